"""One function per single-step subcommand: checked parameters in, files and a typed result out.

Every function takes the frozen parameters of :mod:`pqcad.pipeline.params` (already
checked) and an optional ``log(message)`` for progress lines; it returns a result object
and prints nothing.

Every step that writes writes its outputs as one set (:func:`pqcad.io_util.file_set`):
checked together before any work (two flags naming one file are refused, exit 2), written
to temporaries beside them and renamed together at the end, so an error (bad input found
late, a failed verification, a full disk, an interruption) leaves every previous file as
it was and no temporary behind.
"""
from __future__ import annotations

import re
import time
from dataclasses import dataclass, field
from pathlib import Path

from pqcad.errors import InputError
from pqcad.fabricate import PanelOptions, PanelOutputs, run_panels, writer_names
from pqcad.io_util import check_set, file_set, same_file, write_json
from pqcad.mesh import Mesh, metrics
from pqcad.mesh.io import read_obj, write_obj
from pqcad.pipeline.guards import check_mesh_tolerance, check_subdivision_size
from pqcad.pipeline.inputs import NEAR_FRACTION, read_controls, read_mesh, read_seed_file
from pqcad.pipeline.params import MeshInput
from pqcad.planarize import mean_edge, planarize as solve, write_log
from pqcad.report import plot_convergence, plot_face_values, plot_sketch
from pqcad.sketch import lpc as lpc_mod
from pqcad.sketch.curvature import curvature_stats
from pqcad.sketch.lpc import Sketch
from pqcad.sketch.umbilics import find, find_all
from pqcad.subdivision import onto_surface
from pqcad.topology.registry import job_crude


def _quiet(_msg) -> None:
    return None


# ----------------------------------------------------------------------------- info, check
@dataclass
class InfoResult:
    """The faces of a file: ``faces`` rows as :func:`pqcad.cad.list_faces` gives them."""

    path: str
    format: str
    unit: str
    n_faces: int
    n_shells: int
    bbox: list | None
    faces: list
    shell: object = None  # pqcad.cad.shell.ShellTopology, with --shell

    def to_dict(self) -> dict:
        d = dict(self.__dict__)
        d["shell"] = self.shell.to_dict() if self.shell is not None else None
        return d


def info(p, log=_quiet) -> InfoResult:
    """``pqcad info``: the faces of a STEP/IGES file, with curvature statistics on request."""
    from pqcad.cad import list_faces, load_surface, read_cad

    cad = read_cad(p.file)  # read once: the listing, the curvature and the shell all use it
    d = list_faces(cad)
    if p.face is not None:
        if not p.face < d["n_faces"]:
            raise InputError(f"face {p.face} does not exist (faces 0..{d['n_faces'] - 1})", p.file)
        d["faces"] = [d["faces"][p.face]]
    if p.curvature:
        for f in d["faces"]:
            if f["type"] != "plane" and "error" not in f:
                f["curvature"] = curvature_stats(load_surface(cad, f["index"]))
    shell = None
    if p.shell:
        from pqcad.cad.shell import shell_topology

        shell = shell_topology(cad, crease_deg=p.crease_deg)
    return InfoResult(d["path"], d["format"], d["unit"], d["n_faces"], d["n_shells"], d["bbox"], d["faces"], shell)


@dataclass
class CheckResult:
    """The thesis's quality measures of a mesh (:func:`pqcad.mesh.metrics.mesh_report`)."""

    path: str
    report: dict  # n_vertices, n_faces, face_sizes, metrics: {name: summary}


def check(p, log=_quiet) -> CheckResult:
    """``pqcad check``: metrics of a mesh, with the distance to a surface and displacement."""
    m = read_mesh(MeshInput(p.mesh, p.surface))
    if m.note:
        log(m.note)
    V_ref = None
    if p.reference:
        V_ref, _ = read_obj(p.reference)
        if V_ref.shape != m.V.shape:
            raise InputError(f"reference mesh has {len(V_ref)} vertices, the mesh {len(m.V)}", p.reference)
    dist = m.surface.closest_point(m.V).distance if m.surface is not None else None
    report = metrics.mesh_report(m.V, m.F, V_ref=V_ref, surface_distance=dist)
    report["path"] = str(p.mesh)
    if p.surface:
        report["surface"] = str(p.surface.path)
    return CheckResult(str(p.mesh), report)


# ----------------------------------------------------------------------------- lpc, umbilics
@dataclass
class LpcResult:
    sketch: object  # pqcad.sketch.lpc.Sketch
    umbilics: list
    written: list = field(default_factory=list)
    seconds: float = 0.0

    @property
    def stops(self) -> dict:
        """How the traced lines ended: ``{reason: count}``."""
        out = {}
        for ln in self.sketch.lines:
            for r in ln.stops:
                out[r] = out.get(r, 0) + 1
        return dict(sorted(out.items()))


def lpc(p, log=_quiet) -> LpcResult:
    """``pqcad lpc``: umbilics and the sketch of lines of principal curvature (step 1)."""
    t0 = time.perf_counter()
    paths, names = _sketch_outputs(p)
    check_set(paths, _lpc_inputs(p), names=names)  # before any work
    surf = p.surface.load()
    u = surf.unit
    seeds = read_seed_file(p.seeds) if p.seeds else None
    umb = None
    if p.umbilics:
        t = time.perf_counter()
        umb = find(surf)
        log(f"umbilics: {len(umb)} ({', '.join(x.kind for x in umb) or 'none'}) in {time.perf_counter() - t:.2f} s")
    t = time.perf_counter()
    opts = lpc_mod.SketchOptions(
        seed_grid_n=p.seed_grid, step=p.step.to(u) if p.step else None, steps=p.steps, grow=p.grow,
        grow_dir=p.grow_dir, grow_h=p.grow_h.to(u) if p.grow_h else None, grow_alpha=p.grow_alpha,
        spacing=p.spacing.to(u) if p.spacing else None)
    prog = (lambda fam, r, n: log(f"  {fam} lines: round {r}, {n} accepted")) if p.spacing else None
    sk = lpc_mod.sketch(surf, seeds=seeds, umbilics=umb, options=opts, progress=prog)
    n = sk.to_dict()["n_lines"]
    log(f"lines: {n['max']} max, {n['min']} min (step {sk.params['step']:.4g} {u}, "
        f"limit {sk.params['steps']}) in {time.perf_counter() - t:.2f} s")
    return LpcResult(sk, sk.umbilics, _write_sketch(p, sk, surf), time.perf_counter() - t0)


def _lpc_inputs(p) -> list:
    return [p.surface.path, p.seeds]


def _sketch_outputs(p) -> tuple:
    """``(paths, flags)`` of ``pqcad lpc``'s outputs."""
    return (p.output, p.json, p.png), ("-o", "--json", "--png")


def _write_sketch(p, sk, surf) -> list:
    """The STEP, JSON and PNG of a sketch as one set: all of them land or none."""
    paths, names = _sketch_outputs(p)
    with file_set(paths, protect=_lpc_inputs(p), names=names) as tmp:
        if p.output:
            from pqcad.cad.curves import write_sketch_step

            write_sketch_step(tmp[Path(p.output)], sk)
        if p.json:
            write_json(tmp[Path(p.json)], sk.to_dict())
        if p.png:
            plot_sketch(sk, surf, tmp[Path(p.png)])
    return [x for x in paths if x]


@dataclass
class UmbilicsResult:
    surface: str
    unit: str
    search: object  # pqcad.sketch.umbilics.UmbilicSearch: points and regions

    def to_dict(self) -> dict:
        return {"surface": self.surface, "unit": self.unit, "umbilics": [x.to_dict() for x in self.search.points],
                "regions": [g.to_dict() for g in self.search.regions]}


def umbilics(p, log=_quiet) -> UmbilicsResult:
    """``pqcad umbilics``: isolated umbilics (classified) and umbilic regions of a face."""
    surf = p.surface.load()
    return UmbilicsResult(str(p.surface.path), surf.unit, find_all(surf))


# ----------------------------------------------------------------------------- topology, subdivide
@dataclass
class TopologyResult:
    crude: Mesh
    panel_size: float
    unit: str
    seconds: float
    levels: int = 0  # the subdivision levels the crude mesh is laid for (the layout may fall back)
    levels_asked: int = 0  # --levels

    @property
    def levels_fell_back(self) -> bool:
        return self.levels != self.levels_asked


#: the machine-readable header line of a topology mesh (``pqcad subdivide`` reads it back):
#: ``# pqcad topology: levels 0 (1 asked), panel size 6 m``
_TOPOLOGY_LINE = re.compile(r"^#\s*pqcad topology: levels (\d+)(?: \((\d+) asked\))?, panel size (\S+) (\S+)\s*$")


def topology_line(levels: int, asked: int, panel: float, unit: str) -> str:
    """The header line of a topology mesh naming the levels it is laid for (and those asked
    when the layout fell back), and its panel size."""
    return (f"pqcad topology: levels {levels}" + (f" ({asked} asked)" if asked != levels else "")
            + f", panel size {panel:g} {unit}")


def crude_header(layout: str, surface, crude, panel: float, asked: int, unit: str) -> list:
    """The header lines of a crude mesh's OBJ, the same from ``pqcad topology`` and from a
    ``panelize`` job's crude.obj (one writer's words: the two files are byte for byte the same
    for the same surface, layout, panel size and levels): the layout asked for, the surface,
    the panel size, the levels laid (and those asked when the layout fell back), the crude
    edge, and :func:`topology_line`."""
    used = int(crude.info.get("levels", asked))
    return [f"pqcad topology mesh ({layout} layout) of {surface}, unit {unit}",
            f"panel size {panel:g} {unit}, levels {used}" + (f" ({asked} asked)" if used != asked else "")
            + f", crude edge {crude.info['crude_edge']:g}", topology_line(used, asked, panel, unit)]


def read_topology_line(path) -> dict | None:
    """The levels and panel size a ``pqcad topology`` OBJ header names (its leading comment
    lines), ``{"levels", "asked", "panel_size", "unit"}``, or None (another OBJ)."""
    try:
        with open(path, encoding="utf-8", errors="replace") as fh:
            for k, line in enumerate(fh):
                if not line.startswith("#") or k > 50:
                    return None
                m = _TOPOLOGY_LINE.match(line.strip())
                if m:
                    lev = int(m.group(1))
                    return {"levels": lev, "asked": int(m.group(2)) if m.group(2) else lev,
                            "panel_size": float(m.group(3)), "unit": m.group(4)}
    except (OSError, ValueError):
        return None
    return None


def topology(p, log=_quiet) -> TopologyResult:
    """``pqcad topology``: the crude mesh for a panel size (step 2).

    The layout may lay the crude mesh for fewer levels than asked (no crude cell fits, or a
    flatter candidate at fewer levels): the result, the log and the OBJ header say the
    levels it is laid for (:func:`topology_line`)."""
    t0 = time.perf_counter()
    outs, names, protect = (p.output, p.png), ("-o", "--png"), [p.surface.path]
    check_set(outs, protect, names=names)  # before any work
    surf = p.surface.load()
    panel = p.panel_size.to(surf.unit)
    if p.surface.several:  # one shell grid across the faces
        from pqcad.topology.shell import shell_layout

        lay = shell_layout(surf, panel, p.levels)
        crude = lay.crude
        for x in lay.left_out:
            log(f"warning: face {x['face']} is not laid out: {x['reason']}")
    else:
        crude = job_crude(p.layout, surf, panel, p.levels)[0]  # as pqcad panelize's step 2 (auto: compared)
    used = int(crude.info.get("levels", p.levels))
    if used != p.levels:
        log(f"warning: the {crude.info.get('ran', p.layout)} layout is laid out for {used} subdivision level(s), "
            f"not the {p.levels} asked: subdivide {p.output} with --levels {used} for {panel:g} {surf.unit} panels")
    with file_set(outs, protect, names=names) as tmp:
        write_obj(tmp[Path(p.output)], crude.V, crude.F,
                  header=crude_header(p.layout, p.surface.path, crude, panel, p.levels, surf.unit), unit=surf.unit)
        if p.png and p.surface.several:
            plot_face_values(crude.V, crude.F, lay.crude_face.astype(float), tmp[Path(p.png)],
                             title=f"shell layout by face: {surf.name}", label="face", cmap="tab10")
        elif p.png:
            plot_sketch(Sketch([], [], {}, surf.unit, surf.name), surf, tmp[Path(p.png)],
                        mesh=(crude.V, crude.F, crude.uv), title=f"topology mesh ({p.layout}): {surf.name}",
                        singular=crude.info.get("singularities"), patches=crude.info.get("graph_uv"))
    return TopologyResult(crude, panel, surf.unit, time.perf_counter() - t0, used, p.levels)


@dataclass
class SubdivideResult:
    mesh: Mesh
    output: Path
    unit: str
    max_surface_distance: float | None
    max_relative_planarity: float
    seconds: float
    warnings: list = field(default_factory=list)

    def to_dict(self) -> dict:
        d = {"mesh": str(self.output), "n_vertices": int(len(self.mesh.V)), "n_faces": int(len(self.mesh.F)),
             "seconds": round(self.seconds, 3), "max_relative_planarity": self.max_relative_planarity}
        if self.max_surface_distance is not None:
            d["max_surface_distance"] = self.max_surface_distance
        if self.warnings:
            d["warnings"] = list(self.warnings)
        return d


def levels_warning(mesh, levels: int) -> str | None:
    """A warning when ``mesh``'s ``pqcad topology`` header names other levels than ``levels``
    (the panels will not have the size it was laid out for), else None."""
    t = read_topology_line(mesh)
    if t is None or t["levels"] == levels:
        return None
    size = t["panel_size"] * 2.0 ** (t["levels"] - levels)
    return (f"warning: {mesh} is laid out for {t['levels']} subdivision level(s) (its pqcad topology header), "
            f"--levels {levels} given: panels of about {size:.4g} {t['unit']}, not {t['panel_size']:g} {t['unit']} "
            f"(use --levels {t['levels']})")


def subdivide(p, log=_quiet) -> SubdivideResult:
    """``pqcad subdivide``: constrained Catmull-Clark onto the surface (step 3)."""
    t0 = time.perf_counter()
    src = p.source
    check_set([p.output], src.inputs, names=["-o"])  # before any work
    # the subdivision only evaluates the surface (closest points on it and on its boundary):
    # from the surface cache when it holds it; control curves and points are the kernel's
    m = read_mesh(src, near=NEAR_FRACTION, kernel=bool(src.controls))
    if m.note:
        log(m.note)
    warnings = [w for w in [levels_warning(src.mesh, p.levels)] if w]
    for w in warnings:
        log(w)
    check_subdivision_size(m.F, p.levels, p.force, p.source.mesh, smooth=p.smooth)
    controls = read_controls(p.source.controls, m.unit)
    mesh = onto_surface((m.V, m.F), m.surface, levels=p.levels, smooth=p.smooth, naked=p.naked, controls=controls,
                        callback=lambda step, res: log(f"  level {step}: {len(res.F)} faces"))
    with file_set([p.output], src.inputs, names=["-o"]) as tmp:
        write_obj(tmp[Path(p.output)], mesh.V, mesh.F, header=[
            f"pqcad subdivision of {src.mesh}: levels {p.levels}, smooth {p.smooth}, naked {p.naked}"
            + (f", on {src.surface.path}" if src.surface else "")], unit=m.unit)
    dist = float(m.surface.closest_point(mesh.V, uv0=mesh.uv).distance.max()) if m.surface is not None else None
    return SubdivideResult(mesh, p.output, m.unit, dist, float(metrics.relative_planarity(mesh.V, mesh.F).max()),
                           time.perf_counter() - t0, warnings)


# ----------------------------------------------------------------------------- planarize
def not_reached_name(path) -> Path:
    """``planar.obj`` -> ``planar.NOT-REACHED.obj``: where a result that missed its target goes."""
    p = Path(path)
    return p.with_name(p.stem + ".NOT-REACHED" + p.suffix)


@dataclass
class PlanarizeOutcome:
    result: object  # pqcad.planarize.PlanarizeResult
    output: Path
    kind: str
    tolerance: float
    before: dict  # planarity_report of the input (pqcad.mesh.metrics)
    after: dict  # planarity_report of the result
    seconds: float

    @property
    def converged(self) -> bool:
        return bool(self.result.converged)


def planarize(p, log=_quiet) -> PlanarizeOutcome:
    """``pqcad planarize``: make the quads planar (step 4), keeping to the surface when given."""
    t0 = time.perf_counter()
    protect, nr = p.source.inputs, not_reached_name(p.output)
    # before any work: the outputs, and the not-reached name unless it is an input (planarize
    # x.NOT-REACHED.obj -o x.obj again: refused only if the target is missed again, as before)
    first = nr if not any(q is not None and same_file(nr, q) for q in protect) else None
    check_set((p.output, first, p.log, p.png), protect, names=("-o", "-o (not reached)", "--log", "--png"))
    # the solvers only evaluate the surface (closest points, normals): from the surface cache
    # when it holds it; control curves and points are the kernel's
    m = read_mesh(p.source, near=NEAR_FRACTION, kernel=bool(p.source.controls))
    if m.note:
        log(m.note)
    tol = p.tolerance.value(m.unit)
    check_mesh_tolerance(p.tolerance, m.unit, mean_edge(m.V, m.F), p.source.mesh)
    controls = read_controls(p.source.controls, m.unit)
    cp0 = m.foot  # the closest points of the input, from the check that it lies on the surface
    before = metrics.planarity_report(m.V, m.F, surface_distance=cp0.distance if cp0 is not None else None)
    dev = p.max_deviation.to(m.unit, mean_edge(m.V, m.F)) if p.max_deviation else None
    every = max(1, (p.max_iter or 100) // 20)
    res = solve(m.V, m.F, tol, kind=p.tolerance.kind, method=p.method, surface=m.surface, controls=controls,
                max_iter=p.max_iter, max_deviation=dev,  # the log is written with the set, below
                progress=lambda it, *a: (it % every == 0 and log(f"  iteration {it}")) or True)
    out = p.output if res.converged else nr
    d1 = m.surface.closest_point(res.V).distance if m.surface is not None else None
    after = metrics.planarity_report(res.V, res.F, V_ref=m.V if len(res.V) == len(m.V) else None,
                                     surface_distance=d1)
    with file_set((out, p.log, p.png), protect, names=("-o" if res.converged else "-o (not reached)", "--log",
                                                        "--png")) as tmp:
        write_obj(tmp[Path(out)], res.V, res.F, header=[
            f"pqcad planarize ({p.method}) of {p.source.mesh}: {p.tolerance.kind} tolerance {tol:g}, "
            + ("reached" if res.converged else f"NOT reached ({res.reason})")], unit=m.unit)
        if p.log:
            write_log(tmp[Path(p.log)], res.log_rows)
        if p.png:
            plot_convergence(res.history, tmp[Path(p.png)], tolerance=tol, title=f"{p.method}: {p.source.mesh}")
    return PlanarizeOutcome(res, out, p.tolerance.kind, tol, before, after, time.perf_counter() - t0)


# ----------------------------------------------------------------------------- panels
@dataclass
class PanelsResult:
    panels: object  # pqcad.fabricate.panels.Panels
    written: list
    thickness: float
    unit: str
    n_faces: int
    seconds: float


def panel_options(o, unit: str, tolerance, allow_nonplanar: bool):
    """The :class:`pqcad.fabricate.PanelOptions` of the panel parameters ``o``
    (:class:`pqcad.pipeline.params.PanelParams`) in the model ``unit``: one place for
    ``pqcad panels`` and ``pqcad panelize`` (density, sheet and the design surface included).
    ``tolerance``: ``(kind, value)`` in the model unit, or None."""
    return PanelOptions(side=o.side, edges=o.edges, gap=o.gap.to(unit), allow_nonplanar=allow_nonplanar,
                        tolerance=tolerance, density=o.density, include_surface=o.include_surface,
                        sheet=tuple(x.to("m") for x in o.sheet) if o.sheet else None,  # the nesting takes metres
                        type_tolerance=o.type_tolerance.to(unit) if o.type_tolerance else None,
                        members=tuple(x.to(unit) for x in o.members) if o.members else None)


def panels(p, log=_quiet) -> PanelsResult:
    """``pqcad panels``: panel solids (verified STEP) and the registered outputs asked for
    (schedule, flat patterns, IFC, ...) of a planar mesh."""
    t0 = time.perf_counter()
    rejects = p.output.with_name(p.output.stem + ".rejects.obj")
    extra = [k for k in writer_names() if p.files.get(k)]
    finals = (p.output, *(p.files[k] for k in extra), rejects)
    names = ("-o", *(f"--{k}" for k in extra), "-o (rejects)")
    inputs = [x for x in (p.source.mesh, p.source.surface.path if p.source.surface else None) if x]
    check_set(finals, inputs, names=names)  # before any work
    m = read_mesh(p.source, near=NEAR_FRACTION)  # with --surface: the mesh must lie on it (wrong face or unit)
    if m.note:
        log(m.note)
    u, o = m.unit, p.panel
    check_mesh_tolerance(p.tolerance, u, mean_edge(m.V, m.F), p.source.mesh)
    opts = panel_options(o, u, (p.tolerance.kind, p.tolerance.value(u)) if p.tolerance else None, p.allow_nonplanar)
    with file_set(finals, protect=inputs, names=names) as tmp:  # the set lands whole, after the STEP verified
        outputs = PanelOutputs(tmp[Path(p.output)], {k: tmp[Path(p.files[k])] for k in extra}, tmp[Path(rejects)])
        P, _info, _check, _t = run_panels(m.V, m.F, outputs, o.thickness.to(u), u, opts, surface=m.surface)
    P.rejects_file = str(rejects) if P.rejects else None
    written = [x for x in (p.output, *(p.files[k] for k in extra), P.rejects_file) if x]
    return PanelsResult(P, written, o.thickness.to(u), u, int(len(m.F)), time.perf_counter() - t0)