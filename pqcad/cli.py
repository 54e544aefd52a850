"""The ``pqcad`` command line: the parsers, the signal handling and the exit codes.

Every subcommand's parser takes its defaults from :mod:`pqcad.defaults`; once the arguments
are parsed and the SIGINT/SIGTERM handlers are in, :func:`main` imports
:mod:`pqcad.commands` (its one door to numpy, scipy and the pipeline) and runs the command,
which parses the arguments into the frozen parameters of :mod:`pqcad.pipeline.params`
(checked there, before any work), calls its one function of :mod:`pqcad.pipeline` and
prints the result. A user error (bad file, bad mesh, bad parameter) is printed as one line
``pqcad: <file>: <problem>`` on stderr with exit code 2 and no traceback; set
``PQCAD_DEBUG=1`` to see tracebacks.
"""
from __future__ import annotations

import argparse
import errno
import os
import sys

from pqcad import __version__
from pqcad.defaults import DEFAULTS as D, default_text as dt
from pqcad.errors import EXIT_INPUT, EXIT_INTERNAL, EXIT_OK, PqcadError


class _Parser(argparse.ArgumentParser):
    """argparse that reports usage errors as one pqcad line with exit code 2."""

    def error(self, message):
        self.print_usage(sys.stderr)
        print(f"pqcad: {message}", file=sys.stderr)
        raise SystemExit(EXIT_INPUT)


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
    s.add_argument("--crease", default=D["crease"], metavar="DEG",
                   help=f"a join is a crease above this angle (default {dt('crease')})")
    s.add_argument("--json", action="store_true", help="print JSON")
    s.set_defaults(func="info")


def _add_check(sub) -> None:
    s = sub.add_parser("check", help="quality metrics of a mesh (planarity, continuity, ...)")
    s.add_argument("mesh", help="OBJ mesh")
    s.add_argument("--surface", help="design surface (STEP/IGES): adds the distance to it")
    s.add_argument("--face", metavar="N|all|N,M,...", help="face of the surface file (default: the largest freeform); "
                   "'all' or a list: several faces as one shell")
    s.add_argument("--reference", help="OBJ with the same vertices before a change: adds displacement")
    s.add_argument("--json", action="store_true", help="print JSON")
    s.set_defaults(func="check")


def _add_lpc(sub) -> None:
    s = sub.add_parser("lpc", help="step 1: sketch of lines of principal curvature, with umbilics")
    s.add_argument("surface", help="design surface (STEP/IGES)")
    s.add_argument("--face", type=int, help="face of the file (default: the largest freeform)")
    g = s.add_mutually_exclusive_group()
    g.add_argument("--seed-grid", type=int, default=D["seed_grid"], metavar="N",
                   help=f"seeds on an N x N uv grid (default {dt('seed_grid')})")
    g.add_argument("--seeds", metavar="FILE", help="seed points, x y z per line")
    s.add_argument("--step", help="step length, e.g. 0.2 or 200mm (default from size and curvature)")
    s.add_argument("--steps", type=int, help="step limit per line direction")
    s.add_argument("--grow", type=int, default=D["grow"], metavar="N", help="seed growing: N lines each side")
    s.add_argument("--grow-dir", choices=["max", "min"], default=D["grow_dir"])
    s.add_argument("--grow-h", metavar="H", help="reference sampling distance (default 10 steps)")
    s.add_argument("--grow-alpha", type=float, default=D["grow_alpha"], metavar="A", help="curvature sensitivity")
    s.add_argument("--spacing", metavar="D", help="evenly spaced network with this spacing instead of seeds")
    s.add_argument("--no-umbilics", action="store_true", help="skip the umbilic search")
    s.add_argument("-o", "--output", metavar="LPC.step", help="STEP of the curves and umbilics")
    s.add_argument("--png", help="picture of the sketch")
    s.add_argument("--json", help="JSON of lines, umbilics and parameters")
    s.add_argument("-q", "--quiet", action="store_true", help="no progress messages")
    s.add_argument("--force", action="store_true",
                   help="trace a sketch estimated beyond the limits (2e7 traced nodes; refused otherwise)")
    s.set_defaults(func="lpc")


#: the subcommands whose ``--layout`` lists the registry's layouts; the others' parsers are
#: built without loading it (the registry imports the layouts: about 0.9 s of numpy, scipy and
#: umbilic code that ``pqcad planarize`` or ``pqcad info`` never run)
_LAYOUT_COMMANDS = ("topology", "panelize")


def _add_layout(s, topology: bool = False, registry: bool = True) -> None:
    """``--layout``: the registered layouts (:mod:`pqcad.topology.layouts`), each one's help line;
    ``topology``: those ``pqcad topology`` makes (no panelize method); without ``registry``
    a plain option (the parser of a subcommand that is not the one run)."""
    if not registry:
        s.add_argument("--layout", default=D["layout"], help=f"the topology (crude mesh) layout (default {dt('layout')})")
        return
    from pqcad.topology.layouts import LAYOUTS, layout_names  # the registry (numpy, scipy): after main's handlers

    names = layout_names(topology=topology)
    text = "; ".join(f"{n}: {LAYOUTS[n].help}" for n in names).replace("%", "%%")
    s.add_argument("--layout", choices=names, default=D["layout"],
                   help=f"the topology (crude mesh) layout (default {dt('layout')}). {text}")


def _add_method(s, panelize: bool = False, default=D["method"]) -> None:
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
    s.add_argument("--levels", type=int, default=D["levels"], help=f"subdivision levels to come (default {dt('levels')})")
    _add_layout(s, topology=True, registry=registry)
    s.add_argument("-o", "--output", required=True, metavar="CRUDE.obj")
    s.add_argument("--png", help="picture of the crude mesh")
    s.set_defaults(func="topology")


def _add_subdivide(sub) -> None:
    s = sub.add_parser("subdivide", help="step 3: constrained Catmull-Clark subdivision onto the surface")
    s.add_argument("mesh", help="crude mesh (OBJ)")
    s.add_argument("--surface", help="design surface: new vertices snap onto it, boundary onto its edges")
    s.add_argument("--face", metavar="N|all|N,M,...", help="face of the surface file (default: the largest freeform); "
                   "'all' or a list: several faces as one shell")
    s.add_argument("--levels", type=int, default=D["levels"])
    s.add_argument("--smooth", type=int, help="'Adv' mode: levels without smoothing, then this many smoothing steps")
    s.add_argument("--naked", choices=["loose", "tight", "fixed", "crease"], default=D["naked"],
                   help=f"naked (boundary) edges rule (default {dt('naked')})")
    s.add_argument("--controls", metavar="FILE", help="JSON list of control objects")
    s.add_argument("-o", "--output", required=True, metavar="MESH.obj")
    s.add_argument("--json", action="store_true", help="print a JSON summary")
    s.add_argument("--force", action="store_true", help="run even beyond 200,000 faces")
    s.add_argument("-q", "--quiet", action="store_true")
    s.set_defaults(func="subdivide")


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
    s.set_defaults(func="planarize")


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
    s.add_argument("--side", choices=["out", "in", "mid"], default=D["side"])
    s.add_argument("--edges", choices=["square", "mitre"], default=D["edges"])
    s.add_argument("--gap", help="joint gap, e.g. 10mm")
    s.add_argument("--tolerance", help="largest flattening move allowed, e.g. 2mm (or 1%%)")
    s.add_argument("--allow-nonplanar", action="store_true", help="write faces beyond the tolerance, flagged")
    s.add_argument("--surface", help="design surface: outside side, distance to it, units")
    s.add_argument("--face", type=int)
    s.add_argument("--unit", help="model unit of the OBJ when no surface is given (default: the OBJ's "
                   "'# unit:' line, else m)")
    s.add_argument("--include-surface", action="store_true", help="also write the design surface into the STEP")
    s.add_argument("--density", type=float, default=D["density"], help=f"kg/m^3 for the masses (default {dt('density')}, glass)")
    s.add_argument("--sheet", help="sheet size for the flat patterns, e.g. 3.21mx6m")
    _add_trade_options(s)
    s.add_argument("-o", "--output", required=True, metavar="PANELS.step")
    if registry:  # the outputs' flags; another command's parse does not load the registry
        _add_writers(s)
    s.add_argument("-q", "--quiet", action="store_true")
    s.set_defaults(func="panels")


def _add_panelize(sub, registry: bool = True) -> None:
    s = sub.add_parser("panelize", help="the whole job: surface in, verified STEP panels out")
    s.add_argument("surface", nargs="?", help="STEP/IGES design surface (default: the bundled wave roof)")
    s.add_argument("-o", "--output", default=D["outdir"], metavar="OUTDIR", help=f"output folder (default {dt('outdir')})")
    s.add_argument("--face", metavar="N|all|N,M,...", help="the design face (default the largest freeform face); "
                   "'all' or a list: several faces joined into one shell, panels meeting across their shared edges")
    s.add_argument("--crease", type=float, metavar="DEG", help="with several faces: a join whose faces meet at a "
                   f"larger angle is a crease, a fold line of the panels (default {dt('crease')})")
    s.add_argument("--panel-size", default=D["panel_size"], help=f"target panel edge (default {dt('panel_size')})")
    s.add_argument("--tolerance", default=D["tolerance"],
                   help=f"planarity target: 1%% (rp) or a length (default {dt('tolerance')})")
    s.add_argument("--thickness", default=D["thickness"], help=f"panel thickness (default {dt('thickness')})")
    _add_layout(s, registry=registry)
    s.add_argument("--topology", metavar="CRUDE.obj", help="your own topology mesh instead of an automatic one")
    s.add_argument("--levels", type=int, default=D["levels"])
    _add_method(s, panelize=True)
    s.add_argument("--max-iter", type=int)
    s.add_argument("--max-deviation", metavar="D", help="largest distance of the panels to the surface, part of the "
                   "target: a length (2cm) or a percentage of the panel size (default 2.5%%, for every method)")
    s.add_argument("--split-quads", metavar="SHARE", default=D["split_quads"], help="where the target is missed, up "
                   "to this share of the quads (the most warped: a bend far tighter than a panel) may be split into "
                   f"triangle pairs, which are flat, and the rest solved again; 0: quads only (default {dt('split_quads')})")
    s.add_argument("--side", choices=["out", "in", "mid"], default=D["side"])
    s.add_argument("--edges", choices=["square", "mitre"], default=D["edges"])
    s.add_argument("--include-surface", action="store_true", help="also write the design surface into panels.step")
    s.add_argument("--density", type=float, default=D["density"],
                   help=f"kg/m^3 for the schedule's masses (default {dt('density')}, glass)")
    s.add_argument("--sheet", help="sheet size for the flat patterns, e.g. 3.21mx6m")
    _add_trade_options(s)
    s.add_argument("--gap", default=D["gap"], help=f"joint gap (default {dt('gap')})")
    s.add_argument("--force", action="store_true",
                   help="run a job estimated beyond 200,000 panels or faces (refused otherwise)")
    s.add_argument("-q", "--quiet", action="store_true")
    s.set_defaults(func="panelize")


def _add_study(sub) -> None:
    s = sub.add_parser("study", help="a design study: a grid of panelize jobs (panel sizes x tolerances x layouts x "
                       "files) on a local Dask cluster or a running one, one table and picture of them all")
    s.__class__ = _StudyParser
    s.add_argument("files", nargs="*", metavar="FILE",
                   help="STEP/IGES design surfaces, one grid each (default: the bundled wave roof)")
    s.add_argument("-o", "--output", default=D["study_outdir"], metavar="STUDYDIR",
                   help="the study folder: one panelize job folder per job, study.csv/.json/.png/.html (default study)")
    s.add_argument("--panel-size", default=D["panel_size"], metavar="L,L,...",
                   help=f"panel sizes, e.g. 1.2m,1.5m,1.8m (default {dt('panel_size')})")
    s.add_argument("--tolerance", default=D["tolerance"], metavar="T,T,...",
                   help=f"planarity targets, e.g. 1%%,2%% (default {dt('tolerance')})")
    s.add_argument("--layout", default=D["layout"], metavar="NAME,...",
                   help=f"layouts, e.g. auto,grid (default {dt('layout')})")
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
    s.set_defaults(func="study")


def _add_umbilics(sub) -> None:
    s = sub.add_parser("umbilics", help="umbilics of a surface and their type (lemon, star, monstar)")
    s.add_argument("surface", help="design surface (STEP/IGES)")
    s.add_argument("--face", type=int)
    s.add_argument("--json", action="store_true", help="print JSON")
    s.set_defaults(func="umbilics")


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
                from pqcad.commands import COMMANDS  # the one door to numpy, scipy and the pipeline: after the handlers

                return int(COMMANDS[args.func](args) or 0)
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
