"""Fabrication panels from a planar quad mesh: exact planar polygons, thickness, mitres,
node torsion and the panel schedule (numpy only; the solids and STEP live in
:mod:`pqcad.cad.panels`, the flat patterns in :mod:`pqcad.fabricate.flat`).

Geometry
--------
*Flattening.* Every face gets its least-squares plane (SVD of its vertices), normal
oriented with the face (counter-clockwise seen from the normal, :mod:`pqcad.mesh`). Its
vertices are projected onto that plane only if the largest move is within the planarity
tolerance; faces beyond it are refused (:class:`~pqcad.errors.InputError` listing them)
or, with ``allow_nonplanar=True``, flattened all the same and **flagged** (schedule
column ``flagged``, red in the STEP). Zero-area faces, zero-length edges and
self-intersecting polygons are refused.

*Outside.* ``normal`` is the outward panel normal: the face orientation, or, when a
``normals`` callable (design-surface normals) is given, the face orientation flipped for
the whole mesh when most faces disagree with the design normals. One sign for the whole
mesh, so neighbouring panels always offset to the same side.

*Thickness.* The panel occupies the slab between the levels ``a`` and ``a + t`` along the
outward normal, measured from the flattened face plane (the *reference plane*):
``side="out"``: ``[0, t]``, ``"in"``: ``[-t, 0]``, ``"mid"``: ``[-t/2, t/2]``.

*Edges.* Each panel edge has a side plane ``s . x = d`` (``s`` the unit normal pointing out
of the panel). ``edges="square"``: the plane through the flattened edge perpendicular to
the panel. ``edges="mitre"``: at interior edges the **bisector plane** of the two panels,
shared exactly by both (it contains the mean of the two flattened copies of the mesh edge
and the mean normal ``n_f + n_g``; normal ``u x (n_f + n_g)``), so the two solids lie on
opposite sides of one plane and cannot overlap; boundary edges stay square. A joint gap
moves each panel's side plane at an interior edge back by ``gap / 2`` (both edge styles).
The corners of the reference outline and of the two caps are the intersections of the
level plane with the two side planes of the corner (3 x 3 solves); a straight corner
(parallel side planes) or an edge that would invert (thickness or gap too large for the
mitre) is refused.

*Node torsion.* At each interior vertex the unit normals of the bisector planes of its
edges are stacked (``v x 3``); if the planes share a common axis (a torsion-free node,
as in conical meshes) the matrix has rank 2. ``node_torsion`` is its smallest singular
value, ``node_torsion_deg`` the largest angle by which a bisector plane misses the best
common axis (``node_axis``); NaN at boundary vertices.

Arrays per panel are padded to the largest face size ``k`` with NaN (points) in the
padding; ``sizes`` gives each panel's corner count.
"""
from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pqcad.errors import InputError
from pqcad.geometry.segments import polygons_cross_themselves
from pqcad.io_util import check_target, open_atomic
from pqcad.mesh import as_faces, as_vertices, face_sizes, half_edges, validate
from pqcad.mesh.metrics import absolute_planarity, relative_planarity
from pqcad.units import METRES_PER_UNIT, canonical_unit

__all__ = [
    "FaceRejects",
    "PanelOptions",
    "Panels",
    "build_panels",
    "check_outputs",
    "grid_ids",
    "schedule_rows",
    "write_schedule",
]

SIDES = ("out", "in", "mid")
EDGE_STYLES = ("square", "mitre")
_EDGE_ALIASES = {"square": "square", "mitre": "mitre", "miter": "mitre", "mitred": "mitre",
                 "mitered": "mitre"}

REJECT_REASONS = ("degenerate", "self-intersecting", "not planar within tolerance",
                  "folds onto its neighbour", "straight corner", "inverted edge")


class FaceRejects(InputError):
    """Faces that cannot become panels (exit 2 when raised; ``rejects=True`` leaves them out).

    ``faces`` holds the face indices (of the mesh given to the build) and ``reasons`` one
    reason per face (one of :data:`REJECT_REASONS`).
    """

    def __init__(self, message, faces, reasons):
        super().__init__(message)
        self.faces = np.asarray(faces, dtype=np.int64)
        self.reasons = list(reasons)


# ----------------------------------------------------------------------------------------
# result
# ----------------------------------------------------------------------------------------
@dataclass
class Panels:
    """Planar panels built from a mesh (see the module notes for the geometry).

    Point arrays are ``(m, k, 3)`` padded with NaN; ``sizes[i]`` corners are valid.
    Lengths are in the model unit of the mesh.
    """

    V: np.ndarray                 # (n, 3) input vertices
    F: np.ndarray                 # (m, k) input faces
    ids: list                     # panel names, one per face
    sizes: np.ndarray             # (m,) corners per panel
    thickness: float
    side: str
    edges: str
    gap: float
    levels: tuple                 # (a, b): bottom and top level along ``normal``
    solid: bool                   # solids (t > 0) or zero-thickness faces
    tolerance: dict               # {"kind", "value", "limit_abs"}
    size: float                   # bounding-box diagonal of the mesh
    face_normal: np.ndarray       # (m, 3) unit normal following the face orientation
    normal: np.ndarray            # (m, 3) unit outward normal
    origin: np.ndarray            # (m, 3) centroid of the flattened polygon (on the plane)
    axes: np.ndarray              # (m, 2, 3) in-plane frame e1, e2 (e2 = normal x e1)
    flat: np.ndarray              # (m, k, 3) vertices projected on the best-fit plane
    outline: np.ndarray           # (m, k, 3) section of the panel in the reference plane
    bottom: np.ndarray            # (m, k, 3) cap at level a
    top: np.ndarray               # (m, k, 3) cap at level b
    side_normal: np.ndarray       # (m, k, 3) side plane of edge j (corner j -> j+1)
    side_offset: np.ndarray       # (m, k)
    neighbour: np.ndarray         # (m, k) panel across edge j, -1 on the boundary
    planarity_abs: np.ndarray     # (m,) thesis absolute planarity before flattening
    planarity_rel: np.ndarray     # (m,) thesis relative planarity (rp) before flattening
    move: np.ndarray              # (m,) largest vertex move of the flattening
    planarity_ratio: np.ndarray   # (m,) measured / allowed (> 1: beyond the tolerance)
    flagged: np.ndarray           # (m,) bool: beyond the tolerance, kept (allow_nonplanar)
    area: np.ndarray              # (m,) area of the outline
    area_bottom: np.ndarray       # (m,)
    area_top: np.ndarray          # (m,)
    volume: np.ndarray            # (m,) exact solid volume (prismatoid formula)
    edge_lengths: np.ndarray      # (m, k) outline edge j (corner j -> j+1), NaN padding
    corner_angles: np.ndarray     # (m, k) interior outline angles, radians, in (0, 2 pi)
    diagonal_pairs: list          # [(i, j), ...] corner pairs of the diagonal columns
    diagonals: np.ndarray         # (m, len(diagonal_pairs)), NaN where not a diagonal
    surface_distance: np.ndarray | None   # (m,) largest |distance| to the design surface
    node_torsion: np.ndarray      # (n,) smallest singular value, NaN off interior vertices
    node_torsion_deg: np.ndarray  # (n,)
    node_axis: np.ndarray         # (n, 3)
    warnings: list = field(default_factory=list)
    face_index: np.ndarray | None = None  # (m,) mesh face of each panel (rejects removed)
    rejects: list = field(default_factory=list)  # [{"face", "centre", "reason"}] faces left out
    rejects_file: str | None = None  # where the rejected faces were written (OBJ), if anywhere
    repetition: object = None  # pqcad.fabricate.types.Repetition, set by run_panels

    def __len__(self) -> int:
        return len(self.ids)

    @property
    def count(self) -> int:
        return len(self.ids)

    def corners(self, i: int, which: str = "outline") -> np.ndarray:
        """``(s, 3)`` corners of panel ``i`` of ``outline``, ``bottom``, ``top`` or ``flat``."""
        return getattr(self, which)[i, : int(self.sizes[i])]

    def coords2d(self, which: str = "outline") -> np.ndarray:
        """``(m, k, 2)`` corners in each panel's own plane frame (true shape, model unit)."""
        X = getattr(self, which) - self.origin[:, None, :]
        return np.stack([np.einsum("mki,mi->mk", X, self.axes[:, 0]),
                         np.einsum("mki,mi->mk", X, self.axes[:, 1])], axis=-1)

    def bbox(self) -> np.ndarray:
        """``(2, 3)`` bounding box of all panel corners (both caps)."""
        P = np.concatenate([self.bottom.reshape(-1, 3), self.top.reshape(-1, 3)])
        P = P[np.all(np.isfinite(P), axis=1)]
        return np.stack([P.min(axis=0), P.max(axis=0)])

    def torsion_summary(self) -> dict:
        t = self.node_torsion[np.isfinite(self.node_torsion)]
        a = self.node_torsion_deg[np.isfinite(self.node_torsion_deg)]
        if t.size == 0:
            return {"interior_nodes": 0, "max_sigma": None, "max_angle_deg": None, "worst_vertex": None}
        worst = int(np.nanargmax(self.node_torsion_deg))
        return {"interior_nodes": int(t.size), "max_sigma": float(t.max()),
                "mean_sigma": float(t.mean()), "max_angle_deg": float(a.max()),
                "worst_vertex": worst}


# ----------------------------------------------------------------------------------------
# helpers
# ----------------------------------------------------------------------------------------
def _unit(X):
    L = np.linalg.norm(X, axis=-1, keepdims=True)
    return np.divide(X, L, out=np.zeros_like(X), where=L > 0)


def _dot(a, b):
    return np.einsum("...i,...i->...", a, b)


def _list_faces(faces, ids, limit=12):
    faces = [int(f) for f in faces]
    shown = []
    for f in faces[:limit]:
        shown.append(f"{f} ({ids[f]})" if ids is not None and ids[f] != f"P-{f + 1:04d}" else str(f))
    more = f" (+{len(faces) - limit} more)" if len(faces) > limit else ""
    return ", ".join(shown) + more


def grid_ids(rows, cols) -> list:
    """Panel names ``R03-C07`` from row and column numbers (as given, zero-padded)."""
    rows = np.asarray(rows).astype(np.int64).ravel()
    cols = np.asarray(cols).astype(np.int64).ravel()
    if rows.shape != cols.shape:
        raise InputError(f"row and column ids differ in length ({rows.size} vs {cols.size})")
    wr = max(2, len(str(int(np.abs(rows).max()))) if rows.size else 2)
    wc = max(2, len(str(int(np.abs(cols).max()))) if cols.size else 2)
    return [f"R{int(r):0{wr}d}-C{int(c):0{wc}d}" for r, c in zip(rows, cols)]


def _panel_ids(ids, m):
    if ids is None:
        w = max(4, len(str(m)))
        return [f"P-{i + 1:0{w}d}" for i in range(m)]
    arr = np.asarray(ids, dtype=object) if not isinstance(ids, np.ndarray) else ids
    if isinstance(ids, tuple) and len(ids) == 2 and np.ndim(ids[0]) == 1 and len(ids[0]) == m \
            and not isinstance(ids[0], str):
        out = grid_ids(ids[0], ids[1])  # (rows, cols)
    elif arr.ndim == 2 and arr.shape == (m, 2):
        a = np.asarray(ids)
        if a.dtype.kind not in "iuf":
            raise InputError("row/column ids must be integers")
        out = grid_ids(a[:, 0], a[:, 1])
    else:
        out = [str(s) for s in ids]
    if len(out) != m:
        raise InputError(f"{len(out)} panel ids given for {m} faces")
    bad = [s for s in out if not s.strip() or any(ord(c) < 32 for c in s)]
    if bad:
        raise InputError(f"panel ids must be non-empty printable text, got {bad[0]!r}")
    seen, dup = set(), []
    for s in out:
        if s in seen:
            dup.append(s)
        seen.add(s)
    if dup:
        raise InputError(f"panel ids must be unique: {len(dup)} repeated, first {dup[0]!r}")
    return out


def _resolve_tolerance(tolerance, size):
    """-> (kind, value, absolute floor for rounding)."""
    if tolerance is None:
        return "absolute", 1e-9 * size
    kind = "absolute"
    value = tolerance
    if isinstance(tolerance, (tuple, list)) and len(tolerance) == 2 and isinstance(tolerance[0], str):
        kind, value = tolerance
        if kind not in ("absolute", "relative"):
            raise InputError(f"tolerance kind must be 'absolute' or 'relative', got {kind!r}")
    elif isinstance(tolerance, str):  # read once where the unit is known (pqcad.units.parse_tolerance)
        raise InputError(f"tolerance {tolerance!r}: give (kind, value) or a number in model units "
                         f"(a typed tolerance is read by pqcad.units.parse_tolerance, with the model unit)")
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise InputError(f"tolerance must be a number, got {tolerance!r}") from None
    if not math.isfinite(value) or value < 0:
        raise InputError(f"planarity tolerance must be a finite number >= 0, got {value}")
    return kind, value


def _poly_area(X, n):
    """Signed area of planar polygons ``X`` (ms, s, 3) about normals ``n`` (ms, 3)."""
    o = X[:, :1]
    A = np.cross(X - o, np.roll(X, -1, axis=1) - o).sum(axis=1)
    return 0.5 * _dot(A, n)


# ----------------------------------------------------------------------------------------
# build
# ----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class PanelOptions:
    """Settings of a panels job (lengths in the model unit).

    ``side``, ``edges``, ``gap``, ``tolerance``, ``allow_nonplanar``, ``solid``: see
    :func:`build_panels`. ``density`` (kg/m^3) for the schedule's masses, ``sheet``
    ((w, h) metres, default a 3.21 x 6 m glass sheet) for the DXF nesting,
    ``include_surface``: the design surface in the STEP (used by
    :func:`pqcad.fabricate.run_panels`); ``type_tolerance`` (model unit, default 2 mm) for
    the congruent panel types (:mod:`pqcad.fabricate.types`); ``members`` ((width, depth),
    model unit) for ``IfcMember`` s along the edges in the IFC, None for none.
    """

    side: str = "out"
    edges: str = "square"
    gap: float = 0.0
    tolerance: object = None
    allow_nonplanar: bool = False
    solid: bool | None = None
    density: float = 2500.0
    sheet: tuple | None = None
    include_surface: bool = False
    type_tolerance: float | None = None
    members: tuple | None = None


def build_panels(V, F, thickness, options: PanelOptions | None = None, normals=None, surface_distance=None,
                 ids=None, rejects=False) -> Panels:
    """Planar panels with thickness from a mesh.

    Parameters
    ----------
    V : (n, 3) float array
        Vertices in the model unit.
    F : (m, k) int array
        Faces padded with -1 (quads, or any polygons), oriented (see :mod:`pqcad.mesh`).
    thickness : float
        Panel thickness ``t >= 0`` in the model unit; ``0`` gives zero-thickness faces.
    options : :class:`PanelOptions`, optional
        ``side`` {"out", "in", "mid"}: where the thickness goes relative to the flattened
        face plane. ``edges`` {"square", "mitre"}: side faces square to the panel, or
        mitred on the bisector plane of the two neighbouring panels (boundary edges are
        always square; ``"miter"`` is accepted). ``gap >= 0``: each panel's side plane at an
        interior edge moves back ``gap/2``. ``tolerance``: float, ("absolute"|"relative",
        value) or None: largest allowed flattening move (model units), or relative
        planarity ``rp`` (:func:`pqcad.mesh.metrics.relative_planarity`); ``None``: only
        faces planar to ``1e-9`` of the mesh size. ``allow_nonplanar``: flatten faces beyond
        the tolerance anyway and flag them. ``solid``: ``True`` demands solids (t > 0);
        default solids when ``t > 0``.
    normals : callable, optional
        ``normals(P) -> (p, 3)`` design-surface normals at points ``(p, 3)``; decides
        which side is outside (one sign for the whole mesh).
    surface_distance : (n,) or (m,) array, or callable, optional
        Distances to the design surface per vertex or per face, or
        ``surface_distance(P) -> (p,)`` evaluated at every panel corner and centroid;
        the schedule reports the largest magnitude per panel.
    ids : sequence of str, (m, 2) int array of (row, column), or (rows, cols), optional
        Panel names; default ``P-0001``... (row/column ids give ``R03-C07``).
    rejects : bool
        Leave out the faces that cannot become panels (degenerate, self-intersecting,
        beyond the tolerance without ``allow_nonplanar``, folded onto a neighbour, straight
        corner, inverted edge) instead of raising: they are listed in ``Panels.rejects``
        (mesh face index, centre, reason), ``Panels.face_index`` maps panels to mesh faces
        and default ids ``P-0001``... number the accepted faces in face order.

    Returns
    -------
    Panels

    Raises
    ------
    InputError
        Invalid mesh, bad parameters; without ``rejects`` (:class:`FaceRejects`):
        degenerate or self-intersecting faces, faces beyond the planarity tolerance
        (listed), straight corners or inverted edges in a mitre; with ``rejects``: no
        face left.
    """
    opt = options or PanelOptions()
    V, F = as_vertices(V), as_faces(F)
    validate(V, F)
    ctx = _Context(thickness, opt, normals)
    if not rejects:
        P = _build(V, F, ctx, surface_distance, ids)
        P.face_index = np.arange(len(F))
        return P
    return _build_with_rejects(V, F, ctx, surface_distance, ids)


def _build_with_rejects(V, F, ctx, surface_distance, ids) -> Panels:
    """:func:`build_panels` leaving out, round by round, the faces that cannot be panels."""
    m = len(F)
    user_ids = None if ids is None else _panel_ids(ids, m)
    sd = surface_distance
    per_face = sd is not None and not callable(sd) and np.asarray(sd).size == m != len(V)
    keep = np.arange(m)
    out, why = [], []
    while True:
        Fk = F[keep]
        Fk = Fk[:, : int(face_sizes(Fk).max())]
        try:
            P = _build(V, Fk, ctx, np.asarray(sd).ravel()[keep] if per_face else sd,
                       None if user_ids is None else [user_ids[i] for i in keep])
            break
        except FaceRejects as exc:
            out += keep[exc.faces].tolist()
            why += exc.reasons
            keep = np.delete(keep, exc.faces)
            if keep.size == 0:
                raise InputError(f"no face can become a panel: {reject_summary(why)}; first: {exc}") from None
    P.face_index = keep
    order = np.argsort(out, kind="stable")
    sizes = face_sizes(F)
    P.rejects = [{"face": int(out[i]), "centre": V[F[out[i], :sizes[out[i]]]].mean(axis=0).tolist(),
                  "reason": why[i]} for i in order]
    if P.rejects:
        P.warnings.append(f"{len(P.rejects)} of {m} faces rejected ({reject_summary(why)})")
    return P


def reject_summary(reasons) -> str:
    """``"self-intersecting: 2, degenerate: 1"``: counts per reason, most frequent first."""
    counts = {}
    for r in (x["reason"] if isinstance(x, dict) else x for x in reasons):
        counts[r] = counts.get(r, 0) + 1
    return ", ".join(f"{k}: {v}" for k, v in sorted(counts.items(), key=lambda kv: (-kv[1], kv[0])))


class _Context:
    """The checked parameters of a build: ``t``, ``solid``, ``side``, ``style``, ``gap``,
    ``tolerance``, ``allow_nonplanar``, ``normals``, levels ``a``/``b``."""

    def __init__(self, thickness, opt: PanelOptions, normals):
        try:
            t = float(thickness)
        except (TypeError, ValueError):
            raise InputError(f"thickness must be a number, got {thickness!r}") from None
        if not math.isfinite(t) or t < 0:
            raise InputError(f"thickness must be a finite number >= 0, got {thickness} "
                             f"(use side='in' to put the thickness inside)")
        solid = opt.solid
        if solid is None:
            solid = t > 0
        elif solid and t <= 0:
            raise InputError(f"thickness must be > 0 for solid panels, got {thickness}")
        if opt.side not in SIDES:
            raise InputError(f"side must be one of {', '.join(SIDES)}, got {opt.side!r}")
        style = _EDGE_ALIASES.get(str(opt.edges).lower())
        if style is None:
            raise InputError(f"edges must be 'square' or 'mitre', got {opt.edges!r}")
        try:
            gap = float(opt.gap)
        except (TypeError, ValueError):
            raise InputError(f"gap must be a number, got {opt.gap!r}") from None
        if not math.isfinite(gap) or gap < 0:
            raise InputError(f"joint gap must be a finite number >= 0, got {gap}")
        self.t, self.solid, self.side, self.style, self.gap = t, bool(solid), opt.side, style, gap
        self.tolerance, self.allow_nonplanar, self.normals = opt.tolerance, opt.allow_nonplanar, normals
        self.a, self.b = {"out": (0.0, t), "in": (-t, 0.0), "mid": (-0.5 * t, 0.5 * t)}[opt.side]


def _flatten(V, F, sizes):
    """Best-fit planes and flattening per face size -> dict of per-face arrays."""
    m, k = F.shape
    r = {"flat": np.full((m, k, 3), np.nan), "face_normal": np.zeros((m, 3)), "origin": np.zeros((m, 3)),
         "move": np.zeros(m), "vec_area": np.zeros(m), "min_edge": np.zeros(m),
         "crossing": np.zeros(m, dtype=bool)}
    for s in np.unique(sizes):
        idx = np.flatnonzero(sizes == s)
        P = V[F[idx, :s]]
        Q = P - P.mean(axis=1)[:, None]
        A = 0.5 * np.cross(Q, np.roll(Q, -1, axis=1)).sum(axis=1)
        r["vec_area"][idx] = np.linalg.norm(A, axis=1)
        _, _, vt = np.linalg.svd(Q, full_matrices=False)
        nrm = vt[:, -1, :]
        nrm = np.where((_dot(nrm, A) < 0)[:, None], -nrm, nrm)
        dist = np.einsum("fsi,fi->fs", Q, nrm)
        r["move"][idx] = np.abs(dist).max(axis=1) if s > 3 else 0.0
        X = P - dist[..., None] * nrm[:, None, :] if s > 3 else P.copy()
        r["flat"][idx, :s] = X
        r["face_normal"][idx] = nrm
        r["origin"][idx] = X.mean(axis=1)
        r["min_edge"][idx] = np.linalg.norm(np.roll(X, -1, axis=1) - X, axis=-1).min(axis=1)
        if s > 3:
            r["crossing"][idx] = _self_crossing(X, nrm)
    return r


def _self_crossing(X, nrm):
    """(f,) whether flattened polygons ``X`` (f, s, 3) cross themselves in their plane."""
    e1 = _unit(X[:, 1] - X[:, 0])
    e2 = np.cross(nrm, e1)
    Y = np.stack([_dot(X - X[:, :1], e1[:, None]), _dot(X - X[:, :1], e2[:, None])], axis=-1)
    return polygons_cross_themselves(Y)


def _refuse_degenerate(fl, size, ids):
    degenerate = (fl["vec_area"] <= 1e-12 * size * size) | (fl["min_edge"] <= 1e-9 * size)
    crossing = fl["crossing"] & ~degenerate
    if degenerate.any() or crossing.any():
        bad = np.flatnonzero(degenerate | crossing)
        why = ["degenerate" if degenerate[f] else "self-intersecting" for f in bad]
        if degenerate.any():
            d = np.flatnonzero(degenerate)
            text = (f"{d.size} degenerate face(s) (zero area or a zero-length edge) cannot "
                    f"become panels: faces {_list_faces(d, ids)}")
        else:
            text = f"{bad.size} self-intersecting face(s) cannot become panels: faces {_list_faces(bad, ids)}"
        raise FaceRejects(text, bad, why)


def _planarity(V, F, move, ctx, size, ids):
    """Planarity against the tolerance -> (ap, rp, over, ratio, kind, value, warnings)."""
    kind, tolval = _resolve_tolerance(ctx.tolerance, size)
    ap = absolute_planarity(V, F)
    rp = relative_planarity(V, F)
    measure, floor = (move, 1e-12 * size) if kind == "absolute" else (rp, 1e-12)
    over = measure > tolval + floor
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(tolval > 0, measure / max(tolval, 1e-300), np.where(measure > floor, np.inf, 0.0))
    ratio = np.where(over, np.maximum(ratio, 1.0 + 1e-12), np.minimum(ratio, 1.0))
    warnings = []
    what = f"flattening move {tolval:g}" if kind == "absolute" else f"relative planarity {tolval:g}"
    if over.any():
        bad = np.flatnonzero(over)
        worst = int(bad[np.argmax(measure[bad])])
        text = (f"{bad.size} face(s) beyond the planarity tolerance ({what}; worst face {worst}: "
                f"move {move[worst]:.4g}, rp {rp[worst]:.3g}): faces {_list_faces(bad, ids)}")
        if not ctx.allow_nonplanar:
            raise FaceRejects(text + "; planarise the mesh, raise the tolerance, or allow "
                              "non-planar faces to write them flagged", bad,
                              ["not planar within tolerance"] * bad.size)
        warnings.append(text + "; flattened and flagged")
    return ap, rp, over, ratio, kind, tolval, warnings


def _outside_sign(normals, origin, face_normal, ids, warnings, mesh=None) -> float:
    """+1 or -1 for the whole mesh: the face orientation or its flip, by the design normals.

    A face disagrees with the design surface when its normal does with the design normal at
    its centre's foot and, given ``mesh`` ``(V (n, 3), F (m, k))`` (padded with -1), at each
    of its corners' feet: a thin panel on a strip between two creases (a keel's 5 cm edge at
    1.5 m panels) may have its centre nearer the face beyond a crease than its own, without
    any fold."""
    if normals is None:
        return 1.0
    d = _dot(_design_normals(normals, origin), face_normal)
    sign = -1.0 if np.sum(d < 0) > np.sum(d > 0) else 1.0
    disagree = np.flatnonzero(sign * d < 0)
    if disagree.size and mesh is not None:
        V, F = mesh
        ok = F[disagree] >= 0
        Nc = np.zeros(ok.shape + (3,))
        Nc[ok] = _design_normals(normals, V[F[disagree][ok]])
        dc = np.einsum("fkj,fj->fk", Nc, face_normal[disagree]) * sign
        disagree = disagree[~np.any(ok & (dc > 0), axis=1)]
    if disagree.size:
        warnings.append(f"{disagree.size} face(s) disagree with the design-surface normal "
                        f"(mesh folds over?): faces {_list_faces(disagree, ids)}")
    return sign


def _design_normals(normals, P):
    """The user's ``normals`` callable at ``P (p, 3)``: unit ``(p, 3)``, or one clear error."""
    m = len(P)
    try:
        Nd = np.asarray(normals(P.copy()), dtype=np.float64)
    except InputError:
        raise
    except Exception as exc:  # noqa: BLE001  (a user callable: report it, one line)
        raise InputError(f"design-surface normals callable failed: {type(exc).__name__}: {exc}") from None
    if Nd.shape != (m, 3) or not np.all(np.isfinite(Nd)):
        raise InputError(f"design-surface normals must be finite (p, 3) for p points, got shape {Nd.shape}")
    return _unit(Nd)


def _topology(F, sizes, n):
    """Half-edges with twins -> dict (H, hface, hpos, nxt, twin, interior, neighbour (m, k))."""
    m, k = F.shape
    H, hface, hpos = half_edges(F)
    nxt = (hpos + 1) % sizes[hface]
    key = H[:, 0] * n + H[:, 1]
    order = np.argsort(key)
    skey = key[order]
    rkey = H[:, 1] * n + H[:, 0]
    loc = np.minimum(np.searchsorted(skey, rkey), len(skey) - 1)
    twin = np.where(skey[loc] == rkey, order[loc], -1)
    interior = twin >= 0
    neighbour = np.full((m, k), -1, dtype=np.int64)
    neighbour[hface, hpos] = np.where(interior, hface[np.maximum(twin, 0)], -1)
    return {"H": H, "hface": hface, "hpos": hpos, "nxt": nxt, "twin": twin, "interior": interior,
            "neighbour": neighbour}


def _side_planes(T, flat, face_normal, ctx, shape, ids):
    """Side planes of every panel edge (square, or the shared bisector for a mitre, minus the
    half gap) -> (side_normal (m, k, 3), side_offset (m, k), prim, sb)."""
    hface, hpos, nxt, twin, interior = T["hface"], T["hpos"], T["nxt"], T["twin"], T["interior"]
    A, B = flat[hface, hpos], flat[hface, nxt]
    s_sq = _unit(np.cross(B - A, face_normal[hface]))
    d_sq = _dot(s_sq, A)
    bis_n = np.full((len(hface), 3), np.nan)
    bis_d = np.full(len(hface), np.nan)
    prim = np.flatnonzero(interior & (hface < hface[np.maximum(twin, 0)]))  # once per interior edge
    tw = twin[prim]
    g = hface[tw]
    Ag, Bg = flat[g, nxt[tw]], flat[g, hpos[tw]]  # the twin's head is our tail
    Pm = 0.25 * ((A[prim] + B[prim]) + (Ag + Bg))
    u = _unit((B[prim] - A[prim]) + (Bg - Ag))
    msum = face_normal[hface[prim]] + face_normal[g]
    folded = np.linalg.norm(msum, axis=1) < 1e-6
    if folded.any():
        bad = np.unique(np.concatenate([hface[prim][folded], g[folded]]))
        raise FaceRejects(f"neighbouring faces fold back onto each other (180 degree joint): faces "
                          f"{_list_faces(bad, ids)}", bad, ["folds onto its neighbour"] * bad.size)
    sb = _unit(np.cross(u, msum))
    db = _dot(sb, Pm)
    bis_n[prim], bis_d[prim] = sb, db
    bis_n[tw], bis_d[tw] = -sb, -db
    use_bis = interior & (ctx.style == "mitre")
    side_normal = np.full(shape + (3,), np.nan)
    side_offset = np.full(shape, np.nan)
    side_normal[hface, hpos] = np.where(use_bis[:, None], bis_n, s_sq)
    side_offset[hface, hpos] = np.where(use_bis, bis_d, d_sq) - np.where(interior, 0.5 * ctx.gap, 0.0)
    return side_normal, side_offset, prim, sb


def _caps(flat, normal, origin, side_normal, side_offset, sizes, ctx, ids):
    """Outline and caps: level plane meets the two side planes of each corner -> (outline, bottom, top)."""
    m, k = sizes.size, flat.shape[1]
    shortcut = ctx.style == "square" and ctx.gap == 0.0
    ref = _dot(normal, origin)
    outline, bottom, top = (np.full((m, k, 3), np.nan) for _ in range(3))
    straight = np.zeros(m, dtype=bool)
    for s in np.unique(sizes):
        idx = np.flatnonzero(sizes == s)
        X0, nn = flat[idx, :s], normal[idx]
        if shortcut:
            outline[idx, :s] = X0
            bottom[idx, :s] = X0 + ctx.a * nn[:, None]
            top[idx, :s] = X0 + ctx.b * nn[:, None]
            continue
        S_cur, D_cur = side_normal[idx, :s], side_offset[idx, :s]
        M = np.stack([np.broadcast_to(nn[:, None], S_cur.shape), np.roll(S_cur, 1, axis=1), S_cur], axis=2)
        det = np.linalg.det(M)
        straight[idx] = np.any(np.abs(det) < 1e-9, axis=1)
        Msafe = np.where((np.abs(det) < 1e-9)[..., None, None], np.eye(3), M)
        for lvl, dest in ((0.0, outline), (ctx.a, bottom), (ctx.b, top)):
            rhs = np.stack([np.broadcast_to((ref[idx] + lvl)[:, None], D_cur.shape),
                            np.roll(D_cur, 1, axis=1), D_cur], axis=-1)
            dest[idx, :s] = np.linalg.solve(Msafe, rhs[..., None])[..., 0]
    if straight.any():
        bad = np.flatnonzero(straight)
        raise FaceRejects(f"{bad.size} face(s) have a straight (180 degree) corner, which cannot be "
                          f"mitred or inset: faces {_list_faces(bad, ids)}", bad, ["straight corner"] * bad.size)
    if not shortcut:
        _refuse_inverted(flat, (outline, bottom, top), sizes, ctx, ids)
    return outline, bottom, top


def _refuse_inverted(flat, caps, sizes, ctx, ids):
    size = ctx.size
    inverted = np.zeros(sizes.size, dtype=bool)
    for s in np.unique(sizes):
        idx = np.flatnonzero(sizes == s)
        E0 = np.roll(flat[idx, :s], -1, axis=1) - flat[idx, :s]
        for X in caps:
            E = np.roll(X[idx, :s], -1, axis=1) - X[idx, :s]
            L = np.linalg.norm(E, axis=-1)
            inverted[idx] |= np.any((_dot(E, E0) <= 0) | (L <= 1e-9 * size), axis=1)
    if inverted.any():
        bad = np.flatnonzero(inverted)
        why = "the thickness is too large for the mitre angles" if ctx.style == "mitre" else "the gap is too large"
        raise FaceRejects(f"{bad.size} panel(s) would have an inverted or vanishing edge ({why}, "
                          f"thickness {ctx.t:g}, gap {ctx.gap:g}): faces {_list_faces(bad, ids)}", bad,
                          ["inverted edge"] * bad.size)


def _measures(outline, bottom, top, normal, face_normal, sizes, ctx):
    """Areas, edge lengths, corner angles, diagonals and volumes -> dict."""
    m, k = sizes.size, outline.shape[1]
    r = {"area": np.zeros(m), "area_bottom": np.zeros(m), "area_top": np.zeros(m),
         "edge_lengths": np.full((m, k), np.nan), "corner_angles": np.full((m, k), np.nan)}
    area_mid = np.zeros(m)
    pairs = sorted({(i, j) for s in np.unique(sizes) for i in range(s) for j in range(i + 2, s)
                    if not (i == 0 and j == s - 1)})
    diags = np.full((m, len(pairs)), np.nan)
    for s in np.unique(sizes):
        idx = np.flatnonzero(sizes == s)
        nn, X = normal[idx], outline[idx, :s]
        r["area"][idx] = np.abs(_poly_area(X, nn))
        r["area_bottom"][idx] = np.abs(_poly_area(bottom[idx, :s], nn))
        r["area_top"][idx] = np.abs(_poly_area(top[idx, :s], nn))
        area_mid[idx] = np.abs(_poly_area(0.5 * (bottom[idx, :s] + top[idx, :s]), nn))
        a, b = np.roll(X, -1, axis=1) - X, np.roll(X, 1, axis=1) - X
        r["edge_lengths"][idx, :s] = np.linalg.norm(a, axis=-1)
        ang = np.arctan2(_dot(np.cross(a, b), face_normal[idx][:, None]), _dot(a, b))
        r["corner_angles"][idx, :s] = np.mod(ang, 2 * np.pi)
        for c, (i, j) in enumerate(pairs):
            if j < s and not (i == 0 and j == s - 1):
                diags[idx, c] = np.linalg.norm(X[:, j] - X[:, i], axis=-1)
    if ctx.style == "square" and ctx.gap == 0.0:
        r["volume"] = r["area"] * ctx.t
    else:
        r["volume"] = ctx.t / 6.0 * (r["area_bottom"] + r["area_top"] + 4.0 * area_mid)
    r["diagonal_pairs"], r["diagonals"] = pairs, diags
    return r


def _build(V, F, ctx: _Context, surface_distance, ids) -> Panels:
    """One build of every face of ``(V, F)`` (validated); raises :class:`FaceRejects`."""
    m, k = F.shape
    n = len(V)
    sizes = face_sizes(F)
    ids = _panel_ids(ids, m)
    size = float(np.linalg.norm(V.max(axis=0) - V.min(axis=0))) or 1.0
    ctx.size = size
    fl = _flatten(V, F, sizes)
    _refuse_degenerate(fl, size, ids)
    ap, rp, over, ratio, kind, tolval, warnings = _planarity(V, F, fl["move"], ctx, size, ids)
    flat, face_normal, origin = fl["flat"], fl["face_normal"], fl["origin"]
    normal = _outside_sign(ctx.normals, origin, face_normal, ids, warnings, (V, F)) * face_normal
    e1 = _unit(flat[:, 1] - flat[:, 0] - _dot(flat[:, 1] - flat[:, 0], normal)[:, None] * normal)
    axes = np.stack([e1, np.cross(normal, e1)], axis=1)
    T = _topology(F, sizes, n)
    side_normal, side_offset, prim, sb = _side_planes(T, flat, face_normal, ctx, (m, k), ids)
    outline, bottom, top = _caps(flat, normal, origin, side_normal, side_offset, sizes, ctx, ids)
    meas = _measures(outline, bottom, top, normal, face_normal, sizes, ctx)
    sdist = None
    if surface_distance is not None:
        sdist = _surface_distance(surface_distance, F, sizes, outline, origin, n, m)
    torsion, torsion_deg, axis = _node_torsion(T["H"], T["hface"], prim, sb, T["interior"], n, F)
    return Panels(
        V=V, F=F, ids=ids, sizes=sizes, thickness=ctx.t, side=ctx.side, edges=ctx.style, gap=ctx.gap,
        levels=(ctx.a, ctx.b), solid=ctx.solid,
        tolerance={"kind": kind, "value": tolval, "limit_abs": tolval if kind == "absolute" else None},
        size=size, face_normal=face_normal, normal=normal, origin=origin, axes=axes,
        flat=flat, outline=outline, bottom=bottom, top=top,
        side_normal=side_normal, side_offset=side_offset, neighbour=T["neighbour"],
        planarity_abs=ap, planarity_rel=rp, move=fl["move"], planarity_ratio=ratio,
        flagged=over.copy(), surface_distance=sdist, node_torsion=torsion, node_torsion_deg=torsion_deg,
        node_axis=axis, warnings=warnings, **meas)


def _surface_distance(sd, F, sizes, outline, origin, n, m):
    if callable(sd):
        k = outline.shape[1]
        P = np.concatenate([outline, origin[:, None]], axis=1).reshape(-1, 3)
        ok = np.all(np.isfinite(P), axis=1)
        try:
            d = np.asarray(sd(P[ok]), dtype=np.float64).ravel()
        except InputError:
            raise
        except Exception as exc:  # noqa: BLE001  (a user callable)
            raise InputError(f"surface-distance callable failed: {type(exc).__name__}: {exc}") from None
        if d.shape != (int(ok.sum()),):
            raise InputError(f"surface-distance callable returned {d.shape[0]} values for {int(ok.sum())} points")
        full = np.full(len(P), 0.0)
        full[ok] = np.abs(d)
        return full.reshape(m, k + 1).max(axis=1)
    d = np.asarray(sd, dtype=np.float64).ravel()
    if d.shape == (n,):
        Dv = np.where(F >= 0, np.abs(d)[np.maximum(F, 0)], 0.0)
        return Dv.max(axis=1)
    if d.shape == (m,):
        return np.abs(d)
    raise InputError(f"surface distances must have one value per vertex ({n}) or per face ({m}), "
                     f"got {d.size}")


def _node_torsion(H, hface, prim, sb, interior, n, F):
    torsion = np.full(n, np.nan)
    tdeg = np.full(n, np.nan)
    axis = np.full((n, 3), np.nan)
    boundary = np.zeros(n, dtype=bool)
    boundary[H[~interior].ravel()] = True
    used = np.zeros(n, dtype=bool)
    used[F[F >= 0]] = True
    if prim.size == 0:
        return torsion, tdeg, axis
    vv = np.concatenate([H[prim, 0], H[prim, 1]])
    bb = np.concatenate([sb, sb])
    keep = ~boundary[vv]
    vv, bb = vv[keep], bb[keep]
    order = np.argsort(vv, kind="stable")
    vv, bb = vv[order], bb[order]
    uv, start, cnt = np.unique(vv, return_index=True, return_counts=True)
    for c in np.unique(cnt):
        sel = np.flatnonzero(cnt == c)
        rows = start[sel][:, None] + np.arange(c)[None, :]
        Mx = bb[rows]  # (nv, c, 3)
        if c < 3:
            torsion[uv[sel]] = 0.0
            tdeg[uv[sel]] = 0.0
            axis[uv[sel]] = _unit(np.cross(Mx[:, 0], Mx[:, -1]))
            continue
        _, S, vt = np.linalg.svd(Mx, full_matrices=False)
        a = vt[:, -1, :]
        torsion[uv[sel]] = S[:, -1]
        tdeg[uv[sel]] = np.degrees(np.arcsin(np.clip(np.abs(np.einsum("vci,vi->vc", Mx, a)), 0, 1)).max(axis=1))
        axis[uv[sel]] = a
    return torsion, tdeg, axis


# ----------------------------------------------------------------------------------------
# output checks shared by the writers
# ----------------------------------------------------------------------------------------
def check_outputs(paths, protect=()) -> list:
    """Refuse outputs over protected (input) files, in missing folders, over anything that
    is not a regular file (:func:`pqcad.io_util.check_target`), or twice the same path.
    Returns the paths as :class:`Path`. Nothing is written."""
    out = [Path(p) for p in paths]
    real = [os.path.realpath(os.path.abspath(p)) for p in out]
    if len(set(real)) != len(real):
        raise InputError("the same output path is given twice", out[0])
    return [check_target(p, protect) for p in out]


def _atomic_many(items, protect=()):
    """Write several ``(path, text)`` pairs: all temporaries first, then all renames."""
    with contextlib.ExitStack() as stack:
        for path, text in items:
            stack.enter_context(open_atomic(path, protect)).write(text)


# ----------------------------------------------------------------------------------------
# schedule
# ----------------------------------------------------------------------------------------
def _num(x):
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def schedule_rows(panels: Panels, unit: str, density: float = 2500.0) -> dict:
    """The panel schedule as plain Python data (what :func:`write_schedule` writes to JSON)."""
    u = canonical_unit(unit)
    density = float(density)
    if not math.isfinite(density) or density < 0:
        raise InputError(f"density must be a finite number >= 0 (kg/m^3), got {density}")
    m3 = METRES_PER_UNIT[u] ** 3
    mass = panels.volume * m3 * density
    names = panels.repetition.names if panels.repetition is not None else None
    rows = []
    for i in range(panels.count):
        s = int(panels.sizes[i])
        X = panels.outline[i, :s]
        diag = [{"from": a + 1, "to": b + 1, "length": _num(panels.diagonals[i, c])}
                for c, (a, b) in enumerate(panels.diagonal_pairs) if math.isfinite(panels.diagonals[i, c])]
        rows.append({
            "id": panels.ids[i],
            "face": int(panels.face_index[i]) if panels.face_index is not None else i,
            "corners": X.tolist(),
            "area": float(panels.area[i]),
            "edge_lengths": panels.edge_lengths[i, :s].tolist(),
            "corner_angles_deg": np.degrees(panels.corner_angles[i, :s]).tolist(),
            "diagonals": diag,
            "planarity_abs": float(panels.planarity_abs[i]),
            "planarity_rel": float(panels.planarity_rel[i]),
            "flatten_move": float(panels.move[i]),
            "flagged": bool(panels.flagged[i]),
            "surface_distance": None if panels.surface_distance is None else float(panels.surface_distance[i]),
            "thickness": panels.thickness,
            "volume": float(panels.volume[i]),
            "mass_kg": float(mass[i]),
            "type": names[i] if names else None,
        })
    totals = {
        "panels": panels.count,
        "area": float(panels.area.sum()),
        "volume": float(panels.volume.sum()),
        "mass_kg": float(mass.sum()),
        "flagged": int(panels.flagged.sum()),
        "rejected": len(panels.rejects),
        "max_planarity_abs": float(panels.planarity_abs.max()),
        "max_planarity_rel": float(panels.planarity_rel.max()),
        "max_flatten_move": float(panels.move.max()),
        "max_surface_distance": None if panels.surface_distance is None else float(panels.surface_distance.max()),
        "panel_types": len(panels.repetition.panel_reps) if panels.repetition is not None else None,
    }
    nodes = []
    ok = np.flatnonzero(np.isfinite(panels.node_torsion))
    for v in ok:
        nodes.append({"vertex": int(v), "sigma": float(panels.node_torsion[v]),
                      "angle_deg": float(panels.node_torsion_deg[v])})
    return {
        "unit": u,
        "density_kg_m3": density,
        "thickness": panels.thickness,
        "side": panels.side,
        "edges": panels.edges,
        "gap": panels.gap,
        "tolerance": panels.tolerance,
        "warnings": list(panels.warnings),
        "panels": rows,
        "rejects": [dict(r) for r in panels.rejects],
        "totals": totals,
        "node_torsion": {"summary": panels.torsion_summary(), "nodes": nodes},
    }


def _csv_text(panels: Panels, data: dict) -> str:
    u = data["unit"]
    k = int(panels.sizes.max())
    has_sd = panels.surface_distance is not None
    head = ["id", "face", "corners"]
    for j in range(1, k + 1):
        head += [f"x{j}_{u}", f"y{j}_{u}", f"z{j}_{u}"]
    head.append(f"area_{u}2")
    head += [f"edge{j}_{u}" for j in range(1, k + 1)]
    head += [f"angle{j}_deg" for j in range(1, k + 1)]
    head += [f"diag{a + 1}_{b + 1}_{u}" for a, b in panels.diagonal_pairs]
    head += [f"planarity_abs_{u}", "planarity_rel", f"flatten_move_{u}", "flagged"]
    if has_sd:
        head.append(f"surface_distance_{u}")
    head += [f"thickness_{u}", f"volume_{u}3", "mass_kg"]
    typed = panels.repetition is not None
    if typed:
        head.append("type")

    def f(x):
        return "" if x is None or (isinstance(x, float) and not math.isfinite(x)) else repr(float(x))

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(head)
    for i, r in enumerate(data["panels"]):
        s = int(panels.sizes[i])
        row = [r["id"], r["face"], s]
        for j in range(k):
            row += [f(c) for c in r["corners"][j]] if j < s else ["", "", ""]
        row.append(f(r["area"]))
        row += [f(x) for x in r["edge_lengths"]] + [""] * (k - s)
        row += [f(x) for x in r["corner_angles_deg"]] + [""] * (k - s)
        row += [f(panels.diagonals[i, c]) for c in range(len(panels.diagonal_pairs))]
        row += [f(r["planarity_abs"]), f(r["planarity_rel"]), f(r["flatten_move"]), int(r["flagged"])]
        if has_sd:
            row.append(f(r["surface_distance"]))
        row += [f(r["thickness"]), f(r["volume"]), f(r["mass_kg"])]
        if typed:
            row.append(r["type"])
        w.writerow(row)
    tot = data["totals"]
    row = ["TOTAL", "", tot["panels"]] + [""] * (3 * k) + [f(tot["area"])]
    row += [""] * (2 * k + len(panels.diagonal_pairs))
    row += [f(tot["max_planarity_abs"]), f(tot["max_planarity_rel"]), f(tot["max_flatten_move"]), tot["flagged"]]
    if has_sd:
        row.append(f(tot["max_surface_distance"]))
    row += [f(panels.thickness), f(tot["volume"]), f(tot["mass_kg"])]
    if typed:
        row.append(f"{tot['panel_types']} types")
    w.writerow(row)
    if data.get("rejects"):  # a second table after a blank line: the faces left out
        w.writerow([])
        w.writerow(["rejected_face", f"centre_x_{u}", f"centre_y_{u}", f"centre_z_{u}", "reason"])
        for r in data["rejects"]:
            w.writerow([r["face"]] + [f(c) for c in r["centre"]] + [r["reason"]])
    return buf.getvalue()


def write_schedule(csv_path, json_path, panels: Panels, unit: str, density: float = 2500.0,
                   protect=()) -> dict:
    """Write the panel schedule as CSV and JSON, atomically (both or neither).

    Columns: id, mesh face, corner count, corner coordinates, area, edge lengths (edge j
    runs from corner j to j+1), interior corner angles (degrees), diagonal lengths,
    planarity before flattening (absolute, model units, and relative rp), flattening
    move, flagged, distance to the design surface (when given), thickness, volume, mass
    (kg; ``density`` in kg/m^3, the model unit converted to metres). The last row,
    ``TOTAL``, holds the panel count, total area, volume and mass and the largest
    planarity values. The JSON holds the same per panel plus the node torsion.

    Either path may be ``None`` to skip that file. Returns the JSON data.
    """
    try:
        u = canonical_unit(unit)
    except InputError as exc:
        raise InputError(str(exc), csv_path or json_path) from None
    data = schedule_rows(panels, u, density)
    targets = [p for p in (csv_path, json_path) if p is not None]
    paths = check_outputs(targets, protect)
    items = []
    it = iter(paths)
    if csv_path is not None:
        items.append((next(it), _csv_text(panels, data)))
    if json_path is not None:
        items.append((next(it), json.dumps(data, indent=1, allow_nan=False, default=_json_default) + "\n"))
    if items:
        _atomic_many(items, protect)
    return data


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer, np.bool_)):
        return o.item()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")
