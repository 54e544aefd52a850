"""Issue 31, "every command as safe as panelize": the parameter checks and work guards of
every command (pqcad.pipeline.params, pqcad.pipeline.guards, pqcad.units).

Each refusal runs the real command (``pqcad.cli.main`` in this process) and asserts exit 2,
exactly one line on stderr starting with ``pqcad:`` and naming the flag, no traceback, and
nothing written. The checks fire before the work (at the latest right after the surface is
read), so each test takes about the time of reading the wave roof.

Two checks need the mesh, which pqcad.pipeline.steps / inputs read: an absolute tolerance
against the mesh's mean edge (:func:`pqcad.pipeline.guards.check_mesh_tolerance`) and a
coordinate beyond 1e15 (:func:`pqcad.pipeline.guards.check_coordinates`). Their guards are
tested here directly; their command-line tests run once steps.py / inputs.py call them
(skipped until then).
"""
from __future__ import annotations

import inspect
import math
import os

import numpy as np
import pytest

from pqcad import cli
from pqcad.errors import InputError
from pqcad.pipeline import guards, inputs, params, steps
from pqcad.units import Length, Tolerance
from conftest import FIX  # noqa: E402  (shared test paths)

ROOF = str(FIX / "wave_roof.step")


def _wired(name) -> bool:
    """Whether the step functions call guard ``name`` yet (steps.py, inputs.py)."""
    return any(name in inspect.getsource(m) for m in (steps, inputs))


needs_mesh_tolerance = pytest.mark.skipif(not _wired("check_mesh_tolerance"), reason=(
    "steps.planarize / steps.panels do not call guards.check_mesh_tolerance yet"))
needs_coordinates = pytest.mark.skipif(not _wired("check_coordinates"), reason=(
    "inputs.read_mesh does not call guards.check_coordinates yet"))


def grid_obj(path, n=4, big=None):
    """A flat n x n quad grid, 1 m cells, as an OBJ in metres (``big``: vertex 1's x)."""
    lines = ["# unit: m"]
    for i in range(n + 1):
        for j in range(n + 1):
            x = big if (big is not None and i == j == 0) else float(i)
            lines.append(f"v {x!r} {float(j)!r} 0.0")
    for i in range(n):
        for j in range(n):
            a = i * (n + 1) + j + 1
            lines.append(f"f {a} {a + n + 1} {a + n + 2} {a + 1}")
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture
def work(tmp_path, monkeypatch):
    """``(mesh, out)``: a small quad mesh and an empty output folder; PQCAD_DEBUG unset."""
    monkeypatch.delenv("PQCAD_DEBUG", raising=False)
    out = tmp_path / "out"
    out.mkdir()
    return grid_obj(tmp_path / "m.obj"), out


def refused(capsys, argv, flag, *words, out=None):
    """Run ``pqcad ARGV``: exit 2, one ``pqcad:`` line naming ``flag`` (and ``words``), no
    traceback, nothing on stdout, ``out`` still empty. Returns the line."""
    code = cli.main([str(a) for a in argv])
    cap = capsys.readouterr()
    lines = cap.err.strip().splitlines()
    assert code == 2, cap.err
    assert len(lines) == 1, cap.err
    line = lines[0]
    assert line.startswith("pqcad: ") and "Traceback" not in cap.err and "internal error" not in line, line
    assert flag in line, line
    for w in words:
        assert w in line, line
    assert cap.out == ""
    if out is not None:
        assert os.listdir(out) == [], os.listdir(out)
    return line


# ----------------------------------------------------------------------------- case 6: --measure
@pytest.mark.parametrize("tol,measure,word", [("2mm", "rp", "is a length"), ("2mm", "diagonal", "is a length"),
                                               ("1%", "ap", "is a percentage")])
def test_tolerance_and_measure_disagree(capsys, work, tol, measure, word):
    mesh, out = work
    line = refused(capsys, ["planarize", mesh, "--tolerance", tol, "--measure", measure, "-o", out / "p.obj", "-q"],
                   "--tolerance", "--measure", "disagree", word, out=out)
    assert tol in line


def test_tolerance_with_its_own_measure():
    """Refused: a unit read as a share, a percentage read as a length. Kept: a tolerance of
    its own measure, and a bare number read in the measure's terms (a fraction for rp)."""
    assert Tolerance.parse("2mm", measure="ap").value("m") == pytest.approx(0.002)
    assert Tolerance.parse("1%", measure="rp").value("mm") == pytest.approx(0.01)
    assert Tolerance.parse("1%", measure="diagonal").kind == "diagonal"
    assert Tolerance.parse("0.01", measure="rp").value("mm") == pytest.approx(0.01)
    assert Tolerance.parse("2", measure="ap").value("mm") == 2.0
    for text, measure in (("2mm", "rp"), ("1in", "diagonal"), ("1%", "ap")):
        with pytest.raises(InputError, match="disagree"):
            Tolerance.parse(text, measure=measure)


# ----------------------------------------------------------------------------- case 8: --topology with --layout
@pytest.mark.parametrize("layout", ["bottom-up", "grid"])
def test_topology_with_an_explicit_layout_refused(capsys, work, layout):
    mesh, out = work
    refused(capsys, ["panelize", ROOF, "--topology", mesh, "--layout", layout, "-o", out / "run", "-q"],
            "--topology", f"--layout {layout}", out=out)


def test_topology_with_the_default_layout_parses(work):
    mesh, out = work
    p = params.PanelizeParams.parse({"surface": ROOF, "outdir": out / "run", "topology": str(mesh)})
    assert p.topology == mesh and p.layout == "auto"


# ----------------------------------------------------------------------------- case 9: ranges
@pytest.mark.parametrize("cmd", ["planarize", "panels"])
@pytest.mark.parametrize("tol", ["200%", "25%"])
def test_relative_tolerance_above_20_percent(capsys, work, cmd, tol):
    mesh, out = work
    extra = ["--thickness", "24mm", "-o", out / "p.step"] if cmd == "panels" else ["-o", out / "p.obj"]
    refused(capsys, [cmd, mesh, "--tolerance", tol, *extra, "-q"], "--tolerance", "above 20%", out=out)


def test_bare_fraction_as_rp_above_20_percent(capsys, work):
    mesh, out = work
    refused(capsys, ["planarize", mesh, "--tolerance", "0.5", "--measure", "rp", "-o", out / "p.obj", "-q"],
            "--tolerance", "50%", "above 20%", out=out)


@needs_mesh_tolerance
@pytest.mark.parametrize("cmd", ["planarize", "panels"])
def test_absolute_tolerance_above_a_fifth_of_the_mean_edge(capsys, work, cmd):
    mesh, out = work  # mean edge 1 m
    extra = ["--thickness", "24mm", "-o", out / "p.step"] if cmd == "panels" else ["-o", out / "p.obj"]
    refused(capsys, [cmd, mesh, "--tolerance", "100m", *extra, "-q"], "--tolerance", "mean edge", out=out)


def test_mesh_tolerance_guard():
    tol = Tolerance.parse("100m")
    with pytest.raises(InputError, match=r"--tolerance 100m .*20% of the mesh's mean edge 1 m"):
        guards.check_mesh_tolerance(tol, "m", 1.0, "m.obj")
    guards.check_mesh_tolerance(Tolerance.parse("200mm"), "m", 1.0)  # 20 %: allowed
    guards.check_mesh_tolerance(Tolerance.parse("2mm"), "mm", 10.0)  # 20 %: allowed
    with pytest.raises(InputError, match="mean edge"):
        guards.check_mesh_tolerance(Tolerance.parse("3mm"), "mm", 10.0)
    guards.check_mesh_tolerance(Tolerance.parse("1%"), "m", 1e-9)  # relative: not this guard's
    guards.check_mesh_tolerance(None, "m", 1.0)


def test_topology_panel_size_above_the_surface(capsys, work):
    _mesh, out = work
    refused(capsys, ["topology", ROOF, "--panel-size", "1km", "-o", out / "c.obj"], "--panel-size",
            "larger than the surface", out=out)


# ----------------------------------------------------------------------------- case 13: exit 1 for user errors
@pytest.mark.parametrize("force", [[], ["--force"]])
def test_panelize_panel_size_1e_300(capsys, work, force):
    _mesh, out = work
    refused(capsys, ["panelize", ROOF, "--panel-size", "1e-300m", "-o", out / "run", "-q", *force],
            "--panel-size", "job out of proportion", "more than 1e+308 panels", out=out)


def test_topology_panel_size_1e_300(capsys, work):
    _mesh, out = work
    refused(capsys, ["topology", ROOF, "--panel-size", "1e-300m", "-o", out / "c.obj"], "--panel-size",
            "crude cells", "200,000", out=out)


@pytest.mark.parametrize("cmd", ["panels", "panelize"])
@pytest.mark.parametrize("value", ["1e300m", "1e300", "1001km"])
def test_thickness_beyond_1e6_m(capsys, work, cmd, value):
    mesh, out = work
    argv = ([cmd, mesh, "-o", out / "p.step"] if cmd == "panels" else [cmd, ROOF, "-o", out / "run"])
    refused(capsys, argv + ["--thickness", value, "-q"], "--thickness", "1e+06 m", out=out)


@pytest.mark.parametrize("cmd", ["topology", "subdivide", "panelize"])
def test_levels_beyond_12(capsys, work, cmd):
    mesh, out = work
    argv = {"topology": ["topology", ROOF, "--panel-size", "6m", "-o", out / "c.obj"],
            "subdivide": ["subdivide", mesh, "-o", out / "s.obj", "--force", "-q"],
            "panelize": ["panelize", ROOF, "-o", out / "run", "--force", "-q"]}[cmd]
    refused(capsys, argv + ["--levels", "99999999999999999999"], "--levels 99999999999999999999",
            "job out of proportion", "the limit is 12 levels", out=out)


@needs_coordinates
@pytest.mark.parametrize("cmd", ["planarize", "subdivide", "check"])
def test_vertex_at_1e300_with_surface(capsys, tmp_path, work, cmd):
    _mesh, out = work
    big = grid_obj(tmp_path / "big.obj", big=1e300)
    extra = {"planarize": ["--tolerance", "1%", "-o", out / "p.obj"], "subdivide": ["-o", out / "s.obj"],
             "check": []}[cmd]
    refused(capsys, [cmd, big, "--surface", ROOF, *extra], "big.obj", "1e+300", out=out)


def test_coordinate_guard():
    V = np.zeros((4, 3))
    guards.check_coordinates(V, "m", "m.obj")
    V[2, 1] = -1e300
    with pytest.raises(InputError, match=r"m\.obj: vertex 3 has a coordinate of 1e\+300 m"):
        guards.check_coordinates(V, "m", "m.obj")
    V[2, 1] = 1e15
    guards.check_coordinates(V, "mm", "m.obj")  # the limit itself is allowed


def test_estimates_never_overflow(wave_roof):
    """Tiny and huge panel sizes give estimates (inf at worst), never ZeroDivision or Overflow."""
    for panel in (1e-300, 1e-150, 1e-9, 1e300, math.ulp(0.0)):
        est = guards.estimate_job(wave_roof, panel, 12)
        assert all(not math.isnan(v) for v in est.values())
        if panel < 1:
            with pytest.raises(InputError, match="job out of proportion"):
                guards.check_job_size(est, "m", True, ROOF)  # refused even with force
    est = guards.estimate_job(wave_roof, 1.5, 2)
    guards.check_job_size(est, "m", False, ROOF)  # the default job passes
    assert guards.estimate_job(wave_roof, 1.5, 12)["faces"] == 4.0 ** 12


def test_lengths_unusable_in_the_model_unit():
    big = Length.parse("1e300", "--thickness")  # no limit: only its conversion is checked
    assert big.to("m") == 1e300
    with pytest.raises(InputError, match="--thickness 1e300mi is inf um"):
        Length.parse("1e300mi", "--thickness").to("um")
    with pytest.raises(InputError, match="not a usable length"):
        Length.parse("1e-320um", "--gap", positive=True).to("km")  # positive, zero in km
    t = Length.parse("1e10", "--thickness", max_m=1e6)  # a bare number: known once the unit is
    assert t.to("um") == 1e10  # 10 km
    with pytest.raises(InputError, match="--thickness 1e10 is 1e\\+10 m, larger than 1e\\+06 m"):
        t.to("m")
    assert Length.parse("24mm", max_m=1e6) == Length(24.0, "mm", "24mm")  # limits do not take part in ==


# ----------------------------------------------------------------------------- case 14: lpc and subdivide work
@pytest.mark.parametrize("flag,value,words", [
    ("--seed-grid", "100000", ["1e+10 seeds", "the limit is 2,000"]),
    ("--seed-grid", "1500", ["nodes", "the limit is 2e+07 nodes"]),
    ("--step", "1e-9", ["below 1e-06 of the surface size", "2.45e+11 steps"]),
    ("--steps", "1000000000", ["the limit is 1,000,000 steps"]),
    ("--steps", "1000000", ["1e+08 nodes", "the limit is 2e+07 nodes"]),
    ("--spacing", "1mm", ["below 1/250 of the surface size", "the limit is 0.49 m"]),
    ("--grow", "100000", ["nodes", "the limit is 2e+07 nodes"]),
])
def test_lpc_work_guards(capsys, work, flag, value, words):
    _mesh, out = work
    refused(capsys, ["lpc", ROOF, flag, value, "-o", out / "l.step", "--json", out / "l.json", "-q"], flag, *words,
            out=out)


def test_lpc_guards_keep_the_usual_sketches(wave_roof):
    """The defaults, the tests' and README's sketches and panelize's spacings pass."""
    ok = [dict(), dict(seed_grid=3, step=Length.parse("400mm")), dict(seed_grid=30), dict(seed_grid=70),
          dict(spacing=Length.parse("2m")), dict(spacing=Length.parse("0.5m")), dict(step=Length.parse("10mm")),
          dict(grow=3, grow_h=Length.parse("5m"), seed_grid=2), dict(grow=100000, grow_h=Length.parse("10m")),
          dict(steps=100000)]
    for kw in ok:
        guards.check_lpc_job(wave_roof, **kw)
    guards.check_lpc_job(wave_roof, seed_grid=1500, force=True)  # --force (where the command has it) lifts them


def test_lpc_force_where_the_command_has_it(tmp_path):
    """``force`` in the parameters (the Python API; --force once the command line has it)."""
    p = params.LpcParams.parse({"surface": ROOF, "seed_grid": 100000, "force": True})
    assert p.force and p.seed_grid == 100000
    with pytest.raises(InputError, match="--seed-grid"):
        params.LpcParams.parse({"surface": ROOF, "seed_grid": 100000})


def test_subdivide_smooth_above_1000(capsys, work):
    mesh, out = work
    refused(capsys, ["subdivide", mesh, "--smooth", "100000000", "-o", out / "s.obj", "-q"], "--smooth",
            "the limit is 1,000", "--force", out=out)
    p = params.SubdivideParams.parse({"mesh": str(mesh), "output": str(out / "s.obj"), "smooth": 100000000,
                                      "force": True})
    assert p.smooth == 100000000 and p.force
    p = params.SubdivideParams.parse({"mesh": str(mesh), "output": str(out / "s.obj"), "smooth": 1000})
    assert p.smooth == 1000


def test_subdivision_smoothing_work():
    F = np.arange(4 * 20_000).reshape(-1, 4)  # 20,000 quads
    guards.check_subdivision_size(F, 1, False, "c.obj", smooth=100)  # 80,000 faces x 100
    with pytest.raises(InputError, match="--smooth 1000 on 80,000 faces"):
        guards.check_subdivision_size(F, 1, False, "c.obj", smooth=1000)
    guards.check_subdivision_size(F, 1, True, "c.obj", smooth=1000)
    guards.check_subdivision_size(F, 11, True, "c.obj")  # 3.4e11 faces: --force runs it
    with pytest.raises(InputError, match="even with --force"):
        guards.check_subdivision_size(np.arange(4 * 400_000).reshape(-1, 4), 12, True, "c.obj")  # 6.7e12 faces
