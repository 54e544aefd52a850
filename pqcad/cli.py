"""The ``pqcad`` command line: arguments to parameters, one pipeline call, results to lines.

Every subcommand parses its arguments into the frozen parameters of
:mod:`pqcad.pipeline.params` (checked there, before any work), calls its one function of
:mod:`pqcad.pipeline` and prints the result. A user error (bad file, bad mesh, bad
parameter) is printed as one line ``pqcad: <file>: <problem>`` on stderr with exit code 2
and no traceback; set ``PQCAD_DEBUG=1`` to see tracebacks.
"""
from __future__ import annotations

import argparse
import errno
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
    from pqcad import pipeline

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
    from pqcad import pipeline
    from pqcad.mesh import metrics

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
    from pqcad import pipeline

    r = pipeline.lpc(pipeline.LpcParams.parse(vars(args)), log=_logger(args))
    n = r.sketch.to_dict()["n_lines"]
    print(f"{args.surface}: {n['max']} max and {n['min']} min lines of curvature, "
          f"{len(r.umbilics)} umbilic(s); line ends: " + ", ".join(f"{k} {v}" for k, v in r.stops.items())
          + (f"; wrote {', '.join(map(str, r.written))}" if r.written else "") + f" ({r.seconds:.1f} s)")
    return EXIT_OK


def cmd_umbilics(args) -> int:
    from pqcad import pipeline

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
    from pqcad import pipeline
    from pqcad.mesh import face_sizes

    p = pipeline.TopologyParams.parse(vars(args))
    r = pipeline.topology(p, log=_logger(args))
    c, u = r.crude, r.unit
    quads = int((face_sizes(c.F) == 4).sum())
    print(f"{args.output}: {len(c.V)} vertices, {len(c.F)} faces ({quads} quads), crude edge "
          f"{c.info['crude_edge']:.4g} {u} for {r.panel_size:g} {u} panels after {r.levels} levels"
          + (f" ({p.levels} asked)" if r.levels != p.levels else "") + f" ({r.seconds:.1f} s)")
    return EXIT_OK


def cmd_subdivide(args) -> int:
    from pqcad import pipeline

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
    from pqcad import pipeline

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
    from pqcad import pipeline
    from pqcad.fabricate.panels import reject_summary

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
    from pqcad import pipeline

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
    import time

    from pqcad.study import OUTPUTS, exit_code, run_study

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


class _StudyParser(_Parser):
    """``study``'s parser: the input files may stand before, between and after the options."""

    _inner = False

    def parse_known_args(self, args=None, namespace=None):
        if self._inner:
            return super().parse_known_args(args, namespace)
        self._inner = True
        try:
            return self.parse_known_intermixed_args(args, namespace)
        finally:
            self._inner = False


# ----------------------------------------------------------------------------- main
def _add_info(sub) -> None:
    s = sub.add_parser("info", help="faces of a STEP/IGES file and their properties")
    s.add_argument("file", help="STEP or IGES file")
    s.add_argument("--face", type=int, help="only this face (index as listed)")
    s.add_argument("--curvature", action="store_true", help="also sample principal curvatures")
    s.add_argument("--shell", action="store_true", help="also how the faces meet: joins, creases, free edges")
    s.add_argument("--crease", default="5", metavar="DEG", help="a join is a crease above this angle (default 5)")
    s.add_argument("--json", action="store_true", help="print JSON")
    s.set_defaults(func=cmd_info)


def _add_check(sub) -> None:
    s = sub.add_parser("check", help="quality metrics of a mesh (planarity, continuity, ...)")
    s.add_argument("mesh", help="OBJ mesh")
    s.add_argument("--surface", help="design surface (STEP/IGES): adds the distance to it")
    s.add_argument("--face", metavar="N|all|N,M,...", help="face of the surface file (default: the largest freeform); "
                   "'all' or a list: several faces as one shell")
    s.add_argument("--reference", help="OBJ with the same vertices before a change: adds displacement")
    s.add_argument("--json", action="store_true", help="print JSON")
    s.set_defaults(func=cmd_check)


def _add_lpc(sub) -> None:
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
    s.add_argument("--force", action="store_true",
                   help="trace a sketch estimated beyond the limits (2e7 traced nodes; refused otherwise)")
    s.set_defaults(func=cmd_lpc)


#: the subcommands whose ``--layout`` lists the registry's layouts; the others' parsers are
#: built without loading it (the registry imports the layouts: about 0.9 s of numpy, scipy and
#: umbilic code that ``pqcad planarize`` or ``pqcad info`` never run)
_LAYOUT_COMMANDS = ("topology", "panelize")


def _add_layout(s, topology: bool = False, registry: bool = True) -> None:
    """``--layout``: the registered layouts (:mod:`pqcad.topology.layouts`), each one's help line;
    ``topology``: those ``pqcad topology`` makes (no panelize method); without ``registry``
    a plain option (the parser of a subcommand that is not the one run)."""
    if not registry:
        s.add_argument("--layout", default="auto", help="the topology (crude mesh) layout (default auto)")
        return
    from pqcad.topology.layouts import LAYOUTS, layout_names  # the registry (numpy, scipy): after main's handlers

    names = layout_names(topology=topology)
    text = "; ".join(f"{n}: {LAYOUTS[n].help}" for n in names).replace("%", "%%")
    s.add_argument("--layout", choices=names, default="auto",
                   help=f"the topology (crude mesh) layout (default auto). {text}")


def _add_method(s, panelize: bool = False, default="fast") -> None:
    """``--method``: the registered planarisation methods (:data:`pqcad.planarize.STRATEGIES`);
    ``panelize``: those ``pqcad panelize`` offers."""
    from pqcad.planarize import STRATEGIES, method_names  # numpy: after main's handlers

    names = method_names(panelize=panelize)
    text = "; ".join(f"{n}: {STRATEGIES[n].help}" for n in names).replace("%", "%%")
    s.add_argument("--method", choices=names, default=default, help=f"step 4's method. {text}")


def _add_topology(sub, registry: bool = True) -> None:
    s = sub.add_parser("topology", help="step 2: an automatic topology (crude) mesh")
    s.add_argument("surface", help="design surface (STEP/IGES)")
    s.add_argument("--face", metavar="N|all|N,M,...", help="face of the surface file (default: the largest freeform); "
                   "'all' or a list: several faces as one shell")
    s.add_argument("--panel-size", required=True, help="target panel edge, e.g. 1.5 or 1500mm")
    s.add_argument("--levels", type=int, default=2, help="subdivision levels to come (default 2)")
    _add_layout(s, topology=True, registry=registry)
    s.add_argument("-o", "--output", required=True, metavar="CRUDE.obj")
    s.add_argument("--png", help="picture of the crude mesh")
    s.set_defaults(func=cmd_topology)


def _add_subdivide(sub) -> None:
    s = sub.add_parser("subdivide", help="step 3: constrained Catmull-Clark subdivision onto the surface")
    s.add_argument("mesh", help="crude mesh (OBJ)")
    s.add_argument("--surface", help="design surface: new vertices snap onto it, boundary onto its edges")
    s.add_argument("--face", metavar="N|all|N,M,...", help="face of the surface file (default: the largest freeform); "
                   "'all' or a list: several faces as one shell")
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


def _add_planarize(sub) -> None:
    s = sub.add_parser("planarize", help="step 4: make the quads planar (fast solver or the thesis's DR)")
    s.add_argument("mesh", help="quad mesh (OBJ)")
    s.add_argument("--surface", help="design surface: the fast solver keeps the mesh on it")
    s.add_argument("--face", metavar="N|all|N,M,...", help="face of the surface file (default: the largest freeform); "
                   "'all' or a list: several faces as one shell")
    s.add_argument("--tolerance", required=True, help="1%% (relative, thesis rp) or a length such as 2mm")
    s.add_argument("--measure", choices=["rp", "ap", "diagonal"], help="override the measure of --tolerance")
    _add_method(s)
    s.add_argument("--controls", metavar="FILE", help="JSON list of control objects")
    s.add_argument("--max-deviation", metavar="D", help="largest distance to --surface, part of the target: a length "
                   "(2cm) or a percentage of the mean edge (default 2.5%%, for every method: DR and ShapeUp stop "
                   "where a vertex would pass it)")
    s.add_argument("--max-iter", type=int, help="iteration (DR: cycle) limit")
    s.add_argument("--log", metavar="LOG.csv", help="per-iteration log")
    s.add_argument("--png", help="convergence plot")
    s.add_argument("-o", "--output", required=True, metavar="PLANAR.obj")
    s.add_argument("-q", "--quiet", action="store_true")
    s.set_defaults(func=cmd_planarize)


def _add_trade_options(s) -> None:
    """The options of what the trades downstream take (``panels`` and ``panelize``): types, members."""
    s.add_argument("--type-tolerance", metavar="LENGTH", help="panels within this of each other after a rigid motion "
                   "(no mirror) are one type, in the schedule, report and IFC (default 2mm)")
    s.add_argument("--members", metavar="WxD", help="also write an IfcMember along every mesh edge into the IFC, "
                   "this section (width x depth, e.g. 60x120mm)")


def _add_writers(s) -> None:
    """``--NAME PATH`` for every registered output of the panels job (:mod:`pqcad.fabricate.writers`)."""
    from pqcad.fabricate.writers import writers  # numpy: after main's handlers

    for name, w in writers().items():
        s.add_argument(f"--{name}", metavar=w.metavar, help=w.help)


def _add_panels(sub, registry: bool = True) -> None:
    s = sub.add_parser("panels", help="fabrication output: STEP panel solids, schedule, flat DXF patterns, IFC")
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
    _add_trade_options(s)
    s.add_argument("-o", "--output", required=True, metavar="PANELS.step")
    if registry:  # the outputs' flags; another command's parse does not load the registry
        _add_writers(s)
    s.add_argument("-q", "--quiet", action="store_true")
    s.set_defaults(func=cmd_panels)


def _add_panelize(sub, registry: bool = True) -> None:
    s = sub.add_parser("panelize", help="the whole job: surface in, verified STEP panels out")
    s.add_argument("surface", nargs="?", help="STEP/IGES design surface (default: the bundled wave roof)")
    s.add_argument("-o", "--output", default="pqcad-out", metavar="OUTDIR", help="output folder (default pqcad-out)")
    s.add_argument("--face", metavar="N|all|N,M,...", help="the design face (default the largest freeform face); "
                   "'all' or a list: several faces joined into one shell, panels meeting across their shared edges")
    s.add_argument("--crease", type=float, metavar="DEG", help="with several faces: a join whose faces meet at a "
                   "larger angle is a crease, a fold line of the panels (default 5)")
    s.add_argument("--panel-size", default="1.5m", help="target panel edge (default 1.5m)")
    s.add_argument("--tolerance", default="1%", help="planarity target: 1%% (rp) or a length (default 1%%)")
    s.add_argument("--thickness", default="24mm", help="panel thickness (default 24mm)")
    _add_layout(s, registry=registry)
    s.add_argument("--topology", metavar="CRUDE.obj", help="your own topology mesh instead of an automatic one")
    s.add_argument("--levels", type=int, default=2)
    _add_method(s, panelize=True)
    s.add_argument("--max-iter", type=int)
    s.add_argument("--max-deviation", metavar="D", help="largest distance of the panels to the surface, part of the "
                   "target: a length (2cm) or a percentage of the panel size (default 2.5%%, for every method)")
    s.add_argument("--split-quads", metavar="SHARE", default="10%", help="where the target is missed, up to this "
                   "share of the quads (the most warped: a bend far tighter than a panel) may be split into triangle "
                   "pairs, which are flat, and the rest solved again; 0: quads only (default 10%%)")
    s.add_argument("--side", choices=["out", "in", "mid"], default="out")
    s.add_argument("--edges", choices=["square", "mitre"], default="square")
    s.add_argument("--include-surface", action="store_true", help="also write the design surface into panels.step")
    s.add_argument("--density", type=float, default=2500.0, help="kg/m^3 for the schedule's masses (glass 2500)")
    s.add_argument("--sheet", help="sheet size for the flat patterns, e.g. 3.21mx6m")
    _add_trade_options(s)
    s.add_argument("--gap", default="0", help="joint gap (default 0)")
    s.add_argument("--force", action="store_true",
                   help="run a job estimated beyond 200,000 panels or faces (refused otherwise)")
    s.add_argument("-q", "--quiet", action="store_true")
    s.set_defaults(func=cmd_panelize)


def _add_study(sub) -> None:
    s = sub.add_parser("study", help="a design study: a grid of panelize jobs (panel sizes x tolerances x layouts x "
                       "files) on a local Dask cluster or a running one, one table and picture of them all")
    s.__class__ = _StudyParser
    s.add_argument("files", nargs="*", metavar="FILE",
                   help="STEP/IGES design surfaces, one grid each (default: the bundled wave roof)")
    s.add_argument("-o", "--output", default="study", metavar="STUDYDIR",
                   help="the study folder: one panelize job folder per job, study.csv/.json/.png/.html (default study)")
    s.add_argument("--panel-size", default="1.5m", metavar="L,L,...",
                   help="panel sizes, e.g. 1.2m,1.5m,1.8m (default 1.5m)")
    s.add_argument("--tolerance", default="1%", metavar="T,T,...", help="planarity targets, e.g. 1%%,2%% (default 1%%)")
    s.add_argument("--layout", default="auto", metavar="NAME,...", help="layouts, e.g. auto,grid (default auto)")
    s.add_argument("--face", metavar="N|all|N,M,...", help="the design face(s) of every job, as panelize's --face")
    s.add_argument("--scheduler", metavar="tcp://HOST:8786", help="send the jobs to this running Dask scheduler "
                   "(default $DASK_SCHEDULER_ADDRESS, else a local cluster on 127.0.0.1, closed at the end)")
    s.add_argument("-j", "--workers", type=int, metavar="N", help="worker processes of the local cluster "
                   "(default one per core, at most one per job)")
    g = s.add_argument_group("passed to every job (as pqcad panelize)")
    g.add_argument("--thickness")
    g.add_argument("--levels")
    _add_method(g, panelize=True, default=None)
    g.add_argument("--max-deviation", metavar="D")
    g.add_argument("--split-quads", metavar="SHARE")
    g.add_argument("--crease", metavar="DEG")
    g.add_argument("--type-tolerance", metavar="LENGTH")
    g.add_argument("--force", action="store_true")
    s.add_argument("-q", "--quiet", action="store_true", help="no progress line")
    s.set_defaults(func=cmd_study)


def _add_umbilics(sub) -> None:
    s = sub.add_parser("umbilics", help="umbilics of a surface and their type (lemon, star, monstar)")
    s.add_argument("surface", help="design surface (STEP/IGES)")
    s.add_argument("--face", type=int)
    s.add_argument("--json", action="store_true", help="print JSON")
    s.set_defaults(func=cmd_umbilics)


def build_parser(argv=None) -> argparse.ArgumentParser:
    """The parser of every subcommand. ``argv`` (the arguments to parse): the layout registry is
    loaded only when they name a subcommand whose ``--layout`` lists it, or none (``--help``)."""
    p = _Parser(prog="pqcad", description="Planar quad panels from freeform surfaces.")
    p.add_argument("--version", action="version", version=f"pqcad {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    command = next((a for a in (argv or []) if not a.startswith("-")), None) if argv is not None else None
    registry = command is None or command in _LAYOUT_COMMANDS
    for add in (_add_info, _add_check, _add_lpc, _add_topology, _add_subdivide, _add_planarize, _add_panels,
                _add_panelize, _add_study, _add_umbilics):
        if add in (_add_topology, _add_panelize):
            add(sub, registry=registry)
        elif add is _add_panels:
            add(sub, registry=command is None or command == "panels")
        else:
            add(sub)
    return p


#: errors of the file system about a path the user gave: bad input (exit 2), not a pqcad bug
_USER_OS_ERRORS = {errno.ENAMETOOLONG, errno.ENOTDIR, errno.EISDIR, errno.EACCES, errno.EPERM, errno.EROFS,
                   errno.ENOSPC, errno.EDQUOT, errno.ELOOP, errno.ENOENT}


def _record_early_signals() -> list:
    """SIGINT / SIGTERM before the job's handlers are in (while numpy, scipy and the registry
    load) are recorded, not raised: an exception inside a C extension's import becomes an
    ImportError. Returns the list they land in."""
    import signal

    early = []
    try:
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda signum, frame: early.append(signum))
    except ValueError:  # not the main thread
        pass
    return early


def _interrupted(code: int) -> int:
    print("pqcad: terminated" if code == 143 else "pqcad: interrupted", file=sys.stderr)
    return code


def main(argv=None) -> int:
    early = _record_early_signals()
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(argv)
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # a usage error (exit 2, one line printed), --help or --version (0)
        return int(exc.code or 0)
    if not getattr(args, "func", None):
        parser.print_help()
        return EXIT_INPUT
    import warnings

    # numpy's RuntimeWarnings (NaN at a degenerate point, handled where it matters) are not for users
    warnings.simplefilter("ignore", RuntimeWarning)
    from pqcad.job import Interrupted, handle_signals, pending_signal

    try:
        with handle_signals():  # SIGINT/SIGTERM raise, so staging folders and temporaries are removed
            if early:
                raise Interrupted(early[0])
            try:
                return int(args.func(args) or 0)
            except Exception:
                if pending_signal():  # the interruption surfaced as another error (an import cut in half)
                    raise Interrupted(pending_signal()) from None
                raise
    except PqcadError as exc:
        if os.environ.get("PQCAD_DEBUG"):
            raise
        print(f"pqcad: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt as exc:  # SIGINT: 130, SIGTERM: 143 (pqcad.job.Interrupted)
        return _interrupted(getattr(exc, "exit_code", 130))
    except BrokenPipeError:
        return EXIT_OK
    except OSError as exc:
        if exc.errno not in _USER_OS_ERRORS or os.environ.get("PQCAD_DEBUG"):
            raise
        # a path the user gave that the system refuses (too long, not a folder, read-only, full)
        print(f"pqcad: {exc.filename or ''}{': ' if exc.filename else ''}{exc.strerror or exc}", file=sys.stderr)
        return EXIT_INPUT
    except Exception as exc:  # a bug in pqcad: still one line, but say so
        if os.environ.get("PQCAD_DEBUG"):
            raise
        print(f"pqcad: internal error: {type(exc).__name__}: {' '.join(str(exc).split())} "
              "(set PQCAD_DEBUG=1 for a traceback)", file=sys.stderr)
        return EXIT_INTERNAL
    finally:
        _quiet_after_the_run()


def _quiet_after_the_run() -> None:
    """The run is over (its outputs landed or were removed): a signal from now on cannot
    change its exit status."""
    import signal

    try:
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, signal.SIG_IGN)
    except ValueError:
        pass


if __name__ == "__main__":
    sys.exit(main())
