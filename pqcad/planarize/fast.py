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

Each line is a term of :mod:`pqcad.planarize.terms` (``planarity``, ``closeness``,
``boundary``, ``controls``, ``fairness``, and the ``deviation`` hinge and the guard's rows
below): the right-hand side, the vertex blocks of the system and the merit a step must
decrease are the same weighted sum of them (:meth:`_Run.weights`), and every iteration logs
each term's energy (``HistoryEntry.energies``, the ``energy_*`` columns of ``--log``).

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
SPD matrix with one row per quad (the pattern of quads sharing a vertex), factorised
``L D L^T`` by qdldl (its AMD ordering and elimination tree computed once per mesh, each
step's factorisation numeric only) and reused by every CG iteration of that step. The CG then only has to resolve the off-diagonal fairness coupling: 1-50
iterations per step. (A direct factorisation of the coupled ``3n`` system costs ~50 s at
100,000 faces, the face system ~0.5 s.) Factor once, update: a later step whose soft
weight is within 5x of the factorised one is preconditioned with that (stale)
factorisation first, up to 12 CG iterations (given up as soon as the residual's rate
says they will not do); only then is the face system factorised again at the current
iterate (the CG goes on from where the stale one stopped). While the soft weight is
still large (``s >= 0.05``: the first two steps of the continuation) the system is well
conditioned and the vertex blocks of ``K + J^T J`` (block Jacobi) precondition it for
less than a factorisation; a step whose CG does not converge within 30 iterations that
way falls back to the exact preconditioner. The products use the quad Jacobian as a
sparse ``(mq, 3n)`` matrix (its structure fixed at set-up, the values the gradients).

Set-up is done once per mesh and reused by every iteration and every retry
(:func:`prepare` returns a :class:`Problem`; :func:`solve` runs on it): the scaling, the
vertex kinds and boundary neighbours (one edge map), the fairness operator (vectorised over
quad corners), the incidence matrix, the guard's start values, the projections at the
start positions, and (the first time a step needs it) the sparsity of ``S`` with the slot
of every corner pair in its CSC arrays (one sort of the pair keys), so each step only
computes values (batched ``d x d`` products per vertex of degree
``d`` and one ``bincount``). The planarity values of the iterates come from the residuals
(``|r_f|`` is the measure by construction); the reported values and the stop are confirmed
with :mod:`pqcad.mesh.metrics`.

Everything is vectorised over faces and vertices (index arrays, ``scipy.sparse``); the
work per iteration is about linear in the mesh size (plus the sparse factorisation). The
result is deterministic.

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
from dataclasses import dataclass, field, fields, replace
from typing import NamedTuple

import numpy as np
import scipy.sparse as sp
import qdldl

from pqcad import mesh as _mesh
from pqcad.errors import InputError
from pqcad.geometry.differential import cross
from pqcad.mesh.metrics import absolute_planarity, diagonal_planarity, relative_planarity
from pqcad.planarize.deviation import DEFAULT_DEVIATION
from pqcad.planarize.nofold import FoldGuard, Guard, TargetOutcome
from pqcad.planarize.sweep import SweepOptions, diagonal_gaps, presweep
from pqcad.planarize.terms import (HingeTerm, LineTerm, PlaneTerm, PointTerm, RowTerm, energies, hinge,
                                   vertex_sum)

__all__ = ["planarize", "prepare", "solve", "Problem", "FastResult", "FastOptions", "FoldGuard", "HistoryEntry",
           "planarity_values", "KINDS", "DEFAULT_DEVIATION"]

KINDS = ("relative", "absolute", "diagonal")
_MARGIN = 0.8  # planarity dead zone as a fraction of the tolerance
_JACOBI_SOFT = 0.05  # soft weight above which a step is preconditioned block-Jacobi (no factorisation)
_JACOBI_CG = 30  # CG iterations a block-Jacobi step may take before the exact preconditioner is used
_STALE_CG = 12  # CG iterations with the last factorisation before the face system is factorised again
_STALE_CG_LARGE = 30  # the same from _LARGE quads up, where a factorisation costs ~20 CG iterations
_LARGE = 20000  # quads
_STALE_RATIO = 5.0  # largest change of the soft weight over which a factorisation is reused
_SOFT_MIN = 1e-8  # smallest weight of the soft terms relative to planarity
_LM_TRIES = 8  # step attempts (damping x 10 each) before giving up
_REF_ANCHOR = 0.1  # without a surface: pull to the input positions, relative to closeness
_MAX_STEP = 0.5  # largest vertex move per step, in mean edge lengths
_CORNER_DEG = 30.0  # boundary turning angle above which a boundary vertex is a corner
_SWEEP_FROM = 2.0  # projection sweeps run when the input is farther than this times the tolerance from planar
_CG_TOL = 1e-4  # the CG's relative residual per step (FastOptions.cg_tol None) with a surface, boundary or control
_CG_TOL_ALONE = 1e-2  # the same on a mesh alone
_SWEEP_ESTIMATE = 0.95  # the sweeps' target on an estimated measure (relative planarity), times the tolerance
_SWEPT_SOFT = 1.0  # after the sweeps the soft terms weigh this times the planarity term left
_HALVINGS = 30  # step halvings before a step that folds a quad is given up
#: the smallest scale of a quad's residual, times its diagonals' length sum to the power of the
#: measure's dimension: a quad with a corner of under about 0.01 degree (three corners nearly
#: on a line, a subdivided pole) is measured with the floored scale, so that its row of the
#: Jacobian stays within about 1e5 of the others (unfloored, one such quad on the hullmod hull gave a
#: row of 3e10 and a CG that diverged: a step that a 1e-12 change of the input turned around)
_SCALE_FLOOR = 1e-5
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
    energies: dict | None = None  #: each term's energy at the accepted iterate (unweighted, scaled units)


@dataclass
class FastOptions:
    """Settings of :func:`planarize`: weights, limits, deviation target, no-fold guard.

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
    deviation_from_start : bool
        The deviation term from the first step (a hard band round the surface): the best
        effort of a run whose every iterate left the deviation (its flattest iterate within
        the band, not the start).
    guard : FoldGuard
        The no-fold guard (:mod:`pqcad.planarize.nofold`): corner sines and edge-length floor.
    deviation_weight : float > 0
        Initial weight of the deviation term relative to the planarity term.
    fairness : float >= 0
        Initial weight of the second differences along mesh polylines (regular vertices);
        it decreases with the remaining planarity error (to 1 % of the initial value).
    closeness : float >= 0
        Weight of the surface (tangent-plane) term.
    max_iter : int >= 1
    boundary_weight, control_weight : float >= 0
        Weights of the boundary-curve and control terms (relative to ``closeness``' scale:
        all soft terms share the continuation factor).
    damping : float > 0
        Initial Levenberg-Marquardt damping, relative to the soft terms.
    cg_tol, cg_max_iter
        Relative residual and iteration cap of the conjugate-gradient solve per step;
        ``cg_tol`` None: 1e-2 on a mesh alone (no surface, boundary or control: an inexact
        Gauss-Newton step, the merit test keeps it a descent; 1.5x faster at 100,000 quads),
        1e-4 otherwise.
    soft_start : float in (0, 1]
        Weight of the soft terms relative to planarity at the first step (the
        continuation lowers it from there). 1 = the two balanced; 0.1 saves a step on a
        noisy net that is nearly conjugate, but a net far from conjugate (a grid turned
        against the principal directions) then stalls: it needs the first, strongly
        regularised steps to slide.
    sweeps : int >= 0
        Projection sweeps (:mod:`pqcad.planarize.sweep`) before the first Gauss-Newton step,
        at most this many, when there is no design surface, boundary or control and the input
        is more than twice the tolerance from planar; 0 = none.
    """

    max_deviation: float | None = None
    guard: FoldGuard = field(default_factory=FoldGuard)
    deviation_weight: float = 1.0
    fairness: float = 0.01
    closeness: float = 1.0
    max_iter: int = 100
    boundary_weight: float = 10.0
    control_weight: float = 1.0
    damping: float = 1e-3
    cg_tol: float | None = None
    cg_max_iter: int = 200
    soft_start: float = 1.0
    sweeps: int = 60
    deviation_from_start: bool = False

    @classmethod
    def merged(cls, options, settings: dict) -> "FastOptions":
        """``options`` (default ``FastOptions()``) with the fields in ``settings`` replaced;
        an unknown name is a ``TypeError`` as for any keyword argument."""
        base = options if options is not None else cls()
        if not isinstance(base, cls):
            raise InputError(f"options must be a FastOptions, got {type(base).__name__}")
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(settings) - names)
        if unknown:
            raise TypeError(f"planarize() got an unexpected keyword argument {unknown[0]!r}")
        return replace(base, **settings)

    def checked(self) -> "FastOptions":
        """A copy with the weights checked (:class:`pqcad.errors.InputError` if one is bad)."""
        out = replace(self)
        for name, what, zero in (("fairness", "fairness weight", True), ("closeness", "closeness weight", True),
                                 ("boundary_weight", "boundary weight", True),
                                 ("control_weight", "control weight", True),
                                 ("damping", "damping", False),
                                 ("soft_start", "soft_start", False)):
            setattr(out, name, _check_positive(getattr(self, name), what, allow_zero=zero))
        if self.cg_tol is not None:
            out.cg_tol = _check_positive(self.cg_tol, "cg_tol")
        for name, low in (("max_iter", 1), ("cg_max_iter", 1), ("sweeps", 0)):
            val = getattr(self, name)
            if isinstance(val, bool) or not isinstance(val, (int, np.integer)) or val < low:
                raise InputError(f"{name} must be an integer >= {low}, got {val!r}")
        return out


@dataclass
class FastResult(TargetOutcome):
    """Outcome of :func:`planarize`.

    ``V`` are the new vertex positions (model units): the final iterate when the target
    was reached, else the flattest iterate within the max deviation (the input if none;
    where the input is already beyond it, the flattest iterate no farther off than the
    input; without any, the smallest ``max(planarity / tolerance, distance / max_deviation)``). ``stop`` is one of ``"target reached"``, ``"max_iter"``,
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


def _dot(a, b):
    return np.einsum("...i,...i->...", a, b)


# ----------------------------------------------------------------------------------------
# sparse SPD factorisation
# ----------------------------------------------------------------------------------------
class _Factor:
    """LDL^T of the symmetric positive definite face system (qdldl, the OSQP project's
    factorisation: Apache 2.0, a 5 MB wheel): the fill-reducing ordering (AMD) and the
    elimination tree are computed at the first factorisation of a pattern, every later one
    is numeric only (:meth:`factor` again with the same pattern: qdldl's ``update``), about
    1.5x faster than the first and 2x faster than SuperLU's factorisation of the same
    matrix. No pivoting: ``S = I + J K^-1 J^T`` is SPD."""

    def __init__(self):
        self.solver = None

    def factor(self, U):
        """Factorise the matrix whose upper triangle is ``U`` (CSC, the pattern's)."""
        if self.solver is None:
            self.solver = qdldl.Solver(U, upper=True)
        else:
            self.solver.update(U, upper=True)

    def solve(self, B):
        return self.solver.solve(np.ascontiguousarray(B))


# ----------------------------------------------------------------------------------------
# the solver


# ----------------------------------------------------------------------------------------
# topology: built once per mesh, reused by every iteration and every retry
# ----------------------------------------------------------------------------------------
def _boundary_topology(F, n):
    """From one edge map: the edges ``(e, 2)``, the vertex kinds ``(n,)`` (0 interior,
    1 boundary, 2 corner = boundary vertex with one face) and each boundary vertex's
    previous and next vertex along its boundary loop (``-1`` elsewhere; a vertex on two
    loops, a pinch, keeps the first)."""
    E, inv, H, _, _ = _mesh.edge_map(F)
    Hb = H[np.bincount(inv, minlength=len(E))[inv] == 1]  # boundary half-edges, face orientation
    kind = np.zeros(n, np.int64)
    kind[Hb[:, 0]] = 1
    nf = np.bincount(F[F >= 0], minlength=n)
    kind[(kind == 1) & (nf == 1)] = 2
    prev = np.full(n, -1, np.int64)
    nxt = np.full(n, -1, np.int64)
    nxt[Hb[::-1, 0]] = Hb[::-1, 1]  # reversed: the first half-edge of a vertex wins
    prev[Hb[::-1, 1]] = Hb[::-1, 0]
    return E, kind, (prev, nxt)


def _corner_next_prev(Fq):
    """Per quad corner ``c = 4 f + a`` ``(4 mq,)``: its vertex, the next and the previous vertex of the quad."""
    return Fq.ravel(), Fq[:, [1, 2, 3, 0]].ravel(), Fq[:, [3, 0, 1, 2]].ravel()


def _fairness_operator(F, Fq, n, kind, E, bnb):
    """Second differences along mesh polylines: rows ``v_a - 2 v_b + v_c`` (k x n CSR).

    Regular interior vertices (valence 4, four quads) give two rows (the two pairs of
    opposite neighbours); regular boundary vertices (valence 3, two quads) give one row
    along the boundary (``bnb``: previous and next boundary neighbour). Vectorised: around
    an interior vertex the quad across the edge ``v -> next`` is the one whose corner at
    ``v`` has that vertex as ``prev``; ``prev(c) - 2 v + next(across(c))`` is then a
    straight line of the grid (each line found twice, kept once).
    """
    cnt = np.bincount(E.ravel(), minlength=n)
    s = _mesh.face_sizes(F)
    nq = np.bincount(F[s == 4, :4].ravel(), minlength=n)
    nf = np.bincount(F[F >= 0], minlength=n)
    inner = (kind == 0) & (cnt == 4) & (nq == 4) & (nf == 4)
    v, nx, pv = _corner_next_prev(Fq)
    sel = np.flatnonzero(inner[v])
    key = v[sel] * n + pv[sel]
    order = np.argsort(key, kind="stable")
    want = v[sel] * n + nx[sel]
    j = np.minimum(np.searchsorted(key[order], want), len(order) - 1) if len(order) else want
    hit = key[order][j] == want if len(order) else np.zeros(0, bool)
    a, c = pv[sel][hit], nx[sel][order[j[hit]]]
    once = a < c
    a, b, c = a[once], v[sel][hit][once], c[once]
    bprev, bnext = bnb
    edge = np.flatnonzero((kind == 1) & (cnt == 3) & (nq == 2) & (nf == 2) & (bprev >= 0))
    a = np.concatenate([a, bprev[edge]])
    b = np.concatenate([b, edge])
    c = np.concatenate([c, bnext[edge]])
    order = np.lexsort((a, b))  # rows by centre vertex (deterministic)
    a, b, c = a[order], b[order], c[order]
    k = len(a)
    rows = np.repeat(np.arange(k), 3)
    cols = np.stack([a, b, c], axis=1).ravel()
    return sp.csr_matrix((np.tile([1.0, -2.0, 1.0], k), (rows, cols)), shape=(k, n))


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


class _FacePattern:
    """The sparsity of ``S = I + J K^-1 J^T`` (one row per quad; quads sharing a vertex),
    built once: every pair of quad corners at one vertex and its slot in the CSC arrays.
    Each step only computes the values (:meth:`matrix`), linear in the mesh size."""

    def __init__(self, Fq, n):
        mq = len(Fq)
        vc = Fq.ravel()
        order = np.argsort(vc, kind="stable")
        deg = np.bincount(vc, minlength=n)
        start = np.concatenate([[0], np.cumsum(deg)[:-1]])
        self.groups, keys = [], []
        for d in np.unique(deg[deg > 0]):  # one pass per vertex degree, not per vertex
            verts = np.flatnonzero(deg == d)
            blk = order[start[verts][:, None] + np.arange(d)]  # (nv, d) corners at each vertex
            self.groups.append((verts, blk))
            f = blk // 4
            keys.append((f[:, None, :] * mq + f[:, :, None]).ravel())  # column f2, row f1
        # the pattern and every pair's slot from one sort of the pair keys (quads sharing an
        # edge meet at two vertices: their pair occurs twice and its values add up)
        keys = np.concatenate(keys)
        by_key = np.argsort(keys)
        sk = keys[by_key]
        new = np.concatenate([[True], sk[1:] != sk[:-1]])
        self.pos = np.empty(len(keys), np.int64)
        self.pos[by_key] = np.cumsum(new, dtype=np.int64) - 1  # (a bool cumsum is 10x slower)
        uniq = sk[new]  # sorted: column-major, rows ascending
        col = uniq // mq
        self.indices = (uniq - col * mq).astype(np.int32)
        self.indptr = np.concatenate([[0], np.cumsum(np.bincount(col, minlength=mq))]).astype(np.int32)
        self.diag = np.searchsorted(uniq, np.arange(mq, dtype=np.int64) * (mq + 1))
        self.mq, self.nnz = mq, len(uniq)
        # the upper triangle (row <= column), what the factorisation reads
        self.upper = np.flatnonzero(self.indices <= col)
        self.u_indices = self.indices[self.upper]
        self.u_indptr = np.concatenate([[0], np.cumsum(np.bincount(col[self.upper], minlength=mq))]).astype(np.int32)
        #: the factorisation of this pattern: its ordering and elimination tree, reused by every step
        self.factor = _Factor()

    def values(self, G, Kinv):
        """The values of ``S`` in the pattern's CSC order, ``(nnz,)``, for the quad gradients
        ``G`` (mq, 4, 3) and the vertex blocks ``Kinv``: per vertex of degree ``d`` the ``d x
        d`` products ``G_a^T Kinv_v G_b`` of its corners."""
        Gc = G.reshape(-1, 3)
        vals = []
        for verts, blk in self.groups:
            Gb = Gc[blk]  # (nv, d, 3)
            vals.append(np.matmul(np.matmul(Gb, Kinv[verts]), Gb.transpose(0, 2, 1)).ravel())
        data = np.bincount(self.pos, weights=np.concatenate(vals), minlength=self.nnz)
        data[self.diag] += 1.0
        return data

    def matrix(self, G, Kinv):
        """``S`` (CSC), :meth:`values` in the pattern."""
        return sp.csc_matrix((self.values(G, Kinv), self.indices, self.indptr), shape=(self.mq, self.mq))

    def upper_matrix(self, G, Kinv):
        """The upper triangle of ``S`` (CSC), what :attr:`factor` takes."""
        data = self.values(G, Kinv)[self.upper]
        return sp.csc_matrix((data, self.u_indices, self.u_indptr), shape=(self.mq, self.mq))


class _Woodbury:
    """Exact inverse of ``M = K + J^T J``: ``K`` block diagonal (3 x 3 per vertex, inverse
    ``Kinv``, zero rows for fixed vertices), ``J`` the quad rows ``G`` (mq, 4, 3) (``Jm``:
    the same as a sparse ``(mq, 3n)`` matrix, :meth:`Problem.jacobian`).

    ``M^-1 = K^-1 - K^-1 J^T S^-1 J K^-1``, ``S = I + J K^-1 J^T``: scalar, one row per quad,
    the sparsity of quads sharing a vertex (:class:`_FacePattern`); factorised once per
    step (numerically: the pattern's ordering is reused), used by every CG iteration. The
    factorisation is the pattern's, so a new one replaces the last.
    """

    def __init__(self, Kinv, G, Jm, pb):
        self.Kinv, self.Jm = Kinv, Jm
        self.fac = pb.pattern.factor
        self.fac.factor(pb.pattern.upper_matrix(G, Kinv))

    def apply(self, R):
        y = _blockmul(self.Kinv, R)
        z = self.fac.solve(self.Jm @ y.ravel())
        return y - _blockmul(self.Kinv, (self.Jm.T @ z).reshape(-1, 3))


def _add_diag(B, d):
    """``B_i += d_i I`` in place for blocks ``B`` (n, 3, 3) and ``d`` (n,) (or a scalar)."""
    np.einsum("nii->ni", B)[...] += np.asarray(d, float).reshape(-1, 1)  # a view of the diagonals


def _blockmul(B, Y):
    """``B_i Y_i`` per vertex for 3 x 3 blocks ``B`` (n, 3, 3) and ``Y`` (n, 3)."""
    return np.einsum("nij,nj->ni", B, Y)


class _BlockJacobi:
    """The inverse of the vertex 3 x 3 blocks of ``K + J^T J``: the preconditioner of the
    strongly regularised first steps (soft weight >= ``_JACOBI_SOFT``), where the system is
    well conditioned and a factorisation of the face system would cost more than the
    extra CG iterations it saves."""

    def __init__(self, K, G, pb):
        Gc = G.reshape(-1, 3)
        v = pb.Fq.ravel()
        JJ = np.stack([np.bincount(v, weights=Gc[:, i] * Gc[:, j], minlength=pb.n)
                       for i in range(3) for j in range(3)], axis=1).reshape(-1, 3, 3)
        self.Binv = _free_inv3(K + JJ, pb.freef)

    def apply(self, R):
        return np.einsum("nij,nj->ni", self.Binv, R)


def _free_inv3(K, freef):
    """:func:`_inv3` of the free vertices' blocks ``(n, 3, 3)``, zero for the others (``freef (n,)``
    1 or 0); a singular block (a vertex held fixed, or in no quad) gets zero, not ``0 * inf``."""
    with np.errstate(divide="ignore", invalid="ignore"):
        B = _inv3(K)
    B[~np.isfinite(B).all(axis=(1, 2))] = 0.0
    return B * freef[:, None, None]


def _inv3(K):
    """Inverses of symmetric 3 x 3 blocks ``(n, 3, 3)`` (adjugate over determinant)."""
    a, b, c = K[:, 0, 0], K[:, 0, 1], K[:, 0, 2]
    d, e, f = K[:, 1, 1], K[:, 1, 2], K[:, 2, 2]
    A, B, C = d * f - e * e, c * e - b * f, b * e - c * d
    D, E, Fc = a * f - c * c, b * c - a * e, a * d - b * b
    det = a * A + b * B + c * C
    out = np.stack([A, B, C, B, D, E, C, E, Fc], axis=1).reshape(-1, 3, 3)
    return out / det[:, None, None]


# ----------------------------------------------------------------------------------------
# the problem: checked inputs and everything built from the mesh alone
# ----------------------------------------------------------------------------------------
def _check_mesh(V, F, fixed):
    """Vertices as float64, faces, the quads, the fixed mask and notes on skipped faces."""
    try:
        V = np.asarray(V)
    except (TypeError, ValueError):
        raise InputError("vertex coordinates are not numbers") from None
    if V.dtype.kind not in "fiu":
        raise InputError("vertex coordinates are not numbers")
    V = V.astype(np.float64)
    _mesh.validate(V, F)
    F = _mesh.as_faces(F)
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
    fixed_m = _fixed_mask(fixed, n)
    if fixed_m.all():
        raise InputError(f"all {n} vertices are fixed: nothing can move")
    return V, F, quads, skipped, fixed_m, notes


class Problem:
    """One mesh prepared for :func:`solve`: inputs checked, the scaling, the vertex kinds,
    the fairness operator, the incidence matrix and the face-system pattern. Built once
    (:func:`prepare`) and reused by every run on it (the dispatcher's retries)."""

    def __init__(self, V, F, tolerance, kind, surface, boundary, fixed, controls):
        if isinstance(tolerance, (str, bytes)):
            raise InputError(f"planarity tolerance must be a number > 0, got {tolerance!r}")
        self.tol = _check_positive(tolerance, "planarity tolerance")
        if kind not in KINDS:
            raise InputError(f"unknown planarity kind {kind!r} (choose one of {', '.join(KINDS)})")
        self.kind = kind
        self.V, self.F, self.quads, self.skipped, self.fixed, self.notes = _check_mesh(V, F, fixed)
        self.controls = list(controls or ())
        for i, c in enumerate(self.controls):
            if not callable(getattr(c, "closest", None)):
                raise InputError(f"control {i} ({type(c).__name__}) has no closest() method")
        for what, obj in (("surface", surface), ("boundary", boundary)):
            if obj is not None and not callable(getattr(obj, "closest", None)):
                raise InputError(f"{what} ({type(obj).__name__}) has no closest(P, state) method")
        self.surface, self.boundary = surface, boundary
        self.n = n = len(self.V)
        self.Fq = self.F[self.quads, :4].copy()
        self.FqT = np.ascontiguousarray(self.Fq.T)
        self.E, self.kindv, self.bnb = _boundary_topology(self.F, n)
        self.h = float(np.mean(np.linalg.norm(self.V[self.E[:, 1]] - self.V[self.E[:, 0]], axis=1)))
        if not self.h > 0:
            raise InputError("all edges have zero length")
        self.c0 = self.V.mean(axis=0)
        self.X0 = (self.V - self.c0) / self.h
        self.tau = _MARGIN * (self.tol / self.h if kind == "absolute" else self.tol)  # dead zone, scaled
        self.freef = (~self.fixed).astype(np.float64)
        self._topology()
        self._guards, self._starts = {}, {}

    def _topology(self):
        n, Fq = self.n, self.Fq
        bnb = self.bnb
        self._fair = None  # the fairness operator, built at the first Gauss-Newton step
        mq = len(Fq)
        # vertex-quad incidence (n, mq): a vertex's sum over its quads
        self.Bvf = sp.csr_matrix((np.ones(4 * mq), (Fq.ravel(), np.repeat(np.arange(mq), 4))), shape=(n, mq))
        # the quad Jacobian's CSR structure: row f holds the 12 coordinates of its corners
        self._jcols = (3 * Fq[:, :, None] + np.arange(3)).ravel().astype(np.int32)
        self._jptr = np.arange(0, 12 * mq + 1, 12, dtype=np.int32)
        self._pattern = None
        self.bverts = np.flatnonzero(self.kindv >= 1) if self.boundary is not None else np.zeros(0, np.int64)
        if len(self.bverts):
            pos_in_b = np.full(n, -1, np.int64)
            pos_in_b[self.bverts] = np.arange(len(self.bverts))
            self.ip, self.inx = pos_in_b[bnb[0][self.bverts]], pos_in_b[bnb[1][self.bverts]]
        self.normals_fn = None
        if self.surface is not None:
            fn = getattr(self.surface, "normals", None)
            if not callable(fn):
                inner = getattr(self.surface, "surface", None)
                fn = inner.normals if callable(getattr(inner, "normals", None)) else None
            self.normals_fn = fn
        self.ref_N = self.vertex_normals(self.X0) if self.surface is None else None

    # ------------------------------------------------------------------ helpers
    def to_model(self, Xs):
        """Input + displacement: unmoved vertices keep their exact input bits."""
        out = self.V + (Xs - self.X0) * self.h
        out[self.fixed] = self.V[self.fixed]
        return out

    def _fairness(self):
        if self._fair is None:
            Lf = _fairness_operator(self.F, self.Fq, self.n, self.kindv, self.E, self.bnb)
            LtL = (Lf.T @ Lf).tocsr()
            self._fair = (Lf, LtL, LtL.diagonal())
        return self._fair

    @property
    def Lf(self):
        """Second differences along mesh polylines (k, n) CSR (:func:`_fairness_operator`);
        built when first needed: a run that the projection sweeps finish never needs it."""
        return self._fairness()[0]

    @property
    def LtL(self):
        return self._fairness()[1]

    @property
    def dL(self):
        return self._fairness()[2]

    @property
    def pattern(self) -> _FacePattern:
        """The face-system pattern, built the first time a step needs the exact preconditioner."""
        if self._pattern is None:
            self._pattern = _FacePattern(self.Fq, self.n)
        return self._pattern

    def jacobian(self, G):
        """The quad rows ``G`` (mq, 4, 3) as a sparse ``(mq, 3n)`` CSR matrix."""
        return sp.csr_matrix((G.ravel(), self._jcols, self._jptr), shape=(len(self.Fq), 3 * self.n))

    def vertex_normals(self, Xs):
        P = Xs[self.Fq]
        A = cross(P[:, 2] - P[:, 0], P[:, 3] - P[:, 1])  # twice the vector area
        N = _unit(self.Bvf @ A)
        N[np.linalg.norm(N, axis=1) == 0] = (0.0, 0.0, 1.0)
        return N

    def guard(self, settings: FoldGuard) -> Guard:
        """The no-fold guard of these start positions (one per setting, reused)."""
        key = (bool(settings.enabled), settings.min_edge_ratio, settings.min_angle, settings.weight)
        if key not in self._guards:
            self._guards[key] = Guard(self.X0, self.Fq, self.E, settings)
        return self._guards[key]

    def start(self, opts, st):
        """The geometry terms at the start positions (cached per weights): ``g`` and the
        warm-start states after it (the projections are the costly part of a retry)."""
        key = (opts.closeness, opts.boundary_weight, opts.control_weight)
        if key not in self._starts:
            st0 = {"surface": None, "boundary": None, "controls": [None] * len(self.controls)}
            g = self.refresh(self.X0, st0, opts)
            self._starts[key] = (g, st0)
        g, st0 = self._starts[key]
        st.update(st0, controls=list(st0["controls"]))
        return g

    # ------------------------------------------------------------------ geometry refresh
    def refresh(self, Xs, st, opts):
        """Foot points, normals, tangents, targets at the vertices ``Xs`` (scaled units);
        ``st`` holds the projections' warm starts (updated)."""
        P = self.to_model(Xs)
        g = self._surface_terms(Xs, P, st, opts.closeness)
        g.update(self._boundary_terms(Xs, P, st, opts.boundary_weight))
        kap, ktar = self._control_terms(P, st, opts.control_weight)
        if self.surface is None and opts.closeness > 0:
            # no design surface: the input mesh is the reference; besides its tangent
            # planes a weak pull to the input positions keeps vertices from sliding far
            own = kap == 0
            kap[own] = _REF_ANCHOR * opts.closeness
            ktar[own] = self.X0[own]
        g["kap"], g["ktar"] = kap, ktar
        g["terms"] = (PlaneTerm("closeness", g["c"], g["nu"], g["q"]), LineTerm("boundary", g["beta"], g["btan"], g["by"]),
                      PointTerm("controls", kap, ktar))
        return g

    def _surface_terms(self, Xs, P, st, closeness):
        n, h, c0 = self.n, self.h, self.c0
        if self.surface is None:
            return {"q": self.X0, "nu": self.ref_N, "c": np.full(n, closeness), "dist": None}
        Q, d, st["surface"] = self.surface.closest(P, st["surface"])
        Q = np.asarray(Q, float).reshape(n, 3)
        d = np.asarray(d, float).reshape(n)
        Nn = (np.asarray(self.normals_fn(st["surface"]), float).reshape(n, 3)
              if self.normals_fn is not None else self.vertex_normals(Xs))
        ok = np.isfinite(d) & np.all(np.isfinite(Q), axis=1) & np.all(np.isfinite(Nn), axis=1)
        return {"q": np.where(ok[:, None], (Q - c0) / h, Xs), "nu": np.where(ok[:, None], _unit(np.nan_to_num(Nn)), 0.0),
                "c": np.where(ok, closeness, 0.0), "dist": np.where(ok, d, np.nan)}

    def _boundary_terms(self, Xs, P, st, weight):
        n, bv = self.n, self.bverts
        beta, btan, by = np.zeros(n), np.zeros((n, 3)), np.zeros((n, 3))
        if len(bv):
            Qb, db, st["boundary"] = self.boundary.closest(P[bv], st["boundary"])
            Qb = (np.asarray(Qb, float).reshape(-1, 3) - self.c0) / self.h
            db = np.asarray(db, float).reshape(-1)
            okb = np.isfinite(db) & np.all(np.isfinite(Qb), axis=1)
            Qb = np.where(okb[:, None], Qb, Xs[bv])
            ip, inx = self.ip, self.inx
            t = _unit(Qb[inx] - Qb[ip])
            turn = _dot(_unit(Qb - Qb[ip]), _unit(Qb[inx] - Qb))
            corner = (self.kindv[bv] == 2) | (turn < math.cos(math.radians(_CORNER_DEG))) | \
                (np.linalg.norm(t, axis=1) == 0)
            t[corner] = 0.0  # a point target
            beta[bv] = np.where(okb, weight, 0.0)
            btan[bv], by[bv] = t, Qb
        return {"beta": beta, "btan": btan, "by": by}

    def _control_terms(self, P, st, weight):
        """Soft targets of the controls: priority points > curves > surfaces (``dim``),
        the closest control within a dimension."""
        n = self.n
        kap, ktar = np.zeros(n), np.zeros((n, 3))
        taken = np.zeros(n, bool)
        for dim in sorted({int(getattr(c, "dim", 2)) for c in self.controls}):
            best = np.full(n, np.inf)
            hit = np.zeros(n, bool)
            for i, c in enumerate(self.controls):
                if int(getattr(c, "dim", 2)) != dim:
                    continue
                Qc, dc, st["controls"][i] = c.closest(P, st["controls"][i])
                Qc = np.asarray(Qc, float).reshape(n, 3)
                dc = np.asarray(dc, float).reshape(n)
                rng = float(getattr(c, "range", math.inf))
                w = 1.0 if getattr(c, "snap", False) else float(getattr(c, "weight", 1.0))
                sel = (_control_mask(c, n, self.kindv) & ~taken & np.isfinite(dc) & (dc <= rng)
                       & (dc < best) & np.all(np.isfinite(Qc), axis=1))
                best[sel] = dc[sel]
                ktar[sel] = (Qc[sel] - self.c0) / self.h
                kap[sel] = weight * w
                hit |= sel
            taken |= hit
        return kap, ktar

    # ------------------------------------------------------------------ planarity model
    def planarity_model(self, Xs):
        """Signed residual per quad (``|r|`` = the measure of ``kind`` at ``Xs``, scaled
        units), its gradient ``(mq, 4, 3)`` with the scale frozen, and whether ``|r|`` is
        the measure exactly (False where a degenerate quad's scale was floored)."""
        # coordinates kept apart: tuples of three (mq,) arrays (no strided (mq, 4, 3) temporaries)
        C = [Xs[:, k][self.FqT] for k in range(3)]  # (4, mq) each
        p0, p1, p2, p3 = (tuple(c[i] for c in C) for i in range(4))
        e1, e2, e3 = _sub(p1, p0), _sub(p2, p0), _sub(p3, p0)
        g1, g2, g3 = _cross3(e2, e3), _cross3(e3, e1), _cross3(e1, e2)
        D = _dot3(e1, g1)
        d1, d2 = e2, _sub(p3, p1)
        L1, L2 = np.sqrt(_dot3(d1, d1)), np.sqrt(_dot3(d2, d2))
        if self.kind == "diagonal":
            sc = _norm3(_cross3(d1, d2)) * (0.5 * (L1 + L2))
        else:
            # distance of corner i to the plane of the other three = |D| / c_i
            ca = _norm3(_cross3(_sub(p2, p1), _sub(p3, p1)))
            cb = _norm3(_cross3(_sub(p3, p2), _sub(p0, p2)))
            cc = _norm3(_cross3(_sub(p0, p3), _sub(p1, p3)))
            cd = _norm3(g3)
            if self.kind == "relative":
                ca, cb, cc, cd = ca * L1, cb * L2, cc * L1, cd * L2
            sc = np.minimum(np.minimum(ca, cb), np.minimum(cc, cd))
        size = L1 + L2 + 1e-300
        floor = _SCALE_FLOOR * size ** (2 if self.kind == "absolute" else 3)
        exact = bool(np.all(sc > floor))
        sc = np.maximum(sc, floor)
        inv = 1.0 / sc
        G = np.empty((len(sc), 4, 3))
        for k in range(3):
            G[:, 1, k], G[:, 2, k], G[:, 3, k] = g1[k] * inv, g2[k] * inv, g3[k] * inv
            G[:, 0, k] = -(G[:, 1, k] + G[:, 2, k] + G[:, 3, k])
        return D * inv, G, exact

    def measure(self, Xs, r, exact):
        """Per-quad planarity of ``kind`` (model units for ``"absolute"``): from the
        residual where it is the measure, else from :mod:`pqcad.mesh.metrics`."""
        if exact:
            return np.abs(r) * (self.h if self.kind == "absolute" else 1.0)
        return planarity_values(self.to_model(Xs), self.Fq, self.kind)


def prepare(V, F, tolerance, kind="relative", surface=None, boundary=None, fixed=None, controls=()) -> Problem:
    """Check the inputs of :func:`planarize` and build what depends on the mesh alone.

    Returns a :class:`Problem` for :func:`solve`; solving it again (other weights, a retry)
    reuses its topology, the face-system pattern, the guard and the start projections.
    Parameters and errors as in :func:`planarize`.
    """
    return Problem(V, F, tolerance, kind, surface, boundary, fixed, controls)


def _sub(a, b):
    """``a - b`` of points as tuples of coordinate arrays."""
    return a[0] - b[0], a[1] - b[1], a[2] - b[2]


def _cross3(a, b):
    """Cross product of vectors as tuples of coordinate arrays."""
    return a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]


def _dot3(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _norm3(a):
    return np.sqrt(_dot3(a, a))


# ----------------------------------------------------------------------------------------
# one run: continuation, Levenberg-Marquardt steps, line search back from folds
# ----------------------------------------------------------------------------------------
class _Step(NamedTuple):
    """The linear system of one iteration (scaled units): right-hand side and operators."""

    b: np.ndarray  # (n, 3) gradient of the objective
    Kb: np.ndarray  # (n, 3, 3) vertex blocks of the vertex terms (closeness, boundary, controls, deviation)
    Kx: np.ndarray | None  # (n, 3, 3) vertex-diagonal blocks of the guard rows (None: no row)
    w_f: float  # fairness weight
    Jx: object  # guard rows (sparse) or None
    Jm: object  # the quad rows as a sparse (mq, 3n) matrix


class _Run:
    """The state of one solve of a :class:`Problem` with :class:`FastOptions`."""

    def __init__(self, pb: Problem, o: FastOptions, progress, t_start):
        self.pb, self.o, self.progress, self.t_start = pb, o, progress, t_start
        self.guard = pb.guard(o.guard if o.guard is not None else FoldGuard())
        self.l0_ok = self.guard.l0 > 0
        self.maxdev = math.inf
        if pb.surface is not None:
            md = o.max_deviation
            self.maxdev = DEFAULT_DEVIATION * pb.h if md is None else \
                math.inf if md == math.inf else _check_positive(md, "max_deviation")
        self.tau_d = _MARGIN * self.maxdev / pb.h  # dead zone of the deviation term, scaled units
        self.w_dev = _check_positive(o.deviation_weight, "deviation_weight")
        self.dev_on = bool(o.deviation_from_start)
        self.notes = list(pb.notes)
        self.st = {}
        self.soft, self.lm = o.soft_start, 1.0  # soft-term weight (continuation), LM damping multiplier
        alone = pb.surface is None and pb.boundary is None and not pb.controls
        self.cg_tol = o.cg_tol if o.cg_tol is not None else _CG_TOL_ALONE if alone else _CG_TOL
        self.wood, self.wood_soft = None, 0.0  # the last factorisation of the face system, its soft weight

    # ------------------------------------------------------------------ state
    def _set(self, X, g, model, checked=None, rows=None):
        """Accept ``X`` (with its geometry ``g``, planarity model and guard results)."""
        self.X, self.g = X, g
        self.r, self.G, exact = model
        self.pv = self.pb.measure(X, self.r, exact)
        self.exact = not exact  # True when pv came from the metrics already
        self.pmax = float(np.max(self.pv))
        dist = g["dist"]
        self.dmax = float(np.nanmax(dist)) if dist is not None and np.isfinite(dist).any() else math.nan
        if self.guard.enabled:
            if checked is None:
                checked, rows = self.guard.assess(X)
            self.checked, self.rows = checked, rows
        else:
            self.checked, self.rows = None, []

    def _summary(self):
        """``(min edge ratio, min corner sine)`` at the current iterate."""
        if self.checked is None:
            return self.guard.summary(self.X)[:2]
        _, _, s, ratio = self.checked
        er = float(np.min(ratio[self.l0_ok])) if self.l0_ok.any() else 1.0
        return er, float(s.min()) if s.size else 1.0

    def score(self):  # <= 1: target reached
        dm, md = self.dmax, self.maxdev
        return max(self.pmax / self.pb.tol, dm / md if math.isfinite(dm) and math.isfinite(md) else 0.0)

    def rank(self):
        """The iterate returned: within the deviation first, then the flattest; else (a start
        already beyond the deviation: the iso-grid's cut cells snapped to a trim) the
        flattest no farther off than the start, then the smallest :meth:`score`."""
        if not (math.isfinite(self.dmax) and self.dmax > self.maxdev):
            return (0, self.pmax / self.pb.tol)
        if self.dmax <= self.d_start * (1 + 1e-9):
            return (1, self.pmax / self.pb.tol)
        return (2, self.score())

    def reached(self):
        """Target met; confirmed with :mod:`pqcad.mesh.metrics` when the residuals say so."""
        if self.score() > 1.0:
            return False
        if not self.exact:
            self.pv = planarity_values(self.pb.to_model(self.X), self.pb.Fq, self.pb.kind)
            self.pmax, self.exact = float(np.max(self.pv)), True
        return self.score() <= 1.0

    def _dev_term(self, g):
        """The deviation's hinge (:class:`~pqcad.planarize.terms.HingeTerm`) once it has joined, else None."""
        if math.isfinite(self.tau_d) and self.dev_on:
            return HingeTerm("deviation", self.w_dev, g["nu"], g["q"], self.tau_d)
        return None

    def _dev(self, X, g):
        t = self._dev_term(g)
        return None if t is None else t.residual(X)

    def weights(self, w_f) -> dict:
        """Each term's weight in this iteration's sum: the soft terms' continuation, the
        fairness schedule ``w_f``; the planarity, the deviation and the guard rows at one."""
        return {"planarity": 1.0, "closeness": self.soft, "boundary": self.soft, "controls": self.soft,
                "fairness": w_f}

    def _phi(self, parts, w_f, rows, dev):
        """The objective a step must decrease (weights of this iteration) from the
        :func:`_merit_parts` of the point and its guard rows and deviation residuals."""
        return _weighted(parts, self.weights(w_f)) + _extra_merit(rows, dev)

    # ------------------------------------------------------------------ one iteration
    def _system(self, w_f):
        """The gradient and the vertex blocks of this iteration's sum of terms
        (:mod:`pqcad.planarize.terms`): the vertex terms and the deviation's hinge summed
        with their weights, the planarity's, fairness's and guard's rows."""
        pb, g, X = self.pb, self.g, self.X
        n = pb.n
        terms = list(g["terms"])
        w = self.weights(w_f)
        dev = self._dev_term(g)
        if dev is not None:
            terms.append(dev)
            w["deviation"] = 1.0
        b, Kb = vertex_sum(terms, w, X)
        Jm = pb.jacobian(self.G)
        b += RowTerm("planarity", Jm, hinge(self.r, pb.tau)).gradient(X)
        if w_f > 0:
            b += w_f * (pb.LtL @ X)  # the fairness term's gradient, L^T L X
        Jx, rx = _rows_matrix(self.rows, n)
        if Jx is not None:
            b += RowTerm("guard", Jx, rx).gradient(X)
        b *= pb.freef[:, None]
        return _Step(b, Kb, _rows_blocks(self.rows, n) if self.rows else None, w_f, Jx, Jm)

    def _direction(self, sy):
        """The Gauss-Newton step for the current damping: PCG preconditioned with the exact
        inverse of the block-diagonal + planarity part (:class:`_Woodbury`)."""
        pb, o, G = self.pb, self.o, self.G
        diag = o.damping * self.soft * self.lm
        # Kd: the vertex terms' blocks and the damping (exact, for the products); K: with the
        # guard rows' and the fairness term's diagonal blocks (the preconditioner)
        Kd = sy.Kb.copy()
        _add_diag(Kd, diag)
        K = Kd + sy.Kx if sy.Kx is not None else Kd.copy()
        _add_diag(K, sy.w_f * pb.dL)
        _add_diag(K, 1e-12 * np.trace(K, axis1=1, axis2=2) + 1e-300)
        exact = self.soft < _JACOBI_SOFT
        n, free, w_f, Jx, LtL, Jm = pb.n, pb.freef[:, None], sy.w_f, sy.Jx, pb.LtL, sy.Jm

        def matvec(Y):
            out = (Jm.T @ (Jm @ Y.ravel())).reshape(n, 3)
            out += _blockmul(Kd, Y)
            if w_f > 0:
                out += w_f * (LtL @ Y)
            if Jx is not None:
                out += (Jx.T @ (Jx @ Y.ravel())).reshape(n, 3)
            out *= free
            return out

        ncg, delta, done = 0, None, False
        if not exact:
            delta, ncg, done = _pcg(matvec, -sy.b, _BlockJacobi(K, G, pb).apply, self.cg_tol, _JACOBI_CG)
        elif self.wood is not None and self.soft * _STALE_RATIO >= self.wood_soft:
            # factor once, update: the last factorisation (a few weights ago, at an earlier
            # iterate) preconditions this step unless CG needs too many iterations with it
            limit = _STALE_CG_LARGE if len(pb.Fq) >= _LARGE else _STALE_CG
            delta, ncg, done = _pcg(matvec, -sy.b, self.wood.apply, self.cg_tol, limit, give_up=True)
        if not done:
            self.wood, self.wood_soft = _Woodbury(_free_inv3(K, pb.freef), G, Jm, pb), self.soft
            delta, k, _ = _pcg(matvec, -sy.b, self.wood.apply, self.cg_tol, o.cg_max_iter, delta)
            ncg += k
        step = float(np.sqrt(np.max(_dot(delta, delta))))
        if step > _MAX_STEP:  # trust region: the linear models are local
            delta *= _MAX_STEP / step
        return delta, ncg

    def _shorten(self, delta):
        """Halve ``delta`` until no quad folds or collapses; ``(delta, halvings, check,
        rows)`` (the guard's check and penalty rows at the end point), ``delta`` None when
        even the last halving breaks a floor."""
        if not self.guard.enabled:
            return delta, 0, None, []
        s_ref = self.checked[2]
        for k in range(_HALVINGS):
            chk, rows = self.guard.assess(self.X + delta, s_ref)
            if not (chk[0].any() or chk[1].any()):
                return delta, k, chk, rows
            delta = delta * 0.5
        return None, _HALVINGS, None, []

    def iterate(self, it):
        """One iteration: LM attempts until a step decreases the objective. Returns the
        history entry and whether a step was accepted."""
        pb, o = self.pb, self.o
        decay = min(1.0, max(0.01, (self.pmax - pb.tol) / (self.p0 - pb.tol))) if self.p0 > pb.tol else 0.01
        w_f = o.fairness * self.soft * decay
        if self.mparts is None:
            self.mparts = _merit_parts(self.X, self.g, self.r, pb.tau, pb.Lf)
        phi0 = self._phi(self.mparts, w_f, self.rows, self._dev(self.X, self.g))
        sy = self._system(w_f)
        accepted, halvings, ncg = False, 0, 0
        for _attempt in range(_LM_TRIES):
            delta, ncg = self._direction(sy)
            delta, k, chk, rows = self._shorten(delta)
            halvings += k
            if delta is None:
                self.lm *= 10.0
                continue
            saved = dict(self.st, controls=list(self.st["controls"]))
            Xt = self.X + delta
            gt = pb.refresh(Xt, self.st, o)
            model = pb.planarity_model(Xt)
            parts = _merit_parts(Xt, gt, model[0], pb.tau, pb.Lf)
            if self._phi(parts, w_f, rows, self._dev(Xt, gt)) <= phi0 * (1.0 + 1e-12):
                self.lm = max(1.0, self.lm * 0.3)
                self._set(Xt, gt, model, chk, rows)
                self.mparts = parts
                accepted = True
                break
            self.st.update(saved)  # rejected: restore the warm starts
            self.lm *= 10.0
        summ = self._summary()
        entry = HistoryEntry(it, self.pmax, self.dmax, time.perf_counter() - self.t_start, 1.0 / self.soft,
                             ncg if accepted else 0, summ[0], summ[1], halvings, dict(self.mparts))
        return entry, accepted

    # ------------------------------------------------------------------ the loop
    def run(self):
        pb, o = self.pb, self.o
        g = pb.start(o, self.st)
        self._set(pb.X0.copy(), g, pb.planarity_model(pb.X0))
        self.mparts = None  # the objective's parts at X: at the first step (the sweeps may end the run)
        self._presweep()
        self.p0, self.d_start = self.pmax, self.dmax
        summ = self._summary()
        history = [HistoryEntry(0, self.pmax, self.dmax, time.perf_counter() - self.t_start, 0.0, 0, summ[0], summ[1])]
        best = (self.rank(), self._snapshot())
        best_sc = self.score()
        reason, it, since_best = None, 0, 0
        while True:
            if self.reached():
                reason = "target reached"
                break
            if it >= o.max_iter:
                reason = "max_iter"
                break
            it += 1
            entry, accepted = self.iterate(it)
            history.append(entry)
            sc = self.score()
            since_best = 0 if sc < best_sc * 0.99 else since_best + 1
            best_sc = min(best_sc, sc)
            if self.rank() < best[0]:
                best = (self.rank(), self._snapshot(it))
            if self.progress is not None and self.progress(entry) is False:
                reason = "stopped by progress"
                break
            stalled = not accepted or ((self.soft <= _SOFT_MIN or self.pmax <= pb.tol) and since_best >= 10)
            off_surface = math.isfinite(self.dmax) and self.dmax > self.maxdev
            if off_surface and not self.dev_on and (self.pmax <= pb.tol or stalled):
                # the deviation term joins when planarity is met (or stalls) off the surface:
                # from the start it would hold the mesh from the detours that lead it back
                self.dev_on, since_best, best_sc = True, 0, sc
                continue
            if stalled:
                reason = "stagnation"
                break
            self._continue(off_surface)
        return self._result(reason, it, history, best)

    def _presweep(self):
        """Projection sweeps from the start (module :mod:`pqcad.planarize.sweep`): only without
        a design surface, boundary curves or controls (on a surface they would trade its
        distance for planarity) and far from the target; kept when no quad folds or
        collapses and the planarity drops."""
        pb, o = self.pb, self.o
        if o.sweeps <= 0 or pb.surface is not None or pb.boundary is not None or pb.controls \
                or self.pmax <= _SWEEP_FROM * pb.tol or pb.kind == "absolute":
            return
        # the sweeps stop at the target (the run's check confirms it with the metrics): on the
        # diagonal planarity they close, or on the relative planarity estimated from it
        ratio = None
        if pb.kind == "relative":
            dp = diagonal_gaps(self.X, pb.Fq)[2]
            ratio = np.divide(self.pv, dp, out=np.ones_like(dp), where=dp > 0)
        target = (1.0 if pb.kind == "diagonal" else _SWEEP_ESTIMATE) * pb.tol
        Y, k, _ = presweep(self.X, pb.Fq, pb.freef, target, SweepOptions(max_sweeps=int(o.sweeps)), ratio)
        if k == 0:
            return
        chk, rows = self.guard.assess(Y) if self.guard.enabled else (None, [])
        if chk is not None and (chk[0].any() or chk[1].any()):
            self.notes.append("projection sweeps folded a quad: started from the input instead")
            return
        model = pb.planarity_model(Y)
        pv = pb.measure(Y, model[0], model[2])
        if float(np.max(pv)) >= self.pmax:
            return
        self._set(Y, pb.refresh(Y, self.st, o), model, chk, rows)
        self.mparts = None
        parts = _merit_parts(self.X, self.g, self.r, pb.tau, None)
        e, soft_part = parts["planarity"], parts["closeness"] + parts["boundary"] + parts["controls"]
        # the soft terms still hold the input: weigh them so that they do not outweigh the
        # planarity left (else the first step pulls the swept mesh back)
        self.soft = min(self.soft, max(_SWEPT_SOFT * e / max(soft_part, 1e-300), _SOFT_MIN))
        self.notes.append(f"{k} projection sweep(s) before the first step: max planarity {self.pmax:.3g}")

    def _continue(self, off_surface):
        """Continuation after an iteration that missed the target."""
        pb = self.pb
        if self.pmax > pb.tol:
            # planarity weight driven up: the excess over the dead zone falls about like
            # the soft weight, so divide it by the factor the excess asks for (2..10)
            grow = (self.pmax - _MARGIN * pb.tol) / ((1.0 - _MARGIN) * pb.tol)
            self.soft = max(self.soft / min(max(grow, 2.0), 10.0), _SOFT_MIN)
        if off_surface and self.dev_on:
            self.w_dev = min(2.0 * self.w_dev, 1e3 * self.o.deviation_weight)  # the deviation term stiffens

    def _snapshot(self, it=0):
        return (self.X, self.g, self.pv, self.pmax, self.dmax, self.exact, it)

    def _result(self, reason, it, history, best):
        pb = self.pb
        returned = it
        if reason != "target reached" and best[0] < self.rank():
            self.X, self.g, self.pv, self.pmax, self.dmax, self.exact, returned = best[1]
            self.notes.append(f"stopped ({reason}) without reaching the target: returning the flattest iterate "
                              f"within the deviation (max planarity {self.pmax:.3g}, max distance {self.dmax:.3g})")
        V = pb.to_model(self.X)
        if not self.exact:  # the reported values are those of pqcad.mesh.metrics
            self.pv = planarity_values(V, pb.Fq, pb.kind)
            self.pmax = float(np.max(self.pv))
        p_ok = self.pmax <= pb.tol
        d_ok = not (math.isfinite(self.dmax) and self.dmax > self.maxdev)
        stop = reason
        if not (p_ok and d_ok):
            missed = ([] if p_ok else [f"planarity not reached ({self.pmax:.3g} > {pb.tol:g})"]) + \
                ([] if d_ok else [f"max distance to the surface {self.dmax:.3g} > {self.maxdev:.3g}"])
            reason = f"{stop}: " + "; ".join(missed)
        pv_full = np.full(len(pb.F), np.nan)
        pv_full[pb.quads] = self.pv
        summ = self.guard.summary(self.X)
        dist = self.g["dist"]
        return FastResult(
            V=V, iterations=it, converged=p_ok and d_ok, reason=reason,
            history=history, seconds=time.perf_counter() - self.t_start, kind=pb.kind, tolerance=pb.tol,
            max_planarity=self.pmax, max_surface_distance=self.dmax, planarity=pv_full,
            surface_distance=None if dist is None else dist.copy(),
            skipped_faces=pb.skipped, notes=self.notes, surface_state=self.st.get("surface"), stop=stop,
            max_deviation=self.maxdev, planarity_reached=p_ok, deviation_reached=d_ok, returned_iteration=returned,
            min_edge_ratio=summ[0], min_corner_sine=summ[1], min_signed_area_ratio=summ[2])


def solve(problem: Problem, options: FastOptions | None = None, progress=None, t_start=None) -> FastResult:
    """Planarise a prepared :class:`Problem` (see :func:`planarize`).

    Parameters
    ----------
    problem : Problem, from :func:`prepare`
    options : FastOptions, optional (checked here)
    progress : callable, optional
        ``progress(entry: HistoryEntry)`` after each iteration; returning ``False`` stops.
    t_start : float, optional
        ``time.perf_counter()`` the result's ``seconds`` and history times count from
        (default: now; give the time before :func:`prepare` to count the set-up too).

    Returns
    -------
    FastResult
    """
    t_start = time.perf_counter() if t_start is None else t_start
    opts = options if options is not None else FastOptions()
    if not isinstance(opts, FastOptions):
        raise InputError(f"options must be a FastOptions, got {type(opts).__name__}")
    return _Run(problem, opts.checked(), progress, t_start).run()


def planarize(V, F, tolerance, kind="relative", surface=None, boundary=None, fixed=None,
              controls=(), options: FastOptions | None = None, **settings) -> FastResult:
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
    options : FastOptions, optional
        Weights, limits, deviation target and no-fold guard (default ``FastOptions()``:
        2.5 % of the mean edge, corners kept convex, no edge below 0.3 of its start
        length). Every step is checked: one that would fold a quad or collapse an edge is
        halved until it does not (a line search back from the floors; the barrier rows
        keep steps off them).
    **settings
        Any :class:`FastOptions` field by keyword (``fairness``, ``closeness``,
        ``max_iter``, ``boundary_weight``, ``control_weight``, ``damping``, ``cg_tol``,
        ``cg_max_iter``, ...), overriding ``options``; and ``progress``:
        ``progress(entry: HistoryEntry)`` after each iteration, returning ``False`` stops.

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
    progress = settings.pop("progress", None)
    opts = FastOptions.merged(options, settings)
    pb = prepare(V, F, tolerance, kind, surface, boundary, fixed, controls)
    opts = opts.checked()
    return _Run(pb, opts, progress, t_start).run()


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


def _merit_parts(X, g, r, tau, Lf) -> dict:
    """The energy of every term at ``X``, unweighted (scaled units): ``name -> energy``, the
    planarity's hinge, the vertex terms of ``g`` and the fairness (NaN where ``Lf`` is None,
    not asked for). With an iteration's :meth:`_Run.weights` their sum is the objective, so a
    point's parts serve every later iteration's weights."""
    hr = hinge(r, tau)
    parts = {"planarity": float(hr @ hr), **energies(g["terms"], X)}
    parts["fairness"] = math.nan if Lf is None else RowTerm("fairness", Lf, per_coordinate=True).energy(X)
    return parts


def _weighted(parts, weights) -> float:
    """``sum weights[k] * parts[k]`` over the terms with a weight (a zero weight skips its term)."""
    return float(sum(weights[k] * v for k, v in parts.items() if weights.get(k, 0.0) != 0.0))


def _pcg(matvec, b, precond, rtol, maxit, x0=None, give_up=False):
    """Preconditioned conjugate gradients on ``(n, 3)`` arrays from ``x0`` (default zero);
    returns ``(x, its, converged)`` (``converged``: the relative residual reached ``rtol``).
    ``give_up``: stop early (not converged) once the residual's rate of decrease over the
    first iterations says that ``maxit`` will not be enough."""
    bn = math.sqrt(_vdot(b, b))
    if bn == 0:
        return np.zeros_like(b), 0, True
    if x0 is None:
        x, r = np.zeros_like(b), b.copy()
    else:
        x = x0.copy()
        r = b - matvec(x)
        if math.sqrt(_vdot(r, r)) <= rtol * bn:
            return x, 0, True
    z = precond(r)
    p = z.copy()
    rz = _vdot(r, z)
    k = 0
    for k in range(1, maxit + 1):
        Ap = matvec(p)
        pAp = _vdot(p, Ap)
        if not pAp > 0:
            return x, k, False
        alpha = rz / pAp
        x += alpha * p
        r -= alpha * Ap
        rel = math.sqrt(_vdot(r, r)) / bn
        if rel <= rtol:
            return x, k, True
        if give_up and k >= 3 and (rel >= 1.0 or k * math.log(rtol) / math.log(rel) > 1.5 * maxit):
            return x, k, False
        z = precond(r)
        rz_new = _vdot(r, z)
        p = z + (rz_new / rz) * p
        rz = rz_new
    return x, k, False


def _vdot(a, b):
    """``sum(a * b)`` of two arrays of one shape (not BLAS: its threads wait for a busy core)."""
    return float(np.sum(a * b))
