"""Guards before any work: jobs out of proportion, parameters out of proportion with the surface.

Every guard raises :class:`pqcad.errors.InputError` (exit 2, one line naming the flag, the
estimate and the limit). The limits are module constants: a job-size limit that ``--force``
lifts (:data:`MAX_PANELS`), and hard limits that nothing lifts (a number no machine holds:
:data:`MAX_LEVELS`, :data:`MAX_FORCED`, :data:`MAX_COORDINATE`, :data:`MAX_LENGTH_M`).
The estimates are robust to tiny and huge values (an overflow is an estimate beyond every limit).
"""
from __future__ import annotations

import math

import numpy as np

from pqcad.errors import InputError
from pqcad.mesh import face_sizes
from pqcad.sketch.lpc import default_step
from pqcad.topology import iso_length

MAX_PANELS = 200_000  # a job estimated beyond this many panels or faces needs force=True (--force)
MAX_FORCED = 1e12  # beyond this many panels or faces (~3.3 PB; an overflow too) refused even with --force
BYTES_PER_FACE = 3300  # measured: 328k faces took about 1 GB in step 3
MAX_RELATIVE_TOLERANCE = 0.20
MAX_LEVELS = 12  # 4^12 = 1.7e7 faces a crude quad; beyond it no --force helps
MAX_LENGTH_M = 1e6  # a thickness, gap, sheet or member section beyond 1,000 km is a unit mistake
MAX_COORDINATE = 1e15  # a mesh coordinate beyond this (in the model unit) is bad input
# pqcad lpc (measured on the 120 m wave roof, 2 cores: 3,600 branches x 503 nodes in 4.6 s; the
# spaced network 2 m apart 7.5 s, 1 m apart 65 s: its cost grows with the cube of size / spacing)
MAX_SEED_GRID = 2000  # seeds a side of --seed-grid
MAX_STEPS = 1_000_000  # --steps, nodes a line branch
MIN_STEP_SHARE = 1e-6  # --step at least this share of the surface size (bounding-box diagonal)
MIN_SPACING_SHARE = 1.0 / 250.0  # --spacing at least this share of the surface size
MAX_TRACE_NODES = 20_000_000  # line branches x (steps + 2): the tracer's node array (16 B a node)
BYTES_PER_NODE = 16
# pqcad subdivide --smooth (measured: 1,280 faces x 1,000 steps in 40 s)
MAX_SMOOTH = 1000
MAX_SMOOTH_WORK = 10_000_000  # faces x smoothing steps


def _div(a, b) -> float:
    """``a / b`` as a float that overflows to inf (never ZeroDivisionError or OverflowError)."""
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        return float(np.float64(a) / np.float64(b))


def _mul(*xs) -> float:
    with np.errstate(over="ignore", invalid="ignore"):
        out = np.float64(1.0)
        for x in xs:
            out = out * np.float64(x)
        return float(out)


def _ceil(x) -> float:
    """``ceil(x)`` as a float (inf stays inf)."""
    return float(math.ceil(x)) if math.isfinite(x) else float(x)


def _num(x) -> str:
    """A count for a message: ``12,345``, ``9.6e+09``, ``more than 1e+308``."""
    if not math.isfinite(x):
        return "more than 1e+308"
    return f"{x:,.0f}" if x < 1e7 else f"{x:.3g}"


def _about(x) -> str:
    """``about 12,345`` or ``more than 1e+308`` (an overflow)."""
    return f"about {_num(x)}" if math.isfinite(x) else _num(x)


def _bytes(mem) -> str:
    if not math.isfinite(mem):
        return "more than 1e+308 B"
    return next(f"{mem / f:.3g} {u}" for f, u in ((1e12, "TB"), (1e9, "GB"), (1e6, "MB"), (1, "B"))
                if mem >= f or u == "B")


def _force_hint(force) -> str:
    """``", or pass --force"`` where the command has ``--force`` (``force`` not None)."""
    return "" if force is None else ", or pass --force"


# ----------------------------------------------------------------------------- panelize
def estimate_job(surface, panel, levels, crude_F=None) -> dict:
    """The size of a panelize job before any step, from the surface and the parameters.

    Panels: area / panel_size^2. Faces after subdivision: the crude grid (iso-line lengths
    / crude edge, at least 1 x 1), or the faces of the user's crude mesh ``crude_F`` (a
    k-gon makes k quads at the first level), times ``4**levels``. Memory:
    :data:`BYTES_PER_FACE` per face. A panel size so small that a count overflows gives inf
    (refused by :func:`check_job_size`), never an arithmetic error.

    Returns
    -------
    dict: panels, crude_faces, faces, memory_bytes, area
    """
    check_levels(levels)
    area = float(surface.area)
    panels = _div(_div(area, panel), panel)
    if crude_F is not None:
        crude = float(len(crude_F))
        first = float(face_sizes(crude_F).sum())
        faces = crude if levels == 0 else _mul(first, 4.0 ** (int(levels) - 1))
    else:
        edge = _mul(panel, 2.0 ** int(levels))
        crude = 0.0
        for face in getattr(surface, "faces", [surface]):  # a shell: face by face
            with np.errstate(over="ignore", invalid="ignore"):
                nu = max(1.0, float(np.rint(_div(iso_length(face, 0), edge))))
                nv = max(1.0, float(np.rint(_div(iso_length(face, 1), edge))))
            crude = crude + _mul(nu, nv)
        faces = _mul(crude, 4.0 ** int(levels))
    return {"panels": float(panels), "crude_faces": crude, "faces": float(faces),
            "memory_bytes": _mul(max(faces, panels), BYTES_PER_FACE), "area": area}


def describe_estimate(est, unit) -> str:
    """One line: ``about 9.6e+09 panels (area 9600 m^2), 9.6e+09 faces after subdivision, ~32 TB``."""
    crude = f" ({_num(est['crude_faces'])} crude)" if est.get("crude_faces") else ""
    mem = est["memory_bytes"]
    return (f"{_about(est['panels'])} panels (area {est['area']:.4g} {unit}^2), {_num(est['faces'])} faces after "
            f"subdivision{crude}, {'~' if math.isfinite(mem) else ''}{_bytes(mem)} of memory")


def check_panel_size(surface, panel) -> None:
    """Refuse a panel size (in the surface unit) above the surface size (bounding-box diagonal)."""
    u = surface.unit
    if panel > surface.size:
        raise InputError(f"--panel-size {panel:g} {u} is larger than the surface ({surface.size:.4g} {u} "
                         f"across): at most one panel would fit")


def check_proportions(surface, panel, thickness, kind, tol) -> list:
    """Refuse parameters out of proportion with the surface (exit 2, one line each).

    Refused: a panel size above the surface size (bounding-box diagonal), a relative
    tolerance above 20 % or an absolute one above 20 % of the panel. A thickness above the
    panel size is only warned about (the default 24 mm on a small part in mm); the
    warnings are returned.
    """
    u = surface.unit
    warnings = []
    check_panel_size(surface, panel)
    if thickness > panel:
        warnings.append(f"the thickness {thickness:g} {u} is larger than a panel ({panel:g} {u}): "
                        f"check --thickness and its unit")
    if kind == "relative" and tol > MAX_RELATIVE_TOLERANCE:
        raise InputError(f"--tolerance {100 * tol:g}% is above {100 * MAX_RELATIVE_TOLERANCE:g}%: "
                         f"such panels are not planar (did you mean {tol:g}%?)")
    if kind == "absolute" and tol > MAX_RELATIVE_TOLERANCE * panel:
        raise InputError(f"--tolerance {tol:g} {u} is above 20% of the panel size {panel:g} {u}")
    return warnings


def check_sheet(sheet, panel: float, unit: str) -> None:
    """Refuse, before any work, a ``--sheet`` whose shorter side is below the panel size
    (``sheet``: two :class:`pqcad.units.Length` or None): no panel of the job would fit on it.
    (The exact check, every part against the sheet, runs where the flat patterns are nested.)"""
    if not sheet:
        return
    w, h = (x.to(unit) for x in sheet)
    if min(w, h) < panel:
        raise InputError(f"--sheet {sheet[0].text} x {sheet[1].text} is smaller than a panel ({panel:g} {unit}): "
                         f"no panel would fit on it")


def check_job_size(est, unit, force, path) -> None:
    """Refuse a job estimated beyond :data:`MAX_PANELS` panels or faces unless ``force``, and
    beyond :data:`MAX_FORCED` (or an estimate that overflows) even with ``force``."""
    n = max(est["panels"], est["faces"])
    if not math.isfinite(n) or n > MAX_FORCED:
        raise InputError(f"job out of proportion: {describe_estimate(est, unit)}; the limit is {MAX_PANELS:,} "
                         f"panels ({MAX_FORCED:.0e} even with --force): raise --panel-size or lower --levels", path)
    if not force and n > MAX_PANELS:
        raise InputError(f"job out of proportion: {describe_estimate(est, unit)}; the limit is "
                         f"{MAX_PANELS:,} panels: raise --panel-size, lower --levels, or pass --force", path)


def check_levels(levels) -> None:
    """Refuse ``--levels`` above :data:`MAX_LEVELS` (every crude quad makes 4^levels faces; not
    lifted by ``--force``)."""
    if levels is not None and levels > MAX_LEVELS:
        x = 4.0 ** levels if levels <= 500 else float("inf")
        raise InputError(f"job out of proportion: --levels {levels} makes {_num(x)} faces of every crude quad "
                         f"(4^{levels}); the limit is {MAX_LEVELS} levels ({4 ** MAX_LEVELS:,} faces a quad)")


# ----------------------------------------------------------------------------- subdivide
def check_subdivision_size(F, levels, force, path, smooth=None) -> None:
    """Refuse a subdivision whose face count (k quads per k-gon, then x4 a level) is out of
    proportion: beyond :data:`MAX_PANELS` faces unless ``force``, beyond :data:`MAX_FORCED`
    even with it. With ``smooth`` (``--smooth``): faces x smoothing steps beyond
    :data:`MAX_SMOOTH_WORK` unless ``force``."""
    check_levels(levels)
    faces = float(len(F)) if levels == 0 else _mul(float(face_sizes(F).sum()), 4.0 ** (levels - 1))
    if faces > MAX_PANELS and (not force or faces > MAX_FORCED):
        est = {"panels": faces, "faces": faces, "crude_faces": float(len(F)), "area": float("nan"),
               "memory_bytes": _mul(faces, BYTES_PER_FACE)}
        text = describe_estimate(est, "").split("), ", 1)[1]
        tail = ("lower --levels or pass --force" if faces <= MAX_FORCED
                else f"lower --levels ({MAX_FORCED:.0e} faces even with --force)")
        raise InputError(f"job out of proportion: {len(F)} faces x 4^{levels} levels = {text}; the limit is "
                         f"{MAX_PANELS:,} faces: {tail}", path)
    if smooth and not force and _mul(faces, smooth) > MAX_SMOOTH_WORK:
        raise InputError(f"job out of proportion: --smooth {smooth} on {_num(faces)} faces = {_num(faces * smooth)} "
                         f"face smoothings; the limit is {MAX_SMOOTH_WORK:,}: lower --smooth or --levels, "
                         f"or pass --force", path)


def check_smooth(smooth, force) -> None:
    """Refuse ``--smooth`` above :data:`MAX_SMOOTH` steps unless ``force``."""
    if smooth is not None and smooth > MAX_SMOOTH and not force:
        raise InputError(f"--smooth {smooth} smoothing steps is out of proportion (1,280 faces take 40 s for "
                         f"1,000); the limit is {MAX_SMOOTH:,} steps: lower --smooth, or pass --force")


# ----------------------------------------------------------------------------- tolerances, lengths, meshes
def check_tolerance(tolerance, what: str = "--tolerance") -> None:
    """Refuse a relative (or diagonal) planarity tolerance above :data:`MAX_RELATIVE_TOLERANCE`
    (``tolerance``: :class:`pqcad.units.Tolerance`; an absolute one needs the mesh:
    :func:`check_mesh_tolerance`)."""
    if tolerance is None or tolerance.kind == "absolute":
        return
    tol = tolerance.value("m")  # a fraction, whatever the unit
    if not tol <= MAX_RELATIVE_TOLERANCE:
        text = tolerance.share.text if tolerance.share.length is None else f"{tolerance.share.text} ({100 * tol:g}%)"
        raise InputError(f"{what} {text} is above {100 * MAX_RELATIVE_TOLERANCE:g}%: "
                         f"such panels are not planar (did you mean {tol:g}%?)")


def check_mesh_tolerance(tolerance, unit: str, mean_edge: float, path=None, what: str = "--tolerance") -> None:
    """Refuse an absolute planarity tolerance above :data:`MAX_RELATIVE_TOLERANCE` (20 %) of the
    mesh's mean edge ``mean_edge`` (in ``unit``): ``planarize`` and ``panels`` have no panel
    size, the mean edge stands for it (panelize: 20 % of the panel size). Call it once the
    mesh is read, before any work; a relative tolerance is checked by :func:`check_tolerance`."""
    if tolerance is None or tolerance.kind != "absolute":
        return
    tol = tolerance.value(unit)
    if not tol <= MAX_RELATIVE_TOLERANCE * mean_edge:
        raise InputError(f"{what} {tolerance.share.text} ({tol:.4g} {unit}) is above "
                         f"{100 * MAX_RELATIVE_TOLERANCE:g}% of the mesh's mean edge {mean_edge:.4g} {unit}: "
                         f"such panels are not planar", path)


def check_coordinates(V, unit, path=None) -> None:
    """Refuse a mesh with a coordinate beyond :data:`MAX_COORDINATE` in its unit (``V (n, 3)``):
    bad input naming the mesh file, before the closest points, the solver or a writer meet it."""
    V = np.asarray(V, float)
    if not V.size:
        return
    a = np.abs(V)
    bad = ~(a <= MAX_COORDINATE)
    if bad.any():
        i = int(np.flatnonzero(bad.any(axis=1))[0])
        raise InputError(f"vertex {i + 1} has a coordinate of {a[i].max():.3g} {unit or ''} (beyond "
                         f"{MAX_COORDINATE:.0e}): not a mesh pqcad can work on (wrong unit or a broken export?)",
                         path)


# ----------------------------------------------------------------------------- lpc
def check_lpc_counts(seed_grid, steps, grow) -> None:
    """``pqcad lpc`` before the surface is read: ``--seed-grid`` at most :data:`MAX_SEED_GRID` a
    side, ``--steps`` at most :data:`MAX_STEPS`."""
    if seed_grid is not None and seed_grid > MAX_SEED_GRID:
        n = _mul(seed_grid, seed_grid)
        raise InputError(f"--seed-grid {seed_grid}: {_num(n)} seeds, {_num(4 * n)} line branches to trace; "
                         f"the limit is {MAX_SEED_GRID:,} seeds a side")
    if steps is not None and steps > MAX_STEPS:
        raise InputError(f"--steps {steps}: up to {_num(float(steps))} nodes a line branch "
                         f"(~{_bytes(_mul(steps, 100 * BYTES_PER_NODE))} for the 100 branches of a 5 x 5 seed grid); "
                         f"the limit is {MAX_STEPS:,} steps")


def check_lpc_job(surface, *, seed_grid=5, step=None, steps=None, spacing=None, grow=0, grow_h=None,
                  grow_alpha=0.0, n_seeds=None, force=None) -> None:
    """``pqcad lpc`` once the surface is read, before the umbilics and the tracing: ``--step``
    at least :data:`MIN_STEP_SHARE` of the surface size, ``--spacing`` at least
    :data:`MIN_SPACING_SHARE` of it, and the tracer's nodes (line branches x (steps + 2), the
    defaults of :func:`pqcad.sketch.lpc.sketch` where a flag is not given) at most
    :data:`MAX_TRACE_NODES`. Lengths are :class:`pqcad.units.Length` (or None); ``n_seeds``:
    the seeds of a seed file instead of the grid (None: not counted); ``force`` True lifts
    the limits, False or None keeps them (None: the command has no ``--force`` to suggest)."""
    if force:
        return
    u, size = surface.unit, float(surface.size)
    hint = _force_hint(force)
    h = step.to(u) if step is not None else None
    if h is not None and h < MIN_STEP_SHARE * size:
        raise InputError(f"--step {step.text} is below {MIN_STEP_SHARE:g} of the surface size ({size:.4g} {u} "
                         f"across): {_about(_div(2 * size, h))} steps a line; the limit is "
                         f"{MIN_STEP_SHARE * size:.3g} {u}: raise --step{hint}")
    d = spacing.to(u) if spacing is not None else None
    if d is not None and d < MIN_SPACING_SHARE * size:
        raise InputError(f"--spacing {spacing.text} is below 1/{1 / MIN_SPACING_SHARE:g} of the surface size "
                         f"({size:.4g} {u} across): {_about(_div(size, d))} lines a family (the network's cost "
                         f"grows with their cube); the limit is {MIN_SPACING_SHARE * size:.3g} {u}: "
                         f"raise --spacing{hint}")
    if h is None:
        h = default_step(surface)
    n_steps = float(steps) if steps is not None else _ceil(_div(2.0 * size, h))
    if d is not None:  # the spaced network: about size / spacing lines a family
        branches, flags = _mul(2 * 2, _ceil(_div(size, d))), "--spacing"
    else:
        seeds = float(n_seeds) if n_seeds is not None else _mul(seed_grid, seed_grid)
        branches, flags = _mul(2 * 2, seeds), ("--seed-grid" if n_seeds is None else "the seed file")
        if grow:
            per_line = float(grow)
            if grow_h is not None and not grow_alpha:  # seeds grow_h apart along a line of at most steps x step
                per_line = min(per_line, _ceil(_div(n_steps * h, grow_h.to(u))))
            branches = branches + _mul(seeds, 2 * 2, per_line)  # each way, both branches each
            flags += " and --grow"
    nodes = _mul(branches, n_steps + 2)
    if not nodes <= MAX_TRACE_NODES:
        raise InputError(f"lpc out of proportion: {_num(branches)} line branches ({flags}) x {_num(n_steps + 2)} "
                         f"nodes a branch (step {h:.4g} {u}, at most {_num(n_steps)} steps) = {_num(nodes)} nodes, "
                         f"~{_bytes(_mul(nodes, BYTES_PER_NODE))}; the limit is {MAX_TRACE_NODES:.3g} nodes: "
                         f"fewer seeds or --steps, or a longer --step{hint}")


# ----------------------------------------------------------------------------- topology
def check_topology(surface, panel_size, levels) -> None:
    """``pqcad topology`` once the surface is read: a panel size (:class:`pqcad.units.Length`)
    above the surface size refused as panelize refuses it, and a crude mesh beyond
    :data:`MAX_PANELS` cells (area / crude edge^2, crude edge = panel x 2^levels; an overflow
    is beyond it)."""
    panel = panel_size.to(surface.unit)
    check_panel_size(surface, panel)
    check_levels(levels)
    edge = _mul(panel, 2.0 ** int(levels))
    cells = _div(_div(float(surface.area), edge), edge)
    if not cells <= MAX_PANELS:
        u = surface.unit
        raise InputError(f"--panel-size {panel_size.text} with --levels {levels}: {_about(cells)} crude cells "
                         f"(area {float(surface.area):.4g} {u}^2, crude edge {edge:.3g} {u}); the limit is "
                         f"{MAX_PANELS:,} cells: raise --panel-size or --levels")
