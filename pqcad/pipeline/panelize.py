"""``pqcad panelize``: the whole job, STEP/IGES in, verified STEP panels out, as one set.

One list of typed steps, ``load -> sketch -> layout -> subdivide -> planarize -> fabricate``
(:data:`STEPS`), each timed with its peak memory and logged: each takes the job state
(:class:`JobState`, the products made before it) and returns its own frozen product
(:mod:`pqcad.pipeline.products`), which the state keeps; the pictures and the report read
those products. Everything is written into a staging folder that replaces the output folder
at the end (:class:`pqcad.job.Job`).
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from pqcad import report as rep
from pqcad.errors import UmbilicEverywhere
from pqcad.fabricate import PanelOutputs, run_panels, writers
from pqcad.fabricate.panels import reject_summary
from pqcad.geometry.segments import closest_on_segments
from pqcad.io_util import write_json
from pqcad.job import Job
from pqcad.mesh import Mesh, face_centroids, metrics
from pqcad.mesh.io import read_obj, write_obj
from pqcad.pipeline.bottom_up import bottom_up
from pqcad.pipeline.guards import (check_coordinates, check_job_size, check_proportions, check_sheet,
                                   describe_estimate, estimate_job)
from pqcad.pipeline.inputs import NEAR_FRACTION, in_unit, mesh_on_surface
from pqcad.pipeline.panelize_report import write_report
from pqcad.pipeline.params import PanelizeParams
from pqcad.pipeline.products import Loaded, LayoutProduct, PanelSet, Planarized, SketchProduct, Subdivided
from pqcad.pipeline.record import StepClock, Ticker
from pqcad.pipeline.steps import crude_header, panel_options
from pqcad.planarize import planarize, write_log
from pqcad.planarize.recovery import WIDE_DEVIATION, RecoveryPolicy, recover
from pqcad.sketch.asymptotic import asymptotic_boundary, asymptotic_free_edges, relative_target
from pqcad.sketch.lpc import Sketch, network_sketch, sketch_step, spine_sketch
from pqcad.sketch.shell import shell_sketch
from pqcad.sketch.umbilics import find_all
from pqcad.subdivision import onto_surface
from pqcad.subdivision.controls import PolylineControl
from pqcad.topology import crude_edge_length, validate_crude
from pqcad.topology.registry import LAYOUTS, job_crude


@dataclass
class PanelizeResult:
    """What a panelize run gives back (the full record is ``report``, also in report.json)."""

    status: str  # "ok", "tolerance not reached", "panels rejected", "failed"
    outdir: Path
    unit: str
    panels: int
    faces: int
    rejects: int
    reject_summary: str
    rejects_file: str | None
    max_rp: float
    max_distance: float
    seconds: float
    steps_table: str
    warnings: list = field(default_factory=list)
    report: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.status == "ok"


@dataclass
class JobState:
    """One run: its parameters, staging folder, clock and log, the warnings so far, and the
    product of every step done (None before it)."""

    p: PanelizeParams
    out: Path  # the staging folder
    clock: StepClock
    log: object
    warnings: list = field(default_factory=list)
    loaded: Loaded | None = None
    shell: object = None  # the shell layout of several faces, made in step 1 (it orients the faces)
    sketch: SketchProduct | None = None
    layout: LayoutProduct | None = None
    sub: Subdivided | None = None
    planar: Planarized | None = None
    panels: PanelSet | None = None

    # the loaded values, by the names the steps use
    s = property(lambda self: self.loaded.surface)
    unit = property(lambda self: self.loaded.unit)
    panel = property(lambda self: self.loaded.panel)
    thickness = property(lambda self: self.loaded.thickness)
    gap = property(lambda self: self.loaded.gap)
    kind = property(lambda self: self.loaded.kind)
    tol = property(lambda self: self.loaded.tol)
    several = property(lambda self: self.loaded.several)

    @property
    def levels(self) -> int:
        """The subdivision levels: those the layout is laid for once it is made, else asked."""
        return self.layout.levels if self.layout is not None else self.p.levels


def _titles(run) -> dict:
    """Every step's log title (read when the step starts: it may name earlier products)."""
    p = run.p
    return {"surface": f"surface {p.surface.path}", "lpc": "step 1: umbilics and lines of principal curvature",
            "topology": "step 2: topology mesh",
            "subdivide": f"step 3: Catmull-Clark subdivision, {run.levels} levels, onto the surface",
            "planarize": f"step 4: planarisation ({p.method}) to {p.tolerance.share.text}",
            "panels": f"panels: thickness {run.thickness:g} {run.unit}, {p.panel.edges} edges" if run.loaded else ""}


def panelize(p, log=None) -> PanelizeResult:
    """Run the four steps and the fabrication output for :class:`PanelizeParams` ``p``.

    The output folder holds the previous run until this one ends, then this one (also after
    a missed target); a second run on the same folder is refused (exit 2).

    Raises
    ------
    InputError
        A job out of proportion without ``force``, parameters out of proportion with the
        surface (a panel larger than it, a tolerance above 20 %), an output folder pqcad
        must not replace or that another run holds; nothing is written then.
    """
    import pqcad.cad  # noqa: F401  (the kernel, before the first step: an interrupt must not land in its import)

    log = log or (lambda m: None)
    with Job(p.outdir, inputs=[p.surface.path, p.topology]) as job:
        run = JobState(p, job.path, StepClock(log), log)
        for k, (name, attr, step) in enumerate(STEPS):
            with run.clock.step(name, _titles(run)[name], f"{k + 1}/{len(STEPS)}"):
                setattr(run, attr, step(run))
        with run.clock.step("pictures"):
            _pictures(run)
        report = write_report(run, job)
        log(f"done in {run.clock.total:.1f} s: {job.final}/report.html")
        log(run.clock.table())
    return _result(run, report, job.final)


def _load(run) -> Loaded:
    """Read the surface, convert the lengths to its unit once, refuse a job out of proportion."""
    p = run.p
    s = p.surface.load(Ticker(run.log)) if p.surface.several else p.surface.load()
    several = False
    if p.surface.several:
        run.log(f"      {len(s.faces)} face(s): {s.name}")
        for x in s.skipped:
            _warn(run, f"face {x['face']} is not used: {x['reason']}")
        several = len(s.faces) > 1
        if not several:  # one usable face: the one-face job, with its curvature layouts
            s = s.faces[0]
    u = s.unit
    panel = p.panel_size.to(u)
    user = read_obj(p.topology, with_unit=True) if p.topology is not None else None
    if user is not None:  # in the surface's unit, on the surface (as subdivide asks), before any work
        check_coordinates(user[0], user[2] or u, p.topology)
        V0, _ = in_unit(user[0], user[2], u, p.topology)
        mesh_on_surface(V0, user[1], s, NEAR_FRACTION, p.topology, p.surface.path)
    est = estimate_job(s, panel, p.levels, None if user is None else user[1])
    run.log(f"      estimate: {describe_estimate(est, u)}")
    check_job_size(est, u, p.force, p.surface.path)
    kind, tol = p.tolerance.kind, p.tolerance.value(u)
    for w in check_proportions(s, panel, p.panel.thickness.to(u), kind, tol):
        _warn(run, w)
    check_sheet(p.panel.sheet, panel, u)
    return Loaded(s, u, panel, p.panel.thickness.to(u), p.panel.gap.to(u), kind, tol,
                  p.max_deviation.to(u, panel) if p.max_deviation else None,  # None: the solver's default
                  several, user)


def _sketch(run) -> SketchProduct:
    """Step 1: umbilics (points and regions) and the LPC sketch (the evenly spaced network for the
    ``lpc`` layout, which is made of it, else the spine sketch); umbilics.json, lpc.step."""
    s, path = run.s, run.p.surface.path
    spacing = crude_edge_length(run.panel, run.p.levels)
    if run.several:
        return _sketch_shell(run, spacing)
    try:
        search = find_all(s)
        umb, regions = search.points, [g.to_dict() for g in search.regions]
        if LAYOUTS[run.p.layout].network:  # the layout is made of the traced lines: the evenly spaced network
            sk = network_sketch(s, spacing, umb)
        else:  # a sketch to look at and export, in a few batches, the step shortened only where lines turn
            step, min_step = sketch_step(s, spacing)
            sk = spine_sketch(s, spacing, step, umb, min_step=min_step)
    except UmbilicEverywhere as e:  # a sphere or plane patch: no curvature lines, any layout will do
        run.log(f"      {e}: going on with the grid")
        umb, regions = [], [{"kind": "whole face", "area": float(s.area), "note": str(e)}]
        sk = Sketch(lines=[], unit=run.unit, surface=str(path), params={"spacing": spacing})
    write_json(run.out / "umbilics.json", {"surface": str(path), "unit": run.unit,
                                           "umbilics": [x.to_dict() for x in umb], "regions": regions})
    if sk.lines or umb:
        _write_sketch_step(run, sk)
    run.log(f"      {len(umb)} umbilic(s) ({', '.join(x.kind for x in umb) or 'none'}), "
            f"{len(sk.family('max'))} max + {len(sk.family('min'))} min lines, spacing {spacing:.3g} {run.unit}")
    return SketchProduct(tuple(umb), sk, spacing, _asymptotic(run, asymptotic_boundary))


def _asymptotic(run, measure):
    """The boundary along asymptotic directions (``measure``: of a face or of a shell's free
    edges, :mod:`pqcad.sketch.asymptotic`) at the job's panel and tolerance, logged."""
    asym = measure(run.s, run.panel, relative_target(run.kind, run.tol, run.panel))
    if asym.length > 0:
        run.log(f"      boundary along asymptotic directions: {asym.length:.3g} of {asym.total:.3g} {run.unit} "
                f"({100 * asym.share:.0f} %): a quad row along it leaves the surface or splits")
    return asym


def _split_near_asymptotic(run, split: dict) -> int | None:
    """How many of the split quads lie within two panels of the boundary stretches along
    asymptotic directions (None without such stretches or a face list)."""
    asym, F = run.sketch.asymptotic, run.sub.mesh.F
    faces = np.asarray(split.get("faces", ()), int)
    if asym is None or not len(asym.segments) or not len(faces) or faces.max() >= len(F):
        return None
    c = face_centroids(run.sub.mesh.V, F[faces])
    d = closest_on_segments(c, asym.segments[:, 0], asym.segments[:, 1])[1]
    return int(np.count_nonzero(d <= 2.0 * run.panel))


def _write_sketch_step(run, sk) -> None:
    from pqcad.cad.curves import write_sketch_step  # the kernel

    write_sketch_step(run.out / "lpc.step", sk)


@dataclass
class OnFace:
    """An umbilic point or region of one face of a shell (``face``: its index in the file)."""

    item: object
    face: int

    def __getattr__(self, name):
        return getattr(self.item, name)

    def to_dict(self) -> dict:
        return {**self.item.to_dict(), "face": self.face}


def _sketch_shell(run, spacing) -> SketchProduct:
    """Step 1 on several faces: the umbilics and umbilic regions of every face, with their face,
    and the LPC sketch across the faces (:func:`pqcad.sketch.shell.shell_sketch`: lines continue
    over smooth joins, stop at creases). The shell layout is made first: it orients the faces'
    normals alike, which tells a smooth join from a fold."""
    s = run.s
    run.shell = _shell_layout(run)
    umb, regions, by_face = [], [], {}
    tick = Ticker(run.log)
    for f, (face, index) in enumerate(zip(s.faces, s.indices)):
        tick(f"umbilics: face {f + 1}/{len(s.faces)}")
        try:
            search = find_all(face)
            by_face[f] = search.points
            umb += [OnFace(u, index) for u in search.points]
            regions += [{**g.to_dict(), "face": index} for g in search.regions]
        except UmbilicEverywhere as e:  # a plane or sphere patch
            regions.append({"kind": "whole face", "area": float(face.area), "note": str(e), "face": index})
    write_json(run.out / "umbilics.json", {"surface": str(run.p.surface.path), "unit": run.unit, "faces": s.indices,
                                           "umbilics": [x.to_dict() for x in umb], "regions": regions})
    sk = shell_sketch(s, spacing, by_face, crease_deg=run.p.crease_deg, progress=tick)
    sk.umbilics = umb
    if sk.lines:
        _write_sketch_step(run, sk)
    run.log(f"      {len(umb)} umbilic(s) and {len(regions)} umbilic region(s) on {len(s.faces)} faces, "
            f"{len(sk.family('max'))} max + {len(sk.family('min'))} min lines ({sk.params['continued']} continued "
            f"across joins)")
    return SketchProduct(tuple(umb), sk, spacing, _asymptotic(run, asymptotic_free_edges))


def _shell_layout(run):
    """The shell grid (:func:`pqcad.topology.shell.shell_layout`); the faces' normals
    oriented like the mesh."""
    from pqcad.topology.shell import shell_layout  # the kernel

    s = run.s
    lay = shell_layout(s, run.panel, run.p.levels, crease_deg=run.p.crease_deg, progress=Ticker(run.log))
    for f, o in lay.orient.items():
        s.orient[f] = o
    return lay


def _topology(run) -> LayoutProduct:
    """Step 2: the shell grid, the user's crude mesh, or the layout asked for
    (:func:`pqcad.topology.registry.job_crude`; auto: aligned against the grid, judged after
    subdivision, its other candidates kept for step 4's recovery)."""
    p, s = run.p, run.s
    mesh, alternates = None, []  # the subdivided mesh, when step 2 already made it
    if run.several:
        lay = run.shell
        for x in lay.left_out:
            _warn(run, f"face {x['face']} is not panelled: {x['reason']}")
        creases = [j for j in lay.joins if j["crease"]]
        run.log(f"      {len(lay.counts)} face(s), {len(lay.joins)} join(s), {len(creases)} crease(s)")
        crude, mesh = lay.crude, lay.mesh
    elif run.loaded.user_crude is not None:
        crude = _user_crude(run)
    else:
        crude, mesh = job_crude(p.layout, s, run.panel, p.levels, umbilics=list(run.sketch.umbilics),
                                lines=run.sketch.sketch.lines, alternates=alternates,
                                tolerance=run.tol if run.kind == "relative" else None)
    _write_crude(run, crude)
    info = crude.info or {}
    run.log(f"      {len(crude.F)} crude faces, layout {info.get('ran', p.layout)}: {info.get('why', '')}")
    if info.get("cell_warning"):
        _warn(run, info["cell_warning"])
    return LayoutProduct(crude, int(info.get("levels", p.levels)), mesh, tuple(alternates))


def _warn(run, msg: str) -> None:
    run.warnings.append(msg)
    run.log(f"      warning: {msg}")


def _write_crude(run, crude) -> None:
    head = crude_header(run.p.layout, run.p.surface.path, crude, run.panel, run.p.levels, run.unit) \
        if "crude_edge" in crude.info else [f"pqcad topology mesh (--topology) of {run.p.surface.path}, unit {run.unit}"]
    write_obj(run.out / "crude.obj", crude.V, crude.F, header=head, unit=run.unit)


def _user_crude(run):
    """The user's topology mesh (``--topology``), in the surface unit, checked against the surface."""
    V0, F0, obj_unit = run.loaded.user_crude
    V0, note = in_unit(V0, obj_unit, run.unit, run.p.topology)
    if note:
        run.log(f"      {note}")
    chk = validate_crude(V0, F0, run.s, path=run.p.topology)
    if len(chk["far"]):
        run.log(f"      warning: {len(chk['far'])} crude vertices are more than 5% of the size off the surface")
    return Mesh(V0, F0, chk["uv"], {"layout": "user"})


def _subdivide(run) -> Subdivided:
    """Step 3: constrained Catmull-Clark onto the surface (reused when auto already made it)."""
    lay = run.layout
    mesh = lay.mesh
    if run.several:
        run.log(f"      {len(mesh.F)} faces: each face's grid at {2 ** run.levels} x its crude cells, in its "
                f"parameters (every vertex on its face, join vertices shared)")
    elif mesh is None:
        mesh = onto_surface(lay.crude, run.s, levels=run.levels,
                            callback=lambda k, r: run.log(f"      level {k}: {len(r.F)} faces"))
    else:
        run.log(f"      {len(mesh.F)} faces (subdivided when the layouts were compared)")
    return _subdivided(run, mesh)


def _subdivided(run, mesh) -> Subdivided:
    """subdivided.obj, the distances to the surface and the metrics of the subdivided ``mesh``."""
    write_obj(run.out / "subdivided.obj", mesh.V, mesh.F, header=["pqcad subdivided mesh"],
              unit=run.unit)
    d_sub = run.s.closest_point(mesh.V, uv0=mesh.uv).distance
    return Subdivided(mesh, d_sub, metrics.mesh_report(mesh.V, mesh.F, surface_distance=d_sub))


def _planarize(run) -> Planarized:
    """Step 4: planarity to the target, on the surface; the bottom-up method on request; when
    the kept layout misses the target, step 4's recovery (:func:`pqcad.planarize.recovery.recover`:
    auto's other layouts, a wider deviation, split quads), whose winner the job takes (its
    layout and subdivided mesh replace the kept ones)."""
    p, s, mesh = run.p, run.s, run.sub.mesh
    grown = LAYOUTS[p.layout].bottom_up  # the bottom-up method in the layout's place
    top_down = rounds = None
    if grown:
        top_down = _top_down(run, mesh)
        Vb, Fb, rounds = bottom_up(s, run.panel, run.tol, kind=run.kind, method=p.method, log=run.log)
        mesh = Mesh(Vb, Fb, None, {"layout": "bottom-up"})
        run.sub = replace(run.sub, mesh=mesh)
    controls, n_crease = _crease_controls(run, mesh)
    first = _solve(run, mesh, controls)
    cands = [(run.layout.crude, mesh)] + list(run.layout.alternates)
    policy = RecoveryPolicy(run.kind, run.tol, unit=run.unit, split_share=0.0 if grown else p.split_quads,
                            wide_deviation=None if (run.loaded.max_dev is not None or run.several or grown)
                            else WIDE_DEVIATION * run.panel)
    got = recover(cands, first, lambda m, max_dev=None: _solve(run, m, _crease_controls(run, m)[0], max_dev),
                  policy, log=lambda line: run.log(f"      {line}"))
    res = got.result
    if got.winner:
        _take_alternate(run, *cands[got.winner], first)
    if got.split is not None:
        near = _split_near_asymptotic(run, got.split)
        warning = got.warning
        if near:
            got.split["near_asymptotic_boundary"] = near
            warning += (f"; {near} of them within two panels of the {run.sketch.asymptotic.length:.3g} {run.unit} of "
                        f"boundary along asymptotic directions, where no planar quad row lies on the surface")
        run.warnings.append(warning)
    write_log(run.out / "convergence.csv", res.log_rows)
    reached = bool(res.converged)
    write_obj(run.out / ("planar.obj" if reached else "planar.NOT-REACHED.obj"), res.V, res.F, header=[
        f"pqcad planar mesh ({p.method}), {run.kind} tolerance {run.tol:g}: " + ("reached" if reached else "NOT reached")],
        unit=run.unit)
    start = run.sub.mesh
    d_pl = s.closest_point(res.V).distance  # cold: a warm start from step 3 can stop at a farther foot
    m_pl = metrics.mesh_report(res.V, res.F, V_ref=start.V if len(res.V) == len(start.V) else None,
                               surface_distance=d_pl)
    run.log(f"      {'reached' if reached else 'NOT reached'} ({res.reason}) after {res.iterations} iterations, "
            f"max rp {100 * m_pl['metrics']['relative_planarity']['max']:.3g}%, max distance to surface "
            f"{d_pl.max():.3g} {run.unit}")
    return Planarized(res, reached, d_pl, metrics.relative_planarity(res.V, res.F), m_pl, got.route or None,
                      got.split, n_crease, rounds, top_down)


def _solve(run, mesh, controls=(), max_dev=None):
    """Step 4's solve of ``mesh`` (the run's method, tolerance, surface and deviation)."""
    p = run.p
    return planarize(mesh.V, mesh.F, run.tol, kind=run.kind, method=p.method, surface=run.s, max_iter=p.max_iter,
                     controls=controls,
                     progress=lambda it, *a: (it % 10 == 0 and run.log(f"      iteration {it}")) or True,
                     max_deviation=run.loaded.max_dev if max_dev is None else max_dev)


def _take_alternate(run, crude, alt, res) -> None:
    """The alternate layout ``crude`` (subdivided ``alt``) replaces the kept one, which
    stopped at ``res``: the job's layout and subdivided products, crude.obj, subdivided.obj
    and the layout's report say so."""
    first = run.layout.crude.info or {}
    info = crude.info or {}
    info["compared"] = first.get("compared", info.get("compared"))
    info["why"] = (f"{info.get('why', '')}; the flatter start ({first.get('ran')} at {first.get('levels')} "
                   f"level(s)) stopped at rp {100 * res.max_planarity:.3g} %, this one reached the target")
    info["replaced"] = {"ran": first.get("ran"), "levels": first.get("levels"),
                        "max_rp_planar": float(res.max_planarity)}
    if first.get("cell_warning") in run.warnings:
        run.warnings.remove(first["cell_warning"])
    if info.get("cell_warning"):
        run.warnings.append(info["cell_warning"])
    _write_crude(run, crude)
    run.layout = replace(run.layout, crude=crude, mesh=alt, levels=int(info.get("levels", run.levels)))
    run.sub = _subdivided(run, alt)


def _crease_controls(run, mesh) -> tuple:
    """``(controls, count)``: curve controls keeping the mesh vertices of a shell's creases on
    the crease curves, and how many vertices they hold."""
    lay = run.shell
    lines = [j["polyline"] for j in lay.joins if j["crease"]] if lay is not None else []
    if not lines:
        return [], 0
    A = np.concatenate([ln[:-1] for ln in lines])
    B = np.concatenate([ln[1:] for ln in lines])
    on = closest_on_segments(mesh.V, A, B)[1] <= 1e-5 * run.s.size
    return ([PolylineControl(lines, snap=False, applies_to=on)] if on.any() else []), int(on.sum())


def _top_down(run, mesh) -> dict:
    """The top-down result of the same density, for the bottom-up comparison in the report."""
    td = planarize(mesh.V, mesh.F, run.tol, kind=run.kind, method=run.p.method, surface=run.s,
                   max_iter=run.p.max_iter)
    return {"converged": bool(td.converged), "iterations": int(td.iterations),
            "max_rp": float(metrics.relative_planarity(td.V, td.F).max()),
            "max_surface_distance": float(run.s.closest_point(td.V).distance.max()), "seconds": float(td.seconds)}


def _panels(run) -> PanelSet:
    """Panels with thickness, schedule and flat patterns, verified on re-read; rejects listed."""
    p, res, reached, out = run.p, run.planar.result, run.planar.reached, run.out
    name = "panels.step" if reached else "panels.NOT-REACHED.step"
    # the job's tolerance either way: a missed target flattens and flags only the faces beyond it
    opts = panel_options(p.panel, run.unit, (run.kind, run.tol), not reached)
    files = PanelOutputs(out / name, {k: w.file_in(out, Path(name).stem) for k, w in writers().items()},
                         out / "rejects.obj")
    P, info, check, ptimes = run_panels(res.V, res.F, files, run.thickness, run.unit, opts, surface=run.s,
                                        progress=Ticker(run.log))
    if P.rejects:
        run.log(f"      {len(P.rejects)} of {len(res.F)} faces rejected ({reject_summary(P.rejects)}): rejects.obj")
    return PanelSet(P, info, check, ptimes, name)


#: the job's steps in order: ``(clock name, JobState field, function of the state)``
STEPS = (("surface", "loaded", _load), ("lpc", "sketch", _sketch), ("topology", "layout", _topology),
         ("subdivide", "sub", _subdivide), ("planarize", "planar", _planarize), ("panels", "panels", _panels))


def _pictures(run) -> None:
    """The pictures of the report: sketch and layout, planarity before/after, convergence, histogram."""
    out, s, crude, sk = run.out, run.s, run.layout.crude, run.sketch.sketch
    mesh, res, rp_pl = run.sub.mesh, run.planar.result, run.planar.rp
    rp_sub = metrics.relative_planarity(mesh.V, mesh.F)
    vmax = max(float(rp_sub.max()), run.tol if run.kind == "relative" else 0.0)
    if run.several:  # several faces: the sketch across them, the crude shell grid, the free edges
        rep.plot_sketch_3d(sk, out / "lpc.png", mesh=(crude.V, crude.F), boundary=[e.points for e in s.free_edges],
                           title=f"LPC sketch and shell layout: {s.name}", asymptotic=run.sketch.asymptotic)
    else:
        rep.plot_sketch(sk, s, out / "lpc.png", mesh=(crude.V, crude.F, crude.uv),
                        title=f"LPC sketch and topology mesh: {s.name}", singular=crude.info.get("singularities"),
                        patches=crude.info.get("graph_uv"), asymptotic=run.sketch.asymptotic)
    rep.plot_face_values(mesh.V, mesh.F, rp_sub, out / "planarity_before.png",
                         title="relative planarity after subdivision", label="rp", vmax=vmax)
    rep.plot_face_values(res.V, res.F, rp_pl, out / "planarity_after.png",
                         title=f"relative planarity after {run.p.method}", label="rp", vmax=vmax)
    rep.plot_convergence(res.history, out / "convergence.png", tolerance=run.tol,
                         title=f"{run.p.method}: max planarity per iteration")
    rep.plot_histogram(rp_pl, out / "planarity_hist.png", tolerance=run.tol if run.kind == "relative" else None)
    R = run.panels.panels.repetition
    if R is not None:
        rep.plot_type_sizes(np.bincount(R.panel_type), out / "types.png",
                            title=f"{len(R.panel_reps)} panel types of {len(R.panel_type)} panels "
                                  f"(within {R.tolerance:g} {run.unit})")


def _result(run, report, outdir) -> PanelizeResult:
    rj, pl = report["rejects"], run.planar
    return PanelizeResult(
        status=report["status"], outdir=Path(outdir), unit=run.unit, panels=int(run.panels.panels.count),
        faces=int(len(pl.result.F)), rejects=int(rj["count"]), reject_summary=rj["summary"],
        rejects_file=rj["file"], max_rp=float(np.max(pl.rp)) if len(pl.rp) else 0.0,
        max_distance=float(pl.distance.max()), seconds=float(run.clock.total), steps_table=run.clock.table(),
        warnings=list(report.get("warnings", [])), report=report)


def panelize_files(surface=None, outdir="pqcad-out", log=None, **options) -> PanelizeResult:
    """:func:`panelize` from keywords as a user types them (``panel_size="1.5m"``, ``face=3``)."""
    return panelize(PanelizeParams.parse({"surface": surface, "outdir": outdir, **options}), log=log)
