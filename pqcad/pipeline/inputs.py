"""Reading what a subcommand was given: meshes with their unit, seed points, control files."""
from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np

from pqcad.errors import InputError
from pqcad.mesh import edges
from pqcad.mesh.io import read_obj
from pqcad.pipeline.guards import check_coordinates
from pqcad.subdivision.controls import load_controls
from pqcad.subdivision.surface_controls import control_resolver
from pqcad.units import scale

NEAR_FRACTION = 0.10  # a mesh farther than this fraction of its mean edge from --surface is refused


@dataclass
class LoadedMesh:
    """An OBJ mesh in the model unit, with its design surface when one was given."""

    V: np.ndarray  # (n, 3)
    F: np.ndarray  # (m, k) padded with -1
    surface: object | None  # pqcad.cad.Surface
    unit: str
    note: str | None = None  # "converted from mm", for the log
    foot: object = None  # pqcad.cad.ClosestPoint of V on the surface, when it was computed


def read_mesh(src, near: float | None = None, kernel: bool = True) -> LoadedMesh:
    """Read ``src`` (:class:`pqcad.pipeline.params.MeshInput`): the OBJ, its declared unit
    (``# unit: mm``, checked against ``src.unit``), the surface; coordinates converted to the
    surface unit. With ``near``, a mesh farther from the surface than ``near`` times its
    mean edge is refused (wrong surface, face or unit). ``kernel=False``: the surface is
    only evaluated, so it may come from the surface cache (:meth:`SurfaceRef.load`)."""
    V, F, obj_unit = read_obj(src.mesh, with_unit=True)
    check_coordinates(V, obj_unit or src.unit or "m", src.mesh)
    if src.unit and obj_unit and src.unit != obj_unit:
        raise InputError(f"the OBJ declares unit {obj_unit} ('# unit: {obj_unit}'), --unit says {src.unit}", src.mesh)
    if src.surface is None:
        return LoadedMesh(V, F, None, src.unit or obj_unit or "m")
    surf = src.surface.load(kernel=kernel)
    V, note = in_unit(V, obj_unit, surf.unit, src.mesh)
    foot = check_near(src, V, F, surf, near) if near is not None else None
    return LoadedMesh(V, F, surf, surf.unit, note, foot)


def in_unit(V, obj_unit, unit, path) -> tuple:
    """``(V, note)``: an OBJ's coordinates ``V (n, 3)`` in ``unit``, converted when the OBJ
    declares another unit (``note`` says so, for the log; None when nothing changed)."""
    if not obj_unit or obj_unit == unit:
        return V, None
    f = scale(obj_unit, unit)
    return V * f, f"{path}: unit {obj_unit}, converted to the surface unit {unit} (x {f:g})"


def check_near(src, V, F, surf, fraction):
    """Refuse a mesh that does not lie on the surface: max distance > ``fraction`` of the mean edge.

    Returns the closest points of ``V`` (:class:`pqcad.cad.ClosestPoint`), for reuse."""
    return mesh_on_surface(V, F, surf, fraction, src.mesh, src.surface.path)


def mesh_on_surface(V, F, surf, fraction, mesh_path, surface_path):
    """:func:`check_near` for any mesh ``V (n, 3)``, ``F (m, k)`` (a user's topology mesh too),
    naming ``mesh_path`` and ``surface_path``."""
    E = edges(F)
    mean_edge = float(np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1).mean())
    foot = surf.closest_point(V)
    d = float(foot.distance.max())
    if d > fraction * mean_edge:
        raise InputError(f"the mesh lies up to {d:.4g} {surf.unit} from the surface {surface_path} "
                         f"({d / mean_edge:.3g} of its mean edge {mean_edge:.4g} {surf.unit}; at most "
                         f"{100 * fraction:g}% allowed): wrong surface, face or unit?", mesh_path)
    return foot


def read_seed_file(path) -> np.ndarray:
    """3D seed points ``(n, 3)`` from a text file: ``x y z`` (or ``x,y,z``) per line, ``#`` comments."""
    from pathlib import Path

    rows = []
    for k, line in enumerate(Path(path).read_text(errors="replace").splitlines(), 1):
        line = line.split("#", 1)[0].replace(",", " ").split()
        if not line:
            continue
        try:
            xyz = [float(t) for t in line[:3]]
        except ValueError:
            raise InputError(f"line {k}: cannot read {' '.join(line)!r} as x y z", path) from None
        if len(xyz) != 3:
            raise InputError(f"line {k}: need three coordinates x y z", path)
        rows.append(xyz)
    if not rows:
        raise InputError("no seed point in the file", path)
    return np.array(rows)


def read_controls(path, unit) -> list:
    """The control objects of a JSON controls file (:func:`pqcad.subdivision.controls.load_controls`)."""
    if path is None:  # before the imports: the controls' code (scipy.spatial) loads only for a controls file
        return []
    from pathlib import Path


    try:
        spec = json.loads(Path(path).read_text())
    except json.JSONDecodeError as exc:
        raise InputError(f"not valid JSON: {exc.msg} at line {exc.lineno}", path) from None
    if not isinstance(spec, list):
        raise InputError("a controls file is a JSON list of control objects", path)
    try:
        return load_controls(spec, unit, resolver=control_resolver)
    except InputError as exc:
        raise InputError(str(exc), path) from None
