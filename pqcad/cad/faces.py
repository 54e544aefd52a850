"""Faces of a CAD file: listing them and choosing the design surface."""
from __future__ import annotations

from pathlib import Path

from pqcad.errors import InputError
from pqcad.cad.io import CadFile, bounding_box, face_area, read_cad, surface_type
from pqcad.cad.surface import Surface

FREEFORM_TYPES = {"bspline", "bezier"}


def face_info(face, index: int, shell: int = -1, unit: str = "mm") -> dict:
    """Properties of one face: type, degree, poles, rational, trimmed, area, bounding box."""
    stype = surface_type(face)
    bb = bounding_box(face)
    info = {"index": index, "shell": shell, "type": stype, "area": face_area(face),
            "bbox": None if bb is None else list(bb)}
    if stype != "plane":
        try:
            s = Surface(face, unit=unit, name=f"face {index}")
            info.update(degree=list(s.degree), poles=list(s.n_poles), rational=s.data.rational,
                        trimmed=bool(s.trimmed), domain=list(s.data.domain))
        except InputError as exc:
            info["error"] = str(exc)
    else:
        info.update(degree=None, poles=None, rational=False, trimmed=None)
    return info


def list_faces(path) -> dict:
    """Describe a STEP/IGES file (a path, or a :class:`CadFile` already read): unit, format and
    every face (JSON-ready)."""
    cad = path if isinstance(path, CadFile) else read_cad(path)
    faces = [face_info(f, i, s, cad.unit) for i, (f, s) in enumerate(zip(cad.faces, cad.shell_of_face))]
    return {"path": cad.path, "format": cad.format, "unit": cad.unit, "n_faces": len(faces),
            "n_shells": len({s for s in cad.shell_of_face if s >= 0}),
            "bbox": _overall_bbox(cad.shape, faces), "faces": faces}


def _overall_bbox(shape, faces):
    """The file's bounding box; from the faces' boxes when OpenCascade finds it void."""
    bb = bounding_box(shape)
    if bb is not None:
        return list(bb)
    boxes = [f["bbox"] for f in faces if f["bbox"] is not None]
    if not boxes:
        return None
    return [min(b[i] for b in boxes) for i in range(3)] + [max(b[i] for b in boxes) for i in range(3, 6)]


def _name(cad: CadFile, i: int) -> str:
    return f"{Path(cad.path).name} face {i}"


def _choose_default(cad: CadFile) -> int:
    """The default design face: the largest freeform face, else the largest curved one."""
    types = [surface_type(f) for f in cad.faces]
    curved = [i for i, t in enumerate(types) if t != "plane"]
    if not curved:
        kinds = sorted(set(types))
        raise InputError(f"no freeform face: the file holds {len(types)} face(s) of type "
                         f"{', '.join(kinds) or 'none'}; pqcad needs a curved (B-spline) face", cad.path)
    free = [i for i in curved if types[i] in FREEFORM_TYPES] or curved
    return free[0] if len(free) == 1 else max(free, key=lambda i: face_area(cad.faces[i]))


def load_surface(path, face: int | None = None) -> Surface:
    """The design surface of a STEP/IGES file.

    Parameters
    ----------
    path : str or Path, or a :class:`CadFile` already read
    face : int, optional
        Index of the face (as listed by :func:`list_faces` / ``pqcad info``). By default
        the largest freeform face.

    Raises
    ------
    InputError
        Missing/unreadable file, no curved face, face index out of range.
    """
    cad = path if isinstance(path, CadFile) else read_cad(path)
    path = cad.path
    if not cad.faces:
        raise InputError("the file holds no face", path)
    if face is None:
        face = _choose_default(cad)
    if not 0 <= face < len(cad.faces):
        raise InputError(f"face {face} does not exist (the file has faces 0..{len(cad.faces) - 1})", path)
    try:
        return Surface(cad.faces[face], unit=cad.unit, name=_name(cad, face))
    except InputError as exc:
        raise InputError(str(exc), path) from None


def load_compound(path, faces="all", tol: float | None = None, progress=None):
    """Several faces of a file as one :class:`~pqcad.cad.compound.CompoundSurface`.

    Parameters
    ----------
    path : str or Path, or a :class:`CadFile` already read
    faces : "all" or a sequence of face indices
    tol : float, optional: the distance under which faces touch (default: the sewing
        tolerance of :func:`pqcad.cad.shell.default_tolerance`)
    progress : callable, optional: ``progress(message)`` hears of each face read

    Returns
    -------
    CompoundSurface; its ``skipped`` lists the faces that could not be used (degenerate),
    each ``{"face": index, "reason": ...}``.

    Raises
    ------
    InputError
        Missing/unreadable file, a face index out of range, no usable face.
    """
    from pqcad.cad.compound import CompoundSurface
    from pqcad.cad.shell import default_tolerance

    cad = path if isinstance(path, CadFile) else read_cad(path)
    if not cad.faces:
        raise InputError("the file holds no face", cad.path)
    idx = list(range(len(cad.faces))) if faces == "all" else [int(i) for i in faces]
    for i in idx:
        if not 0 <= i < len(cad.faces):
            raise InputError(f"face {i} does not exist (the file has faces 0..{len(cad.faces) - 1})", cad.path)
    used, surfaces, skipped = [], [], []
    for k, i in enumerate(idx):
        if progress:
            progress(f"reading the faces: {k + 1}/{len(idx)}")
        try:
            surfaces.append(Surface(cad.faces[i], unit=cad.unit, name=_name(cad, i), allow_plane=True))
            used.append(i)
        except InputError as exc:
            skipped.append({"face": i, "reason": str(exc)})
    if not surfaces:
        raise InputError("no usable face: " + "; ".join(f"face {x['face']}: {x['reason']}" for x in skipped),
                         cad.path)
    tol = default_tolerance(cad, used) if tol is None else tol
    cs = CompoundSurface(surfaces, used, name=f"{Path(cad.path).name} faces {_ranges(used)}", tol=tol)
    cs.skipped = skipped
    return cs


def _ranges(idx) -> str:
    """``[0, 1, 2, 5]`` -> ``"0-2,5"``."""
    out, start = [], None
    for k, i in enumerate(idx):
        if start is None:
            start = i
        if k + 1 == len(idx) or idx[k + 1] != i + 1:
            out.append(str(start) if start == i else f"{start}-{i}")
            start = None
    return ",".join(out)


def load_surfaces(path, shell: int | None = None) -> list[Surface]:
    """Every curved face of a file, or of one shell of it, as Surfaces."""
    cad = read_cad(path)
    idx = [i for i, s in enumerate(cad.shell_of_face) if shell is None or s == shell]
    if shell is not None and not idx:
        raise InputError(f"shell {shell} does not exist", path)
    out = [Surface(cad.faces[i], unit=cad.unit, name=_name(cad, i))
           for i in idx if surface_type(cad.faces[i]) != "plane"]
    if not out:
        raise InputError("no curved face", path)
    return out


def as_surface(surface, face=None):
    """A :class:`Surface` from a path (one face of the file, see :func:`load_surface`), a
    cadquery Face / Workplane, an OCP ``TopoDS_Face`` or a Surface (returned as it is)."""
    if isinstance(surface, (str, bytes)) or hasattr(surface, "__fspath__"):
        return load_surface(surface, face)
    if hasattr(surface, "closest_point"):
        return surface
    return Surface(surface)

