"""Tests of pqcad.units (user-typed lengths, unit names) and of the length unit kept
through STEP/IGES writing and reading (pqcad.cad.write_step / write_iges / read_cad) with
real OpenCascade.

The file checks are made twice where it matters: through pqcad's reader, and on the raw
file text (the unit entity / IGES global section and the coordinates themselves), so that
a reader and a writer that are wrong in the same way cannot hide each other.
"""
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from pqcad.errors import InputError
from pqcad.units import METRES_PER_UNIT, OCCT_UNIT_CODE, canonical_unit, parse_length, parse_tolerance, scale
from conftest import ROOT, FIX  # noqa: E402  (shared test paths)
FIXTURES = FIX



# ----------------------------------------------------------------------------- lengths
@pytest.mark.parametrize("text, unit, expected", [
    ("24mm", "m", 0.024),
    ("1.5 m", "mm", 1500.0),
    ("2ft", "m", 0.6096),
    ("0.3", "m", 0.3),          # a bare number is in the model unit
    ("0.3", "mm", 0.3),
    ("-5cm", "m", -0.05),
    ("-5cm", "mm", -50.0),
    ("1e3mm", "m", 1.0),
    ("1e3mm", "mm", 1000.0),
    ("  12 in ", "mm", 304.8),
    ("3 FT", "in", 36.0),
    (".5m", "cm", 50.0),
    ("+2.5E-1 km", "m", 250.0),
    ("10 metres", "mm", 10000.0),
])
def test_parse_length(text, unit, expected):
    assert parse_length(text, unit) == pytest.approx(expected, rel=1e-12)


def test_parse_length_number_passes_through():
    assert parse_length(0.25, "mm") == 0.25
    assert parse_length(3, "m") == 3.0 and isinstance(parse_length(3, "m"), float)


@pytest.mark.parametrize("text, unit, expected", [
    ("1%", "m", ("relative", 0.01)),
    ("0.5 %", "mm", ("relative", 0.005)),
    ("2mm", "m", ("absolute", 0.002)),
    ("2mm", "mm", ("absolute", 2.0)),
    ("0.004", "m", ("absolute", 0.004)),
])
def test_parse_tolerance(text, unit, expected):
    kind, value = parse_tolerance(text, unit)
    assert kind == expected[0]
    assert value == pytest.approx(expected[1], rel=1e-12)


def _assert_one_line(exc, *words):
    msg = str(exc.value)
    assert "\n" not in msg and msg.strip() == msg and msg
    for w in words:
        assert w in msg, f"{w!r} not in {msg!r}"
    return msg


@pytest.mark.parametrize("text", ["abc", "12 parsecs", "%", "", "1.2.3mm", "5 m m", "nan", "mm"])
def test_parse_length_errors(text):
    with pytest.raises(InputError) as exc:
        parse_length(text, "m", what="panel size")
    msg = _assert_one_line(exc, "panel size", repr(text))
    if text == "12 parsecs":
        assert "unknown unit 'parsecs'" in msg


@pytest.mark.parametrize("text", ["abc", "12 parsecs", "%", "x%", "1%%"])
def test_parse_tolerance_errors(text):
    with pytest.raises(InputError) as exc:
        parse_tolerance(text, "m")
    _assert_one_line(exc, "tolerance", repr(text))


@pytest.mark.parametrize("name, short", [
    ("METRE", "m"), ("millimetre", "mm"), ("Foot", "ft"), ("INCH", "in"),
    ("meters", "m"), ("MM", "mm"), ("feet", "ft"), ("in.", "in"), ("  Kilometre ", "km"),
])
def test_canonical_unit(name, short):
    assert canonical_unit(name) == short


@pytest.mark.parametrize("name", ["parsec", "", "metre2", "furlong"])
def test_canonical_unit_unknown(name):
    with pytest.raises(InputError) as exc:
        canonical_unit(name)
    _assert_one_line(exc, repr(name))


def test_scale_and_tables():
    assert scale("in", "mm") == pytest.approx(25.4, rel=1e-15)
    assert scale("ft", "in") == pytest.approx(12.0, rel=1e-15)
    assert scale("m", "m") == 1.0
    assert scale("km", "mm") * scale("mm", "km") == pytest.approx(1.0, rel=1e-15)
    # every unit OpenCascade can keep is a unit pqcad knows
    assert set(OCCT_UNIT_CODE) <= set(METRES_PER_UNIT)


# ----------------------------------------------------------------------------- STEP / IGES
@pytest.fixture(scope="module")
def roof_face():
    """The wave roof (120 m x 24 m in metres) as an untrimmed B-spline face."""
    from pqcad.geometry import analytic
    from pqcad.cad import make

    return make.bspline_face(analytic.WAVE_ROOF.bspline())


def _read(path):
    """(unit, x length, y length) of a file read back by pqcad."""
    from pqcad.cad import bounding_box, read_cad

    cad = read_cad(path)
    bb = bounding_box(cad.shape)
    assert len(cad.faces) == 1
    return cad.unit, bb[3] - bb[0], bb[4] - bb[1]


def _step_raw(path):
    """Declared length unit entity and the largest x of any CARTESIAN_POINT in the file."""
    text = Path(path).read_text()
    unit = re.search(r"LENGTH_UNIT\(\)[^;]*;", text).group(0)
    xs = [float(m.group(1)) for m in re.finditer(r"CARTESIAN_POINT\('[^']*',\(\s*([-+0-9.Ee]+)\s*,", text)]
    assert len(xs) > 900  # 61 x 15 poles
    return unit, max(xs), min(xs)


def _iges_raw(path):
    """Unit flag and unit name of the IGES global section (parameters 14 and 15)."""
    lines = Path(path).read_text().splitlines()
    g = "".join(line[:72] for line in lines if line[72:73] == "G")
    return g


def _no_temp_files(folder, expected):
    names = sorted(os.listdir(folder))
    assert names == sorted(expected), f"unexpected files in {folder}: {names}"


def test_step_unit_round_trip(tmp_path, roof_face):
    from pqcad.cad import write_step

    m_path, mm_path, ft_path = tmp_path / "roof_m.step", tmp_path / "roof_mm.step", tmp_path / "roof_ft.step"
    write_step(m_path, roof_face, "m")
    unit, lx, ly = _read(m_path)
    assert unit == "m"
    assert lx == pytest.approx(120.0, rel=1e-6) and ly == pytest.approx(24.0, rel=1e-6)  # not 120000

    # the same coordinates declared as millimetres: the numbers stay, the unit changes
    write_step(mm_path, roof_face, "mm")
    unit, lx, _ = _read(mm_path)
    assert unit == "mm" and lx == pytest.approx(120.0, rel=1e-6)

    # the metres file again, in the same process: still metres (OCCT's unit statics trap)
    unit, lx, _ = _read(m_path)
    assert unit == "m" and lx == pytest.approx(120.0, rel=1e-6)

    write_step(ft_path, roof_face, "ft")  # a conversion-based unit in STEP
    unit, lx, _ = _read(ft_path)
    assert unit == "ft" and lx == pytest.approx(120.0, rel=1e-6)
    unit, lx, _ = _read(m_path)
    assert unit == "m" and lx == pytest.approx(120.0, rel=1e-6)

    # the raw files: declared unit entity, and the coordinates written as given
    u, xmax, xmin = _step_raw(m_path)
    assert "SI_UNIT($,.METRE.)" in u.replace(" ", "")
    assert xmax == pytest.approx(120.0, rel=1e-12) and xmin == pytest.approx(0.0, abs=1e-9)
    u, xmax, _ = _step_raw(mm_path)
    assert "SI_UNIT(.MILLI.,.METRE.)" in u.replace(" ", "")
    assert xmax == pytest.approx(120.0, rel=1e-12)
    _, xmax, _ = _step_raw(ft_path)
    assert xmax == pytest.approx(120.0, rel=1e-12)
    assert re.search(r"CONVERSION_BASED_UNIT\('FOOT'", Path(ft_path).read_text(), re.I)

    _no_temp_files(tmp_path, ["roof_m.step", "roof_mm.step", "roof_ft.step"])


def test_iges_unit_round_trip(tmp_path, roof_face):
    from pqcad.cad import write_iges

    m_path, mm_path, ft_path = tmp_path / "roof_m.iges", tmp_path / "roof_mm.iges", tmp_path / "roof_ft.igs"
    write_iges(m_path, roof_face, "m")
    unit, lx, ly = _read(m_path)
    assert unit == "m"
    assert lx == pytest.approx(120.0, rel=1e-6) and ly == pytest.approx(24.0, rel=1e-6)

    write_iges(mm_path, roof_face, "mm")
    unit, lx, _ = _read(mm_path)
    assert unit == "mm" and lx == pytest.approx(120.0, rel=1e-6)

    unit, lx, _ = _read(m_path)
    assert unit == "m" and lx == pytest.approx(120.0, rel=1e-6)

    write_iges(ft_path, roof_face, "ft")
    unit, lx, _ = _read(ft_path)
    assert unit == "ft" and lx == pytest.approx(120.0, rel=1e-6)
    unit, lx, _ = _read(m_path)
    assert unit == "m" and lx == pytest.approx(120.0, rel=1e-6)

    # global section: unit flag 6 = metre, 2 = millimetre, 4 = foot (IGES 5.3)
    assert ",6,1HM," in _iges_raw(m_path)
    assert ",2,2HMM," in _iges_raw(mm_path)
    assert ",4,2HFT," in _iges_raw(ft_path)
    # parameter 20 (maximum coordinate) is 120 in every unit: coordinates are not scaled
    for p in (m_path, mm_path, ft_path):
        assert re.search(r",120\.,", _iges_raw(p)), _iges_raw(p)

    _no_temp_files(tmp_path, ["roof_m.iges", "roof_mm.iges", "roof_ft.igs"])


def test_fresh_process_first_reads_keep_file_units(tmp_path):
    """The first STEP/IGES reader built in a process resets OpenCascade's unit statics: the
    very first read_cad of a process (here: before any writer) must still be in the file's
    unit, and so must the reads after it."""
    script = """
import sys
from pqcad.cad import bounding_box, read_cad
for p in sys.argv[1:]:
    c = read_cad(p)
    b = bounding_box(c.shape)
    print(c.unit, repr(b[3] - b[0]))
"""
    files = [FIXTURES / "wave_roof.step", FIXTURES / "torus_patch.step", FIXTURES / "wave_roof.step",
             FIXTURES / "wave_roof.iges", FIXTURES / "torus_patch.iges", FIXTURES / "wave_roof.iges"]
    env = {k: v for k, v in os.environ.items() if k != "PQCAD_DEBUG"}
    p = subprocess.run([sys.executable, "-c", script, *map(str, files)], capture_output=True,
                       text=True, env=env, timeout=120, cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    rows = [line.split() for line in p.stdout.splitlines()]
    assert [r[0] for r in rows] == ["m", "mm", "m"] * 2, p.stdout
    lengths = [float(r[1]) for r in rows]
    assert lengths[0] == pytest.approx(120.0, rel=1e-6) and lengths[2] == pytest.approx(120.0, rel=1e-6)
    assert lengths[3] == pytest.approx(120.0, rel=1e-6) and lengths[5] == pytest.approx(120.0, rel=1e-6)
    # torus patch: ring radius R + r = 11000 mm, ring angle 0..90 deg -> x from 0 to 11000
    assert lengths[1] == pytest.approx(11000.0, rel=1e-6) and lengths[4] == pytest.approx(11000.0, rel=1e-6)


@pytest.mark.parametrize("fmt", ["step", "iges"])
def test_writer_refuses_to_overwrite_protected_input(tmp_path, roof_face, fmt):
    from pqcad.cad import write_iges, write_step

    write = write_step if fmt == "step" else write_iges
    src = tmp_path / f"input.{fmt}"
    write(src, roof_face, "m")
    before = src.read_bytes()
    with pytest.raises(InputError) as exc:
        write(src, roof_face, "mm", protect=[src])
    msg = _assert_one_line(exc, str(src))
    assert "overwrite" in msg
    # the same file spelled differently (relative path, "." in it, a symlink) is still protected
    link = tmp_path / f"link.{fmt}"
    link.symlink_to(src.name)
    for target, prot in ((tmp_path / "." / src.name, os.path.relpath(src)), (src, link), (link, src)):
        with pytest.raises(InputError):
            write(target, roof_face, "mm", protect=[None, prot])
    assert src.read_bytes() == before and link.is_symlink()
    link.unlink()
    _no_temp_files(tmp_path, [src.name])
    # protecting another file does not block the write
    out = tmp_path / f"output.{fmt}"
    write(out, roof_face, "mm", protect=[src, None])
    assert out.stat().st_size > 0 and src.read_bytes() == before
    _no_temp_files(tmp_path, [src.name, out.name])


def test_writer_missing_output_folder(tmp_path, roof_face):
    from pqcad.cad import write_step

    with pytest.raises(InputError) as exc:
        write_step(tmp_path / "no" / "such" / "roof.step", roof_face, "m")
    _assert_one_line(exc, "does not exist")
    _no_temp_files(tmp_path, [])


@pytest.mark.parametrize("unit", ["dm", "yd"])
def test_writer_unit_opencascade_cannot_keep(tmp_path, roof_face, unit):
    from pqcad.cad import write_step

    with pytest.raises(InputError):
        write_step(tmp_path / "roof.step", roof_face, unit)
    _no_temp_files(tmp_path, [])
