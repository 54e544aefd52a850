"""STEP and IGES in and out, with the file's length unit kept end to end.

OpenCascade converts every read shape to its session unit (``xstep.cascade.unit``,
millimetres by default). pqcad instead reads each file *in its own declared unit*: it builds
the reader, reads the file's unit, then sets the session unit to it before the transfer (the
first reader constructed in a process resets these statics, so the order matters). Writers
set both the session unit and the file unit to the model unit, so metres in gives metres out.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

from OCP.BRep import BRep_Builder
from OCP.BRepAdaptor import BRepAdaptor_Surface
from OCP.BRepBndLib import BRepBndLib
from OCP.BRepGProp import BRepGProp
from OCP.Bnd import Bnd_Box
from OCP.GeomAbs import GeomAbs_SurfaceType
from OCP.GProp import GProp_GProps
from OCP.IFSelect import IFSelect_ReturnStatus
from OCP.IGESControl import IGESControl_Reader, IGESControl_Writer
from OCP.Interface import Interface_Static
from OCP.STEPControl import STEPControl_AsIs, STEPControl_Reader, STEPControl_Writer
from OCP.TColStd import TColStd_SequenceOfAsciiString
from OCP.TopAbs import TopAbs_FACE, TopAbs_SHELL
from OCP.TopExp import TopExp
from OCP.TopTools import TopTools_IndexedMapOfShape
from OCP.TopoDS import TopoDS, TopoDS_Compound, TopoDS_Shape

from pqcad.errors import InputError
from pqcad.io_util import atomic_file
from pqcad.units import IGES_UNIT_FLAG, METRES_PER_UNIT, OCCT_UNIT_CODE, canonical_unit
from pqcad.cad._ocp import static

STEP_SUFFIXES = {".step", ".stp", ".p21"}
IGES_SUFFIXES = {".iges", ".igs"}


@dataclass
class CadFile:
    """A shape read from a STEP/IGES file, in the file's own length unit."""

    path: str
    format: str  # "step" or "iges"
    unit: str  # pqcad short unit name ("m", "mm", "ft", ...)
    shape: TopoDS_Shape
    faces: list = field(default_factory=list)  # TopoDS_Face, in file order
    shell_of_face: list = field(default_factory=list)  # shell index per face, -1 if none


def _sniff_format(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix in STEP_SUFFIXES:
        return "step"
    if suffix in IGES_SUFFIXES:
        return "iges"
    with open(path, "rb") as fh:
        head = fh.read(200)
    if head.lstrip().upper().startswith(b"ISO-10303-21"):
        return "step"
    first = head.split(b"\n", 1)[0].rstrip(b"\r")
    if len(first) >= 73 and first[72:73] == b"S":
        return "iges"
    raise InputError("not a STEP or IGES file (unknown extension and content)", path)


def _check_readable(path: Path) -> None:
    if not path.exists():
        raise InputError("file not found", path)
    if path.is_dir():
        raise InputError("is a directory, not a STEP/IGES file", path)
    if path.stat().st_size == 0:
        raise InputError("file is empty", path)


def _check_complete(path: Path, fmt: str) -> None:
    """Refuse a cut-off STEP or IGES file (the readers take the half they get as a valid model).

    STEP: the file must end with ``END-ISO-10303-21;``. IGES: the last record must be the
    terminate (T) section and its S/G/D/P counts must match the records in the file.
    """
    with open(path, "rb") as fh:
        head = fh.read(200)
    if fmt == "step":
        if not head.lstrip().upper().startswith(b"ISO-10303-21"):
            return  # not a STEP file at all: the reader says so
        with open(path, "rb") as fh:
            fh.seek(max(0, path.stat().st_size - 4096))
            tail = fh.read().upper()
        if b"END-ISO-10303-21" not in tail:
            raise InputError("truncated STEP file: it does not end with END-ISO-10303-21; "
                             "(cut off while copying or downloading?)", path)
        _check_references(path)
        return
    first = head.split(b"\n", 1)[0].rstrip(b"\r")
    if len(first) < 73 or first[72:73] not in (b"S", b"G"):
        return  # not a fixed-format IGES file: the reader says so
    with open(path, "rb") as fh:  # a DOS end-of-file byte (Ctrl-Z) after the last record is no content
        lines = [ln.rstrip(b"\r\n\x1a") for ln in fh.read().rstrip(b"\x1a\r\n \t").splitlines()]
    lines = [ln for ln in lines if ln.strip()]
    if not lines or len(lines[-1]) < 73 or lines[-1][72:73] != b"T":
        raise InputError("truncated IGES file: no terminate (T) section at its end "
                         "(cut off while copying or downloading?)", path)
    counts = {}
    for ln in lines:
        if len(ln) >= 73:
            key = ln[72:73]
            counts[key] = counts.get(key, 0) + 1
    term = lines[-1][:32].decode("ascii", "replace")
    for j in range(0, 32, 8):
        field = term[j:j + 8]
        letter, number = field[:1], field[1:].strip()
        if letter in "SGDP" and number.isdigit() and int(number) != counts.get(letter.encode(), 0):
            raise InputError(f"truncated or damaged IGES file: the terminate section announces {int(number)} "
                             f"{letter} records, the file holds {counts.get(letter.encode(), 0)}", path)


FIXED_TIMESTAMP = "2000-01-01T00:00:00"
_FILE_NAME_DATE = re.compile(r"(FILE_NAME\('(?:[^']|'')*',')\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d(')")


def fixed_timestamp(text: str) -> str:
    """The STEP text with the writer's date in ``FILE_NAME`` set to :data:`FIXED_TIMESTAMP`.

    The same shapes then give the same bytes (the date is only informative; the file's
    modification time says when it was written).
    """
    return _FILE_NAME_DATE.sub(lambda m: m.group(1) + FIXED_TIMESTAMP + m.group(2), text, count=1)


_STEP_STRING = re.compile(rb"'(?:[^']|'')*'")
_STEP_DEFINED = re.compile(rb"#(\d+)\s*=")
_STEP_REFERENCE = re.compile(rb"#(\d+)")


def _check_references(path: Path) -> None:
    """Refuse a STEP file whose entities refer to entities it does not hold: a block lost in
    the middle (an editor or a copy that dropped lines) reads as a model with parts missing,
    often "0 faces", without a word from the reader."""
    data = _STEP_STRING.sub(b"''", path.read_bytes())  # a '#' inside a name is no reference
    start = data.upper().find(b"DATA;")
    body = data[start:] if start >= 0 else data
    defined = set(_STEP_DEFINED.findall(body))
    missing = set(_STEP_REFERENCE.findall(body)) - defined
    if missing:
        first = sorted(int(x) for x in missing)[:5]
        raise InputError(f"damaged STEP file: {len(missing)} entit{'y' if len(missing) == 1 else 'ies'} referred to "
                         f"but missing ({', '.join(f'#{n}' for n in first)}{' ...' if len(missing) > 5 else ''}): "
                         "a block of the file was lost (cut while editing or copying?)", path)


def _step_unit(reader: STEPControl_Reader, path: Path) -> str:
    names, angles, solids = (TColStd_SequenceOfAsciiString() for _ in range(3))
    reader.FileUnits(names, angles, solids)
    found = {names.Value(i + 1).ToCString() for i in range(names.Length())}
    if not found:
        return "mm"  # STEP without a declared length unit: OCCT's default
    units = set()
    for name in found:
        key = name.lower().replace(" ", "")
        for prefix, unit in (("milli", "mm"), ("centi", "cm"), ("kilo", "km"), ("micro", "um")):
            if key.startswith(prefix) and ("metre" in key or "meter" in key):
                units.add(unit)
                break
        else:
            try:
                units.add(canonical_unit(key))
            except InputError:
                raise InputError(f"unsupported length unit {name!r}", path) from None
    if len(units) > 1:
        raise InputError(f"mixed length units {sorted(units)} in one file", path)
    return units.pop()


def read_cad(path) -> CadFile:
    """Read a STEP or IGES file in its declared length unit.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    CadFile
        The shape, its faces in file order and the unit.

    Raises
    ------
    InputError
        Missing, empty or unreadable file, or a file with no shape in it.
    """
    path = Path(path)
    _check_readable(path)
    fmt = _sniff_format(path)
    _check_complete(path, fmt)
    if fmt == "step":
        reader = STEPControl_Reader()
        status = reader.ReadFile(str(path))
        if status != IFSelect_ReturnStatus.IFSelect_RetDone:
            raise InputError("not a readable STEP file (the STEP reader rejected it)", path)
        unit = _step_unit(reader, path)
    else:
        reader = IGESControl_Reader()
        status = reader.ReadFile(str(path))
        if status != IFSelect_ReturnStatus.IFSelect_RetDone:
            raise InputError("not a readable IGES file (the IGES reader rejected it)", path)
        gs = reader.IGESModel().GlobalSection()
        flag = gs.UnitFlag()
        if flag == 3:
            try:
                unit = canonical_unit(gs.UnitName().ToCString())
            except InputError as exc:
                raise InputError(str(exc), path) from None
        elif flag in IGES_UNIT_FLAG:
            unit = IGES_UNIT_FLAG[flag]
        else:
            unit = "in"  # IGES default
        # the IGES transfer scales by the model's cascade unit (mm per session unit), which
        # the reader fixed at ReadFile time: set it to the file's own unit
        gs.SetCascadeUnit(METRES_PER_UNIT[unit] * 1000.0)
        reader.IGESModel().SetGlobalSection(gs)
    code = _occt_code(unit, path)
    # after the reader exists (it resets the statics on first use), before the transfer
    Interface_Static.SetCVal_s("xstep.cascade.unit", code)
    try:
        reader.TransferRoots()
        shape = reader.OneShape()
    finally:
        Interface_Static.SetCVal_s("xstep.cascade.unit", "MM")
    if shape is None or shape.IsNull():
        raise InputError(f"no shape could be transferred from this {fmt.upper()} file", path)
    faces, shells = _faces_with_shells(shape)
    return CadFile(str(path), fmt, unit, shape, faces, shells)


def _faces_with_shells(shape):
    """Unique faces in file order, and the index of the shell holding each (-1: none)."""
    fmap = TopTools_IndexedMapOfShape()
    static(TopExp, "MapShapes")(shape, TopAbs_FACE, fmap)
    faces = [static(TopoDS, "Face")(fmap.FindKey(i + 1)) for i in range(fmap.Size())]
    shells = [-1] * len(faces)
    smap = TopTools_IndexedMapOfShape()
    static(TopExp, "MapShapes")(shape, TopAbs_SHELL, smap)
    for s_i in range(smap.Size()):
        inner = TopTools_IndexedMapOfShape()
        static(TopExp, "MapShapes")(smap.FindKey(s_i + 1), TopAbs_FACE, inner)
        for j in range(inner.Size()):
            k = fmap.FindIndex(inner.FindKey(j + 1))
            if k > 0 and shells[k - 1] < 0:
                shells[k - 1] = s_i
    return faces, shells


SURFACE_TYPE_NAMES = {
    GeomAbs_SurfaceType.GeomAbs_Plane: "plane",
    GeomAbs_SurfaceType.GeomAbs_Cylinder: "cylinder",
    GeomAbs_SurfaceType.GeomAbs_Cone: "cone",
    GeomAbs_SurfaceType.GeomAbs_Sphere: "sphere",
    GeomAbs_SurfaceType.GeomAbs_Torus: "torus",
    GeomAbs_SurfaceType.GeomAbs_BezierSurface: "bezier",
    GeomAbs_SurfaceType.GeomAbs_BSplineSurface: "bspline",
    GeomAbs_SurfaceType.GeomAbs_SurfaceOfRevolution: "revolution",
    GeomAbs_SurfaceType.GeomAbs_SurfaceOfExtrusion: "extrusion",
    GeomAbs_SurfaceType.GeomAbs_OffsetSurface: "offset",
    GeomAbs_SurfaceType.GeomAbs_OtherSurface: "other",
}


def surface_type(face) -> str:
    """Name of the geometric type of a face's surface (``"bspline"``, ``"plane"``, ...)."""
    return SURFACE_TYPE_NAMES.get(BRepAdaptor_Surface(face, True).GetType(), "other")


def bounding_box(shape, tight: bool = True):
    """Axis-aligned bounding box ``(xmin, ymin, zmin, xmax, ymax, zmax)`` of a shape.

    ``None`` when the box is void (a degenerate face with no extent OpenCascade can bound).
    """
    box = Bnd_Box()
    try:
        if tight:
            static(BRepBndLib, "AddOptimal")(shape, box, True, False)
        else:
            static(BRepBndLib, "Add")(shape, box)
        if box.IsVoid() and tight:
            static(BRepBndLib, "Add")(shape, box)
    except Exception:  # noqa: BLE001  (OCCT raises Standard_Failure on some degenerate faces)
        return None
    if box.IsVoid():
        return None
    return tuple(float(x) for x in box.Get())


_AREAS: dict = {}  # face -> area
_AREA_CACHE = 512


def face_area(face) -> float:
    """Area of a (trimmed) face (cached per face: the default face choice, ``Surface`` and
    ``list_faces`` ask for the same faces).

    OpenCascade's adaptive integration at 1e-9 (the default rule is ~0.3 % off on rational
    faces). It costs 12 s on a propeller blade of 526 x 13 poles: an untrimmed
    :class:`~pqcad.cad.surface.Surface` integrates in numpy instead
    (:func:`pqcad.geometry.bspline.patch_area`).
    """
    got = _AREAS.get(face)
    if got is not None:
        return got
    props = GProp_GProps()
    try:
        static(BRepGProp, "SurfaceProperties")(face, props, 1e-9)
    except Exception:  # noqa: BLE001  (OCCT fails on some degenerate faces: no area)
        return 0.0
    area = float(props.Mass())
    area = area if area == area else 0.0  # NaN on a degenerate face
    if len(_AREAS) >= _AREA_CACHE:
        _AREAS.pop(next(iter(_AREAS)))
    _AREAS[face] = area
    return area


def make_compound(shapes) -> TopoDS_Compound:
    """One compound of several shapes."""
    comp = TopoDS_Compound()
    builder = BRep_Builder()
    builder.MakeCompound(comp)
    for s in shapes:
        builder.Add(comp, s)
    return comp


def _occt_code(unit: str, path) -> str:
    code = OCCT_UNIT_CODE.get(canonical_unit(unit))
    if code is None:
        raise InputError(f"length unit {unit!r} cannot be written by OpenCascade "
                         f"(use one of {', '.join(OCCT_UNIT_CODE)})", path)
    return code


def write_step(path, shape, unit: str = "mm", protect=()) -> None:
    """Write a shape to STEP (AP214) in ``unit``, atomically (:func:`pqcad.io_util.atomic_file`)."""
    path = Path(path)
    code = _occt_code(unit, path)
    with atomic_file(path, protect, suffix=path.suffix or ".tmp") as tmp:
        try:
            writer = STEPControl_Writer()  # construct first: it resets the statics
            Interface_Static.SetCVal_s("xstep.cascade.unit", code)
            Interface_Static.SetCVal_s("write.step.unit", code)
            Interface_Static.SetCVal_s("write.step.schema", "AP214IS")
            writer.Transfer(shape, STEPControl_AsIs)
            status = writer.Write(str(tmp))
            if status != IFSelect_ReturnStatus.IFSelect_RetDone:
                raise InputError("the STEP writer failed", path)

            tmp.write_bytes(fixed_timestamp(tmp.read_bytes().decode("latin-1")).encode("latin-1"))
        finally:
            Interface_Static.SetCVal_s("xstep.cascade.unit", "MM")
            Interface_Static.SetCVal_s("write.step.unit", "MM")


def write_iges(path, shape, unit: str = "mm", protect=()) -> None:
    """Write a shape to IGES (faces as B-spline surfaces + trims) in ``unit``, atomically."""
    path = Path(path)
    code = _occt_code(unit, path)
    with atomic_file(path, protect, suffix=path.suffix or ".tmp") as tmp:
        writer = IGESControl_Writer(code, 0)
        # the writer scales from the model's cascade unit (mm per model unit), 1 by default
        gs = writer.Model().GlobalSection()
        gs.SetCascadeUnit(METRES_PER_UNIT[canonical_unit(unit)] * 1000.0)
        writer.Model().SetGlobalSection(gs)
        writer.AddShape(shape)
        writer.ComputeModel()
        if not writer.Write(str(tmp)):
            raise InputError("the IGES writer failed", path)
