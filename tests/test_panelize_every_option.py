"""Every ``pqcad panelize`` option reaches its step (issue 28): each changes the output it
should, against a default run of the same small job. (``panelize`` used to build the panels'
options without the parsed ``--density``, ``--sheet`` and ``--include-surface``: parsed, then
silently dropped.) Four real jobs on the bundled wave roof at 6 m panels: the defaults, the
fabrication options, the solver options and the layout options; each test reads its option's
evidence in the files (the schedule, panels.step, panels.ifc, flat.dxf, crude.obj,
report.json)."""
from __future__ import annotations

import json

import numpy as np
import pytest

from pqcad.cad.io import bounding_box, read_cad
from pqcad.mesh.io import read_obj
from conftest import FIX  # noqa: E402  (shared test paths)
from conftest import pqcad_run  # noqa: E402  (pqcad in this process)

pytestmark = pytest.mark.slow

ROOF = FIX / "wave_roof.step"
BASE = ["--panel-size", "6m", "--levels", "1", "--tolerance", "2%", "-q"]
RUNS = {
    "default": [],
    "fabrication": ["--thickness", "10mm", "--side", "in", "--edges", "mitre", "--gap", "20mm", "--density", "7850",
                    "--sheet", "8mx14m", "--include-surface", "--type-tolerance", "1m", "--members", "50x100mm"],
    "solver": ["--method", "dr", "--max-iter", "400", "--max-deviation", "30cm", "--split-quads", "0"],
    "layout": ["--layout", "grid", "--levels", "0", "--panel-size", "12m"],
}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Each job's folder and report, run once for the module."""
    root = tmp_path_factory.mktemp("options")
    out = {}
    for name, extra in RUNS.items():
        d = root / name
        r = pqcad_run("panelize", str(ROOF), "-o", str(d), *BASE, *extra)
        assert r.returncode in (0, 3), r.stderr
        out[name] = (d, json.loads((d / "report.json").read_text()))
    return out


def _schedule(d):
    return json.loads((d / "schedule.json").read_text())


def _step(d, rep):
    return d / rep["panels"]["file"]


def test_thickness_and_density_reach_the_panels(runs):
    (d0, _), (d1, _) = runs["default"], runs["fabrication"]
    s0, s1 = _schedule(d0), _schedule(d1)
    assert s0["thickness"] == pytest.approx(0.024) and s1["thickness"] == pytest.approx(0.010)
    p = s1["panels"][0]
    assert p["mass_kg"] == pytest.approx(7850 * p["volume"], rel=1e-6)
    assert s0["panels"][0]["mass_kg"] == pytest.approx(2500 * s0["panels"][0]["volume"], rel=1e-6)


def test_side_puts_the_solids_under_the_mesh(runs):
    """``--side in``: the solids lie under the planar mesh (the roof's normal is up), ``out``
    over it: the STEP's highest point is the mesh's plus the thickness, or the mesh's."""
    for name, t, above in (("default", 0.024, True), ("fabrication", 0.010, False)):
        d, rep = runs[name]
        V = read_obj(d / "planar.obj")[0] if (d / "planar.obj").exists() else read_obj(d / "planar.NOT-REACHED.obj")[0]
        lo, hi = _box(_step(d, rep))
        assert hi[2] == pytest.approx(V[:, 2].max() + (t if above else 0.0), abs=0.6 * t)


def _box(path):
    """The bounding box of every panel solid in a STEP, read back by OpenCascade."""
    box = np.asarray(bounding_box(read_cad(path).shape))
    return box[:3], box[3:]


def test_edges_gap_and_members_reach_the_ifc_and_schedule(runs):
    d0, d1 = runs["default"][0], runs["fabrication"][0]
    i0 = (d0 / "panels.ifc").read_text()
    i1 = (d1 / ("panels.ifc" if (d1 / "panels.ifc").exists() else "panels.NOT-REACHED.ifc")).read_text()
    assert "IFCEXTRUDEDAREASOLID" in i0 and "IFCFACETEDBREP" not in i0 and "IFCMEMBER(" not in i0
    assert "IFCFACETEDBREP" in i1 and "IFCMEMBER(" in i1  # mitred edges; a member along every edge
    a0 = sum(p["area"] for p in _schedule(d0)["panels"])
    a1 = sum(p["area"] for p in _schedule(d1)["panels"])
    assert a1 < a0 * 0.995  # a 20 mm joint takes a strip off every panel
    assert _schedule(d1)["gap"] == pytest.approx(0.02)


def test_type_tolerance_reaches_the_types(runs):
    t0 = {p["type"] for p in _schedule(runs["default"][0])["panels"]}
    t1 = {p["type"] for p in _schedule(runs["fabrication"][0])["panels"]}
    assert len(t1) < len(t0)  # panels within 1 m of each other are one type


def test_sheet_reaches_the_flat_patterns(runs):
    """``--sheet 8mx14m``: the DXF's sheet rectangles are 8 x 14 m (the default 3.21 x 6 m sheet
    is enlarged to the largest panel)."""
    import ezdxf

    for name, want in (("fabrication", (8.0, 14.0)), ("default", None)):
        doc = ezdxf.readfile(runs[name][0] / "flat.dxf")
        rects = [np.array(e.get_points("xy")) for e in doc.modelspace().query('LWPOLYLINE[layer=="SHEETS"]')]
        sizes = {tuple(np.round(np.ptp(P, axis=0), 6)) for P in rects}
        if want:
            assert sizes == {want}
        else:
            assert (8.0, 14.0) not in sizes


def test_include_surface_writes_the_design_surface_into_the_step(runs):
    t0 = _step(*runs["default"]).read_text(errors="replace")
    t1 = _step(*runs["fabrication"]).read_text(errors="replace")
    assert "B_SPLINE_SURFACE" not in t0 and "B_SPLINE_SURFACE" in t1


def test_solver_options_reach_step_4(runs):
    p0, p1 = runs["default"][1]["planarize"], runs["solver"][1]["planarize"]
    assert p0["method"] == "fast" and p1["method"] == "dr"
    assert p1["iterations"] <= 400
    assert p1["max_deviation"] == pytest.approx(0.30) and p0["max_deviation"] != pytest.approx(0.30)
    V, F = read_obj(runs["solver"][0] / ("planar.obj" if runs["solver"][1]["status"] == "ok"
                                         else "planar.NOT-REACHED.obj"))[:2]
    assert ((F >= 0).sum(axis=1) == 4).all()  # --split-quads 0: quads only


def test_layout_levels_and_panel_size_reach_step_2(runs):
    r0, (d2, r2) = runs["default"][1], runs["layout"]
    # auto compares its candidates after subdivision; --layout grid lays the grid alone
    assert "compared" in r0["crude"]["layout"] and "compared" not in r2["crude"]["layout"]
    assert r2["crude"]["layout"]["ran"].startswith("grid")
    Fc = read_obj(d2 / "crude.obj")[1]
    assert len(Fc) == r2["panels"]["count"]  # 0 levels: the crude cells are the panels
    assert r2["panels"]["count"] < r0["panels"]["count"] / 2  # 12 m panels, not 6 m
    assert r2["params"]["tolerance"]["value"] == pytest.approx(0.02)
