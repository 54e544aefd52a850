"""Planar relaxation by dynamic relaxation (thesis section 4.5, appendix 7.3 "Dynamic Relaxation").

The algorithm (thesis 4.5.3-4.5.4), per cycle ``i``, vectorised over all vertices:

1. planar pulling forces, eq. 4.34-4.35: for every quad and each of its corners ``p`` the
   *out of planarity vector* ``vp = p_r - p`` to the root point ``p_r``, the orthogonal
   projection of ``p`` onto the plane through the face's *other three* vertices (eq. 2.4);
   ``fp = sum vp`` over the quads adjacent to the vertex. Triangles and larger polygons
   get no force (the thesis optimises quads only; they are reported in
   :attr:`DRResult.ignored_faces`). Optional extras of the general DR box: a nodal load
   in global z (``nodal_load``; negative for form finding) and perimeter edge cables
   ``k (p_n - p)`` (``edge_stiffness``; off by default because the thesis disables "Edge
   Stiff" for "Planar Rlx").
2. weighted residual, eq. 4.24 / 4.36: ``r' = (fp[i] + acc[i-1] M + vel[i-1] C) - fp[i-1]``
   with fictitious mass ``M`` (``mass``, "Node Mass") and fictitious damping ``C``; acc, vel
   and f start at zero.
3. velocity, eq. 4.26-4.28: ``vel[i] = vel[i-1] F1/F2 + r'/F2``, ``F1 = M/dt - C/2``,
   ``F2 = M/dt + C/2``; eq. 4.29: ``acc = vel[i] - vel[i-1]``.
4. position, eq. 4.30: ``p[i] = p[i-1] + vel[i] dt``.
5. boundary conditions: control objects (eq. 4.31 snap / attract, via
   :func:`pqcad.subdivision.controls.apply_controls`), then the "Max Displace" limit (distance of a
   non-constrained vertex from its start position), then the fixed vertices (reset
   exactly to their start positions, their velocity zeroed).
6. nodal residual ``r = p[i] - p[i-1]`` (eq. 4.32), global residual ``R = sum |r|``
   (eq. 4.33).

Not in the thesis: the no-fold guard (:mod:`pqcad.planarize.nofold`, ``guard=FoldGuard()``, on by
default): after step 5 the vertices of every quad that the cycle would fold (a corner sine
in the start tangent plane below its floor) or collapse (an edge below 0.3 of its start
length) are held at their previous positions and restart at rest.

Stop when the largest relative planarity (``kind="relative"``, "Planar Rlx %") or
absolute planarity (``kind="absolute"``, "Planar Rlx abs") of the quads is ``<=
tolerance`` (reason ``"tolerance"``, converged), when ``R < residual`` (``"residual"``),
after ``max_cycles`` (``"cycles"``), when ``progress`` returns False (``"aborted"``) or
when the coordinates stop being finite or grow beyond 1e6 x the start extent
(``"diverged"``). Not reaching the target is not an exception here; callers (the CLI)
raise :class:`pqcad.errors.NotReachedError` from ``converged`` if they want exit code 3.

Parameter readings (appendix 7.3)
---------------------------------
``damping``
    The box's "Damping" value ``D``; "for the default value = 1.00 the DL process will be
    executed as an undamped system. Only values larger than 1.00 will consider damping",
    so the viscous coefficient is ``C = D - 1`` (``D >= 1``).
``time_step`` / ``auto_step``
    With "Auto Step" "the program will automatically evaluate a step value which ensures a
    stable process". Linearising the scheme above for a force ``f = -K x`` gives the
    velocity recurrence ``a v[i+1] - (a + M - K dt) v[i] + M v[i-1] = 0`` with
    ``a = M/dt + C/2``; by the Jury criterion it is stable iff ``dt <= 1`` (or ``C`` large)
    and ``K dt^2 < 2 M (1 + dt) + C dt``. The auto step solves
    ``K dt^2 = s (2 M (1 + dt) + C dt)`` (``s = 0.9``, ``dt <= 1``) for ``K`` a Gershgorin
    bound of the force Jacobian at the start: per vertex the sum over its quads of
    ``1 + |a| + |b| + |c|``, ``(a, b, c)`` the affine coordinates of the vertex relative to
    the other three corners (4 for a parallelogram), plus ``2 k`` per perimeter cable.
    (The thesis screenshots show steps 0.5 / 0.1667 / 0.0625 for edge stiffness 1 / 5 / 15,
    i.e. ``1 / (1 + k)``, for the *cable* DR; for planar relaxation there is no formula in
    the text.) ``auto_step=False`` uses ``time_step``. For a regular quad grid the bound is
    16 (4 quads x 4) and the auto step about 0.40; the 0.5 of the thesis's own planar run
    (appendix 7.4 screenshot) violates the criterion for the grid's checkerboard mode
    (16 x 0.25 > 3) and indeed oscillates/diverges on the paraboloid and ellipsoid tests,
    so the thesis's forces must have been scaled differently (its 7.4 box shows a "Force
    Scale 0.10"); only ``K / M`` enters the scheme, so a force scale ``s`` is ``mass = 1/s``.
``edge_stiffness``
    Stiffness of the perimeter cables relative to the (unit) planar forces; 0 = no cables.
``max_displacement``
    "Max Displace": 0 or None = unlimited.
``smoothing_every``
    "Smoothing Frq": every N cycles one Catmull-Clark smoothing step
    (:func:`pqcad.subdivision.catmull_clark.smooth`, naked edges fixed); 0 = never.
``merge_tol``
    "Auto-Merge": vertices closer than this are merged (:func:`pqcad.mesh.merge_close_vertices`)
    before the first cycle and whenever two come closer during the run; the faces and the
    fixed mask are re-indexed, the result carries the new ``F``.
``kinetic``
    Not in the thesis (which uses viscous damping only): experimental kinetic damping
    (restart the integrator at kinetic-energy peaks). Off by default; it helps on the small
    tests (2 x 2: 9 cycles) but stalls on the paraboloid test (no convergence in 20,000).

Iteration counts are the number of cycles ("Cycle 26 of 1000" in the thesis report line);
a mesh already at the target returns after 0 cycles.

The log (thesis 7.4, "planar_rlx_log": Iterations, Residual_%, Displacements, Face
Continuity, Edge Continuity) has one row per cycle with the columns :data:`LOG_COLUMNS`:
``iteration``, ``residual_pct`` (100 x max rp: the planarity residual the "Planar Rlx %"
mode stops on), ``residual`` (eq. 4.33), ``displacement`` (largest distance of a vertex from
its start position), ``face_continuity`` and ``edge_continuity`` (largest fc / ec over the
vertices, degrees, thesis 5.2.2-5.2.3), ``max_rp``, ``max_ap``, ``time_step``.
"""
from __future__ import annotations

import math
import numbers
import time
from dataclasses import dataclass, field, fields, replace

import numpy as np

from pqcad.errors import InputError
from pqcad.io_util import write_text
from pqcad.mesh import as_faces, corner_table, edge_faces, edges, face_sizes, merge_close_vertices, validate
from pqcad.mesh.metrics import diagonal_planarity, vector_angle, vertex_classes
from pqcad.planarize.nofold import FoldGuard, FoldSummary, Guard
from pqcad.subdivision.catmull_clark import smooth as smooth_fn, vertex_kind
from pqcad.subdivision.controls import apply_controls

__all__ = [
    "LOG_COLUMNS",
    "DROptions",
    "DRResult",
    "PlanarityMonitor",
    "auto_time_step",
    "planar_forces",
    "relax",
    "write_log_csv",
]

LOG_COLUMNS = ("iteration", "residual_pct", "residual", "displacement", "face_continuity",
               "edge_continuity", "max_rp", "max_ap", "time_step")

_SAFETY = 0.9
_DEGEN = 1e-12
_BLOWUP = 1e6  # |coordinate| > 1e6 x the start extent: diverged


@dataclass
class DRResult(FoldSummary):
    """Result of :func:`relax` (and :func:`pqcad.planarize.shapeup.shapeup`).

    Attributes
    ----------
    V : (n, 3) float64
        Final vertex positions.
    iterations : int
        Cycles run.
    converged : bool
        The planarity target was reached.
    reason : str
        ``"tolerance"``, ``"residual"``, ``"cycles"`` or ``"diverged"``.
    log_rows : list of dict
        One row per cycle (keys :data:`LOG_COLUMNS`), plus row 0 for the start state.
    seconds : float
        Wall time.
    F : (m, k) int64
        Faces (re-indexed if vertices were merged, else the input faces).
    fixed : (n,) bool
        Fixed mask (re-indexed like ``F``).
    ignored_faces : (j,) int64
        Non-quad faces of the input that were not optimised.
    max_rp, max_ap : float
        Final largest relative / absolute planarity of the quads.
    time_step : float
        Time step used (auto step or the given one).
    min_edge_ratio, min_corner_sine, min_signed_area_ratio : float
        No-fold summary of the final mesh (:meth:`pqcad.planarize.nofold.Guard.summary`).
    """

    V: np.ndarray
    iterations: int
    converged: bool
    reason: str
    log_rows: list = field(default_factory=list)
    seconds: float = 0.0
    F: np.ndarray | None = None
    fixed: np.ndarray | None = None
    ignored_faces: np.ndarray | None = None
    max_rp: float = math.nan
    max_ap: float = math.nan
    time_step: float = math.nan


# ----------------------------------------------------------------------------------------
# checks
# ----------------------------------------------------------------------------------------
def checked_number(x, what, lo=None, lo_open=False, allow_none=False):
    """``x`` as a finite float at or above ``lo`` (above it with ``lo_open``), else InputError
    naming ``what``; None stays None with ``allow_none``."""
    if x is None and allow_none:
        return None
    if isinstance(x, bool) or not isinstance(x, numbers.Real) or not math.isfinite(x):
        raise InputError(f"{what} must be a finite number, got {x!r}")
    x = float(x)
    if lo is not None and (x <= lo if lo_open else x < lo):
        raise InputError(f"{what} must be {'>' if lo_open else '>='} {lo:g}, got {x:g}")
    return x


def checked_int(x, what, lo=0):
    """``x`` as an int at or above ``lo``, else InputError naming ``what``."""
    if isinstance(x, bool) or not isinstance(x, numbers.Integral) or x < lo:
        raise InputError(f"{what} must be an integer >= {lo}, got {x!r}")
    return int(x)


def _fixed_mask(fixed, n):
    if fixed is None:
        return np.zeros(n, dtype=bool)
    a = np.asarray(fixed)
    if a.dtype == bool:
        if a.shape != (n,):
            raise InputError(f"fixed mask has {a.size} entries, the mesh has {n} vertices")
        return a.copy()
    if a.size == 0:
        return np.zeros(n, dtype=bool)
    if a.dtype.kind not in "iu" or a.ndim != 1:
        raise InputError("fixed must be a boolean mask or a list of vertex indices")
    if a.min() < 0 or a.max() >= n:
        raise InputError(f"fixed vertex index out of range 0..{n - 1}")
    m = np.zeros(n, dtype=bool)
    m[a] = True
    return m


def prepare_mesh(V, F, tolerance, kind, fixed):
    """Shared input checks of :func:`relax` and :func:`pqcad.planarize.shapeup.shapeup`.

    Returns ``V`` (float64 copy), ``F`` (int64), the quad indices, the ignored face
    indices, the fixed mask and ``kind``.
    """
    tol = checked_number(tolerance, "tolerance", lo=0.0, lo_open=True)
    if kind not in ("relative", "absolute", "diagonal"):
        raise InputError(f"kind must be 'relative', 'absolute' or 'diagonal', got {kind!r}")
    validate(V, F)
    V = np.array(V, dtype=np.float64)
    F = as_faces(F).copy()
    s = face_sizes(F)
    quads = np.flatnonzero(s == 4)
    ignored = np.flatnonzero(s != 4)
    if len(quads) == 0:
        raise InputError(f"mesh has no quad faces ({len(F)} faces, sizes "
                         f"{', '.join(map(str, sorted(set(s.tolist()))))}): planar relaxation "
                         f"optimises quads only")
    fx = _fixed_mask(fixed, len(V))
    return V, F, quads, ignored, fx, tol


# ----------------------------------------------------------------------------------------
# planarity of quads (vectorised)
# ----------------------------------------------------------------------------------------
class QuadEval:
    """One evaluation of all quad corners: planes, planarity and planar forces.

    ``Fq`` (q, 4) quads; corner ``i`` of a quad is measured against the plane of corners
    ``i+1, i+2, i+3`` (cyclic). Index arrays are built once.
    """

    def __init__(self, Fq, n):
        Fq = np.asarray(Fq, dtype=np.int64)
        self.q = len(Fq)
        self.n = n
        self.I0 = Fq.ravel()
        self.I1 = np.roll(Fq, -1, axis=1).ravel()
        self.I2 = np.roll(Fq, -2, axis=1).ravel()
        self.I3 = np.roll(Fq, -3, axis=1).ravel()

    def __call__(self, V, forces=True):
        """Return ``(rp, ap, f)``: per-quad planarity and the (n, 3) forces (or None)."""
        P, A, B, C = V[self.I0], V[self.I1], V[self.I2], V[self.I3]
        u, w, x = B - A, C - A, P - A
        nx = u[:, 1] * w[:, 2] - u[:, 2] * w[:, 1]
        ny = u[:, 2] * w[:, 0] - u[:, 0] * w[:, 2]
        nz = u[:, 0] * w[:, 1] - u[:, 1] * w[:, 0]
        n2 = nx * nx + ny * ny + nz * nz
        uu = np.einsum("ij,ij->i", u, u)
        ww = np.einsum("ij,ij->i", w, w)
        ok = (n2 > (_DEGEN * _DEGEN) * uu * ww) & (n2 > 0)
        n2s = np.where(ok, n2, 1.0)
        num = np.where(ok, x[:, 0] * nx + x[:, 1] * ny + x[:, 2] * nz, 0.0)
        d = np.abs(num) / np.sqrt(n2s)                      # distance to the plane
        diag = np.sqrt(np.einsum("ij,ij->i", B - P, B - P))  # diagonal through corner
        rel = np.divide(d, diag, out=np.zeros_like(d), where=diag > 0)
        ap = d.reshape(self.q, 4).max(axis=1)
        rp = rel.reshape(self.q, 4).max(axis=1)
        if not forces:
            return rp, ap, None
        t = -num / n2s                                      # eq. 4.35: p_r = p + t n
        f = np.empty((self.n, 3))
        f[:, 0] = np.bincount(self.I0, weights=t * nx, minlength=self.n)
        f[:, 1] = np.bincount(self.I0, weights=t * ny, minlength=self.n)
        f[:, 2] = np.bincount(self.I0, weights=t * nz, minlength=self.n)
        return rp, ap, f


def quad_planarity(V, Fq):
    """``(rp, ap)`` per quad, the same values as :mod:`pqcad.mesh.metrics` (quads only)."""
    V = np.asarray(V, dtype=np.float64)
    rp, ap, _ = QuadEval(Fq, len(V))(V, forces=False)
    return rp, ap


def planar_forces(V, Fq):
    """Planar pulling forces (eq. 4.34-4.35) on all vertices.

    Parameters
    ----------
    V : (n, 3) float array
    Fq : (q, 4) int array
        The quads.

    Returns
    -------
    f : (n, 3) float64
        ``sum over adjacent quads of (p_r - p)``, ``p_r`` the projection of the vertex onto
        the plane through the quad's other three vertices.
    """
    V = np.asarray(V, dtype=np.float64)
    return QuadEval(Fq, len(V))(V)[2]


def scatter_add(idx, X, n):
    """``(n, 3)``: the rows of ``X (k, 3)`` summed into the vertices ``idx (k,)``."""
    out = np.empty((n, 3))
    for c in range(3):
        out[:, c] = np.bincount(idx, weights=X[:, c], minlength=n)
    return out


def auto_time_step(V, F, mass=1.0, damping=1.0, edge_stiffness=0.0, fixed=None):
    """The "Auto Step" time step (module docstring): stable for the linearised scheme.

    Parameters
    ----------
    V, F : mesh (quads are used)
    mass, damping, edge_stiffness : as in :func:`relax`
    fixed : (n,) bool, optional
        Fixed vertices carry no force and are left out of the bound.

    Returns
    -------
    dt : float in (0, 1]
    """
    V = np.asarray(V, dtype=np.float64)
    F = as_faces(F)
    Fq = F[face_sizes(F) == 4][:, :4]
    cab = _perimeter_edges(F) if edge_stiffness > 0 else None
    return _auto_dt(V, Fq, cab, float(mass), float(damping) - 1.0, float(edge_stiffness),
                    fixed)


def _auto_dt(V, Fq, cab, M, C, k_edge, fixed=None):
    Kv = _stiffness_vec(V, Fq, len(V), cab, k_edge)
    if fixed is not None:
        Kv[fixed] = 0.0
    Kb = float(Kv.max()) if len(Kv) else 0.0
    if Kb <= 0:
        return 1.0
    s = _SAFETY
    bq = s * (2 * M + C)
    dt = (bq + math.sqrt(bq * bq + 8 * s * M * Kb)) / (2 * Kb)
    return float(min(1.0, dt))


def _stiffness_vec(V, Fq, n, cab, k_edge):
    P = V[Fq]
    A = np.roll(P, -1, axis=1)
    B = np.roll(P, -2, axis=1)
    C = np.roll(P, -3, axis=1)
    e1, e2, x = B - A, C - A, P - A
    g11 = np.einsum("qki,qki->qk", e1, e1)
    g12 = np.einsum("qki,qki->qk", e1, e2)
    g22 = np.einsum("qki,qki->qk", e2, e2)
    r1 = np.einsum("qki,qki->qk", x, e1)
    r2 = np.einsum("qki,qki->qk", x, e2)
    det = g11 * g22 - g12 ** 2
    ok = det > 1e-12 * g11 * g22
    with np.errstate(divide="ignore", invalid="ignore"):
        b = np.where(ok, (g22 * r1 - g12 * r2) / det, 1.0)
        c = np.where(ok, (g11 * r2 - g12 * r1) / det, 1.0)
    a = 1.0 - b - c
    row = 1.0 + np.abs(a) + np.abs(b) + np.abs(c)
    K = np.bincount(Fq.ravel(), weights=row.ravel(), minlength=n)
    if cab is not None and len(cab) and k_edge > 0:
        K += np.bincount(cab.ravel(), minlength=n) * 2.0 * k_edge
    return K


def _perimeter_edges(F):
    E = edges(F)
    EF = edge_faces(F)
    return E[EF[:, 1] < 0]


# ----------------------------------------------------------------------------------------
# monitoring: planarity + continuity with precomputed topology
# ----------------------------------------------------------------------------------------
class PlanarityMonitor:
    """Per-cycle log values (:data:`LOG_COLUMNS`) with the topology computed once.

    ``face_continuity`` / ``edge_continuity`` agree with :func:`pqcad.mesh.metrics.face_continuity`
    and :func:`pqcad.mesh.metrics.edge_continuity` (maxima, in degrees).
    """

    def __init__(self, V0, F, quads, continuity=True):
        self.V0 = np.array(V0, dtype=np.float64)
        self.F = F
        self.Fq = F[quads][:, :4]
        self.continuity = continuity
        n = len(V0)
        if continuity:
            self.face, _, self.cur, self.nxt, self.prv = corner_table(F)
            E = edges(F)
            EF = edge_faces(F)
            inner = EF[:, 1] >= 0
            self.ef = EF[inner]
            self.ei = E[inner]
            val, bnd, nf = vertex_classes(self.V0, F)
            v = val.astype(np.float64)
            with np.errstate(divide="ignore", invalid="ignore"):
                ideal = np.where(~bnd, 2 * np.pi / v,
                                 np.where(nf == 1, 0.5 * np.pi / (v - 1), np.pi / (v - 1)))
            self.ideal_c = ideal[self.cur]
            self.m = F.shape[0]
            self.n = n

    def _normals(self, V):
        p = V[self.cur]
        cn = np.cross(p - V[self.prv], V[self.nxt] - p)
        L = np.linalg.norm(cn, axis=1, keepdims=True)
        cn = np.divide(cn, L, out=np.zeros_like(cn), where=L > 0)
        acc = scatter_add(self.face, cn, self.m)
        L = np.linalg.norm(acc, axis=1, keepdims=True)
        return np.divide(acc, L, out=np.zeros_like(acc), where=L > 0)

    def row(self, V, iteration, residual, dt, rp=None, ap=None):
        if rp is None:
            rp, ap = quad_planarity(V, self.Fq)
        disp = float(np.sqrt(((V - self.V0) ** 2).sum(axis=1)).max())
        fc = ec = math.nan
        if self.continuity:
            if len(self.ef):
                N = self._normals(V)
                fc = float(np.degrees(vector_angle(N[self.ef[:, 0]], N[self.ef[:, 1]]).max()))
            else:
                fc = 0.0
            ang = vector_angle(V[self.nxt] - V[self.cur], V[self.prv] - V[self.cur])
            ec = float(np.degrees(np.abs(ang - self.ideal_c).max()))
        mrp, map_ = float(rp.max()), float(ap.max())
        return {"iteration": int(iteration), "residual_pct": 100.0 * mrp,
                "residual": float(residual), "displacement": disp,
                "face_continuity": fc, "edge_continuity": ec,
                "max_rp": mrp, "max_ap": map_, "time_step": float(dt)}


def write_log_csv(path, rows):
    """Write log rows (dicts with :data:`LOG_COLUMNS`) as CSV, atomically (temp + rename).

    Parameters
    ----------
    path : str or path-like
    rows : sequence of dict

    Returns
    -------
    pathlib.Path
    """
    lines = [",".join(LOG_COLUMNS)]
    for r in rows:
        vals = []
        for c in LOG_COLUMNS:
            v = r.get(c, "")
            if isinstance(v, float):
                vals.append(repr(v) if math.isfinite(v) else "nan")
            else:
                vals.append(str(v))
        lines.append(",".join(vals))
    return write_text(path, "\n".join(lines) + "\n")


# ----------------------------------------------------------------------------------------
# the relaxation
# ----------------------------------------------------------------------------------------
@dataclass
class DROptions:
    """Settings of :func:`relax` (the thesis's "Planar Rlx" box, appendix 7.3).

    Attributes
    ----------
    max_cycles : int >= 0
        "Cycles" limit.
    residual : float >= 0
        Stop when ``R = sum |p[i] - p[i-1]|`` (eq. 4.33, model units) drops below this
        (0 disables; the thesis box default is 0.010).
    damping : float >= 1
        "Damping": 1 = undamped, viscous ``C = damping - 1``.
    edge_stiffness : float >= 0
        Perimeter cable stiffness (0 = no cables).
    max_displacement : float >= 0
        "Max Displace" (0 or None = unlimited), model units.
    nodal_load : float
        "Nodal Load" in global z per vertex (negative = downward, form finding).
    mass : float > 0
        "Node Mass" ``M``.
    time_step : float > 0
        "Step" used when ``auto_step`` is False.
    auto_step : bool
        "Auto Step": evaluate a stable step (see module docstring).
    smoothing_every : int >= 0
        "Smoothing Frq": a Catmull-Clark smoothing step every N cycles (0 = never).
    merge_tol : float, optional
        "Auto-Merge" distance.
    kinetic : bool
        Experimental kinetic damping (not in the thesis; see the module docstring).
    continuity : bool
        Compute the face/edge continuity log columns (the slowest part of the log).
    control_kind : (n,) int array, optional
        Vertex kinds for controls with ``applies_to="boundary"/"corners"``; computed with
        :func:`pqcad.subdivision.catmull_clark.vertex_kind` when needed and not given.
    guard : :class:`pqcad.planarize.nofold.FoldGuard`, optional
        No-fold guard (default on: corners convex, no edge below 0.3 of its start length):
        after each cycle the vertices of a quad that would fold or collapse are *held* at
        their previous positions and restart at rest. The log rows get ``min_edge_ratio``,
        ``min_corner_sine`` (in the tangent planes of the previous cycle) and ``held``
        (vertices held in that cycle). With ``merge_tol`` (merging collapses edges on
        purpose) the default is no guard.
    watch : :class:`pqcad.planarize.deviation.DeviationWatch`, optional
        The deviation limit as a stopping rule: called after every cycle; the run stops
        (reason ``"deviation"``) at the first cycle with a vertex beyond the limit, and a run
        that misses the target returns the watch's flattest iterate within the limit.
    """

    max_cycles: int = 20000
    residual: float = 0.0
    damping: float = 1.0
    edge_stiffness: float = 0.0
    max_displacement: float | None = 0.0
    nodal_load: float = 0.0
    mass: float = 1.0
    time_step: float = 0.01
    auto_step: bool = True
    smoothing_every: int = 0
    merge_tol: float | None = None
    kinetic: bool = False
    continuity: bool = True
    control_kind: np.ndarray | None = None
    guard: FoldGuard | None = None
    watch: object = None

    @classmethod
    def merged(cls, options, settings: dict):
        """``options`` (default ``cls()``) with the fields named in ``settings`` replaced;
        an unknown name is a ``TypeError`` as for any keyword argument."""
        base = options if options is not None else cls()
        if not isinstance(base, cls):
            raise InputError(f"options must be a {cls.__name__}, got {type(base).__name__}")
        unknown = sorted(set(settings) - {f.name for f in fields(cls)})
        if unknown:
            raise TypeError(f"got an unexpected keyword argument {unknown[0]!r}")
        return replace(base, **settings)

    def checked(self) -> "DROptions":
        """A copy with every setting checked (:class:`pqcad.errors.InputError`)."""
        return replace(
            self, max_cycles=checked_int(self.max_cycles, "max_cycles"), residual=checked_number(self.residual, "residual", lo=0.0),
            damping=checked_number(self.damping, "damping", lo=1.0),
            edge_stiffness=checked_number(self.edge_stiffness, "edge_stiffness", lo=0.0),
            max_displacement=checked_number(0.0 if self.max_displacement is None else self.max_displacement,
                                  "max_displacement", lo=0.0),
            nodal_load=checked_number(self.nodal_load, "nodal_load"), mass=checked_number(self.mass, "mass", lo=0.0, lo_open=True),
            time_step=checked_number(self.time_step, "time_step", lo=0.0, lo_open=True),
            smoothing_every=checked_int(self.smoothing_every, "smoothing_every"),
            merge_tol=None if self.merge_tol is None else checked_number(self.merge_tol, "merge_tol", lo=0.0))


def target_value(kind, row, V=None, Fq=None):
    """The value the stop test compares with the tolerance: max rp, max ap or (``kind``
    ``"diagonal"``) the max diagonal planarity, read from a log row (``max_dp``)."""
    return row["max_rp"] if kind == "relative" else row["max_ap"] if kind == "absolute" else row["max_dp"]


def with_diagonal(row, kind, V, Fq):
    """The log ``row`` with the max diagonal planarity of ``V``, ``Fq (m, 4)`` when ``kind`` is "diagonal"."""
    if kind == "diagonal":
        row["max_dp"] = float(np.nanmax(diagonal_planarity(V, Fq)[0]))
    return row


@np.errstate(over="ignore", invalid="ignore")
def relax(V, F, tolerance, kind="relative", fixed=None, controls=(), options: DROptions | None = None,
          log=None, progress=None, **settings):
    """Planarise the quads of a mesh by dynamic relaxation (thesis 4.5, "Planar Rlx").

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, k) int array
        Padded faces; only quads are optimised (others are kept and reported).
    tolerance : float > 0
        Target: max relative planarity (``kind="relative"``, dimensionless, 0.01 = 1 %),
        max absolute planarity (``kind="absolute"``, model units) or max diagonal planarity
        (``kind="diagonal"``, :func:`pqcad.mesh.metrics.diagonal_planarity`) of the quads.
    kind : {"relative", "absolute", "diagonal"}
    fixed : (n,) bool mask or int indices, optional
        Vertices that never move (kept bit-exact).
    controls : sequence of control objects
        :mod:`pqcad.subdivision.controls` protocol, applied every cycle (eq. 4.31).
    options : DROptions, optional
        The box's settings (:class:`DROptions`).
    log : path, optional
        Write the per-cycle log CSV there at the end (:func:`write_log_csv`).
    progress : callable(row) -> None, optional
        Called after every cycle with the log row; returning ``False`` aborts (reason
        ``"aborted"``).
    **settings
        Any :class:`DROptions` field by keyword (``max_cycles``, ``damping``,
        ``continuity``, ``guard``, ...), overriding ``options``.

    Returns
    -------
    DRResult

    Raises
    ------
    InputError
        tolerance <= 0 or not finite, NaN / inf coordinates, invalid mesh, no quads,
        every vertex of the quads fixed while the target is not met, bad parameters.
    """
    t0 = time.perf_counter()
    o = DROptions.merged(options, settings)
    V, F, quads, ignored, fx, tol = prepare_mesh(V, F, tolerance, kind, fixed)
    run = _Relaxation(V, F, quads, fx, o.checked(), kind, tol, controls)
    rows, reason, it = run.loop(progress, o.watch)
    Vout, max_rp, max_ap = returned_iterate(run.V, rows[-1], o.watch, reason, it, run.Fq)
    res = DRResult(V=Vout, iterations=it, converged=reason == "tolerance", reason=reason,
                   log_rows=rows, F=run.F, fixed=run.fx, ignored_faces=ignored.copy(),
                   max_rp=max_rp, max_ap=max_ap, time_step=run.dt)
    grd = run.grd if run.grd is not None else Guard(run.V0, run.Fq, edges(run.F), FoldGuard())
    res.min_edge_ratio, res.min_corner_sine, res.min_signed_area_ratio = grd.summary(Vout)
    if log is not None:
        write_log_csv(log, rows)
    res.seconds = time.perf_counter() - t0
    return res


def returned_iterate(V, last_row, watch, reason, iterations, Fq):
    """What a relaxation returns: its last iterate, or (a :class:`DeviationWatch` ``watch``
    given and the target missed) the watch's flattest iterate within the deviation.

    Returns
    -------
    V : (n, 3) float
    max_rp, max_ap : float: its largest relative and absolute planarity
    """
    if watch is None or reason == "tolerance" or watch.best_iteration == iterations:
        return V, last_row["max_rp"], last_row["max_ap"]
    rp, ap = quad_planarity(watch.best_V, Fq)
    return watch.best_V, float(rp.max()), float(ap.max())


class _Relaxation:
    """The state of one dynamic relaxation (positions, velocities, forces, topology)."""

    def __init__(self, V, F, quads, fx, o: DROptions, kind, tol, controls):
        self.o, self.kind, self.tol = o, kind, tol
        self.controls = list(controls or ())
        self.C = o.damping - 1.0
        if o.merge_tol is not None:
            n_in = len(V)
            V, F, fx, _, I_new = _merge(V, F, fx, o.merge_tol, with_rep=True)
            if len(V) != n_in:
                self.controls = [_remap_control(c, I_new, len(V)) for c in self.controls]
            quads = np.flatnonzero(face_sizes(F) == 4)
            if len(quads) == 0:
                raise InputError("no quad faces left after merging close vertices")
        self.V, self.F, self.fx, self.quads = V, F, fx, quads
        self.Fq = Fq = F[quads][:, :4]
        in_quad = np.zeros(len(V), dtype=bool)
        in_quad[Fq.ravel()] = True
        if np.all(fx[in_quad]):
            rp, ap = quad_planarity(V, Fq)
            row = with_diagonal({"max_rp": float(rp.max()), "max_ap": float(ap.max())}, kind, V, Fq)
            if target_value(kind, row) > tol:
                raise InputError("every vertex of the quads is fixed: the planarity target cannot be "
                                 "reached (infeasible)")
        self.cab = _perimeter_edges(F) if o.edge_stiffness > 0 else None
        self.dt = _auto_dt(V, Fq, self.cab, o.mass, self.C, o.edge_stiffness, fx) if o.auto_step else o.time_step
        self.F1, self.F2 = o.mass / self.dt - self.C / 2.0, o.mass / self.dt + self.C / 2.0
        if self.F2 <= 0:
            raise InputError("mass / time_step + C / 2 must be > 0")
        self.kind_arr = o.control_kind
        if self.controls and self.kind_arr is None and any(
                isinstance(getattr(c, "applies_to", "all"), str)
                and getattr(c, "applies_to", "all") != "all" for c in self.controls):
            self.kind_arr = vertex_kind(V, F)
        self.states = [None] * len(self.controls)
        self.V0 = V.copy()
        self.scale = max(float(np.abs(self.V0).max()), float(np.ptp(self.V0, axis=0).max()), 1e-300)
        self.vel, self.acc, self.f_prev = np.zeros_like(V), np.zeros_like(V), np.zeros_like(V)
        self.smooth_fn = None
        if o.smoothing_every:
            self.smooth_fn = smooth_fn
        # merging close vertices collapses edges on purpose: no default guard then
        self.gset = o.guard if o.guard is not None else FoldGuard(enabled=o.merge_tol is None)
        self._topology()

    def _topology(self):
        """Monitor, evaluator and guard of the current faces (again after a merge)."""
        V, F = self.V, self.F
        self.mon = PlanarityMonitor(self.V0, F, self.quads, continuity=self.o.continuity)
        self.ev = QuadEval(self.Fq, len(V))
        self.grd = Guard(V, self.Fq, edges(F), self.gset) if self.gset.enabled else None

    def _row(self, it, R, rp, ap, extra=None):
        row = with_diagonal(self.mon.row(self.V, it, R, self.dt, rp, ap), self.kind, self.V, self.Fq)
        if extra:
            row.update(extra)
        return row

    def loop(self, progress, watch=None):
        """Cycles until a stop; returns ``(log rows, reason, cycles)``."""
        rp_, ap_, self.f_cur = self.ev(self.V)
        rows = [self._row(0, math.nan, rp_, ap_)]
        if self.grd is not None:
            _, _, s0_, r0_ = self.grd.check(self.V)
            rows[0].update(min_edge_ratio=float(r0_.min()), min_corner_sine=float(s0_.min()), held=0)
        reason = "tolerance" if target_value(self.kind, rows[0]) <= self.tol else "cycles"
        it = 0
        self.ke_prev = 0.0
        while reason != "tolerance" and it < self.o.max_cycles:
            it += 1
            R, ginfo = self._cycle(it)
            if not np.all(np.isfinite(self.V)) or np.abs(self.V).max() > _BLOWUP * self.scale:
                reason = "diverged"
                break
            if self.o.merge_tol is not None:
                self._remerge()
            rp_, ap_, self.f_cur = self.ev(self.V)
            row = self._row(it, R, rp_, ap_, ginfo)
            rows.append(row)
            if progress is not None and progress(row) is False:
                reason = "aborted"
                break
            if watch is not None and not watch(self.V, target_value(self.kind, row), it):
                reason = "deviation"
                break
            if target_value(self.kind, row) <= self.tol:
                reason = "tolerance"
                break
            if self.o.residual > 0 and R < self.o.residual:
                reason = "residual"
                break
        return rows, reason, it

    def _forces(self):
        o, V = self.o, self.V
        f = self.f_cur
        if self.cab is not None:
            cab = self.cab
            d = V[cab[:, 1]] - V[cab[:, 0]]
            f += o.edge_stiffness * (scatter_add(cab[:, 0], d, len(V)) - scatter_add(cab[:, 1], d, len(V)))
        if o.nodal_load:
            f += np.array([0.0, 0.0, o.nodal_load])
        f[self.fx] = 0.0
        return f

    def _cycle(self, it):
        """One cycle (module docstring, steps 1-6); returns ``R`` and the guard's log values."""
        o, V, M, C = self.o, self.V, self.o.mass, self.C
        f = self._forces()
        rw = (f + self.acc * M + self.vel * C) - self.f_prev       # eq. 4.24 / 4.36
        vnew = self.vel * (self.F1 / self.F2) + rw / self.F2       # eq. 4.26
        if o.kinetic:
            ke = float((vnew ** 2).sum())
            if ke < self.ke_prev:
                vnew[:] = 0.0
                self.vel[:] = 0.0
                f = np.zeros_like(f)  # restart: next r' = fp
                ke = 0.0
            self.ke_prev = ke
        self.acc = vnew - self.vel                                 # eq. 4.29
        self.vel = vnew
        Vn = self._constrain(V + self.vel * self.dt, it)           # eq. 4.30, boundary conditions
        ginfo = None
        if self.grd is not None:  # a quad that would fold or collapse is held where it was
            Vn, _, held, smin, rmin = self.grd.hold(V, Vn, halvings=0)
            # a held vertex restarts at rest under its force: with vel = 0 and acc = f / M the
            # next cycle's velocity is f / F2 (zeroing acc would subtract f from it for good)
            self.vel[held] = 0.0
            self.acc[held] = f[held] / M
            ginfo = dict(min_edge_ratio=rmin, min_corner_sine=smin, held=int(held.sum()))
        self.f_prev = f
        R = float(np.sqrt(((Vn - V) ** 2).sum(axis=1)).sum())      # eq. 4.32-4.33
        self.V = Vn
        return R, ginfo

    def _constrain(self, Vn, it):
        """Controls, smoothing, "Max Displace" and the fixed vertices (step 5)."""
        o, V0, fx = self.o, self.V0, self.fx
        moved = np.zeros(len(Vn), dtype=bool)
        if self.controls:
            Vn, self.states, moved = apply_controls(Vn, self.controls, kind=self.kind_arr, states=self.states)
        if self.smooth_fn is not None and it % o.smoothing_every == 0:
            Vn = self.smooth_fn(Vn, self.F, naked="fixed")
        if o.max_displacement > 0:
            dv = Vn - V0
            L = np.sqrt((dv ** 2).sum(axis=1))
            over = (L > o.max_displacement) & ~moved
            if over.any():
                Vn[over] = V0[over] + dv[over] * (o.max_displacement / L[over])[:, None]
        Vn[fx] = V0[fx]
        self.vel[fx] = 0.0
        self.acc[fx] = 0.0
        return Vn

    def _remerge(self):
        """"Auto-Merge": vertices that came closer than ``merge_tol`` become one."""
        V2, F2m, fx2, rep, I_new = _merge(self.V, self.F, self.fx, self.o.merge_tol, with_rep=True)
        if len(V2) == len(self.V):
            return
        self.F, self.fx, self.V = F2m, fx2, V2
        self.V0, self.vel, self.acc, self.f_prev = self.V0[rep], self.vel[rep], self.acc[rep], self.f_prev[rep]
        self.quads = np.flatnonzero(face_sizes(self.F) == 4)
        if len(self.quads) == 0:
            raise InputError("no quad faces left after merging close vertices")
        self.Fq = self.F[self.quads][:, :4]
        self.cab = _perimeter_edges(self.F) if self.o.edge_stiffness > 0 else None
        self._topology()  # merged: the floors restart from the merged mesh
        if self.controls:
            self.controls = [_remap_control(c, I_new, len(self.V)) for c in self.controls]
            self.states = [None] * len(self.controls)
            if self.kind_arr is not None:
                self.kind_arr = vertex_kind(self.V, self.F)


class _MaskedControl:
    """A control whose per-vertex ``applies_to`` mask was re-indexed after a merge."""

    def __init__(self, control, mask):
        self._c = control
        self.applies_to = mask

    def __getattr__(self, name):
        return getattr(self._c, name)

    def closest(self, P, state=None):
        return self._c.closest(P, state)


def _remap_control(c, I, n_new):
    """Re-index a mask ``applies_to``: a merged vertex keeps a control if any of its
    old vertices had it (``I`` old -> new index)."""
    a = getattr(c, "applies_to", "all")
    if isinstance(a, str):
        return c
    old = np.asarray(a, dtype=bool)
    if old.shape != I.shape:
        return c  # wrong size already: apply_controls reports it
    new = np.zeros(n_new, dtype=bool)
    np.logical_or.at(new, I, old)
    base = c._c if isinstance(c, _MaskedControl) else c
    return _MaskedControl(base, new)


def _merge(V, F, fx, tol, with_rep=False):
    V2, F2, I = merge_close_vertices(V, F, tol)
    fx2 = np.zeros(len(V2), dtype=bool)
    np.logical_or.at(fx2, I, fx)
    if not with_rep:
        return V2, F2, fx2
    rep = np.full(len(V2), len(V), dtype=np.int64)
    np.minimum.at(rep, I, np.arange(len(V), dtype=np.int64))
    return V2, F2, fx2, rep, I
