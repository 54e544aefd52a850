"""Fabrication output: panel solids with thickness (STEP), schedules, flat cutting patterns.

- :mod:`pqcad.fabricate.panels`: panels from a planar mesh (offset, edges, gaps), schedule;
- :mod:`pqcad.fabricate.flat`: flat cutting patterns nested on sheets (DXF);
- :func:`run_panels`: build, write and verify the panels of a planar mesh, with rejects;
- :func:`write_panels`: the same from Python, thickness and tolerance as a user types them.
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from pqcad.errors import InputError, InternalError


def run_panels(mesh_path, V, F, out_step, thickness, unit, surface=None, surface_path=None, side="out",
               edges="square", gap=0.0, tolerance=None, allow_nonplanar=False, density=2500.0,
               schedule=None, schedule_json=None, dxf=None, sheet=None, ids=None, include_surface=False,
               rejects_obj=None):
    """Build, write and verify the panels of a planar mesh (``pqcad panels`` and ``panelize``).

    Faces that cannot become panels (degenerate, self-intersecting, beyond the tolerance
    without ``allow_nonplanar``, ...) are left out: ``panels.rejects`` lists them (mesh
    face index, centre, reason) and, when there are any, they are written to
    ``rejects_obj`` (default: ``<stem>.rejects.obj`` beside ``out_step``).

    Returns
    -------
    panels, step info, verification report, timings (dict of seconds)
    """
    from pqcad.cad.panels import verify_step, write_panels_step
    from pqcad.fabricate.panels import build_panels, write_schedule
    from pqcad.units import METRES_PER_UNIT

    times = {}
    t = time.perf_counter()
    kw = {}
    if surface is not None:
        kw["normals"] = lambda X: surface.normals(surface.closest_point(X).uv)
        kw["surface_distance"] = lambda X: surface.closest_point(X).distance
    P = build_panels(V, F, thickness, side=side, edges=edges, gap=gap, tolerance=tolerance,
                     allow_nonplanar=allow_nonplanar, ids=ids, rejects=True, **kw)
    times["build"] = time.perf_counter() - t
    if rejects_obj is None:
        rejects_obj = Path(out_step).with_name(Path(out_step).stem + ".rejects.obj")
    P.rejects_file = None
    if P.rejects:
        write_rejects_obj(rejects_obj, V, F, P.rejects, unit, protect=[mesh_path, surface_path])
        P.rejects_file = str(rejects_obj)
    protect = [p for p in (mesh_path, surface_path) if p]
    t = time.perf_counter()
    face = surface.face if (surface is not None and include_surface) else None
    info = write_panels_step(out_step, P, unit, surface_face=face, protect=protect)
    times["write"] = time.perf_counter() - t
    t = time.perf_counter()
    try:
        check = verify_step(out_step, P, unit=unit)
    except InputError as exc:  # the file pqcad just wrote does not read back right: pqcad's fault
        raise InternalError(f"internal error: {exc}") from None
    times["verify"] = time.perf_counter() - t
    if schedule or schedule_json:
        write_schedule(schedule, schedule_json, P, unit, density=density, protect=protect)
    if dxf:
        from pqcad.fabricate.flat import write_dxf

        if sheet is None:  # a standard 3.21 x 6 m glass sheet, larger when a panel needs it
            m = METRES_PER_UNIT[unit]
            O2 = P.coords2d("outline")
            big = max(float(np.nanmax(np.ptp(O2[i, :int(P.sizes[i])], axis=0))) for i in range(P.count))
            side = 1.05 * big + 0.05 / m
            sheet = (max(3.21 / m, side) * m, max(6.0 / m, side) * m)  # nest() takes metres
        write_dxf(dxf, P, unit, sheet=sheet, protect=protect)
    return P, info, check, times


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
    ``<stem>.rejects.obj`` beside ``path`` (``panels.rejects_file``). Returns
    ``(panels, step_info, check)``.
    """
    from pqcad.units import parse_length

    V, F = (mesh.V, mesh.F) if hasattr(mesh, "F") else mesh
    from pqcad.cad import as_surface

    s = as_surface(surface) if surface is not None else None
    unit = unit or (s.unit if s is not None else "m")
    t = parse_length(thickness, unit, "thickness")
    if "tolerance" not in kw and hasattr(mesh, "tolerance") and hasattr(mesh, "kind"):
        kw["tolerance"] = (mesh.kind, mesh.tolerance)  # a planarize result: flatten within its target
    P, info, check, _ = run_panels(None, V, F, path, t, unit, surface=s, schedule=schedule, dxf=dxf, **kw)
    return P, info, check
