"""End to end: ``pqcad panelize`` on fixtures and a real public file, and its failures."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pqcad.cad.xcaf import read_named_step
from pqcad.mesh.io import read_obj
from pqcad.mesh.metrics import relative_planarity
from conftest import ROOT, FIX, REAL  # noqa: E402  (shared test paths)
from conftest import pqcad_run  # noqa: E402  (pqcad in this process)

OUTPUTS = ["lpc.step", "umbilics.json", "crude.obj", "subdivided.obj", "planar.obj", "panels.step",
           "schedule.csv", "flat.dxf", "report.json", "report.html", "lpc.png", "planarity_before.png",
           "planarity_after.png", "convergence.png", "planarity_hist.png"]


def panelize(*args):
    """``pqcad panelize ARGS -q`` in this process (:func:`conftest.pqcad_run`)."""
    return pqcad_run("panelize", *args, "-q")


def check_outputs(out: Path, tol: float, unit: str):
    for name in OUTPUTS:
        assert (out / name).exists() and (out / name).stat().st_size > 0, name
    rep = json.loads((out / "report.json").read_text())
    assert rep["status"] == "ok" and rep["params"]["unit"] == unit
    V, F = read_obj(out / "planar.obj")
    assert relative_planarity(V, F).max() <= tol * (1 + 1e-9)
    items, u = read_named_step(out / "panels.step")
    assert u == unit and len(items) == len(F) == rep["panels"]["count"]
    assert rep["panels"]["verified"]["ok"]
    assert all(it.name for it in items)
    return rep


@pytest.mark.slow
@pytest.mark.parametrize("name,panel,tol", [("wave_roof", "3m", 0.003), ("half_ellipsoid", "3m", 0.005)])
def test_panelize_fixture(tmp_path, name, panel, tol):
    out = tmp_path / "out"
    p = panelize(FIX / f"{name}.step", "-o", out, "--panel-size", panel, "--tolerance", f"{100 * tol}%")
    assert p.returncode == 0, p.stderr
    rep = check_outputs(out, tol, "m")
    # the fast solver keeps the mesh on the design surface: well below the panel size
    assert rep["planar"]["surface_distance"]["max"] < 0.01 * 3.0
    assert "panels verified" in p.stdout


@pytest.mark.slow
def test_panelize_real_wigley_hull(tmp_path):
    out = tmp_path / "wigley"
    # the grid layout's quads at the hull's keel/stem corners (a hyperbolic patch) reach rp
    # 0.5 % near the hull only by folding (the fast solver did so before the no-fold guard:
    # a corner sine of -0.17, an edge at 0.11 of its length, 7.9 mm off the hull); now it
    # keeps them convex and within 2.5 % of the panel size, and says the planarity was missed
    # (quads only: with 12 of 128 split into triangle pairs it reaches the target)
    p = panelize(REAL / "dealii_wigley.step", "-o", out, "--panel-size", "0.08m", "--tolerance", "0.5%",
                 "--thickness", "6mm", "--layout", "grid", "--split-quads", "0")
    assert p.returncode == 3, p.stderr
    rep = json.loads((out / "report.json").read_text())
    pl = rep["planarize"]
    assert rep["status"] == "tolerance not reached" and not pl["converged"]
    assert not pl["planarity_reached"] and pl["deviation_reached"] and "planarity not reached" in pl["reason"]
    assert pl["min_corner_sine"] > 0 and pl["min_edge_ratio"] >= 0.3
    assert rep["planar"]["surface_distance"]["max"] <= pl["max_deviation"] < 0.025 * 0.09
    assert (out / "planar.NOT-REACHED.obj").exists() and (out / "NOT-REACHED.txt").exists()
    # the thesis's DR reaches the target without folding too, but leaves the hull further
    # (without a deviation limit: by default DR stops where it leaves the 2.5 % of the panel)
    out_dr = tmp_path / "wigley-dr"
    p = panelize(REAL / "dealii_wigley.step", "-o", out_dr, "--panel-size", "0.08m", "--tolerance", "0.5%",
                 "--thickness", "6mm", "--method", "dr", "--layout", "grid", "--max-deviation", "1m")
    assert p.returncode == 0, p.stderr
    rep_dr = check_outputs(out_dr, 0.005, "m")
    assert rep_dr["planarize"]["min_corner_sine"] > 0
    assert rep["planar"]["surface_distance"]["max"] < rep_dr["planar"]["surface_distance"]["max"]
    # the default layout (whichever auto keeps: the outcome is asserted, not the route)
    # reaches the target, near the hull
    out_auto = tmp_path / "wigley-auto"
    p = panelize(REAL / "dealii_wigley.step", "-o", out_auto, "--panel-size", "0.08m", "--tolerance", "0.5%",
                 "--thickness", "6mm")
    assert p.returncode == 0, p.stderr
    rep_auto = check_outputs(out_auto, 0.005, "m")
    assert rep_auto["planar"]["surface_distance"]["max"] <= 0.05 * 0.08


def test_panelize_default_surface_runs_from_anywhere(tmp_path):
    """No surface given, run from a folder outside the project: the bundled wave roof is found
    (the smallest job, 6 m panels at one level: the panel size is not what is checked)."""
    out = tmp_path / "default"
    p = subprocess.run([sys.executable, "-m", "pqcad.cli", "panelize", "-o", str(out), "--panel-size", "6m",
                        "--levels", "1", "-q"], capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    rep = json.loads((out / "report.json").read_text())
    assert rep["params"]["surface"].endswith("wave_roof.step")


@pytest.mark.slow
def test_panelize_bad_inputs(tmp_path):
    """A file with no freeform face, an output folder that is a file: exit 2, one line; an
    unreachable tolerance with a tiny iteration cap: exit 3, the outputs marked NOT-REACHED
    (on the smallest roof job, 6 m panels at one level; 4 m before: the size is not what is
    checked)."""
    # a STEP with only a box: no usable face
    import cadquery as cq

    box = tmp_path / "box.step"
    cq.exporters.export(cq.Workplane().box(1, 2, 3), str(box))
    p = panelize(box, "-o", tmp_path / "o1")
    assert p.returncode == 2 and p.stderr.startswith("pqcad: ") and "freeform" in p.stderr
    assert "Traceback" not in p.stderr
    # the output folder is a file
    f = tmp_path / "afile"
    f.write_text("x")
    p = panelize(FIX / "wave_roof.step", "-o", f)
    assert p.returncode == 2 and "is a file" in p.stderr
    # an unreachable tolerance with a tiny iteration cap: exit 3, outputs marked
    out = tmp_path / "o3"
    p = panelize(FIX / "wave_roof.step", "-o", out, "--panel-size", "6m", "--levels", "1",
                 "--tolerance", "0.0001%", "--max-iter", "2")
    assert p.returncode == 3, p.stderr
    assert (out / "planar.NOT-REACHED.obj").exists() and (out / "NOT-REACHED.txt").exists()
    assert not (out / "planar.obj").exists()
    rep = json.loads((out / "report.json").read_text())
    assert rep["status"] == "tolerance not reached"


def test_python_api_chain(tmp_path):
    import pqcad
    from pqcad import api

    s = pqcad.load(FIX / "elliptic_paraboloid.step")
    crude = api.topology(s, panel_size=2.0, levels=1)
    mesh = api.subdivide(crude, s, levels=1)
    res = api.planarize(mesh, "0.2%", surface=s)
    assert res.converged and res.max_planarity <= 0.002
    P, info, check = api.write_panels(res, tmp_path / "p.step", "20mm", surface=s)
    assert check["ok"] and len(read_named_step(tmp_path / "p.step")[0]) == len(res.F)
    # a cadquery face can be passed straight in
    import cadquery as cq

    face = cq.importers.importStep(str(FIX / "hyperbolic_paraboloid.step")).faces().val()
    crude2 = api.topology(face, panel_size=2000.0, levels=1)  # cadquery imports STEP in mm
    assert len(crude2.F) > 4 and np.isfinite(crude2.V).all()


def test_translational_net_is_exactly_planar():
    from pqcad.cad import load_surface
    from pqcad.topology import translational_net

    s = load_surface(FIX / "half_ellipsoid.step")
    V, F, uv = translational_net(s, 3.0)
    assert len(F) > 50
    assert relative_planarity(V, F).max() < 1e-12  # parallelograms


def test_bottom_up_moulds_a_planar_net_onto_the_surface():
    """pqcad.pipeline.bottom_up on the half ellipsoid at 3 m (its own 8 rounds): the
    translation net starts exactly planar far from the surface; each round of attraction,
    smoothing and planarisation keeps every face within the 0.5 % asked and the distance to
    the surface falls below a twentieth of the start's."""
    from pqcad.cad import load_surface
    from pqcad.pipeline.bottom_up import bottom_up

    s = load_surface(FIX / "half_ellipsoid.step")
    V, F, hist = bottom_up(s, 3.0, 0.005, log=lambda *a: None)
    assert [h["round"] for h in hist] == list(range(9)) and hist[0]["max_rp"] < 1e-12
    assert all(h["max_rp"] <= 0.005 * (1 + 1e-9) for h in hist)
    assert hist[-1]["max_distance"] < 0.05 * hist[0]["max_distance"]
    assert relative_planarity(V, F).max() == pytest.approx(hist[-1]["max_rp"], rel=1e-12)
    d = s.closest_point(V).distance
    assert d.max() == pytest.approx(hist[-1]["max_distance"], rel=1e-6)


@pytest.mark.slow
def test_panelize_bottom_up_is_compared_with_top_down(tmp_path):
    out = tmp_path / "bu"
    # (not on a paraboloid: that is a translation surface, whose net lies on it from the start)
    p = panelize(FIX / "half_ellipsoid.step", "-o", out, "--panel-size", "3m", "--tolerance", "0.5%",
                 "--layout", "bottom-up")
    assert p.returncode == 0, p.stderr
    rep = json.loads((out / "report.json").read_text())
    bu = rep["bottom_up"]
    assert bu["rounds"][0]["max_rp"] < 1e-12  # it starts exactly planar
    # the attraction rounds mould it onto the surface: the distance falls by a large factor
    assert bu["rounds"][-1]["max_distance"] < 0.5 * bu["rounds"][0]["max_distance"]
    assert bu["final_max_rp"] <= 0.005 * (1 + 1e-9)
    assert "max_surface_distance" in bu["top_down"]
    assert "Bottom-up against top-down" in (out / "report.html").read_text()


@pytest.mark.slow
def test_panelize_lpc_layout_on_the_wave_roof(tmp_path):
    """The curvature-line layout all the way to verified panels (1.5 m panels)."""
    out = tmp_path / "lpc"
    p = panelize(FIX / "wave_roof.step", "-o", out, "--panel-size", "1.5m", "--tolerance", "0.5%", "--layout", "lpc")
    assert p.returncode == 0, p.stderr
    rep = check_outputs(out, 0.005, "m")
    assert rep["params"]["layout"] == "lpc"


@pytest.mark.slow
def test_pipeline_result_matches_its_report_and_prints_the_step_table(tmp_path, capsys):
    """The front door from Python: a typed result whose figures are the report's, every step
    timed with its peak memory (report.json timings_s), and the CLI prints the per-step table.
    (On the wave roof at 6 m panels, 80 of them: what is checked does not depend on the panel
    size; 3 m before.)"""
    from pqcad import cli, pipeline

    r = pipeline.panelize_files(FIX / "wave_roof.step", tmp_path / "a", panel_size="6m", tolerance="1%",
                                thickness="20mm")
    rep = json.loads((tmp_path / "a" / "report.json").read_text())
    assert isinstance(r, pipeline.PanelizeResult) and r.ok and r.status == rep["status"] == "ok"
    assert r.panels == rep["panels"]["count"] and r.unit == "m" and r.rejects == 0
    assert r.max_rp == pytest.approx(rep["planar"]["relative_planarity"]["max"])
    assert r.max_distance == pytest.approx(rep["planar"]["surface_distance"]["max"])
    steps = ("surface", "lpc", "topology", "subdivide", "planarize", "panels", "pictures")
    t = rep["timings_s"]
    assert all(t[s] >= 0 for s in steps) and sum(t[s] for s in steps) <= t["total"] + 1e-6
    assert set(t["peak_mb"]) == set(steps) and min(t["peak_mb"].values()) > 50  # OCP alone is ~350 MB
    assert "steps" not in rep and "peak_mb" not in json.dumps({k: v for k, v in rep.items() if k != "timings_s"})
    assert cli.main(["panelize", str(FIX / "wave_roof.step"), "-o", str(tmp_path / "b"), "--panel-size", "6m",
                     "--thickness", "20mm"]) == 0
    err = capsys.readouterr().err
    table = err[err.index("  step "):].splitlines()
    assert [ln.split()[0] for ln in table[1:len(steps) + 2]] == list(steps) + ["total"]
