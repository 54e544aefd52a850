"""The panels job: build, write and verify the panels of a planar mesh, with rejects,
into the files of a :class:`PanelOutputs` (:func:`run_panels`); :func:`write_panels` from
Python.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from pqcad.errors import InputError, InternalError
from pqcad.fabricate.panels import PanelOptions, build_panels
from pqcad.fabricate.types import DEFAULT_TYPE_TOLERANCE_M, repetition
from pqcad.fabricate.writers import WriteContext, write_outputs, writer_names, writers
from pqcad.mesh import face_sizes
from pqcad.mesh.io import write_obj
from pqcad.units import METRES_PER_UNIT, parse_length, parse_tolerance

__all__ = ["PanelOptions", "PanelOutputs", "run_panels", "write_panels", "write_rejects_obj"]


@dataclass(frozen=True)
class PanelOutputs:
    """The files of a panels job: ``step``, and ``files`` the registered outputs to write
    beside it (:mod:`pqcad.fabricate.writers`: ``name -> path``, e.g. ``{"schedule":
    "p.csv", "ifc": "p.ifc"}``; absent or None: not written). ``rejects_obj`` defaults to
    ``<stem>.rejects.obj`` beside ``step``, written only when faces are rejected."""

    step: Path
    files: dict = field(default_factory=dict)
    rejects_obj: Path | None = None

    def __post_init__(self):
        unknown = set(self.files) - set(writer_names())
        if unknown:
            raise InputError(f"unknown output(s) {', '.join(sorted(unknown))}; the registered ones: "
                             f"{', '.join(writer_names())}")


def _write_and_verify(P, outputs, unit, face, times):
    from pqcad.cad.panels import verify_step, write_panels_step  # the kernel, loaded when a STEP is written

    t = time.perf_counter()
    info = write_panels_step(outputs.step, P, unit, surface_face=face)
    times["write"] = time.perf_counter() - t
    t = time.perf_counter()
    try:
        check = verify_step(outputs.step, P, unit=unit)
    except InputError as exc:  # the file pqcad just wrote does not read back right: pqcad's fault
        raise InternalError(f"internal error: {exc}") from None
    times["verify"] = time.perf_counter() - t
    return info, check


def run_panels(V, F, outputs: PanelOutputs, thickness, unit, options=None, surface=None, progress=None, ids=None):
    """Build, write and verify the panels of a planar mesh (``pqcad panels`` and ``panelize``).

    Parameters
    ----------
    V, F : the planar mesh, (n, 3) float and (m, k) int padded with -1
    outputs : :class:`PanelOutputs`, paths the caller has checked once (``pqcad panels``: the
        temporaries of its file set; ``panelize``: the job's staging folder)
    thickness : float, model unit; unit : the model unit
    options : :class:`~pqcad.fabricate.panels.PanelOptions` (default: its defaults)
    surface : :class:`pqcad.cad.Surface`, optional: outside side, surface distances
    progress : callable, optional: ``progress(message)`` hears of each stage done (built,
        written and verified)
    ids : the panels' names (default P0001, ...)

    Faces that cannot become panels are left out: ``panels.rejects`` lists them (mesh face
    index, centre, reason) and, when there are any, they are written to ``outputs.rejects_obj``.
    The registered outputs are written in registry order, those marked ``first`` before the
    STEP, the others after it verified (:func:`pqcad.fabricate.writers.write_outputs`).

    Returns
    -------
    panels, step info, verification report (with each output's own check under its name),
    timings (dict of seconds)
    """
    opt = options if options is not None else PanelOptions()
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
        write_rejects_obj(rejects_obj, V, F, P.rejects, unit)
        P.rejects_file = str(rejects_obj)
    face = surface.face if (surface is not None and opt.include_surface) else None
    ctx = WriteContext(P, unit, opt, times)
    checks = write_outputs(ctx, outputs.files, first=True)
    info, check = _write_and_verify(P, outputs, unit, face, times)
    if progress and any(v is not None for v in outputs.files.values()):
        progress("panels: verified on re-read, writing " + ", ".join(
            Path(v).name for k, v in outputs.files.items() if v is not None and not writers()[k].first))
    checks.update(write_outputs(ctx, outputs.files, first=False))
    return P, info, {**check, **checks}, times


def _repetition(P, unit, opt):
    """The panel and node types of ``P`` at the option's tolerance (default 2 mm)."""
    tol = opt.type_tolerance if opt.type_tolerance is not None else DEFAULT_TYPE_TOLERANCE_M / METRES_PER_UNIT[unit]
    return repetition(P, tol)


def write_rejects_obj(path, V, F, rejects, unit, protect=()):
    """The faces that could not become panels, as an OBJ (own vertices, unit header).

    The header lists ``face <mesh index>: <reason>`` in the order of the ``f`` lines.
    """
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


def write_panels(mesh, path, thickness, surface=None, unit=None, ids=None, **kw):
    """Fabrication output: panel solids in STEP (verified on re-read) and the outputs named.

    ``thickness`` may carry a unit (``"24mm"``). Other keywords: a registered output's name
    and its path (``schedule="p.csv"``, ``dxf="flat.dxf"``, ``ifc="p.ifc"``,
    :func:`pqcad.fabricate.writers.writer_names`), ``rejects_obj``, or a field of
    :class:`PanelOptions`. Faces are flattened within ``tolerance`` (default: the target of
    a :func:`planarize` result passed as ``mesh``, else exactly planar faces only). Faces
    that cannot become panels are left out and listed in ``panels.rejects`` (mesh face
    index, centre, reason), written to ``<stem>.rejects.obj`` beside ``path``
    (``panels.rejects_file``). Returns ``(panels, step_info, check)``.
    """
    from pqcad.cad import as_surface  # the kernel

    V, F = (mesh.V, mesh.F) if hasattr(mesh, "F") else mesh
    s = as_surface(surface) if surface is not None else None
    unit = unit or (s.unit if s is not None else "m")
    t = parse_length(thickness, unit, "thickness")
    if "tolerance" not in kw and hasattr(mesh, "tolerance") and hasattr(mesh, "kind"):
        kw["tolerance"] = (mesh.kind, mesh.tolerance)  # a planarize result: flatten within its target
    elif isinstance(kw.get("tolerance"), str):  # as a user types it ("1%", "2mm"): read once, in the unit
        kw["tolerance"] = parse_tolerance(kw["tolerance"], unit)
    files = {k: kw.pop(k) for k in list(kw) if k in writer_names()}
    bad = set(kw) - {f.name for f in fields(PanelOptions)} - {"rejects_obj"}
    if bad:
        raise TypeError(f"write_panels() got unexpected keyword(s) {', '.join(sorted(bad))}")
    outputs = PanelOutputs(Path(path), files, kw.pop("rejects_obj", None))
    P, info, check, _ = run_panels(V, F, outputs, t, unit, PanelOptions(**kw), surface=s, ids=ids)
    return P, info, check
