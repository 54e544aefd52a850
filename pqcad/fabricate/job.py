"""The panels job: build, write and verify the panels of a planar mesh, with rejects,
into the files of a :class:`PanelOutputs` (:func:`run_panels`); :func:`write_panels` from
Python.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from pqcad.errors import InputError, InternalError
from pqcad.fabricate.panels import PanelOptions

__all__ = ["PanelOptions", "PanelOutputs", "run_panels", "write_panels", "write_rejects_obj"]


@dataclass(frozen=True)
class PanelOutputs:
    """The files of a panels job (``None``: not written). ``rejects_obj`` defaults to
    ``<stem>.rejects.obj`` beside ``step``, written only when faces are rejected."""

    step: Path
    schedule: Path | None = None
    schedule_json: Path | None = None
    dxf: Path | None = None
    rejects_obj: Path | None = None
    ifc: Path | None = None


_OUTPUT_KEYS = {f.name for f in fields(PanelOutputs)} - {"step"}
_OPTION_KEYS = {f.name for f in fields(PanelOptions)}


def _split_legacy(outputs, options, legacy):
    """The old keyword form of :func:`run_panels` (``side=``, ``schedule=``, ...) as the two objects."""
    bad = set(legacy) - _OUTPUT_KEYS - _OPTION_KEYS - {"ids"}
    if bad:
        raise TypeError(f"run_panels() got unexpected keyword(s) {', '.join(sorted(bad))}")
    if not isinstance(outputs, PanelOutputs):
        outputs = PanelOutputs(step=Path(outputs), **{k: legacy[k] for k in _OUTPUT_KEYS & set(legacy)})
    opts = {k: legacy[k] for k in _OPTION_KEYS & set(legacy)}
    options = PanelOptions(**opts) if options is None else (
        PanelOptions(**{**options.__dict__, **opts}) if opts else options)
    return outputs, options


def _default_sheet(P, unit):
    """A standard 3.21 x 6 m glass sheet (metres, what ``nest()`` takes), larger when a panel needs it.

    Sized by the largest panel's diameter (its longest corner-to-corner distance): the
    nesting turns each panel to its own orientation, whose bounding box can be longer than
    the panel's extent along the pattern's axes (a long panel lying diagonally), never
    longer than its diameter."""
    from pqcad.units import METRES_PER_UNIT

    m = METRES_PER_UNIT[unit]
    O2 = P.coords2d("outline")
    big = max(float(np.max(np.linalg.norm(Q[:, None] - Q[None], axis=2)))
              for Q in (O2[i, :int(P.sizes[i])] for i in range(P.count)))
    side = 1.05 * big + 0.05 / m
    return (max(3.21 / m, side) * m, max(6.0 / m, side) * m)


def _write_and_verify(P, outputs, unit, face, protect, times):
    from pqcad.cad.panels import verify_step, write_panels_step

    t = time.perf_counter()
    info = write_panels_step(outputs.step, P, unit, surface_face=face, protect=protect)
    times["write"] = time.perf_counter() - t
    t = time.perf_counter()
    try:
        check = verify_step(outputs.step, P, unit=unit)
    except InputError as exc:  # the file pqcad just wrote does not read back right: pqcad's fault
        raise InternalError(f"internal error: {exc}") from None
    times["verify"] = time.perf_counter() - t
    return info, check


def run_panels(V, F, outputs, thickness, unit, options=None, surface=None, inputs=(), progress=None, **legacy):
    """Build, write and verify the panels of a planar mesh (``pqcad panels`` and ``panelize``).

    Parameters
    ----------
    inputs : input files the outputs must never replace (the mesh, the surface; None entries skipped)
    V, F : the planar mesh, (n, 3) float and (m, k) int padded with -1
    outputs : :class:`PanelOutputs`, or the STEP path (then ``schedule=``, ``schedule_json=``,
        ``dxf=``, ``rejects_obj=`` keywords, the old form)
    thickness : float, model unit; unit : the model unit
    options : :class:`~pqcad.fabricate.panels.PanelOptions` (the old keywords ``side=``,
        ``edges=``, ``gap=``, ``tolerance=``, ``allow_nonplanar=``, ``density=``, ``sheet=``,
        ``include_surface=`` override its fields); ``ids=`` names the panels
    surface : :class:`pqcad.cad.Surface`, optional: outside side, surface distances
    progress : callable, optional: ``progress(message)`` hears of each stage done (built,
        written and verified)

    Faces that cannot become panels are left out: ``panels.rejects`` lists them (mesh face
    index, centre, reason) and, when there are any, they are written to ``outputs.rejects_obj``.

    Returns
    -------
    panels, step info, verification report, timings (dict of seconds)
    """
    from pqcad.fabricate.panels import build_panels, write_schedule

    ids = legacy.pop("ids", None)
    outputs, opt = _split_legacy(outputs, options, legacy)
    times = {}
    t = time.perf_counter()
    kw = {}
    if surface is not None:
        kw["normals"] = lambda X: surface.normals(surface.closest_point(X).uv)
        kw["surface_distance"] = lambda X: surface.closest_point(X).distance
    P = build_panels(V, F, thickness, opt, ids=ids, rejects=True, **kw)
    times["build"] = time.perf_counter() - t
    t = time.perf_counter()
    P.repetition = _repetition(P, unit, opt)
    times["types"] = time.perf_counter() - t
    if progress:
        progress(f"panels: {len(F)} built in {times['build']:.0f} s, writing and verifying {Path(outputs.step).name}")
    step = Path(outputs.step)
    rejects_obj = outputs.rejects_obj or step.with_name(step.stem + ".rejects.obj")
    P.rejects_file = None
    if P.rejects:
        write_rejects_obj(rejects_obj, V, F, P.rejects, unit, protect=list(inputs))
        P.rejects_file = str(rejects_obj)
    protect = [p for p in inputs if p]
    face = surface.face if (surface is not None and opt.include_surface) else None
    if outputs.dxf:  # first: a sheet too small for a part is refused before the long writes
        from pqcad.fabricate.flat import write_dxf

        sheet = opt.sheet if opt.sheet is not None else _default_sheet(P, unit)
        write_dxf(outputs.dxf, P, unit, sheet=sheet, protect=protect, types=P.repetition.names)
    info, check = _write_and_verify(P, outputs, unit, face, protect, times)
    if progress:
        progress("panels: verified on re-read, writing the schedule and panels.ifc")
    if outputs.schedule or outputs.schedule_json:
        write_schedule(outputs.schedule, outputs.schedule_json, P, unit, density=opt.density, protect=protect)
    if outputs.ifc:
        check = {**check, "ifc": _write_ifc(P, outputs.ifc, unit, opt, protect, times)}
    return P, info, check, times


def _repetition(P, unit, opt):
    """The panel and node types of ``P`` at the option's tolerance (default 2 mm)."""
    from pqcad.fabricate.types import DEFAULT_TYPE_TOLERANCE_M, repetition
    from pqcad.units import METRES_PER_UNIT

    tol = opt.type_tolerance if opt.type_tolerance is not None else DEFAULT_TYPE_TOLERANCE_M / METRES_PER_UNIT[unit]
    return repetition(P, tol)


#: plates whose volume the job checks with IfcOpenShell's geometry engine (as the STEP's 256)
IFC_SAMPLE = 256


def _write_ifc(P, path, unit, opt, protect, times) -> dict:
    """panels.ifc, read back with IfcOpenShell: plates and ids, unit, every volume from its
    geometry engine (the schema validation, a second per thousand panels, is the tests')."""
    from pqcad.fabricate.ifc import verify_ifc, write_ifc

    t = time.perf_counter()
    info = write_ifc(path, P, unit, types=P.repetition.names, members=opt.members, protect=protect)
    times["ifc_write"] = time.perf_counter() - t
    t = time.perf_counter()
    check = verify_ifc(path, P, unit, schema=False, sample=IFC_SAMPLE)
    times["ifc_verify"] = time.perf_counter() - t
    return {**check, "bytes": info["bytes"]}


def write_rejects_obj(path, V, F, rejects, unit, protect=()):
    """The faces that could not become panels, as an OBJ (own vertices, unit header).

    The header lists ``face <mesh index>: <reason>`` in the order of the ``f`` lines.
    """
    from pqcad.mesh import face_sizes
    from pqcad.mesh.io import write_obj

    idx = np.array([r["face"] for r in rejects], dtype=np.int64)
    Fr = F[idx]
    Fr = Fr[:, : int(face_sizes(Fr).max())]
    used = np.unique(Fr[Fr >= 0])
    remap = np.full(len(V), -1, dtype=np.int64)
    remap[used] = np.arange(used.size)
    Fn = np.where(Fr >= 0, remap[np.maximum(Fr, 0)], -1)
    head = [f"pqcad rejects: {len(rejects)} face(s) that could not become panels (mesh face index: reason)"]
    head += [f"face {r['face']}: {r['reason']}" for r in rejects]
    write_obj(path, V[used], Fn, header=head, unit=unit, protect=[p for p in protect if p])


def write_panels(mesh, path, thickness, surface=None, unit=None, schedule=None, dxf=None, **kw):
    """Fabrication output: panel solids in STEP (verified on re-read), schedule, flat DXF.

    ``thickness`` may carry a unit (``"24mm"``). Faces are flattened within ``tolerance``
    (default: the target of a :func:`planarize` result passed as ``mesh``, else exactly
    planar faces only). Faces that cannot become panels are left out and listed in
    ``panels.rejects`` (mesh face index, centre, reason), written to
    ``<stem>.rejects.obj`` beside ``path`` (``panels.rejects_file``). Other keywords:
    the fields of :class:`PanelOptions` and :class:`PanelOutputs`, ``ids``. Returns
    ``(panels, step_info, check)``.
    """
    from pqcad.cad import as_surface
    from pqcad.units import parse_length

    V, F = (mesh.V, mesh.F) if hasattr(mesh, "F") else mesh
    s = as_surface(surface) if surface is not None else None
    unit = unit or (s.unit if s is not None else "m")
    t = parse_length(thickness, unit, "thickness")
    if "tolerance" not in kw and hasattr(mesh, "tolerance") and hasattr(mesh, "kind"):
        kw["tolerance"] = (mesh.kind, mesh.tolerance)  # a planarize result: flatten within its target
    P, info, check, _ = run_panels(V, F, path, t, unit, surface=s, schedule=schedule, dxf=dxf, **kw)
    return P, info, check
