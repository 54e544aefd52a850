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

from . import __version__
from .errors import InputError

DEFAULT_SURFACE = Path(__file__).resolve().parents[1] / "fixtures" / "wave_roof.step"


def run_panels(mesh_path, V, F, out_step, thickness, unit, surface=None, surface_path=None, side="out",
               edges="square", gap=0.0, tolerance=None, allow_nonplanar=False, density=2500.0,
               schedule=None, schedule_json=None, dxf=None, sheet=None, ids=None, include_surface=False):
    """Build, write and verify the panels of a planar mesh (``pqcad panels`` and ``panelize``).

    Returns
    -------
    panels, step info, verification report, timings (dict of seconds)
    """
    from .cad.panels import verify_step, write_panels_step
    from .panels import build_panels, write_schedule
    from .units import METRES_PER_UNIT

    times = {}
    t = time.perf_counter()
    kw = {}
    if surface is not None:
        kw["normals"] = lambda X: surface.normals(surface.closest_point(X).uv)
        kw["surface_distance"] = lambda X: surface.closest_point(X).distance
    P = build_panels(V, F, thickness, side=side, edges=edges, gap=gap, tolerance=tolerance,
                     allow_nonplanar=allow_nonplanar, ids=ids, **kw)
    times["build"] = time.perf_counter() - t
    protect = [p for p in (mesh_path, surface_path) if p]
    t = time.perf_counter()
    face = surface.face if (surface is not None and include_surface) else None
    info = write_panels_step(out_step, P, unit, surface_face=face, protect=protect)
    times["write"] = time.perf_counter() - t
    t = time.perf_counter()
    check = verify_step(out_step, P, unit=unit)
    times["verify"] = time.perf_counter() - t
    if schedule or schedule_json:
        write_schedule(schedule, schedule_json, P, unit, density=density, protect=protect)
    if dxf:
        from .flat import write_dxf

        if sheet is None:  # a standard 3.21 x 6 m glass sheet, larger when a panel needs it
            m = METRES_PER_UNIT[unit]
            O2 = P.coords2d("outline")
            big = max(float(np.nanmax(np.ptp(O2[i, :int(P.sizes[i])], axis=0))) for i in range(P.count))
            side = 1.05 * big + 0.05 / m
            sheet = (max(3.21 / m, side) * m, max(6.0 / m, side) * m)  # nest() takes metres
        write_dxf(dxf, P, unit, sheet=sheet, protect=protect)
    return P, info, check, times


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
    from .mesh import corner_vertices
    from .metrics import relative_planarity
    from .planarize import planarize
    from .subdivide import smooth
    from .topology import translational_net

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


def _summ(report: dict) -> dict:
    """The maxima and means worth a line in report.json."""
    out = {k: report[k] for k in ("n_vertices", "n_faces", "face_sizes")}
    for key, sm in report["metrics"].items():
        if sm.get("count"):
            out[key] = {"max": sm["max"], "mean": sm["mean"], "p95": sm.get("p95")}
    return out


def _versions() -> dict:
    import numpy
    import scipy

    from .cad import OCP_VERSION

    return {"pqcad": __version__, "python": platform.python_version(), "numpy": numpy.__version__,
            "scipy": scipy.__version__, "OCP": OCP_VERSION, "machine": platform.machine()}


def panelize(surface_path=None, outdir="pqcad-out", panel_size=1.5, tolerance="1%", thickness="24mm",
             layout="grid", levels=2, method="fast", face=None, topology_obj=None, side="out",
             edges="square", gap="0", max_iter=None, log=print, max_deviation=None) -> dict:
    """Run the four steps and the fabrication output; return the report (also written).

    Parameters
    ----------
    surface_path : STEP/IGES file (default: the bundled wave roof)
    outdir : output folder (created; must not be a file)
    panel_size, thickness, gap : lengths (numbers in the model unit, or "1.5m", "24mm")
    tolerance : planarity target, "1%" (rp) or a length (ap)
    layout : "grid" or "lpc" (automatic topology), ignored with ``topology_obj``
    method : "fast" or "dr"
    max_deviation : largest distance to the surface, part of the target: a length or a
        percentage of ``panel_size`` ("2.5%"); default 2.5 % of the mean edge for the fast
        solver, none for DR. A missed deviation counts as "not reached" like a missed planarity.

    Returns
    -------
    dict: the report; ``report["status"]`` is "ok" or "tolerance not reached"
    """
    from . import api, metrics, report as rep
    from .cad import load_surface
    from .cad.curves import write_sketch_step
    from .io_util import write_json
    from .meshio import read_obj, write_obj
    from .units import parse_length, parse_tolerance

    surface_path = Path(surface_path) if surface_path else DEFAULT_SURFACE
    out = Path(outdir)
    if out.exists() and not out.is_dir():
        raise InputError("the output folder is a file", out)
    t_all = time.perf_counter()
    timings = {}
    steps_total = 6

    def stage(k, name):
        log(f"[{k}/{steps_total}] {name}")
        return time.perf_counter()

    t = stage(1, f"surface {surface_path}")
    s = load_surface(surface_path, face)
    unit = s.unit
    out.mkdir(parents=True, exist_ok=True)
    panel = parse_length(panel_size, unit, "--panel-size")
    t_mm = parse_length(thickness, unit, "--thickness")
    gap_v = parse_length(gap, unit, "--gap") if gap else 0.0
    kind, tol = parse_tolerance(tolerance, unit, "--tolerance")
    if not tol > 0:
        raise InputError(f"--tolerance must be positive, got {tolerance!r}")
    if not panel > 0:
        raise InputError(f"--panel-size must be positive, got {panel_size!r}")
    if t_mm < 0:
        raise InputError(f"--thickness must not be negative, got {thickness!r}")
    from .planarize import parse_deviation

    max_dev = parse_deviation(max_deviation, unit, panel)  # None: the solver's default
    params = {"surface": str(surface_path), "face": face, "unit": unit, "panel_size": panel,
              "tolerance": {"kind": kind, "value": tol}, "thickness": t_mm, "layout": layout if topology_obj is None
              else f"user mesh {topology_obj}", "levels": levels, "method": method, "side": side, "edges": edges,
              "gap": gap_v, "max_iter": max_iter}
    timings["surface"] = time.perf_counter() - t
    # ---------------------------------------------------------------- step 1
    t = stage(2, "step 1: umbilics and lines of principal curvature")
    from .topology import crude_edge_length
    from .umbilics import find

    umb = find(s)
    write_json(out / "umbilics.json", {"surface": str(surface_path), "unit": unit,
                                       "umbilics": [u.to_dict() for u in umb]})
    spacing = crude_edge_length(panel, levels)
    sketch = api.lpc(s, spacing=spacing, umbilics=umb)
    write_sketch_step(out / "lpc.step", sketch, protect=[surface_path])
    log(f"      {len(umb)} umbilic(s) ({', '.join(u.kind for u in umb) or 'none'}), "
        f"{len(sketch.family('max'))} max + {len(sketch.family('min'))} min lines, spacing {spacing:.3g} {unit}")
    timings["lpc"] = time.perf_counter() - t
    # ---------------------------------------------------------------- step 2
    t = stage(3, "step 2: topology mesh")
    if topology_obj is not None:
        from .topology import validate_crude

        V0, F0 = read_obj(topology_obj)
        chk = validate_crude(V0, F0, s, path=topology_obj)
        if len(chk["far"]):
            log(f"      warning: {len(chk['far'])} crude vertices are more than 5% of the size off the surface")
        crude = api.Mesh(V0, F0, chk["uv"], {"layout": "user"})
    else:
        crude = api.topology(s, panel, levels, layout="grid" if layout == "bottom-up" else layout, umbilics=umb,
                             lines=sketch.lines if layout == "lpc" else None)
    write_obj(out / "crude.obj", crude.V, crude.F, header=[f"pqcad crude mesh of {surface_path}, unit {unit}"],
              protect=[surface_path, topology_obj])
    log(f"      {len(crude.F)} crude faces")
    timings["topology"] = time.perf_counter() - t
    # ---------------------------------------------------------------- step 3
    t = stage(4, f"step 3: Catmull-Clark subdivision, {levels} levels, onto the surface")
    mesh = api.subdivide(crude, s, levels=levels, callback=lambda k, r: log(f"      level {k}: {len(r.F)} faces"))
    write_obj(out / "subdivided.obj", mesh.V, mesh.F, header=[f"pqcad subdivided mesh, unit {unit}"],
              protect=[surface_path])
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
        protect=[surface_path])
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
        dxf=out / "flat.dxf")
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
    status = "ok" if reached and check.get("ok", True) else ("tolerance not reached" if not reached else "failed")
    report = {
        "status": status, "params": params, "versions": _versions(), "timings_s": timings,
        "umbilics": [u.to_dict() for u in umb],
        "lpc": {"max_lines": len(sketch.family("max")), "min_lines": len(sketch.family("min")),
                "spacing": spacing, "step": sketch.params.get("step")},
        "crude": {"n_vertices": int(len(crude.V)), "n_faces": int(len(crude.F))},
        "subdivided": _summ(m_sub),
        "planarize": {"method": method, "converged": reached, "reason": res.reason,
                      "iterations": int(res.iterations), "seconds": float(res.seconds),
                      "max_deviation": float(res.max_deviation) if np.isfinite(res.max_deviation) else None,
                      "planarity_reached": bool(res.planarity_reached),
                      "deviation_reached": bool(res.deviation_reached), "min_edge_ratio": float(res.min_edge_ratio),
                      "min_corner_sine": float(res.min_corner_sine)},
        "planar": _summ(m_pl),
        "panels": {"file": panels_name, "count": int(len(res.F)), "verified": check, "step": info,
                   "times_s": ptimes, "torsion": P.torsion_summary() if hasattr(P, "torsion_summary") else None},
        "outputs": sorted(p.name for p in out.iterdir() if not p.name.startswith(".")),
    }
    if topdown is not None:
        report["bottom_up"] = {"rounds": bu_hist, "final_max_rp": float(rp_pl.max()),
                               "final_max_surface_distance": float(d_pl.max()), "top_down": topdown}
    write_json(out / "report.json", report)
    sections = [
        ("Summary", f"status: {status}; {len(res.F)} panels of about {panel:g} {unit}, {method} planarisation "
                    f"{'reached' if reached else 'did NOT reach'} {tolerance} in {res.iterations} iterations; "
                    f"total {timings['total']:.1f} s", [], {k: round(v, 3) for k, v in timings.items()}),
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
    if not reached:
        from .io_util import write_text

        write_text(out / "NOT-REACHED.txt", f"The planarity target {tolerance} was not reached ({res.reason}); "
                   f"max rp {m_pl['metrics']['relative_planarity']['max']:.4g}. The files marked NOT-REACHED "
                   "hold the best result; panels beyond the tolerance are flagged in the schedule.\n")
    log(f"done in {timings['total']:.1f} s: {out}/report.html")
    return report
