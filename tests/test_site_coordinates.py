"""Scale-free geometry (issue 31, case 11): the default job on the wave roof moved to site
coordinates (1e6 m out, a georeferenced model) and scaled by 1e-3 and 1e3 gives the same
panel count, status and relative metrics as the original, and its STEP and IFC verify."""
from __future__ import annotations

import json

import pytest
from OCP.BRepBuilderAPI import BRepBuilderAPI_Transform
from OCP.gp import gp_Pnt, gp_Trsf, gp_Vec

from conftest import FIX
from pqcad import cli
from pqcad.cad.io import read_cad, write_step


def _moved(tmp_path, name, shift=(0.0, 0.0, 0.0), scale=1.0):
    t = gp_Trsf()
    if scale != 1.0:
        t.SetScale(gp_Pnt(0, 0, 0), scale)
    m = gp_Trsf()
    m.SetTranslation(gp_Vec(*shift))
    shape = BRepBuilderAPI_Transform(read_cad(FIX / "wave_roof.step").shape, m.Multiplied(t), True).Shape()
    path = tmp_path / f"{name}.step"
    write_step(path, shape, "m")
    return path


PANEL = 3.0  # m: 320 panels, the same checks at a quarter of the default job's time


def _job(tmp_path, src, name, k=1.0):
    out = tmp_path / name
    code = cli.main(["panelize", str(src), "-o", str(out), "-q", "--panel-size", repr(PANEL * k),
                     "--thickness", repr(0.024 * k), "--force"])
    rep = json.loads((out / "report.json").read_text())
    return code, rep


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The roof as it is (one job for the three cases)."""
    return _job(tmp_path_factory.mktemp("ref"), FIX / "wave_roof.step", "ref")


@pytest.mark.slow
@pytest.mark.parametrize("case", ["site", "small", "large"])
def test_moved_and_scaled_roofs_give_the_same_panels(tmp_path, case, reference):
    shift, k = {"site": ((1e6, 1e6, 0.0), 1.0), "small": ((0.0, 0.0, 0.0), 1e-3), "large": ((0.0, 0.0, 0.0), 1e3)}[case]
    code0, ref = reference
    code, rep = _job(tmp_path, _moved(tmp_path, case, shift, k), case, k)
    assert code == code0 == 0 and rep["status"] == ref["status"]
    assert rep["panels"]["count"] == ref["panels"]["count"]
    assert rep["panels"]["verified"]["ok"] and rep["panels"]["verified"]["ifc"]["plates"] == rep["panels"]["count"]
    a, b = ref["planar"]["relative_planarity"], rep["planar"]["relative_planarity"]
    assert b["max"] == pytest.approx(a["max"], rel=1e-3) and b["mean"] == pytest.approx(a["mean"], rel=1e-3)
    assert rep["planar"]["surface_distance"]["max"] <= 0.025 * PANEL * k
