"""The ``pqcad`` subcommands: checked parameters in, one pipeline call, results printed.

:mod:`pqcad.cli` parses the arguments and installs the signal handlers, then imports this
module (its one lazy door to numpy, scipy and the pipeline) and runs the command named by
the parser (:data:`COMMANDS`). Each command parses its arguments into the frozen parameters
of :mod:`pqcad.pipeline.params`, calls its one function of :mod:`pqcad.pipeline` and prints
the result; it returns the exit code.
"""
from __future__ import annotations

import json
import sys
import time

from pqcad import pipeline
from pqcad.errors import EXIT_NOT_REACHED, EXIT_OK
from pqcad.fabricate.panels import reject_summary
from pqcad.mesh import face_sizes, metrics
from pqcad.study import OUTPUTS, exit_code, run_study

def _fmt(x, digits=4):
    return f"{x:.{digits}g}"


def _logger(args):
    """Progress lines on stderr, none with ``--quiet``."""
    if getattr(args, "quiet", False):
        return lambda msg: None
    return _log_line


def _log_line(msg) -> None:
    """One progress line in one write (``print`` writes the text and the newline apart, so an
    interrupt between them would glue the next line onto it)."""
    sys.stderr.write(f"{msg}\n")
    sys.stderr.flush()


def _json(obj) -> int:
    print(json.dumps(obj, indent=2))
    return EXIT_OK


# ----------------------------------------------------------------------------- info, check
def cmd_info(args) -> int:
    r = pipeline.info(pipeline.InfoParams.parse(vars(args)))
    if args.json:
        return _json(r.to_dict())
    u = r.unit
    print(f"{r.path}: {r.format.upper()}, unit {u}, {r.n_faces} face(s) in {r.n_shells} shell(s)")
    if r.bbox is not None:
        size = max(b - a for a, b in zip(r.bbox[:3], r.bbox[3:]))
        bb = [0.0 if abs(v) < 1e-6 * size else v for v in r.bbox]  # hide tolerance gaps
        print(f"  bounding box [{', '.join(_fmt(v) for v in bb[:3])}] .. [{', '.join(_fmt(v) for v in bb[3:])}] {u}")
    else:
        print("  bounding box: void (degenerate faces only)")
    print(f"  {'face':>4s} {'shell':>5s} {'type':9s} {'degree':7s} {'poles':8s} {'rational':8s} "
          f"{'trimmed':7s} {'area (' + u + '^2)':>14s}  size ({u})")
    for f in r.faces:
        _print_face(f, u)
    if r.shell is not None:
        _print_shell(r.shell, u)
    return EXIT_OK


def _print_shell(st, u) -> None:
    groups = st.components()
    print(f"  sewn within {_fmt(st.tolerance, 3)} {u}: {len(st.joins)} join(s), {len(st.creases)} crease(s) above "
          f"{st.crease_deg:g} deg, {st.free_edges} free edge(s) ({_fmt(st.free_length)} {u}), "
          f"{len(groups)} connected group(s): " + "; ".join(" ".join(map(str, g)) for g in groups))
    for j in st.joins:
        print(f"    faces {j.faces[0]:3d} - {j.faces[1]:<3d} {_fmt(j.length):>10s} {u}, gap {_fmt(j.gap, 2)}, "
              f"angle {j.angle_deg:6.2f} deg" + ("  crease" if j.crease else ""))


def _print_face(f, u) -> None:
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


def cmd_check(args) -> int:
    r = pipeline.check(pipeline.CheckParams.parse(vars(args)), log=_logger(args))
    rep = r.report
    if args.json:
        return _json(rep)
    sizes = ", ".join(f"{v} {'quads' if k == '4' else k + '-gons'}" for k, v in rep["face_sizes"].items())
    print(f"{args.mesh}: {rep['n_vertices']} vertices, {rep['n_faces']} faces ({sizes}), "
          f"{rep['n_edges']} edges, {rep['n_boundary_loops']} boundary loop(s)")
    print(metrics.summary_table(rep["metrics"]), end="")
    rp = rep["metrics"]["relative_planarity"]
    if rp.get("count"):
        print(f"max relative planarity {100 * rp['max']:.3g}% (thesis rp), "
              f"max absolute planarity {_fmt(rep['metrics']['absolute_planarity']['max'])}")
    return EXIT_OK


# ----------------------------------------------------------------------------- lpc, umbilics
def cmd_lpc(args) -> int:
    r = pipeline.lpc(pipeline.LpcParams.parse(vars(args)), log=_logger(args))
    n = r.sketch.to_dict()["n_lines"]
    print(f"{args.surface}: {n['max']} max and {n['min']} min lines of curvature, "
          f"{len(r.umbilics)} umbilic(s); line ends: " + ", ".join(f"{k} {v}" for k, v in r.stops.items())
          + (f"; wrote {', '.join(map(str, r.written))}" if r.written else "") + f" ({r.seconds:.1f} s)")
    return EXIT_OK


def cmd_umbilics(args) -> int:
    r = pipeline.umbilics(pipeline.UmbilicsParams.parse(vars(args)))
    if args.json:
        return _json(r.to_dict())
    u, umb = r.unit, r.search.points
    print(f"{args.surface}: {len(umb)} umbilic(s), {len(r.search.regions)} umbilic region(s)")
    for g in r.search.regions:
        print(f"  {g.kind} {g.shape}: area {_fmt(g.area)} {u}^2 around ({', '.join(_fmt(v, 7) for v in g.centre)})")
    for k, x in enumerate(umb, 1):
        p = ", ".join(_fmt(v, 7) for v in x.point)
        print(f"  {k:2d} {x.kind:8s} index {x.index:+.1f}, {x.n_lines} line(s), at ({p}) {u}, k = {_fmt(x.k)}/{u}")
    return EXIT_OK


# ----------------------------------------------------------------------------- topology, subdivide
def cmd_topology(args) -> int:
    p = pipeline.TopologyParams.parse(vars(args))
    r = pipeline.topology(p, log=_logger(args))
    c, u = r.crude, r.unit
    quads = int((face_sizes(c.F) == 4).sum())
    print(f"{args.output}: {len(c.V)} vertices, {len(c.F)} faces ({quads} quads), crude edge "
          f"{c.info['crude_edge']:.4g} {u} for {r.panel_size:g} {u} panels after {r.levels} levels"
          + (f" ({p.levels} asked)" if r.levels != p.levels else "") + f" ({r.seconds:.1f} s)")
    return EXIT_OK


def cmd_subdivide(args) -> int:
    r = pipeline.subdivide(pipeline.SubdivideParams.parse(vars(args)), log=_logger(args))
    if args.json:
        return _json(r.to_dict())
    extra = (f", max distance to the surface {r.max_surface_distance:.3g} {r.unit}"
             if r.max_surface_distance is not None else "")
    print(f"{args.output}: {len(r.mesh.F)} faces, max rp {100 * r.max_relative_planarity:.3g}%{extra} "
          f"({r.seconds:.1f} s)")
    return EXIT_OK


# ----------------------------------------------------------------------------- planarize, panels
def cmd_planarize(args) -> int:
    log = _logger(args)
    r = pipeline.planarize(pipeline.PlanarizeParams.parse(vars(args)), log=log)
    res = r.result
    print(f"{args.mesh}: {args.method}, {r.kind} tolerance {r.tolerance:g}: "
          + ("reached" if res.converged else f"NOT reached ({res.reason})")
          + f" after {res.iterations} iterations in {res.seconds:.2f} s; wrote {r.output}")
    print(f"  {'max of':32s} {'before':>12s} {'after':>12s}")
    for key in ("relative_planarity", "absolute_planarity", "diagonal_planarity_relative", "surface_distance"):
        if key in r.before["metrics"]:
            print(f"  {key:32s} {r.before['metrics'][key]['max']:12.4g} {r.after['metrics'][key]['max']:12.4g}")
    if "displacement" in r.after["metrics"]:
        print(f"  {'displacement':32s} {'':>12s} {r.after['metrics']['displacement']['max']:12.4g}")
    log(f"total {r.seconds:.1f} s")
    return EXIT_OK if r.converged else EXIT_NOT_REACHED


def cmd_panels(args) -> int:
    log = _logger(args)
    r = pipeline.panels(pipeline.PanelsParams.parse(vars(args)), log=log)
    P = r.panels
    print(f"{args.mesh}: {P.count} panels, thickness {r.thickness:g} {r.unit} ({args.side}, {args.edges} edges), "
          f"verified on re-read; wrote {', '.join(map(str, r.written))} ({r.seconds:.1f} s)")
    summary = reject_summary(P.rejects) if P.rejects else ""
    for w in getattr(P, "warnings", [])[:5]:
        if not (P.rejects and w.endswith("faces rejected (" + summary + ")")):
            log(f"  warning: {w}")
    if P.rejects:
        print(f"pqcad: {len(P.rejects)} of {r.n_faces} faces rejected ({summary}): {P.rejects_file}", file=sys.stderr)
        return EXIT_NOT_REACHED
    return EXIT_OK


# ----------------------------------------------------------------------------- panelize
def cmd_panelize(args) -> int:
    p = pipeline.PanelizeParams.parse({**vars(args), "outdir": args.output})
    r = pipeline.panelize(p, log=_logger(args))
    print(f"{args.output}: {r.status}; {r.panels} panels, max rp {100 * r.max_rp:.3g}%, max distance to the "
          f"surface {r.max_distance:.3g} {r.unit}, panels verified on re-read ({r.seconds:.1f} s)")
    for w in r.warnings[:5]:
        if "faces rejected" not in w:
            print(f"pqcad: warning: {w}", file=sys.stderr)
    if r.rejects:
        print(f"pqcad: {r.rejects} of {r.faces} faces rejected ({r.reject_summary}): "
              f"{r.outdir / r.rejects_file}", file=sys.stderr)
    return EXIT_OK if r.ok else EXIT_NOT_REACHED


# ----------------------------------------------------------------------------- study
def cmd_study(args) -> int:
    options = {k: getattr(args, k) for k in ("thickness", "levels", "method", "max_deviation", "split_quads", "crease",
                                              "type_tolerance", "force")}
    progress = _StudyProgressLine() if not args.quiet else None
    t0 = time.monotonic()
    try:
        rows = run_study(args.files or None, args.panel_size, args.tolerance, args.layout, args.output, args.face,
                         args.scheduler, args.workers, options, progress)
    finally:
        if progress:
            progress.end()
    for r in rows:
        how = "" if r.ran else ", reused"
        if r.failed:
            print(f"  {r.job}: FAILED (exit {r.exit_code}{how}): {r.message}")
        else:
            print(f"  {r.job}: {r.status}{how}; {r.panels} panels, max rp {100 * r.max_rp:.3g}%, max distance "
                  f"{r.max_distance:.3g} {r.unit}" + (f", {r.quads_split} quads split" if r.quads_split else "")
                  + (f" ({r.seconds:.1f} s)" if r.seconds is not None else ""))
    n_ok, n_failed = sum(r.reached for r in rows), sum(r.failed for r in rows)
    print(f"{args.output}: {len(rows)} job(s), {n_ok} reached, {len(rows) - n_ok - n_failed} missed, {n_failed} failed "
          f"({sum(r.ran for r in rows)} ran, {sum(not r.ran for r in rows)} reused); wrote {', '.join(OUTPUTS)} "
          f"({time.monotonic() - t0:.1f} s)")
    return exit_code(rows)


class _StudyProgressLine:
    """``study: 3 of 8 done, 2 running, 1 failed, about 40 s left`` on stderr: one line
    rewritten in place on a terminal, a line per update otherwise."""

    def __init__(self):
        self.tty = sys.stderr.isatty()
        self.shown = False

    def __call__(self, p) -> None:
        left = "" if p.seconds_left is None or p.done == p.total else (
            f", about {p.seconds_left:.0f} s left" if p.seconds_left < 90 else
            f", about {p.seconds_left // 60:.0f} min {p.seconds_left % 60:.0f} s left")
        line = (f"study: {p.done} of {p.total} done" + (f" ({p.reused} reused)" if p.reused else "")
                + f", {p.running} running, {p.failed} failed{left}")
        sys.stderr.write(f"\r{line}\x1b[K" if self.tty else f"{line}\n")
        sys.stderr.flush()
        self.shown = True

    def end(self) -> None:
        if self.tty and self.shown:
            sys.stderr.write("\n")
            sys.stderr.flush()


#: the parser's command name -> its function
COMMANDS = {"info": cmd_info, "check": cmd_check, "lpc": cmd_lpc, "umbilics": cmd_umbilics, "topology": cmd_topology,
            "subdivide": cmd_subdivide, "planarize": cmd_planarize, "panels": cmd_panels, "panelize": cmd_panelize,
            "study": cmd_study}
