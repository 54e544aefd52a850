"""Step 4: planarity optimisation, one entry point for every method.

- ``method="fast"`` (default): Gauss-Newton guided projection that keeps the mesh on the
  exact design surface (:mod:`pqcad.planarize.fast`);
- ``method="dr"``: the thesis's dynamic relaxation (:mod:`pqcad.planarize.dr`);
- ``method="shapeup"``: the common local-global baseline (:mod:`pqcad.planarize.shapeup`).

Tolerances: ``kind="relative"`` (thesis rp, ``0.01`` = 1 %), ``"absolute"`` (thesis ap in
model units) or ``"diagonal"`` (distance between the diagonals over their mean length).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from pqcad.errors import InputError
from pqcad.planarize.nofold import FoldSummary, TargetOutcome, carried

METHODS = ("fast", "dr", "shapeup")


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
    from pqcad.planarize.fast import planarity_values

    vals = planarity_values(V, F, kind)
    return float(np.nanmax(vals)) if np.isfinite(vals).any() else 0.0


def planarize(V, F, tolerance: float, kind: str = "relative", method: str = "fast", surface=None,
              fixed=None, controls=(), max_iter: int | None = None, boundary: str = "slide",
              log=None, progress=None, max_deviation=None, **options) -> PlanarizeResult:
    """Make the quads of a mesh planar to ``tolerance``.

    Parameters
    ----------
    V, F : the mesh (faces padded with -1; non-quads are left out and reported)
    tolerance : float > 0, in the measure ``kind``
    method : "fast", "dr" or "shapeup"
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
        ``deviation_reached``, and ``reason`` says which one failed). Default for the fast
        solver: 2.5 % of the mean edge length of the input; for DR and ShapeUp (which do not
        keep to the surface) only a given value is a target.
    options : passed to the method (e.g. ``fairness``, ``damping``, ``edge_stiffness``;
        ``guard=FoldGuard(...)`` for the no-fold guard of the fast solver and DR)
    """
    from pqcad.mesh import corner_vertices

    if method not in METHODS:
        raise InputError(f"unknown method {method!r} (one of {', '.join(METHODS)})")
    if not (isinstance(tolerance, (int, float)) and math.isfinite(tolerance) and tolerance > 0):
        raise InputError(f"tolerance must be a positive number, got {tolerance!r}")
    V = np.asarray(V, float)
    F = np.asarray(F)
    n = len(V)
    if fixed is None:
        mask = np.zeros(n, bool)
        mask[corner_vertices(V, F)] = True
    else:
        fixed = np.asarray(fixed)
        mask = fixed.astype(bool) if fixed.dtype == bool and fixed.shape == (n,) else np.isin(np.arange(n), fixed)
    user_progress = progress

    def progress(entry):  # every method reports its iterations as progress(iteration: int)
        if user_progress is None:
            return None
        it = getattr(entry, "iteration", None)
        if it is None and isinstance(entry, dict):
            it = entry.get("iteration", 0)
        return user_progress(int(it or 0))

    surf_ctrl = bnd_ctrl = None
    if surface is not None:
        from pqcad.subdivision.surface_controls import BoundaryControl, SurfaceControl

        surf_ctrl = SurfaceControl(surface)
        if boundary == "slide":
            bnd_ctrl = BoundaryControl(surface)
    if max_deviation is not None and not (isinstance(max_deviation, (int, float)) and max_deviation > 0):
        raise InputError(f"max_deviation must be a positive length, got {max_deviation!r}")
    if method == "fast":
        from pqcad.planarize.fast import FastOptions, FoldGuard, planarize as fast

        guard = options.pop("guard", None)
        from dataclasses import replace

        opts = replace(options.pop("options", None) or FastOptions())
        if max_deviation is not None:
            opts.max_deviation = float(max_deviation)
        if guard is not None:
            opts.guard = guard if isinstance(guard, FoldGuard) else FoldGuard(enabled=bool(guard))
        res = fast(V, F, tolerance, kind=kind, surface=surf_ctrl, boundary=bnd_ctrl, fixed=mask,
                   controls=controls, max_iter=max_iter or 100, progress=progress, options=opts, **options)
        if not res.converged and res.stop == "stagnation" and "fairness" not in options:
            # fairness can hold a strongly curved mesh away from the target (the Wigley hull's
            # pointed ends): try again with a tenth, then none, and keep the first that gets
            # there; a retry counts only when it meets the deviation target too (converged)
            for fair in (1e-3, 0.0):
                retry = fast(V, F, tolerance, kind=kind, surface=surf_ctrl, boundary=bnd_ctrl, fixed=mask,
                             controls=controls, max_iter=max_iter or 100, progress=progress,
                             fairness=fair, options=opts, **options)
                if retry.converged:
                    retry.reason = f"{retry.reason} (fairness {fair:g} after stagnation)"
                    res = retry
                    break
        hist = {"planarity": [h.planarity for h in res.history],
                "surface_distance": [h.surface_distance for h in res.history],
                "seconds": [h.seconds for h in res.history] if hasattr(res.history[0], "seconds") else []}
        hist["min_edge_ratio"] = [h.min_edge_ratio for h in res.history]
        hist["min_corner_sine"] = [h.min_corner_sine for h in res.history]
        out = PlanarizeResult(res.V, F, method, kind, tolerance, res.converged, res.reason, res.iterations,
                              res.seconds, hist, res.max_planarity, res.max_surface_distance, res.skipped_faces,
                              **carried(res))
        rows = [{"iteration": h.iteration, "max_planarity": h.planarity, "max_surface_distance": h.surface_distance,
                 "min_edge_ratio": h.min_edge_ratio, "min_corner_sine": h.min_corner_sine} for h in res.history]
        out.log_rows = rows
    else:
        if kind == "diagonal":
            raise InputError(f"the {method} method stops on rp or ap: use a relative (%) or absolute tolerance")
        if method == "dr":
            from pqcad.planarize.dr import relax

            res = relax(V, F, tolerance, kind=kind, fixed=mask, controls=controls,
                        max_cycles=max_iter or 20000, progress=progress, **options)
        else:
            from pqcad.planarize.shapeup import shapeup

            options.pop("guard", None)  # the baseline has no guard
            res = shapeup(V, F, tolerance, kind=kind, fixed=mask, max_iter=max_iter or 10000,
                          progress=progress, **options)
        key = "max_rp" if kind == "relative" else "max_ap"
        hist = {"planarity": [r.get(key, math.nan) for r in res.log_rows]}
        for k in ("min_edge_ratio", "min_corner_sine"):
            if res.log_rows and k in res.log_rows[0]:
                hist[k] = [r.get(k, math.nan) for r in res.log_rows]
        out = PlanarizeResult(res.V, res.F, method, kind, tolerance, res.converged, res.reason, res.iterations,
                              res.seconds, hist, _measure(res.V, res.F, kind), math.nan,
                              getattr(res, "ignored_faces", np.zeros(0, np.int64)), list(res.log_rows))
        out.planarity_reached = bool(res.converged)
        for k, v in carried(res, FoldSummary).items():
            setattr(out, k, float(v))
    if surface is not None:
        out.max_surface_distance = float(surface.closest_point(out.V).distance.max())
        if method != "fast" and max_deviation is not None:
            _deviation_target(out, float(max_deviation))
    if log is not None:
        write_log(log, out.log_rows)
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


def parse_deviation(text, unit, panel):
    """A max deviation as given by a user: a length (``"2cm"``, ``0.02``) in the model
    ``unit`` or a percentage of ``panel`` (the panel size / mean edge, ``"2.5%"``)."""
    from pqcad.units import parse_length

    if text is None:
        return None
    t = str(text).strip()
    if t.endswith("%"):
        try:
            pct = float(t[:-1])
        except ValueError:
            raise InputError(f"--max-deviation: not a percentage: {text!r}") from None
        value = pct / 100.0 * float(panel)
    else:
        value = parse_length(t, unit, "--max-deviation")
    if not (math.isfinite(value) and value > 0):
        raise InputError(f"--max-deviation must be positive, got {text!r}")
    return float(value)


def mean_edge(V, F) -> float:
    """Mean edge length of a mesh (the panel size when none is given)."""
    from pqcad.mesh import edges

    E = edges(np.asarray(F))
    return float(np.mean(np.linalg.norm(V[E[:, 1]] - V[E[:, 0]], axis=1))) if len(E) else 0.0


def write_log(path, rows) -> None:
    """Per-iteration log rows as CSV (columns in first-seen order), atomically."""
    from pqcad.io_util import write_text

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
