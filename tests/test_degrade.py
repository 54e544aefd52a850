"""Issue 11, items 3-7: degrade instead of abort, refusals before work, degenerate faces, OBJ units.

Real files, real OpenCascade: every panel file written is read back and its solids checked
with ``BRepCheck_Analyzer``; rejected faces are compared with the bad faces built here.
"""
from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
import warnings
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from OCP.BRepCheck import BRepCheck_Analyzer
from OCP.BRepGProp import BRepGProp
from OCP.GProp import GProp_GProps
from OCP.TopAbs import TopAbs_SOLID

from pqcad import api, cli
from pqcad.cad.xcaf import read_named_step
from pqcad.mesh.io import read_obj, write_obj
from pqcad.mesh.metrics import relative_planarity
from conftest import ROOT, FIX, REAL  # noqa: E402  (shared test paths)

WAVE = FIX / "wave_roof.step"


def run(*args, cwd=ROOT, timeout=300):
    env = {k: v for k, v in os.environ.items() if k != "PQCAD_DEBUG"}
    return subprocess.run([sys.executable, "-m", "pqcad.cli", *map(str, args)], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=timeout)


def main(capfd, *args):
    """``pqcad.cli.main(ARGS)`` in this process (no interpreter start, no second OCP import)."""
    os.environ.pop("PQCAD_DEBUG", None)
    code = cli.main([str(a) for a in args])
    out, err = capfd.readouterr()
    return SimpleNamespace(returncode=code, stdout=out, stderr=err)


def one_line(p):
    """The stderr of a refused command: exactly one ``pqcad:`` line, no traceback, no warning."""
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("pqcad: "), p.stderr
    assert "Traceback" not in p.stderr and "Warning" not in p.stderr
    return lines[0]


# ----------------------------------------------------------------------------- a mesh with bad faces
def bad_mesh():
    """A planar 5 x 4 grid (1 m squares, z = 0) with a bow-tie face (19) and a degenerate face (0).

    Returns V, F and the expected rejects {face: (centre, reason)}.
    """
    nx, ny = 5, 4
    X, Y = np.meshgrid(np.arange(nx + 1.0), np.arange(ny + 1.0), indexing="ij")
    V = np.column_stack([X.ravel(), Y.ravel(), np.zeros(X.size)])

    def idx(i, j):
        return i * (ny + 1) + j

    F = np.array([[idx(i, j), idx(i + 1, j), idx(i + 1, j + 1), idx(i, j + 1)]
                  for i in range(nx) for j in range(ny)])
    V[idx(nx, ny)] = [nx - 0.7, ny - 1.5, 0.0]  # the last face's far corner pulled across: a bow-tie
    V[idx(0, 0)] = V[idx(1, 0)]                 # face 0 gets a zero-length edge: degenerate
    expect = {0: (V[F[0]].mean(axis=0), "degenerate"), 19: (V[F[19]].mean(axis=0), "self-intersecting")}
    return V, F, expect


def check_solids(path, names, thickness, areas):
    """Every item of the STEP file: a valid solid with the expected name and volume."""
    items, unit = read_named_step(path)
    assert unit == "m" and [it.name for it in items] == names
    for it, a in zip(items, areas):
        assert it.shape.ShapeType() == TopAbs_SOLID and BRepCheck_Analyzer(it.shape).IsValid()
        props = GProp_GProps()
        BRepGProp.VolumeProperties_s(it.shape, props)
        assert props.Mass() == pytest.approx(a * thickness, rel=1e-9)


def check_rejects_obj(path, expect):
    Vr, Fr, unit = read_obj(path, with_unit=True)
    assert unit == "m" and len(Fr) == len(expect)
    centres = np.array([Vr[f[f >= 0]].mean(axis=0) for f in Fr])
    np.testing.assert_allclose(centres, [expect[k][0] for k in sorted(expect)], atol=1e-12)
    text = Path(path).read_text()
    for k, (_, why) in expect.items():
        assert f"# face {k}: {why}" in text


def test_panels_cli_writes_valid_panels_and_rejects(tmp_path):
    V, F, expect = bad_mesh()
    write_obj(tmp_path / "bad.obj", V, F, unit="m")
    p = run("panels", "bad.obj", "--thickness", "10mm", "-o", "p.step", "--schedule", "p.csv", "--json", "p.json",
            cwd=tmp_path)
    assert p.returncode == 3, p.stderr
    line = one_line(p)
    assert "2 of 20 faces rejected (degenerate: 1, self-intersecting: 1): p.rejects.obj" in line
    good = [f for f in range(20) if f not in expect]
    areas = np.ones(len(good))  # the untouched faces are unit squares, except the bow-tie's neighbours
    for i, f in enumerate(good):  # exact polygon area of each accepted face (shoelace, z = 0)
        x, y = V[F[f], 0], V[F[f], 1]
        areas[i] = 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
    check_solids(tmp_path / "p.step", [f"P-{i + 1:04d}" for i in range(18)], 0.01, areas)
    check_rejects_obj(tmp_path / "p.rejects.obj", expect)
    js = json.loads((tmp_path / "p.json").read_text())
    assert [r["face"] for r in js["panels"]] == good and js["totals"]["rejected"] == 2
    assert {r["face"]: r["reason"] for r in js["rejects"]} == {k: v[1] for k, v in expect.items()}
    rows = list(csv.reader((tmp_path / "p.csv").read_text().splitlines()))
    head = rows.index(["rejected_face", "centre_x_m", "centre_y_m", "centre_z_m", "reason"])
    got = {int(r[0]): (np.array(r[1:4], float), r[4]) for r in rows[head + 1:]}
    assert set(got) == set(expect)
    for k, (c, why) in expect.items():
        np.testing.assert_allclose(got[k][0], c, atol=1e-12)
        assert got[k][1] == why


def test_panels_api_rejects(tmp_path):
    V, F, expect = bad_mesh()
    P, info, check = api.write_panels((V, F), tmp_path / "api.step", "10mm", unit="m", schedule=tmp_path / "s.csv")
    assert P.count == 18 and check["ok"]
    assert [r["face"] for r in P.rejects] == [0, 19] and [r["reason"] for r in P.rejects] == ["degenerate",
                                                                                            "self-intersecting"]
    assert list(P.face_index) == [f for f in range(20) if f not in expect]
    assert Path(P.rejects_file) == tmp_path / "api.rejects.obj"
    check_rejects_obj(P.rejects_file, expect)
    items, _ = read_named_step(tmp_path / "api.step")
    assert len(items) == 18 and all(BRepCheck_Analyzer(it.shape).IsValid() for it in items)


def test_panels_all_faces_bad_is_input_error(tmp_path, capfd, monkeypatch):
    monkeypatch.chdir(tmp_path)
    V = np.array([[0, 0, 0], [1, 1, 0], [1, 0, 0], [0, 1, 0.0]])  # one bow-tie, nothing else
    write_obj(tmp_path / "bow.obj", V, [[0, 1, 2, 3]], unit="m")
    p = main(capfd, "panels", "bow.obj", "--thickness", "10mm", "-o", "p.step")
    assert p.returncode == 2 and "no face can become a panel" in one_line(p)
    assert not (tmp_path / "p.step").exists()


@pytest.mark.slow
@pytest.mark.xdist_group("wigley-1-30")  # one worker runs both users of the job, one after the other
def test_panelize_real_hull_degrades(shared_panelize):
    """The Wigley hull at 1/30 of its size, every other default: the job reaches 1 % (exit 0),
    every face a valid panel solid, none rejected, no rejects file. (Rejects themselves, the
    degraded end, are the bad mesh's above: the hull gives none.)

    The job is tests/test_layout.py's Wigley run, run once a session (``shared_panelize``):
    the hull's IGES copy (the same points as the STEP file's, fixtures/real/README.md), at
    exactly 1/30 (0.08408 m; 0.0841 m before) with the default 1 % given by name. The file's
    format does not matter to what is asserted here (tests/test_workflow.py runs the STEP file
    end to end)."""
    from pqcad.cad import load_surface

    path = REAL / "dealii_wigley.iges"
    panel = load_surface(path).size / 30.0
    p = shared_panelize(path, "--panel-size", repr(panel), "--tolerance", "1%", "-q", timeout=300)
    out = p.out
    assert p.returncode == 0, p.stderr
    rep = json.loads((out / "report.json").read_text())
    rj = rep["rejects"]
    assert rep["status"] == "ok" and rep["planarize"]["converged"] and rj["count"] == 0
    assert not (out / "rejects.obj").exists() and not (out / "NOT-REACHED.txt").exists()
    items, unit = read_named_step(out / "panels.step")
    assert len(items) == rep["panels"]["count"] == rep["panels"]["faces"]
    assert all(BRepCheck_Analyzer(it.shape).IsValid() for it in items)
    V, F = read_obj(out / "planar.obj")
    assert len(F) == len(items) and relative_planarity(V, F).max() <= 0.01 * (1 + 1e-9)


# ----------------------------------------------------------------------------- refusals before work
@pytest.mark.parametrize("args,words", [
    (("--panel-size", "1mm"), ["job out of proportion", "about 3.03e+09 panels", "200,000", "--force"]),
    (("--levels", "12"), ["job out of proportion", "faces after subdivision", "--force"]),
    (("--tolerance", "30%"), ["above 20%"]),
    (("--panel-size", "500m"), ["larger than the surface"]),
])
def test_panelize_refused_within_seconds(tmp_path, capfd, args, words):
    out = tmp_path / "out"
    p = main(capfd, "panelize", "-o", out, *args, "-q")
    assert p.returncode == 2, p.stderr
    line = one_line(p)
    for w in words:
        assert w in line, line
    assert not out.exists()


def test_job_estimate_against_the_surface_area():
    """1 mm panels on the wave roof: area / panel^2 panels (area from OpenCascade, checked here
    against a fine triangulation of sampled surface points)."""
    from pqcad.cad import load_surface
    from pqcad.pipeline.guards import check_proportions, estimate_job

    s = load_surface(WAVE)
    u0, u1, v0, v1 = s.bounds
    U, W = np.meshgrid(np.linspace(u0, u1, 301), np.linspace(v0, v1, 301), indexing="ij")
    P = s.points(np.column_stack([U.ravel(), W.ravel()])).reshape(301, 301, 3)
    a = 0.5 * np.linalg.norm(np.cross(P[1:, :-1] - P[:-1, :-1], P[:-1, 1:] - P[:-1, :-1]), axis=-1).sum() \
        + 0.5 * np.linalg.norm(np.cross(P[1:, :-1] - P[1:, 1:], P[:-1, 1:] - P[1:, 1:]), axis=-1).sum()
    est = estimate_job(s, 1e-3, 2)
    assert est["area"] == pytest.approx(a, rel=1e-3)
    assert est["panels"] == pytest.approx(a / 1e-6, rel=1e-3)
    assert est["faces"] == pytest.approx(est["panels"], rel=0.05)  # the grid covers the untrimmed roof
    assert estimate_job(s, 1.5, 12)["faces"] == 4.0 ** 12  # one crude face, 12 levels
    # a thickness above the panel size is a warning, not a refusal
    assert "larger than a panel" in check_proportions(s, 1.5, 2.0, "relative", 0.01)[0]
    assert check_proportions(s, 1.5, 0.024, "relative", 0.01) == []


def test_subdivide_levels_12_refused(tmp_path, capfd, monkeypatch):
    monkeypatch.chdir(tmp_path)
    V, F, _ = bad_mesh()
    write_obj(tmp_path / "c.obj", V, F, unit="m")
    p = main(capfd, "subdivide", "c.obj", "--levels", "12", "-o", "s.obj")
    assert p.returncode == 2
    line = one_line(p)
    assert "20 faces x 4^12 levels" in line and f"{20 * 4 ** 12:.3g}" in line and "--force" in line
    assert not (tmp_path / "s.obj").exists()


def roof_grid(n=12):
    """A quad grid on the wave roof (vertices on the surface) and its mean edge."""
    from pqcad.cad import load_surface

    s = load_surface(WAVE)
    u0, u1, v0, v1 = s.bounds
    U, W = np.meshgrid(np.linspace(u0, u1, n + 1), np.linspace(v0, v1, n + 1), indexing="ij")
    V = s.points(np.column_stack([U.ravel(), W.ravel()]))
    F = np.array([[i * (n + 1) + j, (i + 1) * (n + 1) + j, (i + 1) * (n + 1) + j + 1, i * (n + 1) + j + 1]
                  for i in range(n) for j in range(n)])
    return V, F


def test_mesh_off_the_surface_refused(tmp_path, capfd, monkeypatch):
    monkeypatch.chdir(tmp_path)
    V, F = roof_grid()
    write_obj(tmp_path / "on.obj", V, F, unit="m")
    write_obj(tmp_path / "off.obj", V + [0, 0, 100.0], F, unit="m")
    p = main(capfd, "planarize", "off.obj", "--surface", WAVE, "--tolerance", "1%", "-o", "p.obj")
    assert p.returncode == 2
    line = one_line(p)
    assert "off.obj" in line and "lies up to 100" in line and "10%" in line
    p = main(capfd, "subdivide", "off.obj", "--surface", WAVE, "--levels", "1", "-o", "s.obj")
    assert p.returncode == 2 and "lies up to 100" in one_line(p)
    assert not (tmp_path / "p.obj").exists() and not (tmp_path / "s.obj").exists()
    p = main(capfd, "subdivide", "on.obj", "--surface", WAVE, "--levels", "1", "-o", "s.obj")
    assert p.returncode == 0, p.stderr
    assert read_obj(tmp_path / "s.obj", with_unit=True)[2] == "m"


@pytest.mark.parametrize("ext", ["step", "iges"])
def test_truncated_file_refused(tmp_path, capfd, ext):
    data = (FIX / f"wave_roof.{ext}").read_bytes()
    half = tmp_path / f"half.{ext}"
    half.write_bytes(data[: len(data) // 2])
    p = main(capfd, "info", half)
    assert p.returncode == 2
    line = one_line(p)
    assert str(half) in line and "truncated" in line
    p = main(capfd, "panelize", half, "-o", tmp_path / "out", "-q")
    assert p.returncode == 2 and "truncated" in one_line(p)
    assert not (tmp_path / "out").exists()
    if ext == "iges":  # a terminate line that announces more records than the file holds
        lines = data.decode().splitlines(keepends=True)
        body = [ln for ln in lines if len(ln) > 72 and ln[72] in "SGD"] + \
               [ln for ln in lines if len(ln) > 72 and ln[72] == "P"][:10] + [lines[-1]]
        cut = tmp_path / "cut.iges"
        cut.write_text("".join(body))
        p = main(capfd, "info", cut)
        assert p.returncode == 2 and "announces" in one_line(p)


# ----------------------------------------------------------------------------- degenerate faces
def degenerate_step(path):
    """A STEP with a wavy face, a face collapsed to a line (all poles of a row coincide) and a wavy one."""
    from pqcad.geometry.bspline import BSplineSurfaceData
    from pqcad.cad.io import make_compound, write_step
    from pqcad.cad.make import bspline_face

    kn = np.array([0, 0, 0, 0, 1, 1, 1, 1.0])
    U, W = np.meshgrid(np.linspace(0, 10, 4), np.linspace(0, 10, 4), indexing="ij")
    good = np.stack([U, W, 0.5 * np.sin(U / 3) * np.cos(W / 3)], -1)
    line = np.stack([U, 0 * W + 20.0, 0 * W], -1)  # zero area: the face is a segment
    faces = [bspline_face(BSplineSurfaceData(3, 3, kn, kn, P)) for P in (good, line)]
    write_step(path, make_compound(faces), unit="m")


def test_info_and_step1_survive_degenerate_faces(tmp_path, capfd, monkeypatch):
    degenerate_step(tmp_path / "deg.step")
    p = run("info", "deg.step", "--curvature", cwd=tmp_path, timeout=60)
    assert p.returncode == 0, p.stderr
    assert "Warning" not in p.stderr and "Traceback" not in p.stderr
    assert "face 1 is degenerate: zero area" in p.stdout
    monkeypatch.chdir(tmp_path)
    p = main(capfd, "info", "deg.step", "--json")
    info = json.loads(p.stdout)
    assert info["faces"][1]["area"] == pytest.approx(0.0, abs=1e-9) and "degenerate" in info["faces"][1]["error"]
    assert info["faces"][0]["area"] == pytest.approx(100.0, rel=0.01)
    p = main(capfd, "lpc", "deg.step", "--seed-grid", "3", "-q")  # step 1 on the default face 0
    assert p.returncode == 0, p.stderr
    from pqcad.cad import load_surface
    from pqcad.sketch.umbilics import find

    s = load_surface(tmp_path / "deg.step")
    assert s.name.endswith("face 0")
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # the kernel side: no numpy warning at all
        s.normals(np.array([[0.5, 0.5]]))
        find(s)
    p = main(capfd, "panelize", "deg.step", "--face", "1", "-o", "out", "-q")
    assert p.returncode == 2 and "face 1 is degenerate" in one_line(p)


# ----------------------------------------------------------------------------- OBJ units
def test_obj_unit_round_trip_and_conversion(tmp_path, capfd, monkeypatch):
    monkeypatch.chdir(tmp_path)
    V, F = roof_grid(6)
    write_obj(tmp_path / "mm.obj", V * 1000.0, F, unit="millimetre", header=["a roof grid", "in mm"])
    text = (tmp_path / "mm.obj").read_text().splitlines()
    assert text[:3] == ["# unit: mm", "# a roof grid", "# in mm"]
    V2, F2, u = read_obj(tmp_path / "mm.obj", with_unit=True)
    assert u == "mm" and np.array_equal(V2, V * 1000.0) and np.array_equal(F2, F)
    assert read_obj(tmp_path / "mm.obj")[0].shape == V.shape  # the two-value form is unchanged
    write_obj(tmp_path / "none.obj", V, F)
    assert read_obj(tmp_path / "none.obj", with_unit=True)[2] is None
    # a mm mesh on a metre surface: converted (and said), so it lies on the surface
    p = main(capfd, "check", "mm.obj", "--surface", WAVE, "--json")
    assert p.returncode == 0, p.stderr
    assert "unit mm, converted to the surface unit m" in p.stderr
    assert json.loads(p.stdout)["metrics"]["surface_distance"]["max"] < 1e-6
    # the unit the OBJ declares against --unit
    p = main(capfd, "panels", "mm.obj", "--thickness", "10mm", "--unit", "m", "-o", "x.step")
    assert p.returncode == 2 and "declares unit mm" in one_line(p)


def test_no_numpy_warning_on_a_hull_with_collapsed_edges():
    """The Rhino hull's keel and stem collapse (Su or Sv = 0): curvature there is NaN, silently."""
    from pqcad.cad import load_surface

    s = load_surface(REAL / "hullmod_rhino_hull.igs")
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        from pqcad.sketch.curvature import curvature_stats

        c = curvature_stats(s)
    assert c["samples"] == 625 and np.isfinite(c["max_abs_k"])
    p = run("info", REAL / "hullmod_rhino_hull.igs", "--curvature", timeout=120)
    assert p.returncode == 0 and p.stderr == "", p.stderr


def test_build_panels_reject_reasons_and_ids():
    """Each reason on its own face; user ids follow their faces, default ids renumber."""
    from pqcad.fabricate.panels import FaceRejects, PanelOptions, build_panels

    V, F, _ = bad_mesh()
    V = V.copy()
    V[7, 2] = 0.2  # vertex (1, 2): its four faces are no longer planar
    lifted = sorted({f for f in range(20) if 7 in F[f]})
    with pytest.raises(FaceRejects, match="degenerate"):  # the raise mode is unchanged
        build_panels(V, F, 0.01, PanelOptions(tolerance=0.01))
    P = build_panels(V, F, 0.01, PanelOptions(tolerance=0.01), rejects=True, ids=[f"F{i}" for i in range(20)])
    why = {r["face"]: r["reason"] for r in P.rejects}
    assert why == {0: "degenerate", 19: "self-intersecting", **{f: "not planar within tolerance" for f in lifted}}
    keep = [f for f in range(20) if f not in why]
    assert list(P.face_index) == keep and P.ids == [f"F{i}" for i in keep]
    for r in P.rejects:  # centre: the mean of the face's own vertices
        np.testing.assert_allclose(r["centre"], V[F[r["face"]]].mean(axis=0))
    P2 = build_panels(V, F, 0.01, PanelOptions(tolerance=0.01, allow_nonplanar=True), rejects=True)
    assert [r["face"] for r in P2.rejects] == [0, 19] and P2.flagged.sum() == len(lifted)
    assert P2.ids == [f"P-{i + 1:04d}" for i in range(18)]


# ----------------------------------------------------------------------------- every real file ends with panels
# (OptiWISE's largest face is its face 3: tests/test_layout.py's end-to-end run of it checks the same)
REAL_FILES = [pytest.param("dealii_goteborg.step", 0, marks=pytest.mark.slow),
              pytest.param("hullmod_rhino_hull.igs", 0,  # the job of tests/test_layout.py's hard hull test
                           marks=[pytest.mark.slow, pytest.mark.xdist_group("hullmod-1-30")]),
              pytest.param("dealii_DTMB-5415_bulbous_bow.iges", 3, marks=pytest.mark.slow)]


@pytest.mark.parametrize("name,code", REAL_FILES)
def test_real_file_ends_with_panels_near_the_surface(shared_panelize, name, code):
    """Largest freeform face, panel 1/30 of its size, default layout, 1 %: every panel written
    as a valid solid, none rejected, the mesh within 5 % of the panel size of the surface.

    Gothenburg and hullmod reach 1 % (exit 0; where no flat quad lies near the
    surface, some quads are split into triangle pairs). The DTMB 5415 bow cannot: its largest
    face (the bulb) ends at the bulb's nose in a degenerate corner (at ``(u1, v0)`` the
    parameter lines meet, ``|Su x Sv|`` falls to 1e-7 and the radius of curvature to about
    1e-6 m: a panel spans over 5 radians on 3.5 % of the face, over 1 radian on 15 %), the
    crude grid's subdivided quads fold there (a negative corner sine) and no flat quad fits
    them: exit 3, every panel still written under the NOT-REACHED names, no plain
    ``planar.obj`` / ``panels.step``, and the shortfall listed: the faces beyond the tolerance
    counted on stderr, flagged in the schedule, and NOT-REACHED.txt saying so. (The slower
    files run in scripts/bench_fixtures_real.py.) The job runs once a session
    (``shared_panelize``): hullmod's is tests/test_layout.py's hard hull job, the same command."""
    from pqcad.cad import load_surface

    s = load_surface(REAL / name)
    panel = s.size / 30.0
    p = shared_panelize(REAL / name, "--panel-size", repr(panel), "-q", timeout=300)
    out = p.out
    assert p.returncode == code, p.stderr
    rep = json.loads((out / "report.json").read_text())
    assert rep["rejects"]["count"] == 0 and not (out / "rejects.obj").exists(), rep["rejects"]
    mark = "" if code == 0 else ".NOT-REACHED"
    items, _ = read_named_step(out / f"panels{mark}.step")
    assert all(BRepCheck_Analyzer(it.shape).IsValid() for it in items)
    assert len(items) == rep["panels"]["count"] == rep["panels"]["faces"]
    assert rep["planar"]["surface_distance"]["max"] <= 0.05 * panel
    V, F = read_obj(out / f"planar{mark}.obj")
    rp = relative_planarity(V, F)
    if code == 0:
        assert rep["status"] == "ok" and rp.max() <= 0.01 * (1 + 1e-9)
        assert not (out / "NOT-REACHED.txt").exists()
        return
    assert rep["status"] == "tolerance not reached" and not rep["planarize"]["converged"]
    assert not (out / "planar.obj").exists() and not (out / "panels.step").exists()
    assert "was not reached" in (out / "NOT-REACHED.txt").read_text()
    beyond = int((rp > 0.01 * (1 + 1e-9)).sum())
    assert beyond > 0 and f"{beyond} face(s) beyond the planarity tolerance" in p.stderr, p.stderr
    rows = [r for r in csv.DictReader((out / "schedule.csv").read_text().splitlines()) if r["id"] != "TOTAL"]
    assert len(rows) == len(F) and sum(r["flagged"] == "1" for r in rows) == beyond
