"""The ``pqcad`` command line: argument parsing and printing only.

Every subcommand calls the Python API. A user error (bad file, bad mesh, bad parameter) is
printed as one line ``pqcad: <file>: <problem>`` on stderr with exit code 2 and no
traceback; set ``PQCAD_DEBUG=1`` to see tracebacks.
"""
from __future__ import annotations

import argparse
import json
import os
import sys

from pqcad import __version__
from pqcad.errors import PqcadError

EXIT_OK, EXIT_INTERNAL, EXIT_INPUT, EXIT_NOT_REACHED = 0, 1, 2, 3


class _Parser(argparse.ArgumentParser):
    """argparse that reports usage errors as one pqcad line with exit code 2."""

    def error(self, message):
        self.print_usage(sys.stderr)
        print(f"pqcad: {message}", file=sys.stderr)
        raise SystemExit(EXIT_INPUT)


def _fmt(x, digits=4):
    return f"{x:.{digits}g}"


# ----------------------------------------------------------------------------- info
def cmd_info(args) -> int:
    from pqcad.cad import list_faces

    info = list_faces(args.file)
    if args.face is not None:
        if not 0 <= args.face < info["n_faces"]:
            raise PqcadError(f"face {args.face} does not exist (faces 0..{info['n_faces'] - 1})", args.file)
        info["faces"] = [info["faces"][args.face]]
    if args.curvature:
        from pqcad.cad import load_surface

        for f in info["faces"]:
            if f["type"] != "plane" and "error" not in f:
                f["curvature"] = curvature_stats(load_surface(args.file, f["index"]))
    if args.json:
        print(json.dumps(info, indent=2))
        return EXIT_OK
    u = info["unit"]
    print(f"{info['path']}: {info['format'].upper()}, unit {u}, {info['n_faces']} face(s) "
          f"in {info['n_shells']} shell(s)")
    if info["bbox"] is not None:
        size = max(b - a for a, b in zip(info["bbox"][:3], info["bbox"][3:]))
        info["bbox"] = [0.0 if abs(v) < 1e-6 * size else v for v in info["bbox"]]  # hide tolerance gaps
        bb = info["bbox"]
        print(f"  bounding box [{', '.join(_fmt(v) for v in bb[:3])}] .. [{', '.join(_fmt(v) for v in bb[3:])}] {u}")
    else:
        print("  bounding box: void (degenerate faces only)")
    print(f"  {'face':>4s} {'shell':>5s} {'type':9s} {'degree':7s} {'poles':8s} {'rational':8s} "
          f"{'trimmed':7s} {'area (' + u + '^2)':>14s}  size ({u})")
    for f in info["faces"]:
        deg = "x".join(map(str, f["degree"])) if f.get("degree") else "-"
        poles = "x".join(map(str, f["poles"])) if f.get("poles") else "-"
        rat = "yes" if f.get("rational") else "no"
        trim = "-" if f.get("trimmed") is None else ("yes" if f["trimmed"] else "no")
        b = f["bbox"]
        size = " x ".join(_fmt(b[i + 3] - b[i], 3) for i in range(3)) if b is not None else "void box"
        print(f"  {f['index']:4d} {f['shell']:5d} {f['type']:9s} {deg:7s} {poles:8s} {rat:8s} {trim:7s} "
              f"{f['area']:14.6g}  {size}")
        if "curvature" in f:
            c = f["curvature"]
            print(f"       curvature on a {c['grid']}x{c['grid']} grid: max |k| {_fmt(c['max_abs_k'])}/{u} "
                  f"(min radius {_fmt(c['min_radius'])} {u}), K>0 {c['synclastic']}, K<0 {c['anticlastic']}, "
                  f"near-umbilic samples {c['near_umbilic']}"
                  + (f", degenerate samples {c['degenerate_samples']}" if c["degenerate_samples"] else ""))
        if "error" in f:
            print(f"       ! {f['error']}")
    return EXIT_OK


def curvature_stats(surface, grid: int = 25) -> dict:
    """Curvature summary of a face on a ``grid x grid`` parameter grid (inside the trims)."""
    import numpy as np

    u0, u1, v0, v1 = surface.bounds
    U, V = np.meshgrid(np.linspace(u0, u1, grid), np.linspace(v0, v1, grid), indexing="ij")
    uv = np.column_stack([U.ravel(), V.ravel()])
    uv = uv[surface.contains(uv)]
    c = surface.curvature(uv)
    ok = np.isfinite(c.k1) & np.isfinite(c.k2)  # NaN at degenerate points (a collapsed edge, a pole)
    k1, k2, K = c.k1[ok], c.k2[ok], c.K[ok]
    kmax = np.maximum(np.abs(k1), np.abs(k2))
    top = float(kmax.max()) if kmax.size else float("nan")
    scale = np.maximum(kmax, 1e-300)
    clear = np.abs(k2 * k1) > (1e-3 * scale) ** 2
    rel = np.abs(k1 - k2) / np.maximum(np.abs(k1) + np.abs(k2), 1.0 / surface.size)
    return {"grid": grid, "samples": int(len(uv)), "degenerate_samples": int(np.sum(~ok)), "max_abs_k": top,
            "min_radius": float(1.0 / top) if top > 0 else float("inf"),
            "synclastic": int(np.sum(clear & (K > 0))), "anticlastic": int(np.sum(clear & (K < 0))),
            "near_umbilic": int(np.sum(rel < 1e-3))}


# ----------------------------------------------------------------------------- check
def cmd_check(args) -> int:
    import numpy as np

    from pqcad.mesh import metrics
    from pqcad.mesh.io import read_obj

    V, F, obj_unit = read_obj(args.mesh, with_unit=True)
    surface_distance = None
    if args.surface:
        from pqcad.cad import load_surface

        surf = load_surface(args.surface, args.face)
        V = _convert_obj(args, V, obj_unit, surf.unit)
        surface_distance = surf.closest_point(V).distance
    V_ref = None
    if args.reference:
        V_ref, F_ref = read_obj(args.reference)
        if V_ref.shape != V.shape:
            raise PqcadError(f"reference mesh has {len(V_ref)} vertices, the mesh {len(V)}", args.reference)
    report = metrics.mesh_report(V, F, V_ref=V_ref, surface_distance=surface_distance)
    report["path"] = str(args.mesh)
    if args.surface:
        report["surface"] = str(args.surface)
    if args.json:
        print(json.dumps(report, indent=2))
        return EXIT_OK
    sizes = ", ".join(f"{v} {'quads' if k == '4' else k + '-gons'}" for k, v in report["face_sizes"].items())
    print(f"{args.mesh}: {report['n_vertices']} vertices, {report['n_faces']} faces ({sizes}), "
          f"{report['n_edges']} edges, {report['n_boundary_loops']} boundary loop(s)")
    print(metrics.summary_table(report["metrics"]), end="")
    rp = report["metrics"]["relative_planarity"]
    if rp.get("count"):
        print(f"max relative planarity {100 * rp['max']:.3g}% (thesis rp), "
              f"max absolute planarity {_fmt(report['metrics']['absolute_planarity']['max'])}")
    del np
    return EXIT_OK


# ----------------------------------------------------------------------------- lpc, umbilics
def _log(args, msg):
    if not getattr(args, "quiet", False):
        print(msg, file=sys.stderr, flush=True)


def _read_seed_file(path):
    """3D seed points from a text file: ``x y z`` (or ``x,y,z``) per line, ``#`` comments."""
    import numpy as np

    from pathlib import Path

    p = Path(path)
    if not p.exists():
        raise PqcadError("seed file not found", path)
    rows = []
    for k, line in enumerate(p.read_text(errors="replace").splitlines(), 1):
        line = line.split("#", 1)[0].replace(",", " ").split()
        if not line:
            continue
        try:
            xyz = [float(t) for t in line[:3]]
        except ValueError:
            raise PqcadError(f"line {k}: cannot read {' '.join(line)!r} as x y z", path) from None
        if len(xyz) != 3:
            raise PqcadError(f"line {k}: need three coordinates x y z", path)
        rows.append(xyz)
    if not rows:
        raise PqcadError("no seed point in the file", path)
    return np.array(rows)


def _outputs(args, *names):
    """Check output paths before any work (:func:`pqcad.io_util.check_target`): folder exists,
    target absent or a regular file, no output over an input."""
    from pqcad.io_util import check_target

    inputs = [getattr(args, k, None) for k in ("surface", "seeds", "mesh", "controls", "reference")]
    for name in names:
        out = getattr(args, name, None)
        if out:
            check_target(out, [p for p in inputs if p])


def cmd_lpc(args) -> int:
    import time

    from pqcad.sketch import lpc
    from pqcad.cad import load_surface
    from pqcad.units import parse_length

    _outputs(args, "output", "png", "json")
    t0 = time.perf_counter()
    surf = load_surface(args.surface, args.face)
    u = surf.unit
    step = parse_length(args.step, u, "--step") if args.step else None
    spacing = parse_length(args.spacing, u, "--spacing") if args.spacing else None
    grow_h = parse_length(args.grow_h, u, "--grow-h") if args.grow_h else None
    seeds = _read_seed_file(args.seeds) if args.seeds else None
    umb = None
    if not args.no_umbilics:
        from pqcad.sketch.umbilics import find

        t = time.perf_counter()
        umb = find(surf)
        kinds = ", ".join(x.kind for x in umb) or "none"
        _log(args, f"umbilics: {len(umb)} ({kinds}) in {time.perf_counter() - t:.2f} s")
    t = time.perf_counter()
    sk = lpc.sketch(surf, seeds=seeds, seed_grid_n=args.seed_grid, step=step, steps=args.steps,
                    grow=args.grow, grow_dir=args.grow_dir, grow_h=grow_h, grow_alpha=args.grow_alpha,
                    spacing=spacing, umbilics=umb,
                    progress=(lambda fam, r, n: _log(args, f"  {fam} lines: round {r}, {n} accepted"))
                    if spacing else None)
    n = sk.to_dict()["n_lines"]
    _log(args, f"lines: {n['max']} max, {n['min']} min (step {sk.params['step']:.4g} {u}, "
               f"limit {sk.params['steps']}) in {time.perf_counter() - t:.2f} s")
    written = []
    if args.output:
        from pqcad.cad.curves import write_sketch_step

        write_sketch_step(args.output, sk, protect=[args.surface])
        written.append(args.output)
    if args.json:
        from pqcad.io_util import write_json

        write_json(args.json, sk.to_dict())
        written.append(args.json)
    if args.png:
        from pqcad.report import plot_sketch

        plot_sketch(sk, surf, args.png)
        written.append(args.png)
    stops = {}
    for ln in sk.lines:
        for r in ln.stops:
            stops[r] = stops.get(r, 0) + 1
    print(f"{args.surface}: {n['max']} max and {n['min']} min lines of curvature, "
          f"{len(sk.umbilics)} umbilic(s); line ends: "
          + ", ".join(f"{k} {v}" for k, v in sorted(stops.items()))
          + (f"; wrote {', '.join(map(str, written))}" if written else "")
          + f" ({time.perf_counter() - t0:.1f} s)")
    return EXIT_OK


def cmd_umbilics(args) -> int:
    from pqcad.cad import load_surface
    from pqcad.sketch.umbilics import find_all

    surf = load_surface(args.surface, args.face)
    search = find_all(surf)
    umb = search.points
    if args.json:
        print(json.dumps({"surface": str(args.surface), "unit": surf.unit,
                          "umbilics": [x.to_dict() for x in umb],
                          "regions": [g.to_dict() for g in search.regions]}, indent=2))
        return EXIT_OK
    print(f"{args.surface}: {len(umb)} umbilic(s), {len(search.regions)} umbilic region(s)")
    for g in search.regions:
        print(f"  {g.kind} {g.shape}: area {_fmt(g.area)} {surf.unit}^2 around ({', '.join(_fmt(v, 7) for v in g.centre)})")
    for k, x in enumerate(umb, 1):
        p = ", ".join(_fmt(v, 7) for v in x.point)
        print(f"  {k:2d} {x.kind:8s} index {x.index:+.1f}, {x.n_lines} line(s), at ({p}) {surf.unit}, "
              f"k = {_fmt(x.k)}/{surf.unit}")
    return EXIT_OK


# ----------------------------------------------------------------------------- topology, subdivide
def _load_controls_file(path, unit):
    from pathlib import Path

    from pqcad.subdivision.surface_controls import control_resolver
    from pqcad.subdivision.controls import load_controls

    p = Path(path)
    if not p.exists():
        raise PqcadError("controls file not found", path)
    try:
        spec = json.loads(p.read_text())
    except json.JSONDecodeError as exc:
        raise PqcadError(f"not valid JSON: {exc.msg} at line {exc.lineno}", path) from None
    if not isinstance(spec, list):
        raise PqcadError("a controls file is a JSON list of control objects", path)
    try:
        return load_controls(spec, unit, resolver=control_resolver)
    except PqcadError as exc:
        raise PqcadError(str(exc), path) from None


def _mesh_and_surface(args, *outputs, near=None):
    """Check the outputs, read ``args.mesh`` and, when given, ``args.surface`` (and its unit).

    The OBJ's declared unit (``# unit: mm``) is checked against ``--unit`` and converted to
    the surface unit. With ``near``, a mesh farther from the surface than ``near`` times its
    mean edge is refused.
    """
    from pqcad.mesh.io import read_obj

    _outputs(args, *outputs)
    V, F, obj_unit = read_obj(args.mesh, with_unit=True)
    given = getattr(args, "unit", None)
    if given and obj_unit:
        from pqcad.units import canonical_unit

        if canonical_unit(given) != obj_unit:
            raise PqcadError(f"the OBJ declares unit {obj_unit} ('# unit: {obj_unit}'), --unit says {given}",
                             args.mesh)
    surf, unit = None, given or obj_unit or "m"
    if args.surface:
        from pqcad.cad import load_surface

        surf = load_surface(args.surface, args.face)
        V = _convert_obj(args, V, obj_unit, surf.unit)
        unit = surf.unit
        if near is not None:
            _check_near(args, V, F, surf, near)
    return V, F, surf, unit


def _convert_obj(args, V, obj_unit, unit):
    """Coordinates of an OBJ in the surface unit (converted, and said so, when the OBJ declares another)."""
    if not obj_unit or obj_unit == unit:
        return V
    from pqcad.units import scale

    f = scale(obj_unit, unit)
    _log(args, f"{args.mesh}: unit {obj_unit}, converted to the surface unit {unit} (x {f:g})")
    return V * f


NEAR_FRACTION = 0.10  # a mesh farther than this fraction of its mean edge from --surface is refused


def _check_near(args, V, F, surf, fraction):
    """Refuse a mesh that does not lie on the surface: max distance > ``fraction`` of the mean edge."""
    import numpy as np

    from pqcad.mesh import edges

    E = edges(F)
    mean_edge = float(np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1).mean())
    d = float(surf.closest_point(V).distance.max())
    if d > fraction * mean_edge:
        raise PqcadError(f"the mesh lies up to {d:.4g} {surf.unit} from the surface {args.surface} "
                         f"({d / mean_edge:.3g} of its mean edge {mean_edge:.4g} {surf.unit}; at most "
                         f"{100 * fraction:g}% allowed): wrong surface, face or unit?", args.mesh)


def _guard_subdivide(args, F):
    """Refuse a subdivision whose face count (k quads per k-gon, then x4 a level) is out of proportion."""
    from pqcad.mesh import face_sizes
    from pqcad.workflow import BYTES_PER_FACE, MAX_PANELS, describe_estimate

    if args.levels < 0:
        raise PqcadError(f"--levels must not be negative, got {args.levels}")
    faces = float(len(F)) if args.levels == 0 else float(face_sizes(F).sum()) * 4.0 ** (args.levels - 1)
    if faces > MAX_PANELS and not args.force:
        est = {"panels": faces, "faces": faces, "crude_faces": float(len(F)), "area": float("nan"),
               "memory_bytes": faces * BYTES_PER_FACE}
        text = describe_estimate(est, "").split("), ", 1)[1]
        raise PqcadError(f"job out of proportion: {len(F)} faces x 4^{args.levels} levels = {text}; the limit is "
                         f"{MAX_PANELS:,} faces: lower --levels or pass --force", args.mesh)


def cmd_topology(args) -> int:
    import time

    from pqcad import api
    from pqcad.cad import load_surface
    from pqcad.mesh.io import write_obj
    from pqcad.units import parse_length

    _outputs(args, "output", "png")
    t0 = time.perf_counter()
    surf = load_surface(args.surface, args.face)
    panel = parse_length(args.panel_size, surf.unit, "--panel-size")
    crude = api.topology(surf, panel, args.levels, layout=args.layout)
    write_obj(args.output, crude.V, crude.F, header=[
        f"pqcad topology mesh ({args.layout} layout) of {args.surface}, unit {surf.unit}",
        f"panel size {panel:g} {surf.unit}, levels {args.levels}, crude edge {crude.info['crude_edge']:g}"],
        protect=[args.surface], unit=surf.unit)
    if args.png:
        from pqcad.sketch.lpc import Sketch
        from pqcad.report import plot_sketch

        plot_sketch(Sketch([], [], {}, surf.unit, surf.name), surf, args.png, mesh=(crude.V, crude.F, crude.uv),
                    title=f"topology mesh ({args.layout}): {surf.name}")
    from pqcad.mesh import face_sizes

    sizes = face_sizes(crude.F)
    print(f"{args.output}: {len(crude.V)} vertices, {len(crude.F)} faces ({int((sizes == 4).sum())} quads), "
          f"crude edge {crude.info['crude_edge']:.4g} {surf.unit} for {panel:g} {surf.unit} panels after "
          f"{args.levels} levels ({time.perf_counter() - t0:.1f} s)")
    return EXIT_OK


def cmd_subdivide(args) -> int:
    import time

    from pqcad import api
    from pqcad.mesh.io import write_obj

    t0 = time.perf_counter()
    V, F, surf, unit = _mesh_and_surface(args, "output", "png", near=NEAR_FRACTION)
    _guard_subdivide(args, F)
    controls = _load_controls_file(args.controls, unit) if args.controls else ()
    log = (lambda step, res: _log(args, f"  level {step}: {len(res.F)} faces")) if not args.quiet else None
    mesh = api.subdivide((V, F), surf, levels=args.levels, smooth=args.smooth, naked=args.naked,
                         controls=controls, callback=log)
    write_obj(args.output, mesh.V, mesh.F, header=[
        f"pqcad subdivision of {args.mesh}: levels {args.levels}, smooth {args.smooth}, naked {args.naked}"
        + (f", on {args.surface}" if surf is not None else "")], protect=[args.mesh, args.surface], unit=unit)
    info = {"mesh": str(args.output), "n_vertices": int(len(mesh.V)), "n_faces": int(len(mesh.F)),
            "seconds": round(time.perf_counter() - t0, 3)}
    if surf is not None:
        info["max_surface_distance"] = float(surf.closest_point(mesh.V, uv0=mesh.uv).distance.max())
    from pqcad.mesh import metrics

    info["max_relative_planarity"] = float(metrics.relative_planarity(mesh.V, mesh.F).max())
    if args.json:
        print(json.dumps(info, indent=2))
    else:
        extra = (f", max distance to the surface {info['max_surface_distance']:.3g} {unit}"
                 if surf is not None else "")
        print(f"{args.output}: {info['n_faces']} faces, max rp {100 * info['max_relative_planarity']:.3g}%"
              f"{extra} ({info['seconds']:.1f} s)")
    return EXIT_OK


# ----------------------------------------------------------------------------- planarize
def _tolerance(args, unit):
    from pqcad.units import parse_tolerance

    kind, value = parse_tolerance(args.tolerance, unit, "--tolerance")
    if args.measure:
        kind = {"rp": "relative", "ap": "absolute", "diagonal": "diagonal"}[args.measure]
    if not value > 0:
        raise PqcadError(f"--tolerance must be positive, got {args.tolerance!r}")
    return kind, value


def not_reached_name(path):
    """``planar.obj`` -> ``planar.NOT-REACHED.obj``: where a result that missed its target goes."""
    from pathlib import Path

    p = Path(path)
    return p.with_name(p.stem + ".NOT-REACHED" + p.suffix)


def cmd_planarize(args) -> int:
    import time

    from pqcad.mesh import metrics
    from pqcad.mesh.io import write_obj
    from pqcad.planarize import planarize

    t0 = time.perf_counter()
    V, F, surf, unit = _mesh_and_surface(args, "output", "log", "png", near=NEAR_FRACTION)
    kind, tol = _tolerance(args, unit)
    controls = _load_controls_file(args.controls, unit) if args.controls else ()
    before = metrics.mesh_report(V, F, surface_distance=surf.closest_point(V).distance if surf else None)

    def progress(it, *rest):
        if not args.quiet and it % max(1, (args.max_iter or 100) // 20) == 0:
            _log(args, f"  iteration {it}")
        return True

    from pqcad.planarize import mean_edge, parse_deviation

    max_dev = parse_deviation(args.max_deviation, unit, mean_edge(V, F)) if surf is not None else None
    if args.max_deviation is not None and surf is None:
        raise PqcadError("--max-deviation needs --surface (the distance is to the design surface)")
    res = planarize(V, F, tol, kind=kind, method=args.method, surface=surf, controls=controls,
                    max_iter=args.max_iter, log=args.log, progress=progress, max_deviation=max_dev)
    out = args.output if res.converged else not_reached_name(args.output)
    write_obj(out, res.V, res.F, header=[
        f"pqcad planarize ({args.method}) of {args.mesh}: {kind} tolerance {tol:g}, "
        + ("reached" if res.converged else f"NOT reached ({res.reason})")], protect=[args.mesh, args.surface],
        unit=unit)
    after = metrics.mesh_report(res.V, res.F, V_ref=V if len(res.V) == len(V) else None,
                                surface_distance=surf.closest_point(res.V).distance if surf else None)
    if args.png:
        from pqcad.report import plot_convergence

        plot_convergence(res.history, args.png, tolerance=tol, title=f"{args.method}: {args.mesh}")
    rows = {}
    for key in ("relative_planarity", "absolute_planarity", "diagonal_planarity_relative", "surface_distance"):
        if key in before["metrics"]:
            rows[key] = (before["metrics"][key]["max"], after["metrics"][key]["max"])
    print(f"{args.mesh}: {args.method}, {kind} tolerance {tol:g}: "
          + ("reached" if res.converged else f"NOT reached ({res.reason})")
          + f" after {res.iterations} iterations in {res.seconds:.2f} s; wrote {out}")
    print(f"  {'max of':32s} {'before':>12s} {'after':>12s}")
    for k, (b, a) in rows.items():
        print(f"  {k:32s} {b:12.4g} {a:12.4g}")
    if "displacement" in after["metrics"]:
        print(f"  {'displacement':32s} {'':>12s} {after['metrics']['displacement']['max']:12.4g}")
    _log(args, f"total {time.perf_counter() - t0:.1f} s")
    return EXIT_OK if res.converged else EXIT_NOT_REACHED


# ----------------------------------------------------------------------------- panels
def cmd_panels(args) -> int:
    import time

    from pqcad.units import parse_length, parse_tolerance
    from pqcad.workflow import run_panels

    t0 = time.perf_counter()
    V, F, surf, unit = _mesh_and_surface(args, "output", "schedule", "json", "dxf")
    t = parse_length(args.thickness, unit, "--thickness")
    if t < 0:
        raise PqcadError(f"--thickness must not be negative, got {args.thickness!r}")
    gap = parse_length(args.gap, unit, "--gap") if args.gap else 0.0
    tol = parse_tolerance(args.tolerance, unit, "--tolerance") if args.tolerance else None
    # the flat-pattern sheet is given to the nesting in metres (default: 3.21 x 6 m, or larger)
    sheet = tuple(parse_length(x, "m", "--sheet") for x in args.sheet.lower().split("x")) if args.sheet else None
    P, info, check, times = run_panels(
        args.mesh, V, F, args.output, t, unit, surface=surf, surface_path=args.surface, side=args.side,
        edges=args.edges, gap=gap, tolerance=tol, allow_nonplanar=args.allow_nonplanar, density=args.density,
        schedule=args.schedule, schedule_json=args.json, dxf=args.dxf, sheet=sheet,
        include_surface=args.include_surface)
    written = [x for x in (args.output, args.schedule, args.json, args.dxf, P.rejects_file) if x]
    print(f"{args.mesh}: {P.count} panels, thickness {t:g} {unit} ({args.side}, {args.edges} edges), "
          f"verified on re-read; wrote {', '.join(map(str, written))} ({time.perf_counter() - t0:.1f} s)")
    for w in getattr(P, "warnings", [])[:5]:
        if not w.endswith("faces rejected (" + _reject_summary(P) + ")"):
            _log(args, f"  warning: {w}")
    if P.rejects:
        print(f"pqcad: {len(P.rejects)} of {len(F)} faces rejected ({_reject_summary(P)}): {P.rejects_file}",
              file=sys.stderr)
        return EXIT_NOT_REACHED
    return EXIT_OK


def _reject_summary(P) -> str:
    from pqcad.fabricate.panels import reject_summary

    return reject_summary(P.rejects)


# ----------------------------------------------------------------------------- panelize
def cmd_panelize(args) -> int:
    from pathlib import Path

    from pqcad.workflow import panelize

    if args.surface and not Path(args.surface).exists():
        raise PqcadError("file not found", args.surface)
    rep = panelize(args.surface, args.output, panel_size=args.panel_size, tolerance=args.tolerance,
                   thickness=args.thickness, layout=args.layout, levels=args.levels, method=args.method,
                   face=args.face, topology_obj=args.topology, side=args.side, edges=args.edges,
                   gap=args.gap, max_iter=args.max_iter, force=args.force, max_deviation=args.max_deviation,
                   log=(lambda m: None) if args.quiet else (lambda m: print(m, file=sys.stderr, flush=True)))
    pl = rep["planar"]
    print(f"{args.output}: {rep['status']}; {rep['panels']['count']} panels, max rp "
          f"{100 * pl['relative_planarity']['max']:.3g}%, max distance to the surface "
          f"{pl['surface_distance']['max']:.3g} {rep['params']['unit']}, panels verified on re-read "
          f"({rep['timings_s']['total']:.1f} s)")
    for w in rep.get("warnings", [])[:5]:
        if "faces rejected" not in w:
            print(f"pqcad: warning: {w}", file=sys.stderr)
    rj = rep.get("rejects") or {}
    if rj.get("count"):
        print(f"pqcad: {rj['count']} of {rj['of_faces']} faces rejected ({rj['summary']}): "
              f"{Path(args.output) / rj['file']}", file=sys.stderr)
    return EXIT_OK if rep["status"] == "ok" else EXIT_NOT_REACHED


# ----------------------------------------------------------------------------- main
def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="pqcad", description="Planar quad panels from freeform surfaces.")
    p.add_argument("--version", action="version", version=f"pqcad {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    s = sub.add_parser("info", help="faces of a STEP/IGES file and their properties")
    s.add_argument("file", help="STEP or IGES file")
    s.add_argument("--face", type=int, help="only this face (index as listed)")
    s.add_argument("--curvature", action="store_true", help="also sample principal curvatures")
    s.add_argument("--json", action="store_true", help="print JSON")
    s.set_defaults(func=cmd_info)

    s = sub.add_parser("check", help="quality metrics of a mesh (planarity, continuity, ...)")
    s.add_argument("mesh", help="OBJ mesh")
    s.add_argument("--surface", help="design surface (STEP/IGES): adds the distance to it")
    s.add_argument("--face", type=int, help="face of the surface file (default: the largest freeform)")
    s.add_argument("--reference", help="OBJ with the same vertices before a change: adds displacement")
    s.add_argument("--json", action="store_true", help="print JSON")
    s.set_defaults(func=cmd_check)

    s = sub.add_parser("lpc", help="step 1: sketch of lines of principal curvature, with umbilics")
    s.add_argument("surface", help="design surface (STEP/IGES)")
    s.add_argument("--face", type=int, help="face of the file (default: the largest freeform)")
    g = s.add_mutually_exclusive_group()
    g.add_argument("--seed-grid", type=int, default=5, metavar="N", help="seeds on an N x N uv grid (default 5)")
    g.add_argument("--seeds", metavar="FILE", help="seed points, x y z per line")
    s.add_argument("--step", help="step length, e.g. 0.2 or 200mm (default from size and curvature)")
    s.add_argument("--steps", type=int, help="step limit per line direction")
    s.add_argument("--grow", type=int, default=0, metavar="N", help="seed growing: N lines each side")
    s.add_argument("--grow-dir", choices=["max", "min"], default="max")
    s.add_argument("--grow-h", metavar="H", help="reference sampling distance (default 10 steps)")
    s.add_argument("--grow-alpha", type=float, default=0.0, metavar="A", help="curvature sensitivity")
    s.add_argument("--spacing", metavar="D", help="evenly spaced network with this spacing instead of seeds")
    s.add_argument("--no-umbilics", action="store_true", help="skip the umbilic search")
    s.add_argument("-o", "--output", metavar="LPC.step", help="STEP of the curves and umbilics")
    s.add_argument("--png", help="picture of the sketch")
    s.add_argument("--json", help="JSON of lines, umbilics and parameters")
    s.add_argument("-q", "--quiet", action="store_true", help="no progress messages")
    s.set_defaults(func=cmd_lpc)

    s = sub.add_parser("topology", help="step 2: an automatic topology (crude) mesh")
    s.add_argument("surface", help="design surface (STEP/IGES)")
    s.add_argument("--face", type=int)
    s.add_argument("--panel-size", required=True, help="target panel edge, e.g. 1.5 or 1500mm")
    s.add_argument("--levels", type=int, default=2, help="subdivision levels to come (default 2)")
    s.add_argument("--layout", choices=["auto", "grid", "lpc"], default="auto",
                   help="iso-parametric grid or along the lines of curvature")
    s.add_argument("-o", "--output", required=True, metavar="CRUDE.obj")
    s.add_argument("--png", help="picture of the crude mesh")
    s.set_defaults(func=cmd_topology)

    s = sub.add_parser("subdivide", help="step 3: constrained Catmull-Clark subdivision onto the surface")
    s.add_argument("mesh", help="crude mesh (OBJ)")
    s.add_argument("--surface", help="design surface: new vertices snap onto it, boundary onto its edges")
    s.add_argument("--face", type=int)
    s.add_argument("--levels", type=int, default=2)
    s.add_argument("--smooth", type=int, help="'Adv' mode: levels without smoothing, then this many smoothing steps")
    s.add_argument("--naked", choices=["loose", "tight", "fixed", "crease"], default="fixed",
                   help="naked (boundary) edges rule (default fixed)")
    s.add_argument("--controls", metavar="FILE", help="JSON list of control objects")
    s.add_argument("-o", "--output", required=True, metavar="MESH.obj")
    s.add_argument("--json", action="store_true", help="print a JSON summary")
    s.add_argument("--force", action="store_true", help="run even beyond 200,000 faces")
    s.add_argument("-q", "--quiet", action="store_true")
    s.set_defaults(func=cmd_subdivide)

    s = sub.add_parser("planarize", help="step 4: make the quads planar (fast solver or the thesis's DR)")
    s.add_argument("mesh", help="quad mesh (OBJ)")
    s.add_argument("--surface", help="design surface: the fast solver keeps the mesh on it")
    s.add_argument("--face", type=int)
    s.add_argument("--tolerance", required=True, help="1%% (relative, thesis rp) or a length such as 2mm")
    s.add_argument("--measure", choices=["rp", "ap", "diagonal"], help="override the measure of --tolerance")
    s.add_argument("--method", choices=["fast", "dr", "shapeup"], default="fast")
    s.add_argument("--controls", metavar="FILE", help="JSON list of control objects")
    s.add_argument("--max-deviation", metavar="D", help="largest distance to --surface, part of the target: a length "
                   "(2cm) or a percentage of the mean edge (2.5%%, the fast solver's default)")
    s.add_argument("--max-iter", type=int, help="iteration (DR: cycle) limit")
    s.add_argument("--log", metavar="LOG.csv", help="per-iteration log")
    s.add_argument("--png", help="convergence plot")
    s.add_argument("-o", "--output", required=True, metavar="PLANAR.obj")
    s.add_argument("-q", "--quiet", action="store_true")
    s.set_defaults(func=cmd_planarize)

    s = sub.add_parser("panels", help="fabrication output: STEP panel solids, schedule, flat DXF patterns")
    s.add_argument("mesh", help="planar quad mesh (OBJ)")
    s.add_argument("--thickness", required=True, help="panel thickness, e.g. 24mm (0: faces only)")
    s.add_argument("--side", choices=["out", "in", "mid"], default="out")
    s.add_argument("--edges", choices=["square", "mitre"], default="square")
    s.add_argument("--gap", help="joint gap, e.g. 10mm")
    s.add_argument("--tolerance", help="largest flattening move allowed, e.g. 2mm (or 1%%)")
    s.add_argument("--allow-nonplanar", action="store_true", help="write faces beyond the tolerance, flagged")
    s.add_argument("--surface", help="design surface: outside side, distance to it, units")
    s.add_argument("--face", type=int)
    s.add_argument("--unit", help="model unit of the OBJ when no surface is given (default: the OBJ's "
                   "'# unit:' line, else m)")
    s.add_argument("--include-surface", action="store_true", help="also write the design surface into the STEP")
    s.add_argument("--density", type=float, default=2500.0, help="kg/m^3 for the masses (glass 2500)")
    s.add_argument("--sheet", help="sheet size for the flat patterns, e.g. 3.21mx6m")
    s.add_argument("-o", "--output", required=True, metavar="PANELS.step")
    s.add_argument("--schedule", metavar="PANELS.csv")
    s.add_argument("--json", metavar="PANELS.json", help="schedule as JSON")
    s.add_argument("--dxf", metavar="FLAT.dxf")
    s.add_argument("-q", "--quiet", action="store_true")
    s.set_defaults(func=cmd_panels)

    s = sub.add_parser("panelize", help="the whole job: surface in, verified STEP panels out")
    s.add_argument("surface", nargs="?", help="STEP/IGES design surface (default: the bundled wave roof)")
    s.add_argument("-o", "--output", default="pqcad-out", metavar="OUTDIR", help="output folder (default pqcad-out)")
    s.add_argument("--face", type=int)
    s.add_argument("--panel-size", default="1.5m", help="target panel edge (default 1.5m)")
    s.add_argument("--tolerance", default="1%", help="planarity target: 1%% (rp) or a length (default 1%%)")
    s.add_argument("--thickness", default="24mm", help="panel thickness (default 24mm)")
    s.add_argument("--layout", choices=["auto", "grid", "lpc", "bottom-up"], default="auto",
                   help="topology: iso-grid, along curvature lines, or the thesis's bottom-up method (5.8)")
    s.add_argument("--topology", metavar="CRUDE.obj", help="your own topology mesh instead of an automatic one")
    s.add_argument("--levels", type=int, default=2)
    s.add_argument("--method", choices=["fast", "dr"], default="fast")
    s.add_argument("--max-iter", type=int)
    s.add_argument("--max-deviation", metavar="D", help="largest distance of the panels to the surface, part of the "
                   "target: a length (2cm) or a percentage of the panel size (default 2.5%% with the fast solver)")
    s.add_argument("--side", choices=["out", "in", "mid"], default="out")
    s.add_argument("--edges", choices=["square", "mitre"], default="square")
    s.add_argument("--gap", default="0", help="joint gap (default 0)")
    s.add_argument("--force", action="store_true",
                   help="run a job estimated beyond 200,000 panels or faces (refused otherwise)")
    s.add_argument("-q", "--quiet", action="store_true")
    s.set_defaults(func=cmd_panelize)

    s = sub.add_parser("umbilics", help="umbilics of a surface and their type (lemon, star, monstar)")
    s.add_argument("surface", help="design surface (STEP/IGES)")
    s.add_argument("--face", type=int)
    s.add_argument("--json", action="store_true", help="print JSON")
    s.set_defaults(func=cmd_umbilics)
    return p


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return EXIT_INPUT
    import warnings

    # numpy's RuntimeWarnings (NaN at a degenerate point, handled where it matters) are not for users
    warnings.simplefilter("ignore", RuntimeWarning)
    from pqcad.job import handle_signals

    try:
        with handle_signals():  # SIGINT/SIGTERM raise, so staging folders and temporaries are removed
            return int(args.func(args) or 0)
    except PqcadError as exc:
        if os.environ.get("PQCAD_DEBUG"):
            raise
        print(f"pqcad: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt as exc:  # SIGINT: 130, SIGTERM: 143 (pqcad.job.Interrupted)
        code = getattr(exc, "exit_code", 130)
        print("pqcad: terminated" if code == 143 else "pqcad: interrupted", file=sys.stderr)
        return code
    except BrokenPipeError:
        return EXIT_OK
    except Exception as exc:  # a bug in pqcad: still one line, but say so
        if os.environ.get("PQCAD_DEBUG"):
            raise
        print(f"pqcad: internal error: {type(exc).__name__}: {' '.join(str(exc).split())} "
              "(set PQCAD_DEBUG=1 for a traceback)", file=sys.stderr)
        return EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main())
