"""The whole job: STEP/IGES in, verified STEP panels out (``pqcad panelize``).

Steps (each timed, logged, measured): read the surface; umbilics and the LPC sketch
(step 1); the topology mesh (step 2, automatic or the user's OBJ); constrained
Catmull-Clark subdivision onto the surface (step 3); planarisation with the surface
control (step 4); panels with thickness, schedule and flat patterns, verified on re-read.
Everything goes to one output folder with ``report.json`` and ``report.html``.
"""
from __future__ import annotations

import platform
import time
from pathlib import Path

import numpy as np

from pqcad import __version__
from pqcad.errors import InputError, InternalError

from pqcad.fabricate import run_panels, write_rejects_obj  # noqa: F401

DEFAULT_SURFACE = Path(__file__).resolve().parents[1] / "fixtures" / "wave_roof.step"


def bottom_up(surface, panel_size, tolerance, kind="relative", rounds=8, attraction=0.5, method="fast",
              log=print):
    """The thesis's "bottom-up" method (section 5.8, future work there).

    Start from an exactly planar quad mesh near the surface (the translation net of its
    middle iso-lines, :func:`pqcad.topology.translational_net`), then repeat attraction to
    the surface (each vertex moved ``attraction`` of the way to its closest point), one
    Catmull-Clark smoothing step and planarisation, so that the planar mesh is moulded
    onto the surface while keeping its faces planar.

    Returns
    -------
    V (n, 3), F (m, 4), list of per-round dicts (max rp, max distance to the surface)
    """
    from pqcad.mesh import corner_vertices
    from pqcad.mesh.metrics import relative_planarity
    from pqcad.planarize import planarize
    from pqcad.subdivision.catmull_clark import smooth
    from pqcad.topology import translational_net

    X, F, uv = translational_net(surface, panel_size)
    corners = corner_vertices(X, F)
    hist = [{"round": 0, "max_rp": float(relative_planarity(X, F).max()),
             "max_distance": float(surface.closest_point(X, uv0=uv).distance.max())}]
    for k in range(rounds):
        cp = surface.closest_point(X, uv0=uv)
        uv = cp.uv
        X = X + attraction * (cp.points - X)
        X = smooth(X, F, naked="fixed", corners=corners)
        X = planarize(X, F, tolerance, kind=kind, method=method, surface=None, max_iter=30).V
        d = surface.closest_point(X, uv0=uv).distance
        hist.append({"round": k + 1, "max_rp": float(relative_planarity(X, F).max()),
                     "max_distance": float(d.max())})
        log(f"      bottom-up round {k + 1}: max rp {100 * hist[-1]['max_rp']:.3g}%, "
            f"max distance {hist[-1]['max_distance']:.3g}")
    return X, F, hist


MAX_PANELS = 200_000  # a job estimated beyond this many panels or faces needs force=True (--force)
BYTES_PER_FACE = 3300  # measured: 328k faces took about 1 GB in step 3
MAX_RELATIVE_TOLERANCE = 0.20


def estimate_job(surface, panel, levels, crude_F=None) -> dict:
    """The size of a panelize job before any step, from the surface and the parameters.

    Panels: area / panel_size^2. Faces after subdivision: the crude grid (iso-line lengths
    / crude edge, at least 1 x 1), or the faces of the user's crude mesh ``crude_F`` (a
    k-gon makes k quads at the first level), times ``4**levels``. Memory:
    :data:`BYTES_PER_FACE` per face.

    Returns
    -------
    dict: panels, crude_faces, faces, memory_bytes, area
    """
    from pqcad.topology import _iso_length, crude_edge_length

    area = float(surface.area)
    panels = area / (panel * panel)
    if crude_F is not None:
        from pqcad.mesh import face_sizes

        crude = float(len(crude_F))
        first = float(face_sizes(crude_F).sum())
        faces = crude if levels == 0 else first * 4.0 ** (int(levels) - 1)
    else:
        edge = crude_edge_length(panel, levels)
        with np.errstate(over="ignore"):
            nu = max(1.0, round(_iso_length(surface, 0) / edge))
            nv = max(1.0, round(_iso_length(surface, 1) / edge))
        crude = nu * nv
        faces = crude * 4.0 ** int(levels)
    return {"panels": float(panels), "crude_faces": crude, "faces": float(faces),
            "memory_bytes": float(max(faces, panels) * BYTES_PER_FACE), "area": area}


def describe_estimate(est, unit) -> str:
    """One line: ``about 9.6e+09 panels (area 9600 m^2), 9.6e+09 faces after subdivision, ~32 TB``."""
    def num(x):
        return f"{x:,.0f}" if x < 1e7 else f"{x:.3g}"

    mem = est["memory_bytes"]
    mtxt = next(f"{mem / f:.3g} {u}" for f, u in ((1e12, "TB"), (1e9, "GB"), (1e6, "MB"), (1, "B")) if mem >= f or u == "B")
    crude = f" ({num(est['crude_faces'])} crude)" if est.get("crude_faces") else ""
    return (f"about {num(est['panels'])} panels (area {est['area']:.4g} {unit}^2), {num(est['faces'])} faces after "
            f"subdivision{crude}, ~{mtxt} of memory")


def check_proportions(surface, panel, thickness, kind, tol) -> list:
    """Refuse parameters out of proportion with the surface (exit 2, one line each).

    Refused: a panel size above the surface size (bounding-box diagonal), a relative
    tolerance above 20 % or an absolute one above 20 % of the panel. A thickness above the
    panel size is only warned about (the default 24 mm on a small part in mm); the
    warnings are returned.
    """
    u = surface.unit
    warnings = []
    if panel > surface.size:
        raise InputError(f"--panel-size {panel:g} {u} is larger than the surface ({surface.size:.4g} {u} "
                         f"across): at most one panel would fit")
    if thickness > panel:
        warnings.append(f"the thickness {thickness:g} {u} is larger than a panel ({panel:g} {u}): "
                        f"check --thickness and its unit")
    if kind == "relative" and tol > MAX_RELATIVE_TOLERANCE:
        raise InputError(f"--tolerance {100 * tol:g}% is above {100 * MAX_RELATIVE_TOLERANCE:g}%: "
                         f"such panels are not planar (did you mean {tol:g}%?)")
    if kind == "absolute" and tol > MAX_RELATIVE_TOLERANCE * panel:
        raise InputError(f"--tolerance {tol:g} {u} is above 20% of the panel size {panel:g} {u}")
    return warnings


def rejects_section(P, n_faces) -> dict:
    """The rejects section of report.json: count, file, counts per reason and every face."""
    from pqcad.fabricate.panels import reject_summary

    by = {}
    for r in P.rejects:
        by[r["reason"]] = by.get(r["reason"], 0) + 1
    return {"count": len(P.rejects), "of_faces": int(n_faces),
            "file": Path(P.rejects_file).name if P.rejects_file else None,
            "by_reason": by, "summary": reject_summary(P.rejects), "faces": [dict(r) for r in P.rejects]}


def _summ(report: dict) -> dict:
    """The maxima and means worth a line in report.json."""
    out = {k: report[k] for k in ("n_vertices", "n_faces", "face_sizes")}
    for key, sm in report["metrics"].items():
        if sm.get("count"):
            out[key] = {"max": sm["max"], "mean": sm["mean"], "p95": sm.get("p95")}
    return out


def collect_timings(report: dict) -> dict:
    """Move every time measured in ``report`` into ``report["timings_s"]`` (in place).

    Keys named ``seconds`` or ending in ``_s`` (``read_s``, ``times_s``, ...) anywhere in
    the report go to ``timings_s`` under their dotted path (``"planarize.seconds"``), so
    that the rest of report.json is the same for the same input and parameters.
    """
    timings = report.setdefault("timings_s", {})

    def walk(d, prefix):
        for k in list(d):
            v = d[k]
            if k == "seconds" or k.endswith("_s"):
                del d[k]
                if isinstance(v, dict):
                    timings.update({f"{prefix}{k}.{kk}": vv for kk, vv in v.items()})
                else:
                    timings[prefix + k] = v
            elif isinstance(v, dict):
                walk(v, f"{prefix}{k}.")

    for k, v in report.items():
        if k != "timings_s" and isinstance(v, dict):
            walk(v, k + ".")
    return timings


def _versions() -> dict:
    import numpy
    import scipy

    from pqcad.cad import OCP_VERSION

    return {"pqcad": __version__, "python": platform.python_version(), "numpy": numpy.__version__,
            "scipy": scipy.__version__, "OCP": OCP_VERSION, "machine": platform.machine()}


CHOICES = {"layout": ("auto", "grid", "lpc", "bottom-up"), "method": ("fast", "dr"), "side": ("out", "in", "mid"),
           "edges": ("square", "mitre")}


def check_panelize_params(panel_size, tolerance, thickness, levels=2, max_iter=None, gap="0", face=None,
                          choices=None) -> None:
    """Every parameter of :func:`panelize` checked before any work (InputError, exit 2).

    Lengths are read for their syntax, unit and sign (in metres: the sign and the
    validity do not depend on the unit); they are converted to the surface's unit once it
    is read. Refused: a panel size or tolerance that is not positive, a negative thickness
    or gap, a negative number of levels or face index, an iteration limit below 1, a value
    that is not finite, an unknown unit, a ``choices`` value (``{"layout": "grid", ...}``)
    not in :data:`CHOICES`.
    """
    import math

    from pqcad.units import parse_length, parse_tolerance

    def length(text, what, positive):
        v = parse_length(text, "m", what)
        if not math.isfinite(v):
            raise InputError(f"{what} must be a finite length, got {text!r}")
        if (v <= 0) if positive else (v < 0):
            raise InputError(f"{what} must be {'positive' if positive else 'zero or more'}, got {text!r}")

    length(panel_size, "--panel-size", True)
    length(thickness, "--thickness", False)
    length(gap if gap else 0, "--gap", False)
    kind, tol = parse_tolerance(tolerance, "m", "--tolerance")
    if not (math.isfinite(tol) and tol > 0):
        raise InputError(f"--tolerance must be positive, got {tolerance!r}")
    for what, v, low in (("--levels", levels, 0), ("--max-iter", max_iter, 1), ("--face", face, 0)):
        if v is None and what != "--levels":
            continue
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < low:
            raise InputError(f"{what} must be a whole number of at least {low}, got {v!r}")
    for what, v in (choices or {}).items():
        if v not in CHOICES[what]:
            raise InputError(f"--{what} must be one of {', '.join(CHOICES[what])}, got {v!r}")


def panelize(surface_path=None, outdir="pqcad-out", panel_size=1.5, tolerance="1%", thickness="24mm",
             layout="auto", levels=2, method="fast", face=None, topology_obj=None, side="out",
             edges="square", gap="0", max_iter=None, log=print, force=False, max_deviation=None) -> dict:
    """Run the four steps and the fabrication output; return the report (also written).

    Parameters
    ----------
    surface_path : STEP/IGES file (default: the bundled wave roof)
    outdir : output folder, written as a whole (:class:`pqcad.job.Job`): it holds the
        previous run until this one ends, then this one; must not be a file, a device or
        a folder of other files
    panel_size, thickness, gap : lengths (numbers in the model unit, or "1.5m", "24mm")
    tolerance : planarity target, "1%" (rp) or a length (ap)
    layout : "auto" (curvature-aligned, else the grid), "grid", "lpc" or "bottom-up";
        ignored with ``topology_obj``
    method : "fast" or "dr"
    force : run a job whose estimate (:func:`estimate_job`) is beyond :data:`MAX_PANELS`
    max_deviation : largest distance to the surface, part of the target: a length or a
        percentage of ``panel_size`` ("2.5%"); default 2.5 % of the mean edge for the fast
        solver, none for DR. A missed deviation counts as "not reached" like a missed planarity.

    Returns
    -------
    dict: the report; ``report["status"]`` is "ok", "tolerance not reached" or "panels rejected"

    Raises
    ------
    InputError
        Bad file or parameters (checked before any work: :func:`check_panelize_params`; a
        thickness above the panel size, a tolerance above 20 %, a panel larger than the
        surface), an output folder pqcad must not replace, another run on the same
        folder, or a job out of proportion without ``force``; nothing is written then.
    """
    from pqcad.job import Job

    check_panelize_params(panel_size, tolerance, thickness, levels, max_iter, gap, face,
                          {"layout": layout, "method": method, "side": side, "edges": edges})
    surface_path = Path(surface_path) if surface_path else DEFAULT_SURFACE
    for f in (surface_path, topology_obj):
        if f is not None and not Path(f).is_file():
            raise InputError("file not found" if not Path(f).exists() else "not a file", f)
    with Job(outdir, inputs=[surface_path, topology_obj]) as job:
        return _panelize_in(job, surface_path, panel_size, tolerance, thickness, layout, levels, method, face,
                            topology_obj, side, edges, gap, max_iter, log, force, max_deviation)


def _panelize_in(job, surface_path, panel_size, tolerance, thickness, layout, levels, method, face,
                 topology_obj, side, edges, gap, max_iter, log, force, max_deviation) -> dict:
    """The body of :func:`panelize`, writing into ``job.path`` (the staging folder)."""
    from pqcad import api, report as rep
    from pqcad.mesh import metrics
    from pqcad.cad import load_surface
    from pqcad.cad.curves import write_sketch_step
    from pqcad.io_util import write_json
    from pqcad.mesh.io import read_obj, write_obj
    from pqcad.units import parse_length, parse_tolerance

    out = job.path
    t_all = time.perf_counter()
    timings = {}
    steps_total = 6

    def stage(k, name):
        log(f"[{k}/{steps_total}] {name}")
        return time.perf_counter()

    t = stage(1, f"surface {surface_path}")
    s = load_surface(surface_path, face)
    unit = s.unit
    panel = parse_length(panel_size, unit, "--panel-size")
    t_mm = parse_length(thickness, unit, "--thickness")
    gap_v = parse_length(gap, unit, "--gap") if gap else 0.0
    kind, tol = parse_tolerance(tolerance, unit, "--tolerance")
    user_crude = read_obj(topology_obj, with_unit=True) if topology_obj is not None else None
    est = estimate_job(s, panel, levels, None if user_crude is None else user_crude[1])
    log(f"      estimate: {describe_estimate(est, unit)}")
    if not force and max(est["panels"], est["faces"]) > MAX_PANELS:
        raise InputError(f"job out of proportion: {describe_estimate(est, unit)}; the limit is "
                         f"{MAX_PANELS:,} panels: raise --panel-size, lower --levels, or pass --force", surface_path)
    warnings = check_proportions(s, panel, t_mm, kind, tol)
    for w in warnings:
        log(f"      warning: {w}")
    from pqcad.planarize import parse_deviation

    max_dev = parse_deviation(max_deviation, unit, panel)  # None: the solver's default
    params = {"surface": str(surface_path), "face": face, "unit": unit, "panel_size": panel,
              "tolerance": {"kind": kind, "value": tol}, "thickness": t_mm, "layout": layout if topology_obj is None
              else f"user mesh {topology_obj}", "levels": levels, "method": method, "side": side, "edges": edges,
              "gap": gap_v, "max_iter": max_iter}
    timings["surface"] = time.perf_counter() - t
    # ---------------------------------------------------------------- step 1
    t = stage(2, "step 1: umbilics and lines of principal curvature")
    from pqcad.topology import crude_edge_length
    from pqcad.errors import UmbilicEverywhere
    from pqcad.sketch.lpc import Sketch
    from pqcad.sketch.umbilics import find_all

    spacing = crude_edge_length(panel, levels)
    try:
        search = find_all(s)
        umb, regions = search.points, [g.to_dict() for g in search.regions]
        sketch = api.lpc(s, spacing=spacing, umbilics=umb)
    except UmbilicEverywhere as e:  # a sphere or plane patch: no curvature lines, any layout will do
        log(f"      {e}: going on with the grid")
        umb, regions = [], [{"kind": "whole face", "area": float(s.area), "note": str(e)}]
        sketch = Sketch(lines=[], unit=unit, surface=str(surface_path), params={"spacing": spacing})
    write_json(out / "umbilics.json", {"surface": str(surface_path), "unit": unit,
                                       "umbilics": [u.to_dict() for u in umb], "regions": regions})
    if sketch.lines or umb:
        write_sketch_step(out / "lpc.step", sketch, protect=[surface_path])
    log(f"      {len(umb)} umbilic(s) ({', '.join(u.kind for u in umb) or 'none'}), "
        f"{len(sketch.family('max'))} max + {len(sketch.family('min'))} min lines, spacing {spacing:.3g} {unit}")
    timings["lpc"] = time.perf_counter() - t
    # ---------------------------------------------------------------- step 2
    t = stage(3, "step 2: topology mesh")
    mesh = None  # the subdivided mesh, when step 2 already made it
    if topology_obj is not None:
        from pqcad.topology import validate_crude

        V0, F0, obj_unit = user_crude
        if obj_unit and obj_unit != unit:
            from pqcad.units import scale

            V0 = V0 * scale(obj_unit, unit)
            log(f"      {topology_obj}: unit {obj_unit}, converted to the surface unit {unit}")
        chk = validate_crude(V0, F0, s, path=topology_obj)
        if len(chk["far"]):
            log(f"      warning: {len(chk['far'])} crude vertices are more than 5% of the size off the surface")
        crude = api.Mesh(V0, F0, chk["uv"], {"layout": "user"})
    elif layout == "auto":  # curvature-aligned against the grid, judged after subdivision
        crude, mesh = api.auto_topology(s, panel, levels)
    else:
        crude = api.topology(s, panel, levels, layout="grid" if layout == "bottom-up" else layout, umbilics=umb,
                             lines=sketch.lines if layout == "lpc" else None)
    write_obj(out / "crude.obj", crude.V, crude.F, header=[f"pqcad crude mesh of {surface_path}"],
              protect=[surface_path, topology_obj], unit=unit)
    log(f"      {len(crude.F)} crude faces, layout {(crude.info or {}).get('ran', layout)}: "
        f"{(crude.info or {}).get('why', '')}")
    timings["topology"] = time.perf_counter() - t
    # ---------------------------------------------------------------- step 3
    levels = int((crude.info or {}).get("levels", levels))  # a narrow face: topology one level finer
    t = stage(4, f"step 3: Catmull-Clark subdivision, {levels} levels, onto the surface")
    if mesh is None:
        mesh = api.subdivide(crude, s, levels=levels, callback=lambda k, r: log(f"      level {k}: {len(r.F)} faces"))
    else:
        log(f"      {len(mesh.F)} faces (subdivided when the layouts were compared)")
    write_obj(out / "subdivided.obj", mesh.V, mesh.F, header=["pqcad subdivided mesh"],
              protect=[surface_path], unit=unit)
    d_sub = s.closest_point(mesh.V, uv0=mesh.uv).distance
    m_sub = metrics.mesh_report(mesh.V, mesh.F, surface_distance=d_sub)
    timings["subdivide"] = time.perf_counter() - t
    # ---------------------------------------------------------------- step 4
    t = stage(5, f"step 4: planarisation ({method}) to {tolerance}")

    def progress(it, *a):
        if it % 10 == 0:
            log(f"      iteration {it}")
        return True

    topdown = None
    if layout == "bottom-up":
        # the top-down result of the same density, for the comparison in the report
        td = api.planarize((mesh.V, mesh.F), tol, surface=s, kind=kind, method=method, max_iter=max_iter)
        td_d = s.closest_point(td.V).distance
        topdown = {"converged": bool(td.converged), "iterations": int(td.iterations),
                   "max_rp": float(metrics.relative_planarity(td.V, td.F).max()),
                   "max_surface_distance": float(td_d.max()), "seconds": float(td.seconds)}
        Vb, Fb, bu_hist = bottom_up(s, panel, tol, kind=kind, method=method, log=log)
        mesh = api.Mesh(Vb, Fb, None, {"layout": "bottom-up"})
    res = api.planarize((mesh.V, mesh.F), tol, surface=s, kind=kind, method=method, max_iter=max_iter,
                        progress=progress, log=out / "convergence.csv", max_deviation=max_dev)
    reached = bool(res.converged)
    planar_name = "planar.obj" if reached else "planar.NOT-REACHED.obj"
    write_obj(out / planar_name, res.V, res.F, header=[
        f"pqcad planar mesh ({method}), {kind} tolerance {tol:g}: " + ("reached" if reached else "NOT reached")],
        protect=[surface_path], unit=unit)
    d_pl = s.closest_point(res.V).distance
    m_pl = metrics.mesh_report(res.V, res.F, V_ref=mesh.V if len(res.V) == len(mesh.V) else None,
                               surface_distance=d_pl)
    log(f"      {'reached' if reached else 'NOT reached'} ({res.reason}) after {res.iterations} iterations, "
        f"max rp {100 * m_pl['metrics']['relative_planarity']['max']:.3g}%, max distance to surface "
        f"{d_pl.max():.3g} {unit}")
    timings["planarize"] = time.perf_counter() - t
    # ---------------------------------------------------------------- panels
    t = stage(6, f"panels: thickness {t_mm:g} {unit}, {edges} edges")
    panels_name = "panels.step" if reached else "panels.NOT-REACHED.step"
    P, info, check, ptimes = run_panels(
        None, res.V, res.F, out / panels_name, t_mm, unit, surface=s, surface_path=str(surface_path),
        side=side, edges=edges, gap=gap_v, tolerance=(kind, tol) if reached else None,
        allow_nonplanar=not reached, schedule=out / "schedule.csv", schedule_json=out / "schedule.json",
        dxf=out / "flat.dxf", rejects_obj=out / "rejects.obj")
    if P.rejects:
        from pqcad.fabricate.panels import reject_summary

        log(f"      {len(P.rejects)} of {len(res.F)} faces rejected ({reject_summary(P.rejects)}): rejects.obj")
    timings["panels"] = time.perf_counter() - t
    # ---------------------------------------------------------------- pictures
    t = time.perf_counter()
    rp_sub = metrics.relative_planarity(mesh.V, mesh.F)
    rp_pl = metrics.relative_planarity(res.V, res.F)
    vmax = max(float(rp_sub.max()), tol if kind == "relative" else 0.0)
    {  # the pictures, written as PNG files beside the report
        "lpc.png": rep.plot_sketch(sketch, s, out / "lpc.png", mesh=(crude.V, crude.F, crude.uv),
                                   title=f"LPC sketch and topology mesh: {s.name}"),
        "planarity_before.png": rep.plot_face_values(mesh.V, mesh.F, rp_sub, out / "planarity_before.png",
                                                     title="relative planarity after subdivision", label="rp",
                                                     vmax=vmax),
        "planarity_after.png": rep.plot_face_values(res.V, res.F, rp_pl, out / "planarity_after.png",
                                                    title=f"relative planarity after {method}", label="rp",
                                                    vmax=vmax),
        "convergence.png": rep.plot_convergence(res.history, out / "convergence.png", tolerance=tol,
                                                title=f"{method}: max planarity per iteration"),
        "planarity_hist.png": rep.plot_histogram(rp_pl, out / "planarity_hist.png",
                                                 tolerance=tol if kind == "relative" else None),
    }
    timings["pictures"] = time.perf_counter() - t
    timings["total"] = time.perf_counter() - t_all
    if not reached:
        from pqcad.io_util import write_text

        write_text(out / "NOT-REACHED.txt", f"The planarity target {tolerance} was not reached ({res.reason}); "
                   f"max rp {m_pl['metrics']['relative_planarity']['max']:.4g}. The files marked NOT-REACHED "
                   "hold the best result; panels beyond the tolerance are flagged in the schedule.\n")
    status = "ok" if reached and check.get("ok", True) else ("tolerance not reached" if not reached else "failed")
    if status == "ok" and P.rejects:
        status = "panels rejected"
    report = {
        "status": status, "params": params, "versions": _versions(), "timings_s": timings,
        "umbilics": [u.to_dict() for u in umb],
        "lpc": {"max_lines": len(sketch.family("max")), "min_lines": len(sketch.family("min")),
                "spacing": spacing, "step": sketch.params.get("step")},
        "crude": {"n_vertices": int(len(crude.V)), "n_faces": int(len(crude.F)),
                  "layout": {k: v for k, v in (crude.info or {}).items() if k in
                             ("layout", "ran", "why", "smoothing", "alignment_deg", "grid_alignment_deg",
                              "levels", "compared")}},
        "subdivided": _summ(m_sub),
        "planarize": {"method": method, "converged": reached, "reason": res.reason,
                      "iterations": int(res.iterations), "seconds": float(res.seconds),
                      "max_deviation": float(res.max_deviation) if np.isfinite(res.max_deviation) else None,
                      "planarity_reached": bool(res.planarity_reached),
                      "deviation_reached": bool(res.deviation_reached), "min_edge_ratio": float(res.min_edge_ratio),
                      "min_corner_sine": float(res.min_corner_sine)},
        "planar": _summ(m_pl),
        "panels": {"file": panels_name, "count": int(P.count), "faces": int(len(res.F)),
                   "verified": {**check, "path": panels_name}, "step": {**info, "path": panels_name},
                   "times_s": ptimes, "torsion": P.torsion_summary() if hasattr(P, "torsion_summary") else None},
        "rejects": rejects_section(P, len(res.F)),
        "warnings": warnings + list(P.warnings),
        "outputs": sorted({p.name for p in out.iterdir()} | {"report.html", "report.json"}),
    }
    if topdown is not None:
        report["bottom_up"] = {"rounds": bu_hist, "final_max_rp": float(rp_pl.max()),
                               "final_max_surface_distance": float(d_pl.max()), "top_down": topdown}
    collect_timings(report)
    sections = [
        ("Summary", f"status: {status}; {P.count} panels of about {panel:g} {unit}"
                    + (f" ({len(P.rejects)} faces rejected: {report['rejects']['summary']}, see rejects.obj)"
                       if P.rejects else "") + f", {method} planarisation "
                    f"{'reached' if reached else 'did NOT reach'} {tolerance} in {res.iterations} iterations "
                    "(times: report.json, timings_s)", [], None),
        ("Step 1: lines of principal curvature and topology", f"{len(umb)} umbilic(s)", ["lpc.png"], None),
        ("Planarity before and after", "thesis relative planarity rp per panel",
         ["planarity_before.png", "planarity_after.png", "planarity_hist.png"],
         {"max rp": {"subdivided": m_sub["metrics"]["relative_planarity"]["max"],
                     "planar": m_pl["metrics"]["relative_planarity"]["max"]},
          "max distance to surface": {"subdivided": float(d_sub.max()), "planar": float(d_pl.max())}}),
        ("Convergence", res.reason, ["convergence.png"], None),
        ("Bottom-up against top-down", "thesis 5.8: a planar mesh moulded onto the surface" if topdown else
         "top-down only (run with --layout bottom-up to compare)", [],
         {"bottom-up": {"max rp": float(rp_pl.max()), "max distance": float(d_pl.max())},
          "top-down": {"max rp": topdown["max_rp"], "max distance": topdown["max_surface_distance"]}}
         if topdown else None),
        ("Outputs", ", ".join(report["outputs"]), [], None),
    ]
    rep.write_html(out / "report.html", f"pqcad panelize: {surface_path.name}", sections)
    report["manifest"] = job.manifest()  # every output but report.json: name, size, SHA-256
    write_json(out / "report.json", report)
    log(f"done in {timings['total']:.1f} s: {job.final}/report.html")
    return report
