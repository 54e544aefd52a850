"""Fast planarisation that stays on the design surface (Gauss-Newton guided projection).

:func:`planarize` makes the quads of a mesh planar to a tolerance while keeping the
vertices close to the exact design surface; vertices may *slide along* the surface and
along the boundary curves (the thesis's dynamic relaxation only pushes them off it).

Formulation
-----------
Guided projection (Tang, Sun, Gomes, Wallner, Pottmann, "Form-finding with polyhedral
meshes made simple", SIGGRAPH 2014) with the per-face plane variables eliminated. A quad
``p0 p1 p2 p3`` is planar iff the volume form

    D = (p1 - p0) . ((p2 - p0) x (p3 - p0))

vanishes; the distance of corner ``i`` to the plane of the other three is ``|D| / c_i``
(``c_i`` twice the area of the triangle of the other three) and the distance between the
diagonal lines is ``|D| / |d1 x d2|``. So each quad gives one scalar residual
``r_f = D / s_f`` with the scale ``s_f`` frozen at the current iterate and chosen so that
``|r_f|`` *equals* the planarity measure of ``kind`` there (``min_i c_i * diagonal_i`` for
rp, ``min_i c_i`` for ap, ``|d1 x d2| * mean diagonal`` for the diagonal measure). Its
gradient is exact: ``dD/dp1 = (p2-p0) x (p3-p0)``, ``dD/dp2 = (p3-p0) x (p1-p0)``,
``dD/dp3 = (p1-p0) x (p2-p0)``, ``dD/dp0 = -(sum of the others)``.

One Gauss-Newton (Levenberg-Marquardt) step minimises, over the displacement ``delta`` of
the free vertices, in coordinates divided by the mean edge length ``h``:

    sum_quads  hinge(r_f + J_f delta)^2                       planarity (constraint-like)
  + s w_c  sum_verts |n_i . (v_i + delta_i - q_i)|^2          closeness: tangent plane at
                                                              the foot point q_i (normal n_i)
  + s w_b  sum_bnd   |(I - t t^T)(v_b + delta_b - y_b)|^2     boundary: tangent line of the
                                                              boundary curve at the foot
                                                              point y_b (a point at corners)
  + s w_k  sum_ctrl  |v_j + delta_j - c_j|^2                  control objects (soft targets)
  + s w_f  sum_polylines |v_a - 2 v_b + v_c|^2                fairness along mesh polylines
  + s eps  |delta|^2                                          damping (adaptive, LM)

``hinge(r) = sign(r) max(|r| - tau, 0)`` with the dead zone ``tau = 0.8 tolerance``: the
planarity term only pulls faces *to* the tolerance, not to exact planarity, so the mesh
leaves the surface no more than needed. The weight ``s`` of the soft terms starts at 1
and is divided by 2..10 after every iteration that misses the target (the planarity
weight is driven up, continuation), by the factor the excess over the dead zone asks
for; the fairness weight also decreases in proportion to the remaining planarity error.
Foot points, normals, boundary tangents and control targets are refreshed every iteration
(surface projections warm-started from the last parameters), so vertices slide on the
surface. No vertex moves more than half a mean edge length per step (trust region: the
tangent-plane and planarity models are local). A step is accepted when the objective (with
refreshed foot points) decreases, else the damping grows tenfold and the step is
recomputed. Without a surface, the input mesh is the reference: its tangent planes at
the input vertices, plus a pull to the input positions with a tenth of the weight.
Fixed vertices are hard (zero displacement; their output coordinates are the input ones,
bit for bit; so are those of every vertex that did not move).

No fold, max deviation
----------------------
A planar residual is as small for a collapsed or folded quad as for a good one; left
alone the solver reached tight tolerances by shrinking an edge to 1-2 % of its length or
folding a thin quad into a bow-tie. The guard of :mod:`pqcad.planarize.nofold` (settings
``FastOptions.guard``, a :class:`~pqcad.planarize.nofold.FoldGuard`) adds barrier rows (residuals +
Jacobian rows, like the planarity rows) for corners whose sine in the start tangent plane
falls below ``sin(10 deg)`` (or half its start value) and for edges shorter than
``min_edge_ratio + 0.1 (1 - min_edge_ratio)`` of their start length; their vertex-diagonal
3 x 3 blocks go into the preconditioner, the rest into the CG products. Every step is then
checked against the hard floors (corner sines > half the barrier's start, edges >=
``min_edge_ratio`` = 0.3 of their start length) and halved until it passes: no iterate
folds or collapses a quad. With a surface, ``FastOptions.max_deviation`` (default 2.5 % of
the mean edge) is part of the target: a per-vertex hinge on the tangent-plane distance
(dead zone 0.8 of it, not softened, doubled after every iteration that misses it) joins once
the planarity is met (or stalls) with the mesh off the surface. ``converged`` needs both;
the result says which one failed.

Linear algebra
--------------
The step solves the ``3n x 3n`` normal equations ``(K + J^T J + s w_f L^T L) delta = -b`` by
preconditioned conjugate gradients; the matrix is never assembled (products use the
sparse quad Jacobian, 12 entries per row, and the fairness operator). ``K`` (closeness,
boundary, controls, damping and the diagonal of the fairness term) is block diagonal with
3 x 3 blocks, so the preconditioner ``(K + J^T J)^-1`` is applied *exactly* with the
Woodbury identity ``K^-1 - K^-1 J^T S^-1 J K^-1``: ``S = I + J K^-1 J^T`` is a scalar sparse
SPD matrix with one row per quad (the pattern of quads sharing a vertex), factorised once
per step by SuperLU (minimum-degree ordering, diagonal pivots) and reused by every CG
iteration of that step. The CG then only has to resolve the off-diagonal fairness
coupling: 1-50 iterations per step. (A direct factorisation of the coupled ``3n`` system
costs ~50 s at 100,000 faces, the face system ~1 s.)

Everything is vectorised over faces and vertices (index arrays, ``scipy.sparse``); the
work per iteration is about linear in the mesh size. The result is deterministic.

Limits
------
A net far from conjugate (e.g. a grid rotated against the principal directions) can only
become planar by large global sliding (a shear of the whole net) or by leaving the
surface far; damped local steps do not find the shear. The solver then needs many
iterations, or stalls above the target ("stagnation": the iterate with the smallest max
planarity is returned). Larger faces (> 4 vertices) and triangles are not planarised
(reported in ``skipped_faces``).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spl

from pqcad import mesh as _mesh
from pqcad.errors import InputError
from pqcad.mesh.metrics import absolute_planarity, diagonal_planarity, relative_planarity
from pqcad.planarize.nofold import FoldGuard, Guard, TargetOutcome, corner_sines

__all__ = ["planarize", "FastResult", "FastOptions", "FoldGuard", "HistoryEntry", "planarity_values",
           "KINDS", "DEFAULT_DEVIATION"]

KINDS = ("relative", "absolute", "diagonal")
_MARGIN = 0.8  # planarity dead zone as a fraction of the tolerance
_SOFT_MIN = 1e-8  # smallest weight of the soft terms relative to planarity
_LM_TRIES = 8  # step attempts (damping x 10 each) before giving up
_REF_ANCHOR = 0.1  # without a surface: pull to the input positions, relative to closeness
_MAX_STEP = 0.5  # largest vertex move per step, in mean edge lengths
_CORNER_DEG = 30.0  # boundary turning angle above which a boundary vertex is a corner
DEFAULT_DEVIATION = 0.025  # default max distance to the surface, as a fraction of the mean edge
_HALVINGS = 30  # step halvings before a step that folds a quad is given up
_LINE_SEARCH = 1  # step lengths tried (1, 1/4, 1/16, ...) before the damping grows


class HistoryEntry(NamedTuple):
    """State after one iteration (iteration 0 is the input mesh)."""

    iteration: int
    planarity: float  #: max planarity of the quads (the measure of ``kind``)
    surface_distance: float  #: max distance of a vertex to the surface (NaN without one)
    seconds: float  #: wall time since the start of :func:`planarize`
    weight: float  #: planarity weight relative to the soft terms used for this step
    cg_iterations: int  #: conjugate-gradient iterations of the accepted step
    min_edge_ratio: float = math.nan  #: smallest edge length / its start length
    min_corner_sine: float = math.nan  #: smallest signed corner sine of the quads (< 0: folded)
    halvings: int = 0  #: times the step was halved because it would fold or collapse a quad


@dataclass
class FastOptions:
    """Settings of :func:`planarize` beyond the weights.

    Attributes
    ----------
    max_deviation : float or None
        Largest distance of a vertex to the surface (model units), part of the target when a
        surface is given: ``None`` = ``DEFAULT_DEVIATION`` (2.5 %) of the mean edge length
        of the input mesh, ``math.inf`` = no deviation target. A hinge term (weight
        ``deviation_weight``, doubled after each iteration that misses it) pulls vertices
        farther than 0.8 of it back to their tangent planes; it joins once the planarity
        is met (or stalls) with the mesh off the surface (from the start it would hold the
        mesh from the detours that lead it back).
    guard : FoldGuard
        The no-fold guard (:mod:`pqcad.planarize.nofold`): corner sines and edge-length floor.
    deviation_weight : float > 0
        Initial weight of the deviation term relative to the planarity term.
    """

    max_deviation: float | None = None
    guard: FoldGuard = field(default_factory=FoldGuard)
    deviation_weight: float = 1.0


@dataclass
class FastResult(TargetOutcome):
    """Outcome of :func:`planarize`.

    ``V`` are the new vertex positions (model units): the final iterate when the target
    was reached, else the flattest iterate within the max deviation (the input if none;
    without any, the smallest ``max(planarity / tolerance, distance / max_deviation)``). ``stop`` is one of ``"target reached"``, ``"max_iter"``,
    ``"stagnation"``, ``"stopped by progress"``; ``reason`` is ``stop`` followed by what
    was missed, e.g. ``"stagnation: planarity not reached (0.012 > 0.01)"`` or
    ``"max_iter: max distance to the surface 0.41 > 0.0375"``. ``converged`` iff both the
    planarity and (with a surface) the deviation target hold (``planarity_reached``,
    ``deviation_reached``). ``min_edge_ratio`` is the smallest final / start edge length,
    ``min_corner_sine`` the smallest signed corner sine (< 0: a folded or non-convex quad),
    ``min_signed_area_ratio`` the smallest final / start signed corner-triangle area.
    ``history`` holds one :class:`HistoryEntry` per iteration (0 = input).
    ``skipped_faces`` lists the faces (indices into ``F``) that are not quads and were
    left out of the planarity terms; ``notes`` says so in words. ``planarity`` holds the
    per-face value of the chosen measure (NaN for skipped faces), ``surface_distance`` the
    per-vertex distance to the surface (``None`` without a surface).
    """

    V: np.ndarray
    iterations: int
    converged: bool
    reason: str
    history: list
    seconds: float
    kind: str = "relative"
    tolerance: float = 0.0
    max_planarity: float = math.nan
    max_surface_distance: float = math.nan
    planarity: np.ndarray | None = None
    surface_distance: np.ndarray | None = None
    skipped_faces: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    notes: list = field(default_factory=list)
    surface_state: object = None
    stop: str = ""

    def __repr__(self) -> str:  # short: the arrays are large
        return (f"FastResult({self.reason!r}, converged={self.converged}, iterations={self.iterations}, "
                f"max {self.kind} planarity {self.max_planarity:.3g} (tolerance {self.tolerance:g}), "
                f"max surface distance {self.max_surface_distance:.3g}, {self.seconds:.2f} s, "
                f"{len(self.skipped_faces)} non-quad faces skipped)")


def planarity_values(V, Fq, kind):
    """Per-quad planarity of ``kind`` as in :mod:`pqcad.mesh.metrics`: ``"relative"`` rp,
    ``"absolute"`` ap (model units), ``"diagonal"`` the relative distance of the diagonals."""
    if kind == "relative":
        return relative_planarity(V, Fq)
    if kind == "absolute":
        return absolute_planarity(V, Fq)
    return diagonal_planarity(V, Fq)[0]


# ----------------------------------------------------------------------------------------
# input checks
# ----------------------------------------------------------------------------------------
def _check_positive(x, what, allow_zero=False):
    try:
        xf = float(x)
    except (TypeError, ValueError):
        raise InputError(f"{what} must be a number, got {x!r}") from None
    if isinstance(x, bool) or math.isnan(xf) or math.isinf(xf) or xf < 0 or (xf == 0 and not allow_zero):
        raise InputError(f"{what} must be a finite number {'>=' if allow_zero else '>'} 0, got {x!r}")
    return xf


def _fixed_mask(fixed, n):
    if fixed is None:
        return np.zeros(n, bool)
    a = np.asarray(fixed)
    if a.dtype == bool:
        if a.shape != (n,):
            raise InputError(f"fixed mask must have one entry per vertex ({n}), got shape {a.shape}")
        return a.copy()
    if a.size == 0:
        return np.zeros(n, bool)
    if a.dtype.kind not in "iu" or a.ndim != 1:
        raise InputError("fixed must be a boolean vertex mask or a list of vertex indices")
    if a.min() < 0 or a.max() >= n:
        raise InputError(f"fixed vertex index out of range (mesh has {n} vertices): "
                         f"{int(a.min()) if a.min() < 0 else int(a.max())}")
    m = np.zeros(n, bool)
    m[a] = True
    return m


def _unit(X):
    L = np.linalg.norm(X, axis=-1, keepdims=True)
    return np.divide(X, L, out=np.zeros_like(X), where=L > 0)


def _cross(a, b):
    """np.cross for (..., 3) arrays without its overhead."""
    return np.stack([a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
                     a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
                     a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]], axis=-1)


def _dot(a, b):
    return np.einsum("...i,...i->...", a, b)


# ----------------------------------------------------------------------------------------
# sparse SPD factorisation
# ----------------------------------------------------------------------------------------
class _Factor:
    """SuperLU of a symmetric positive definite matrix (minimum-degree ordering on
    ``A + A^T``, diagonal pivots: a Cholesky-like LU that keeps the symmetric fill)."""

    def __init__(self):
        self.lu = None

    def factor(self, M):
        self.lu = spl.splu(M.tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                           options=dict(SymmetricMode=True))

    def solve(self, B):
        return self.lu.solve(np.ascontiguousarray(B))


# ----------------------------------------------------------------------------------------
# the solver
# ----------------------------------------------------------------------------------------
def _vertex_kinds(F, n):
    """0 interior, 1 boundary, 2 corner (boundary vertex with one face)."""
    kind = np.zeros(n, np.int64)
    b = _mesh.boundary_vertices(F)
    kind[b] = 1
    nf = np.bincount(F[F >= 0], minlength=n)
    kind[b[nf[b] == 1]] = 2
    return kind


def _fairness_operator(F, n, kind):
    """Second differences along mesh polylines: rows ``v_a - 2 v_b + v_c`` (k x n CSR).

    Regular interior vertices (valence 4, four quads) give two rows (the two pairs of
    opposite neighbours); regular boundary vertices (valence 3, two quads) give one row
    along the boundary.
    """
    F = np.asarray(F)
    ring = _mesh.vertex_neighbours(F, n)
    flat = np.concatenate(ring) if n else np.zeros(0, np.int64)
    cnt = _mesh.valence(F, n)  # = len(ring[i]) on a manifold mesh
    if int(cnt.sum()) != len(flat):  # non-manifold fans: count the lists themselves
        cnt = np.array([len(r) for r in ring], dtype=np.int64)
    off = np.concatenate([[0], np.cumsum(cnt)[:-1]])
    s = _mesh.face_sizes(F)
    nq = np.bincount(F[s == 4, :4].ravel(), minlength=n)
    nf = np.bincount(F[F >= 0], minlength=n)
    inner = np.flatnonzero((kind == 0) & (cnt == 4) & (nq == 4) & (nf == 4))
    edge = np.flatnonzero((kind == 1) & (cnt == 3) & (nq == 2) & (nf == 2))
    a = np.concatenate([flat[off[inner]], flat[off[inner] + 1], flat[off[edge]]])
    b = np.concatenate([inner, inner, edge])
    c = np.concatenate([flat[off[inner] + 2], flat[off[inner] + 3], flat[off[edge] + 2]])
    k = len(a)
    rows = np.repeat(np.arange(k), 3)
    cols = np.stack([a, b, c], axis=1).ravel()
    vals = np.tile([1.0, -2.0, 1.0], k)
    return sp.csr_matrix((vals, (rows, cols)), shape=(k, n))


def _boundary_neighbours(F, n):
    """For boundary vertices: their previous and next vertex along the boundary loop."""
    prev = np.full(n, -1, np.int64)
    nxt = np.full(n, -1, np.int64)
    for loop in _mesh.boundary_loops(F):  # one Python iteration per loop, not per vertex
        loop = np.asarray(loop)
        p, q = np.roll(loop, 1), np.roll(loop, -1)
        first = prev[loop] < 0  # a vertex visited twice (pinch) keeps its first neighbours
        prev[loop[first]] = p[first]
        nxt[loop[first]] = q[first]
    return prev, nxt


def _control_mask(c, n, kind):
    a = getattr(c, "applies_to", "all")
    if isinstance(a, str):
        if a == "all":
            return np.ones(n, bool)
        if a == "boundary":
            return kind >= 1
        if a == "corners":
            return kind == 2
        raise InputError(f"control applies_to must be 'all', 'boundary', 'corners' or a mask, got {a!r}")
    m = np.asarray(a, bool)
    if m.shape != (n,):
        raise InputError(f"control applies_to mask has {m.size} entries, the mesh has {n} vertices")
    return m


def planarize(V, F, tolerance, kind="relative", surface=None, boundary=None, fixed=None,
              controls=(), fairness=0.01, closeness=1.0, max_iter=100, progress=None, *,
              boundary_weight=10.0, control_weight=1.0, damping=1e-3, cg_tol=1e-4,
              cg_max_iter=200, options: FastOptions | None = None) -> FastResult:
    """Planarise the quads of ``(V, F)`` to ``tolerance`` while staying on ``surface``.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, k) int array
        Faces padded with -1; non-quad faces are left out of the planarity terms (listed
        in ``FastResult.skipped_faces``).
    tolerance : float > 0
        Target for the largest planarity value of the quads, in the measure ``kind``.
    kind : {"relative", "absolute", "diagonal"}
        ``"relative"``: thesis rp (:func:`pqcad.mesh.metrics.relative_planarity`, 0.01 = 1 %);
        ``"absolute"``: ap in model units; ``"diagonal"``: distance between the diagonals
        over their mean length (:func:`pqcad.mesh.metrics.diagonal_planarity`).
    surface : object, optional
        Design surface with ``closest(P, state) -> (Q, dist, state)`` and
        ``normals(state) -> (n, 3)`` (e.g. :class:`pqcad.subdivision.surface_controls.SurfaceControl`; one
        without ``normals`` but with a ``.surface`` that has ``normals(uv)`` works too, else
        the mesh's vertex normals are used). Every vertex is tied to the tangent plane at
        its foot point, refreshed each iteration and warm-started with ``state``. Without a
        surface the vertices are tied (same weight) to the tangent planes of the *input*
        mesh at the input positions; ``closeness=0`` removes the term.
    boundary : object, optional
        Projector onto the boundary curves (protocol of
        :class:`pqcad.subdivision.surface_controls.BoundaryControl`), called with the boundary vertices
        only. Each boundary vertex is tied to the tangent line of the curve at its foot
        point (direction along the mesh boundary); mesh corners and vertices where the
        boundary turns by more than 30 degrees to the foot point itself.
    fixed : (n,) bool mask or index array, optional
        Vertices that do not move (hard).
    controls : sequence of controls
        Point/curve/surface controls (:mod:`pqcad.subdivision.controls` protocol): vertices within
        ``range`` that the control ``applies_to`` are pulled to their closest points as
        soft targets of weight ``control_weight * weight`` (``snap``: weight 1).
        Priority points > curves > surfaces (``dim``), the closest control within a
        dimension.
    fairness : float >= 0
        Initial weight of the second differences along mesh polylines (regular vertices);
        it decreases with the remaining planarity error (to 1 % of the initial value).
    closeness : float >= 0
        Weight of the surface (tangent-plane) term.
    max_iter : int >= 1
    progress : callable, optional
        ``progress(entry: HistoryEntry)`` after each iteration; returning ``False`` stops.
    boundary_weight, control_weight : float >= 0
        Weights of the boundary-curve and control terms (relative to ``closeness``' scale:
        all soft terms share the continuation factor).
    damping : float > 0
        Initial Levenberg-Marquardt damping, relative to the soft terms.
    cg_tol, cg_max_iter
        Relative residual and iteration cap of the conjugate-gradient solve per step.
    options : FastOptions, optional
        Deviation target and no-fold guard (default ``FastOptions()``: 2.5 % of the mean
        edge, corners kept convex, no edge below 0.3 of its start length). Every step is
        checked: one that would fold a quad or collapse an edge is halved until it does
        not (a line search back from the floors; the barrier rows keep steps off them).

    Returns
    -------
    FastResult

    Raises
    ------
    InputError
        Non-positive or NaN tolerance, unknown ``kind``, invalid mesh (NaN coordinates,
        bad indices: :class:`pqcad.errors.MeshError`), no quad face, all vertices fixed,
        negative or NaN weights, objects without ``closest``.
    """
    t_start = time.perf_counter()
    # ------------------------------------------------------------------ checks
    if isinstance(tolerance, (str, bytes)):
        raise InputError(f"planarity tolerance must be a number > 0, got {tolerance!r}")
    tol = _check_positive(tolerance, "planarity tolerance")
    if kind not in KINDS:
        raise InputError(f"unknown planarity kind {kind!r} (choose one of {', '.join(KINDS)})")
    fairness = _check_positive(fairness, "fairness weight", allow_zero=True)
    closeness = _check_positive(closeness, "closeness weight", allow_zero=True)
    boundary_weight = _check_positive(boundary_weight, "boundary weight", allow_zero=True)
    control_weight = _check_positive(control_weight, "control weight", allow_zero=True)
    damping = _check_positive(damping, "damping")
    cg_tol = _check_positive(cg_tol, "cg_tol")
    for name, val in (("max_iter", max_iter), ("cg_max_iter", cg_max_iter)):
        if isinstance(val, bool) or not isinstance(val, (int, np.integer)) or val < 1:
            raise InputError(f"{name} must be an integer >= 1, got {val!r}")
    try:
        V = np.asarray(V)
    except (TypeError, ValueError):
        raise InputError("vertex coordinates are not numbers") from None
    if V.dtype.kind not in "fiu":
        raise InputError("vertex coordinates are not numbers")
    V = V.astype(np.float64)
    _mesh.validate(V, F)
    F = _mesh._faces(F)
    n = len(V)
    s = _mesh.face_sizes(F)
    quads = s == 4
    skipped = np.flatnonzero(~quads)
    if not quads.any():
        raise InputError(f"the mesh has no quad face ({len(F)} faces of "
                         f"{'/'.join(map(str, np.unique(s)))} vertices): nothing to planarise")
    notes = []
    if len(skipped):
        notes.append(f"{len(skipped)} non-quad face(s) left out of the planarity terms "
                     f"(first: face {int(skipped[0])} with {int(s[skipped[0]])} vertices)")
    Fq = F[quads, :4].copy()
    mq = len(Fq)
    fixed_m = _fixed_mask(fixed, n)
    free = ~fixed_m
    if not free.any():
        raise InputError(f"all {n} vertices are fixed: nothing can move")
    controls = list(controls or ())
    for i, c in enumerate(controls):
        if not callable(getattr(c, "closest", None)):
            raise InputError(f"control {i} ({type(c).__name__}) has no closest() method")
    for what, obj in (("surface", surface), ("boundary", boundary)):
        if obj is not None and not callable(getattr(obj, "closest", None)):
            raise InputError(f"{what} ({type(obj).__name__}) has no closest(P, state) method")

    # ------------------------------------------------------------------ scaling
    E = _mesh.edges(F)
    h = float(np.mean(np.linalg.norm(V[E[:, 1]] - V[E[:, 0]], axis=1)))
    if not h > 0:
        raise InputError("all edges have zero length")
    c0 = V.mean(axis=0)
    X = (V - c0) / h
    X0 = X.copy()
    tau = _MARGIN * (tol / h if kind == "absolute" else tol)  # dead zone, scaled units

    def to_model(Xs):  # input + displacement: unmoved vertices keep their exact input bits
        out = V + (Xs - X0) * h
        out[fixed_m] = V[fixed_m]
        return out

    # ------------------------------------------------------------------ topology
    kindv = _vertex_kinds(F, n)
    Lf = _fairness_operator(F, n, kindv)
    LtL = (Lf.T @ Lf).tocsr()
    dL = LtL.diagonal()
    Bq = sp.csr_matrix((np.ones(4 * mq), (Fq.ravel(), np.arange(4 * mq))), shape=(n, 4 * mq))
    freef = free.astype(np.float64)
    bverts = np.flatnonzero(kindv >= 1) if boundary is not None else np.zeros(0, np.int64)
    if len(bverts):
        bprev, bnext = _boundary_neighbours(F, n)
        pos_in_b = np.full(n, -1, np.int64)
        pos_in_b[bverts] = np.arange(len(bverts))
        ip, inx = pos_in_b[bprev[bverts]], pos_in_b[bnext[bverts]]

    def vertex_normals(Xs):
        P = Xs[Fq]
        A = _cross(P[:, 2] - P[:, 0], P[:, 3] - P[:, 1])  # twice the vector area
        N = _unit(Bq @ np.repeat(A, 4, axis=0))
        N[np.linalg.norm(N, axis=1) == 0] = (0.0, 0.0, 1.0)
        return N

    # ------------------------------------------------------------------ geometry refresh
    normals_fn = None
    if surface is not None:
        normals_fn = getattr(surface, "normals", None)
        if not callable(normals_fn):
            inner = getattr(surface, "surface", None)
            normals_fn = inner.normals if callable(getattr(inner, "normals", None)) else None
    st = {"surface": None, "boundary": None, "controls": [None] * len(controls)}
    ref_N = vertex_normals(X0) if surface is None else None

    def refresh(Xs):
        """Foot points, normals, tangents, targets at the vertices ``Xs`` (scaled units)."""
        g = {}
        P = to_model(Xs)
        if surface is not None:
            Q, d, st["surface"] = surface.closest(P, st["surface"])
            Q = np.asarray(Q, float).reshape(n, 3)
            d = np.asarray(d, float).reshape(n)
            Nn = (np.asarray(normals_fn(st["surface"]), float).reshape(n, 3)
                  if normals_fn is not None else vertex_normals(Xs))
            ok = np.isfinite(d) & np.all(np.isfinite(Q), axis=1) & np.all(np.isfinite(Nn), axis=1)
            g["q"] = np.where(ok[:, None], (Q - c0) / h, Xs)
            g["nu"] = np.where(ok[:, None], _unit(np.nan_to_num(Nn)), 0.0)
            g["c"] = np.where(ok, closeness, 0.0)
            g["dist"] = np.where(ok, d, np.nan)
        else:
            g["q"], g["nu"], g["c"], g["dist"] = X0, ref_N, np.full(n, closeness), None
        beta, btan, by = np.zeros(n), np.zeros((n, 3)), np.zeros((n, 3))
        if len(bverts):
            Qb, db, st["boundary"] = boundary.closest(P[bverts], st["boundary"])
            Qb = (np.asarray(Qb, float).reshape(-1, 3) - c0) / h
            db = np.asarray(db, float).reshape(-1)
            okb = np.isfinite(db) & np.all(np.isfinite(Qb), axis=1)
            Qb = np.where(okb[:, None], Qb, Xs[bverts])
            t = _unit(Qb[inx] - Qb[ip])
            turn = _dot(_unit(Qb - Qb[ip]), _unit(Qb[inx] - Qb))
            corner = (kindv[bverts] == 2) | (turn < math.cos(math.radians(_CORNER_DEG))) | \
                (np.linalg.norm(t, axis=1) == 0)
            t[corner] = 0.0  # a point target
            beta[bverts] = np.where(okb, boundary_weight, 0.0)
            btan[bverts], by[bverts] = t, Qb
        g["beta"], g["btan"], g["by"] = beta, btan, by
        kap, ktar = np.zeros(n), np.zeros((n, 3))
        if controls:
            taken = np.zeros(n, bool)
            for dim in sorted({int(getattr(c, "dim", 2)) for c in controls}):
                best = np.full(n, np.inf)
                hit = np.zeros(n, bool)
                for i, c in enumerate(controls):
                    if int(getattr(c, "dim", 2)) != dim:
                        continue
                    Qc, dc, st["controls"][i] = c.closest(P, st["controls"][i])
                    Qc = np.asarray(Qc, float).reshape(n, 3)
                    dc = np.asarray(dc, float).reshape(n)
                    rng = float(getattr(c, "range", math.inf))
                    w = 1.0 if getattr(c, "snap", False) else float(getattr(c, "weight", 1.0))
                    sel = (_control_mask(c, n, kindv) & ~taken & np.isfinite(dc) & (dc <= rng)
                           & (dc < best) & np.all(np.isfinite(Qc), axis=1))
                    best[sel] = dc[sel]
                    ktar[sel] = (Qc[sel] - c0) / h
                    kap[sel] = control_weight * w
                    hit |= sel
                taken |= hit
        if surface is None and closeness > 0:
            # no design surface: the input mesh is the reference; besides its tangent
            # planes a weak pull to the input positions keeps vertices from sliding far
            own = kap == 0
            kap[own] = _REF_ANCHOR * closeness
            ktar[own] = X0[own]
        g["kap"], g["ktar"] = kap, ktar
        return g

    # ------------------------------------------------------------------ planarity model
    def planarity_model(Xs):
        """Signed residual per quad (``|r|`` = the measure of ``kind`` at ``Xs``, scaled
        units) and its gradient ``(mq, 4, 3)`` with the scale frozen."""
        P = Xs[Fq]
        p0, p1, p2, p3 = P[:, 0], P[:, 1], P[:, 2], P[:, 3]
        e1, e2, e3 = p1 - p0, p2 - p0, p3 - p0
        g1, g2, g3 = _cross(e2, e3), _cross(e3, e1), _cross(e1, e2)
        D = _dot(e1, g1)
        d1, d2 = e2, p3 - p1
        L1, L2 = np.linalg.norm(d1, axis=1), np.linalg.norm(d2, axis=1)
        if kind == "diagonal":
            sc = np.linalg.norm(_cross(d1, d2), axis=1) * (0.5 * (L1 + L2))
        else:
            # distance of corner i to the plane of the other three = |D| / c_i
            ca = np.linalg.norm(_cross(p2 - p1, p3 - p1), axis=1)
            cb = np.linalg.norm(_cross(p3 - p2, p0 - p2), axis=1)
            cc = np.linalg.norm(_cross(p0 - p3, p1 - p3), axis=1)
            cd = np.linalg.norm(g3, axis=1)
            if kind == "relative":
                ca, cb, cc, cd = ca * L1, cb * L2, cc * L1, cd * L2
            sc = np.minimum(np.minimum(ca, cb), np.minimum(cc, cd))
        size = L1 + L2 + 1e-300
        sc = np.maximum(sc, 1e-12 * size ** (2 if kind == "absolute" else 3))
        G = np.stack([-(g1 + g2 + g3), g1, g2, g3], axis=1) / sc[:, None, None]
        return D / sc, G

    def measure(Xs, g):
        pv = planarity_values(to_model(Xs), Fq, kind)
        dist = g["dist"]
        dmax = float(np.nanmax(dist)) if dist is not None and np.isfinite(dist).any() else math.nan
        return pv, float(np.max(pv)), dmax

    # ------------------------------------------------------------------ guard, deviation
    opts = options if options is not None else FastOptions()
    if not isinstance(opts, FastOptions):
        raise InputError(f"options must be a FastOptions, got {type(opts).__name__}")
    guard = Guard(X0, Fq, E, opts.guard if opts.guard is not None else FoldGuard())
    maxdev = math.inf
    if surface is not None:
        md = opts.max_deviation
        maxdev = DEFAULT_DEVIATION * h if md is None else \
            math.inf if md == math.inf else _check_positive(md, "max_deviation")
    tau_d = _MARGIN * maxdev / h  # dead zone of the deviation term, scaled units
    w_dev = _check_positive(opts.deviation_weight, "deviation_weight")

    dev_on = [False]

    def extra(Xs, gg, N, w_d):
        """The guard's penalty rows and the deviation hinge at ``Xs`` (normals ``N``)."""
        rows = guard.rows(Xs, N) if guard.enabled else []
        dev = None
        if math.isfinite(tau_d) and dev_on[0]:
            dev = w_d * _hinge(_dot(gg["nu"], Xs - gg["q"]), tau_d)
        return rows, dev

    def score(pm, dm):  # <= 1: target reached
        return max(pm / tol, dm / maxdev if math.isfinite(dm) and math.isfinite(maxdev) else 0.0)

    def rank(pm, dm):  # the iterate returned: within the deviation first, then the flattest
        near = not (math.isfinite(dm) and dm > maxdev)
        return (0, pm / tol) if near else (1, score(pm, dm))

    # ------------------------------------------------------------------ iteration
    g = refresh(X)
    r, G = planarity_model(X)
    pv, pmax, dmax = measure(X, g)
    p0 = pmax
    summ = guard.summary(X)
    history = [HistoryEntry(0, pmax, dmax, time.perf_counter() - t_start, 0.0, 0, summ[0], summ[1])]
    best = (rank(pmax, dmax), X, g, pv, pmax, dmax)
    best_sc = score(pmax, dmax)
    soft = 1.0  # weight of the soft terms relative to planarity (continuation)
    lm = 1.0  # Levenberg-Marquardt multiplier of the damping
    reason = None
    it = 0
    since_best = 0
    while True:
        if score(pmax, dmax) <= 1.0:
            reason = "target reached"
            break
        if it >= max_iter:
            reason = "max_iter"
            break
        it += 1
        decay = min(1.0, max(0.01, (pmax - tol) / (p0 - tol))) if p0 > tol else 0.01
        w_f = fairness * soft * decay
        N = guard.N0  # the tangent planes of the start (a normal that follows a quad turns over with it)
        s_ref = corner_sines(X, Fq, N) if guard.enabled else None
        rows, dev = extra(X, g, N, w_dev)
        phi0 = _merit(X, g, r, tau, soft, w_f, Lf) + _extra_merit(rows, dev)
        nu, cw = g["nu"], g["c"] * soft
        beta, btan, kap = g["beta"] * soft, g["btan"], g["kap"] * soft
        Gf = G.reshape(-1, 3)
        Jx, rx = _rows_matrix(rows, n)
        b = Bq @ (np.repeat(_hinge(r, tau), 4)[:, None] * Gf)
        b += nu * (cw * _dot(nu, X - g["q"]))[:, None]
        bd = X - g["by"]
        b += beta[:, None] * (bd - btan * _dot(btan, bd)[:, None])
        b += kap[:, None] * (X - g["ktar"])
        if w_f > 0:
            b += w_f * (LtL @ X)
        cdev = np.zeros(n)
        if dev is not None:
            b += nu * (w_dev * dev)[:, None]
            cdev = np.where(dev != 0, w_dev * w_dev, 0.0)
        if Jx is not None:
            b += (Jx.T @ rx).reshape(n, 3)
        b *= freef[:, None]
        # 3 x 3 blocks of the non-planarity terms (fairness, guard rows: their diagonal only)
        Kb = ((cw + cdev)[:, None, None] * nu[:, :, None] * nu[:, None, :]
              + beta[:, None, None] * (np.eye(3) - btan[:, :, None] * btan[:, None, :]))
        Kb += _rows_blocks(rows, n)
        accepted = False
        halvings = 0
        for _attempt in range(_LM_TRIES):
            diag = kap + damping * soft * lm
            K = Kb + (diag + w_f * dL)[:, None, None] * np.eye(3)
            K += (1e-12 * np.trace(K, axis1=1, axis2=2) + 1e-300)[:, None, None] * np.eye(3)
            Kinv = np.linalg.inv(K) * freef[:, None, None]
            pre = _Woodbury(Kinv, G, Fq, Bq, n)

            def matvec(Y, diag=diag):
                JY = np.einsum("fki,fki->f", G, Y[Fq])
                out = Bq @ (np.repeat(JY, 4)[:, None] * Gf)
                out += nu * ((cw + cdev) * _dot(nu, Y))[:, None]
                out += beta[:, None] * (Y - btan * _dot(btan, Y)[:, None])
                out += diag[:, None] * Y
                if w_f > 0:
                    out += w_f * (LtL @ Y)
                if Jx is not None:
                    out += (Jx.T @ (Jx @ Y.ravel())).reshape(n, 3)
                out *= freef[:, None]
                return out

            delta, ncg = _pcg(matvec, -b, pre.apply, cg_tol, cg_max_iter)
            step = float(np.sqrt(np.max(_dot(delta, delta))))
            if step > _MAX_STEP:  # trust region: the linear models are local
                delta *= _MAX_STEP / step
            if guard.enabled:  # line search back from a fold or a collapsed edge
                for _ in range(_HALVINGS):
                    bq, be = guard.violations(X + delta, N, s_ref)
                    if not (bq.any() or be.any()):
                        break
                    delta *= 0.5
                    halvings += 1
                else:
                    lm *= 10.0
                    continue
            saved = dict(st, controls=list(st["controls"]))
            for _ls in range(_LINE_SEARCH):  # the step, then a quarter, a sixteenth of it
                Xt = X + delta
                gt = refresh(Xt)
                rt, Gt = planarity_model(Xt)
                phit = _merit(Xt, gt, rt, tau, soft, w_f, Lf) + _extra_merit(*extra(Xt, gt, N, w_dev))
                if phit <= phi0 * (1.0 + 1e-12):
                    accepted = True
                    break
                st.update(saved)  # rejected: restore the warm starts
                delta *= 0.25
            if accepted:
                lm = max(1.0, lm * 0.3)
                break
            lm *= 10.0
        if accepted:
            X, g, r, G = Xt, gt, rt, Gt
            pv, pmax, dmax = measure(X, g)
        summ = guard.summary(X)
        entry = HistoryEntry(it, pmax, dmax, time.perf_counter() - t_start, 1.0 / soft,
                             ncg if accepted else 0, summ[0], summ[1], halvings)
        history.append(entry)
        sc = score(pmax, dmax)
        since_best = 0 if sc < best_sc * 0.99 else since_best + 1
        best_sc = min(best_sc, sc)
        if rank(pmax, dmax) < best[0]:
            best = (rank(pmax, dmax), X, g, pv, pmax, dmax)
        if progress is not None and progress(entry) is False:
            reason = "stopped by progress"
            break
        stalled = not accepted or ((soft <= _SOFT_MIN or pmax <= tol) and since_best >= 10)
        off_surface = math.isfinite(dmax) and dmax > maxdev
        if off_surface and not dev_on[0] and (pmax <= tol or stalled):
            # the deviation term joins when planarity is met (or stalls) off the surface:
            # from the start it would hold the mesh from the detours that lead it back
            dev_on[0], since_best, best_sc = True, 0, sc
            continue
        if stalled:
            reason = "stagnation"
            break
        if pmax > tol:
            # planarity weight driven up: the excess over the dead zone falls about like
            # the soft weight, so divide it by the factor the excess asks for (2..10)
            grow = (pmax - _MARGIN * tol) / ((1.0 - _MARGIN) * tol)
            soft = max(soft / min(max(grow, 2.0), 10.0), _SOFT_MIN)
        if off_surface and dev_on[0]:
            w_dev = min(2.0 * w_dev, 1e3 * opts.deviation_weight)  # the deviation term stiffens

    if reason != "target reached" and best[0] < rank(pmax, dmax):
        _, X, g, pv, pmax, dmax = best
        notes.append(f"stopped ({reason}) without reaching the target: returning the flattest iterate "
                     f"within the deviation (max planarity {pmax:.3g}, max distance {dmax:.3g})")
    p_ok = pmax <= tol
    d_ok = not (math.isfinite(dmax) and dmax > maxdev)
    stop = reason
    if not (p_ok and d_ok):
        missed = ([] if p_ok else [f"planarity not reached ({pmax:.3g} > {tol:g})"]) + \
            ([] if d_ok else [f"max distance to the surface {dmax:.3g} > {maxdev:.3g}"])
        reason = f"{stop}: " + "; ".join(missed)
    pv_full = np.full(len(F), np.nan)
    pv_full[quads] = pv
    summ = guard.summary(X)
    return FastResult(
        V=to_model(X), iterations=it, converged=p_ok and d_ok, reason=reason,
        history=history, seconds=time.perf_counter() - t_start, kind=kind, tolerance=tol,
        max_planarity=pmax, max_surface_distance=dmax, planarity=pv_full,
        surface_distance=None if g["dist"] is None else g["dist"].copy(),
        skipped_faces=skipped, notes=notes, surface_state=st["surface"], stop=stop,
        max_deviation=maxdev, planarity_reached=p_ok, deviation_reached=d_ok,
        min_edge_ratio=summ[0], min_corner_sine=summ[1], min_signed_area_ratio=summ[2])


def _rows_matrix(rows, n):
    """Penalty rows (list of :class:`pqcad.planarize.nofold.Rows`) as a sparse ``(k, 3n)`` Jacobian
    and the residual vector; ``(None, None)`` when there is none."""
    if not rows:
        return None, None
    mats, res = [], []
    off = 0
    for R in rows:
        k, m = R.vid.shape
        ri = np.repeat(np.arange(k) + off, 3 * m)
        ci = (3 * R.vid[:, :, None] + np.arange(3)).ravel()
        mats.append((R.grad.ravel(), ri, ci))
        res.append(R.r)
        off += k
    vals, ri, ci = (np.concatenate(x) for x in zip(*mats))
    return sp.csr_matrix((vals, (ri, ci)), shape=(off, 3 * n)), np.concatenate(res)


def _rows_blocks(rows, n):
    """The vertex-diagonal 3 x 3 blocks ``(n, 3, 3)`` of ``J^T J`` of the penalty rows."""
    out = np.zeros((n, 3, 3))
    for R in rows:
        outer = R.grad[:, :, :, None] * R.grad[:, :, None, :]
        np.add.at(out, R.vid.ravel(), outer.reshape(-1, 3, 3))
    return out


def _extra_merit(rows, dev):
    e = sum(float(R.r @ R.r) for R in rows)
    if dev is not None:
        e += float(dev @ dev)
    return e


def _hinge(r, tau):
    """``sign(r) max(|r| - tau, 0)``: the part of a residual outside the dead zone."""
    return np.sign(r) * np.maximum(np.abs(r) - tau, 0.0)


def _merit(X, g, r, tau, soft, w_f, Lf):
    """The objective a step must decrease (scaled units, weights of this iteration)."""
    hr = _hinge(r, tau)
    e = float(hr @ hr)
    e += soft * float(np.sum(g["c"] * _dot(g["nu"], X - g["q"]) ** 2))
    bd = X - g["by"]
    bd = bd - g["btan"] * _dot(g["btan"], bd)[:, None]
    e += soft * float(np.sum(g["beta"] * _dot(bd, bd)))
    kd = X - g["ktar"]
    e += soft * float(np.sum(g["kap"] * _dot(kd, kd)))
    if w_f > 0:
        LX = Lf @ X
        e += w_f * float(np.sum(LX * LX))
    return e


class _Woodbury:
    """Exact inverse of ``M = K + J^T J``: ``K`` block diagonal (3 x 3 per vertex, inverse
    ``Kinv``, zero rows for fixed vertices), ``J`` the quad rows ``G`` (mq, 4, 3).

    ``M^-1 = K^-1 - K^-1 J^T S^-1 J K^-1``, ``S = I + J K^-1 J^T``: scalar, one row per quad,
    the sparsity of quads sharing a vertex; factorised once, used by every CG iteration.
    """

    def __init__(self, Kinv, G, Fq, Bq, n):
        self.Kinv, self.G, self.Fq, self.Bq = Kinv, G, Fq, Bq
        mq = len(G)
        U = np.einsum("fkij,fkj->fki", Kinv[Fq], G)
        rows = np.repeat(np.arange(mq), 12)
        cols = (3 * Fq[:, :, None] + np.arange(3)).reshape(mq, 12).ravel()
        H = sp.csr_matrix((G.ravel(), (rows, cols)), shape=(mq, 3 * n))
        HU = sp.csr_matrix((U.ravel(), (rows, cols)), shape=(mq, 3 * n))
        self.fac = _Factor()
        self.fac.factor(HU @ H.T + sp.identity(mq, format="csr"))

    def apply(self, R):
        y = np.einsum("nij,nj->ni", self.Kinv, R)
        z = self.fac.solve(np.einsum("fki,fki->f", self.G, y[self.Fq]))
        JTz = self.Bq @ (np.repeat(z, 4)[:, None] * self.G.reshape(-1, 3))
        return y - np.einsum("nij,nj->ni", self.Kinv, JTz)


def _pcg(matvec, b, precond, rtol, maxit):
    """Preconditioned conjugate gradients on ``(n, 3)`` arrays from zero; returns ``(x, its)``."""
    x = np.zeros_like(b)
    r = b.copy()
    bn = math.sqrt(float(np.sum(b * b)))
    if bn == 0:
        return x, 0
    z = precond(r)
    p = z.copy()
    rz = float(np.sum(r * z))
    k = 0
    for k in range(1, maxit + 1):
        Ap = matvec(p)
        pAp = float(np.sum(p * Ap))
        if not pAp > 0:
            break
        alpha = rz / pAp
        x += alpha * p
        r -= alpha * Ap
        if math.sqrt(float(np.sum(r * r))) <= rtol * bn:
            break
        z = precond(r)
        rz_new = float(np.sum(r * z))
        p = z + (rz_new / rz) * p
        rz = rz_new
    return x, k
