"""Step 4's front door: one request checked once, the registry of methods (strategies), and
:func:`planarize`, which hands the request to the method's strategy.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from pqcad.errors import InputError
from pqcad.io_util import write_text
from pqcad.mesh import corner_vertices, edges
from pqcad.planarize import fast
from pqcad.planarize.deviation import DEFAULT_DEVIATION, DeviationWatch
from pqcad.planarize.dr import relax
from pqcad.planarize.fast import planarity_values
from pqcad.planarize.nofold import FoldSummary, TargetOutcome, carried
from pqcad.planarize.shapeup import shapeup
from pqcad.subdivision.surface_controls import BoundaryControl, SurfaceControl



@dataclass
class PlanarizeResult(TargetOutcome):
    """The planarised mesh and how the solver got there."""

    V: np.ndarray
    F: np.ndarray
    method: str
    kind: str
    tolerance: float
    converged: bool
    reason: str
    iterations: int
    seconds: float
    history: dict = field(default_factory=dict)  # "planarity", "surface_distance" per iteration
    max_planarity: float = math.nan
    max_surface_distance: float = math.nan
    skipped_faces: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    log_rows: list = field(default_factory=list)


def _measure(V, F, kind):
    vals = planarity_values(V, F, kind)
    return float(np.nanmax(vals)) if np.isfinite(vals).any() else 0.0


@dataclass(frozen=True)
class SolveSettings:
    """The run settings of :func:`planarize` that every method takes (given to it as
    keywords, or ``settings=`` an instance): ``fixed`` ((n,) bool mask or vertex indices that
    must not move; None: the mesh's corners), ``controls`` (control objects of
    :mod:`pqcad.subdivision.controls`), ``max_iter`` (None: the method's default),
    ``boundary`` ("slide": the fast solver keeps boundary vertices on the surface's boundary
    curves), ``log`` (a path for the per-iteration CSV), ``progress``
    (``progress(iteration) -> bool | None``, False stops) and ``max_deviation`` (model units;
    None: :data:`DEFAULT_DEVIATION` of the mean edge)."""

    fixed: object = None
    controls: tuple = ()
    max_iter: int | None = None
    boundary: str = "slide"
    log: object = None
    progress: object = None
    max_deviation: float | None = None

    @classmethod
    def take(cls, settings, options: dict) -> "SolveSettings":
        """``settings`` (or the defaults) with the keywords of ``options`` that name its
        fields, which are taken out of ``options`` (what remains are the method's settings)."""
        mine = {k: options.pop(k) for k in list(options) if k in cls.__dataclass_fields__}
        if settings is not None and mine:
            raise TypeError(f"planarize() got the run settings both as settings= and as keywords: {', '.join(mine)}")
        return replace(settings or cls(), **mine)


@dataclass(frozen=True)
class Request:
    """What every method is asked, checked once by :func:`planarize`: the mesh, the
    target, the fixed mask (``(n,)`` bool), the controls, the surface terms (the fast
    solver's :class:`~pqcad.subdivision.surface_controls.SurfaceControl` and
    ``BoundaryControl``, or None), the iteration limit (None: the method's default) and
    ``progress(iteration: int)``."""

    V: np.ndarray
    F: np.ndarray
    tolerance: float
    kind: str
    fixed: np.ndarray
    controls: tuple = ()
    surface_term: object = None
    boundary_term: object = None
    max_iter: int | None = None
    max_deviation: float | None = None
    progress: object = None
    surface: object = None  # the design surface, for every method's deviation limit


class Strategy:
    """One planarisation method behind :func:`planarize`: ``solve(request, options)``
    returns a :class:`PlanarizeResult`; ``options`` are the caller's method settings
    (keywords of the method's options dataclass, ``options=`` an instance of it,
    ``guard=``).

    Attributes
    ----------
    name : the ``--method`` value
    help : one line for ``--help``
    panelize : offered by ``pqcad panelize`` and ``pqcad study`` (a baseline is offered by
        ``pqcad planarize`` only)
    """

    name = ""
    help = ""
    panelize = True

    def solve(self, req: Request, options: dict) -> PlanarizeResult:  # pragma: no cover - interface
        raise NotImplementedError


class FastStrategy(Strategy):
    """:mod:`pqcad.planarize.fast`: one :class:`~pqcad.planarize.fast.Problem` per call,
    solved again with less fairness when the first run stagnates."""

    name = "fast"
    help = "Gauss-Newton guided projection that keeps the mesh on the design surface (default)"

    def solve(self, req, options):
        guard = options.pop("guard", None)
        opts = replace(options.pop("options", None) or fast.FastOptions())
        if req.max_deviation is not None:
            opts.max_deviation = float(req.max_deviation)
        if guard is not None:
            opts.guard = guard if isinstance(guard, fast.FoldGuard) else fast.FoldGuard(enabled=bool(guard))
        user_fairness = "fairness" in options
        opts = fast.FastOptions.merged(opts, options)
        opts.max_iter = req.max_iter or opts.max_iter
        t0 = time.perf_counter()  # the first run's times include the set-up
        pb = fast.prepare(req.V, req.F, req.tolerance, req.kind, req.surface_term, req.boundary_term,
                          req.fixed, req.controls)
        res = fast.solve(pb, opts, req.progress, t0)
        if not res.converged and res.stop == "stagnation" and not user_fairness:
            # fairness can hold a strongly curved mesh away from the target (the Wigley hull's
            # pointed ends): try again with a tenth, then none, and keep the first that gets
            # there; a retry counts only when it meets the deviation target too (converged).
            # The problem (topology, face-system pattern, start projections) is reused.
            for fair in (1e-3, 0.0):
                retry = fast.solve(pb, replace(opts, fairness=fair), req.progress)
                if retry.converged:
                    retry.reason = f"{retry.reason} (fairness {fair:g} after stagnation)"
                    res = retry
                    break
        if not res.converged and req.surface_term is not None and res.max_planarity >= res.history[0].planarity:
            # no iterate flatter than the input stayed within the deviation (a hard, strongly
            # curved face: hullmod at 1/30 of its size): once more with the deviation term ten
            # times stronger from the start, kept if flatter (still within the deviation)
            retry = fast.solve(pb, replace(opts, deviation_weight=10.0 * opts.deviation_weight,
                                           deviation_from_start=True), req.progress)
            if retry.max_planarity < res.max_planarity and (retry.deviation_reached or not res.deviation_reached):
                retry.reason = f"{retry.reason} (deviation weight x10: no flatter iterate stayed near the surface)"
                res = retry
        return self.result(res, req)

    @staticmethod
    def result(res, req):
        h = res.history
        hist = {"planarity": [e.planarity for e in h], "surface_distance": [e.surface_distance for e in h],
                "seconds": [e.seconds for e in h], "min_edge_ratio": [e.min_edge_ratio for e in h],
                "min_corner_sine": [e.min_corner_sine for e in h]}
        out = PlanarizeResult(res.V, req.F, "fast", req.kind, req.tolerance, res.converged, res.reason,
                              res.iterations, res.seconds, hist, res.max_planarity, res.max_surface_distance,
                              res.skipped_faces, **carried(res))
        names = next((list(e.energies) for e in h if getattr(e, "energies", None)), [])
        out.log_rows = [{"iteration": e.iteration, "max_planarity": e.planarity,
                         "max_surface_distance": e.surface_distance, "min_edge_ratio": e.min_edge_ratio,
                         "min_corner_sine": e.min_corner_sine,  # and each term's energy (pqcad.planarize.terms)
                         **{f"energy_{k}": (e.energies or {}).get(k, math.nan) for k in names}} for e in h]
        return out


class _RelaxationStrategy(Strategy):
    """DR and ShapeUp: both return a :class:`~pqcad.planarize.dr.DRResult`."""

    limit = "max_iter"

    def run(self, req, options, watch):  # pragma: no cover - interface
        raise NotImplementedError

    @staticmethod
    def watch(req):
        """The deviation limit as a stopping rule (:class:`DeviationWatch`): with a surface, the
        given limit or, as for the fast solver, :data:`DEFAULT_DEVIATION` of the mean edge."""
        if req.surface is None:
            return None
        limit = req.max_deviation if req.max_deviation is not None else DEFAULT_DEVIATION * mean_edge(req.V, req.F)
        return DeviationWatch(req.surface, limit, req.V, _measure(req.V, req.F, req.kind))

    def solve(self, req, options):
        if req.max_iter:
            options[self.limit] = req.max_iter
        watch = self.watch(req)
        res = self.run(req, options, watch)
        key = {"relative": "max_rp", "absolute": "max_ap", "diagonal": "max_dp"}[req.kind]
        hist = {"planarity": [r.get(key, math.nan) for r in res.log_rows]}
        for k in ("min_edge_ratio", "min_corner_sine"):
            if res.log_rows and k in res.log_rows[0]:
                hist[k] = [r.get(k, math.nan) for r in res.log_rows]
        ignored = getattr(res, "ignored_faces", np.zeros(0, np.int64))
        # all quads: the last log row holds the final maximum already
        best_effort = watch is not None and not res.converged and watch.best_iteration != res.iterations
        pmax = res.log_rows[-1][key] if len(ignored) == 0 and res.log_rows and not best_effort \
            else _measure(res.V, res.F, req.kind)
        reason = res.reason
        if watch is not None and not res.converged:
            reason = f"{reason}: {watch.describe(_MEASURES[req.kind])}"
        out = PlanarizeResult(res.V, res.F, self.name, req.kind, req.tolerance, res.converged, reason,
                              res.iterations, res.seconds, hist, float(pmax), math.nan, ignored, list(res.log_rows))
        out.planarity_reached = bool(res.converged)
        out.returned_iteration = watch.best_iteration if best_effort else res.iterations
        if watch is not None:
            out.max_deviation = watch.limit
        for k, v in carried(res, FoldSummary).items():
            setattr(out, k, float(v))
        return out


class DRStrategy(_RelaxationStrategy):
    """:func:`pqcad.planarize.dr.relax` (``max_iter`` is its cycle limit)."""

    name, limit = "dr", "max_cycles"
    help = "the thesis's dynamic relaxation"

    def run(self, req, options, watch):
        return relax(req.V, req.F, req.tolerance, kind=req.kind, fixed=req.fixed, controls=req.controls,
                     progress=req.progress, watch=watch, **options)


class ShapeUpStrategy(_RelaxationStrategy):
    """:func:`pqcad.planarize.shapeup.shapeup` (the baseline: no controls, no guard)."""

    name = "shapeup"
    help = "the local-global ShapeUp baseline"
    panelize = False

    def run(self, req, options, watch):
        options.pop("guard", None)  # the baseline has no guard
        return shapeup(req.V, req.F, req.tolerance, kind=req.kind, fixed=req.fixed, progress=req.progress,
                       watch=watch, **options)


#: every registered method by name, in the order registered (:func:`register_method`)
STRATEGIES: dict[str, Strategy] = {}


def register_method(strategy: Strategy) -> Strategy:
    """Add a planarisation method (a :class:`Strategy` instance) to :data:`STRATEGIES`: the
    ``--method`` choices, help and parameter checks of ``pqcad planarize`` (and, with
    ``panelize`` set, of ``pqcad panelize`` and ``pqcad study``) read it. Returns it."""
    if not isinstance(strategy, Strategy) or not strategy.name or strategy.name in STRATEGIES:
        raise ValueError(f"a method needs a new name, got {getattr(strategy, 'name', strategy)!r}")
    STRATEGIES[strategy.name] = strategy
    return strategy


def method_names(panelize: bool = False) -> tuple[str, ...]:
    """The registered methods; ``panelize``: those ``pqcad panelize`` offers."""
    return tuple(n for n, m in STRATEGIES.items() if m.panelize or not panelize)


for _method in (FastStrategy(), DRStrategy(), ShapeUpStrategy()):
    register_method(_method)
METHODS = method_names()  # the built-in methods

#: the planarity measure of each tolerance kind, as the reasons name it
_MEASURES = {"relative": "max rp", "absolute": "max ap", "diagonal": "max diagonal planarity"}


def _progress_adapter(user_progress):
    """Every method reports its iterations as ``progress(iteration: int)``."""
    if user_progress is None:
        return None

    def progress(entry):
        it = getattr(entry, "iteration", None)
        if it is None and isinstance(entry, dict):
            it = entry.get("iteration", 0)
        return user_progress(int(it or 0))

    return progress


def _request(V, F, tolerance, kind, method, surface, call: SolveSettings) -> Request:
    """Check the method-independent arguments once and build the :class:`Request`."""
    if method not in STRATEGIES:
        raise InputError(f"unknown method {method!r} (one of {', '.join(STRATEGIES)})")
    if not (isinstance(tolerance, (int, float)) and math.isfinite(tolerance) and tolerance > 0):
        raise InputError(f"tolerance must be a positive number, got {tolerance!r}")
    V = np.asarray(V, float)
    F = np.asarray(F)
    n = len(V)
    fixed = call.fixed
    if fixed is None:
        mask = np.zeros(n, bool)
        mask[corner_vertices(V, F)] = True
    else:
        fixed = np.asarray(fixed)
        mask = fixed.astype(bool) if fixed.dtype == bool and fixed.shape == (n,) else np.isin(np.arange(n), fixed)
    surf_ctrl = bnd_ctrl = None
    if surface is not None and method == "fast":
        surf_ctrl = SurfaceControl(surface)
        if call.boundary == "slide":
            bnd_ctrl = BoundaryControl(surface)
    md = call.max_deviation
    if md is not None and not (isinstance(md, (int, float)) and md > 0):
        raise InputError(f"max_deviation must be a positive length, got {md!r}")
    return Request(V, F, float(tolerance), kind, mask, tuple(call.controls or ()), surf_ctrl, bnd_ctrl,
                   call.max_iter, md, _progress_adapter(call.progress), surface)


def planarize(V, F, tolerance: float, kind: str = "relative", method: str = "fast", surface=None,
              settings: SolveSettings | None = None, **options) -> PlanarizeResult:
    """Make the quads of a mesh planar to ``tolerance``.

    The run settings (:class:`SolveSettings`: ``fixed``, ``controls``, ``max_iter``,
    ``boundary``, ``log``, ``progress``, ``max_deviation``) are given as keywords or as
    ``settings=``; every other keyword is the method's.

    Parameters
    ----------
    V, F : the mesh (faces padded with -1; non-quads are left out and reported)
    tolerance : float > 0, in the measure ``kind`` ("relative", "absolute", "diagonal")
    method : "fast", "dr" or "shapeup" (:data:`STRATEGIES`)
    surface : :class:`pqcad.cad.Surface`, optional: the fast solver keeps the vertices on
        it (tangent-plane closeness, refreshed foot points) and, with ``boundary="slide"``,
        boundary vertices on its boundary curves; every method reports the distance to it
    fixed : (n,) bool mask or indices of vertices that must not move (default: the mesh's
        corners, i.e. boundary vertices with one face)
    controls : control objects (:mod:`pqcad.subdivision.controls`), as in subdivision
    max_iter : iteration / cycle limit
    log : optional path of a per-iteration CSV log (the thesis's columns for DR)
    progress : optional ``progress(iteration) -> bool | None``; returning False stops
    max_deviation : float, optional
        Largest distance of a vertex to ``surface`` (model units), part of the target:
        ``converged`` only when both planarity and deviation hold (``planarity_reached``,
        ``deviation_reached``, and ``reason`` says which one failed). Default: 2.5 % of the
        mean edge length of the input (:data:`DEFAULT_DEVIATION`), for every method. DR and
        ShapeUp (which do not keep to the surface) take it as a stopping rule
        (:class:`~pqcad.planarize.deviation.DeviationWatch`): they stop at the first iterate
        beyond it. A run that misses its target returns its flattest iterate within the
        deviation (``returned_iteration``; best effort).
    options : the method's settings: keywords of its options dataclass
        (:class:`~pqcad.planarize.fast.FastOptions`, :class:`~pqcad.planarize.dr.DROptions`,
        :class:`~pqcad.planarize.shapeup.ShapeUpOptions`, e.g. ``fairness``, ``damping``,
        ``edge_stiffness``), or ``options=`` an instance of it; ``guard=FoldGuard(...)`` for
        the no-fold guard of the fast solver and DR
    """
    call = SolveSettings.take(settings, options)
    req = _request(V, F, tolerance, kind, method, surface, call)
    out = STRATEGIES[method].solve(req, options)
    if surface is not None:
        out.max_surface_distance = float(surface.closest_point(out.V).distance.max())
        if method != "fast":
            _deviation_target(out, float(out.max_deviation))
    if call.log is not None:
        write_log(call.log, out.log_rows)
    return out


def _deviation_target(out, max_deviation):
    """DR / ShapeUp with a given deviation: converged only when the mesh keeps to it."""
    out.max_deviation = max_deviation
    out.deviation_reached = out.max_surface_distance <= max_deviation
    if not out.deviation_reached:
        out.converged = False
        missed = [] if out.planarity_reached else ["planarity not reached"]
        missed.append(f"max distance to the surface {out.max_surface_distance:.3g} > {max_deviation:.3g}")
        out.reason = f"{out.reason}: " + "; ".join(missed)


def mean_edge(V, F) -> float:
    """Mean edge length of a mesh (the panel size when none is given)."""
    E = edges(np.asarray(F))
    return float(np.mean(np.linalg.norm(V[E[:, 1]] - V[E[:, 0]], axis=1))) if len(E) else 0.0


def write_log(path, rows) -> None:
    """Per-iteration log rows as CSV (columns in first-seen order), atomically."""
    cols = []
    for r in rows:
        cols.extend(k for k in r if k not in cols)
    lines = [",".join(cols)]
    for r in rows:
        vals = []
        for c in cols:
            v = r.get(c, "")
            vals.append(repr(float(v)) if isinstance(v, (float, np.floating)) else str(v))
        lines.append(",".join(vals))
    write_text(path, "\n".join(lines) + "\n")
