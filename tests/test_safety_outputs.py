"""Every command that writes writes its outputs as one set (issue 31, cases 3, 4, 5, 7, 9).

``lpc``, ``topology``, ``subdivide`` and ``planarize`` write through
:func:`pqcad.io_util.file_set` as ``panels`` does (tests/test_panels_set.py): a writer that
fails late (a full disk, simulated here for real with a file-size limit on the process, so
the OS refuses the write: ``EFBIG``) leaves every previous file byte for byte and no
temporary; two flags naming one file (also through ``./``, ``d/..`` or a linked folder)
are refused before any work (exit 2, one line naming both flags). ``topology`` says the
levels the crude mesh is laid for (the layout may fall back) and ``subdivide`` warns when
its ``--levels`` differs from them; ``panels --surface`` refuses a mesh that does not lie
on the surface (100 m off, or millimetres read as metres), as ``planarize`` does.

Small real runs: the wave roof at 6 m panels (80 crude cells), a few seconds each.
"""
from __future__ import annotations

import hashlib
import os
import resource
import signal
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest

from pqcad import cli
from pqcad.mesh.io import read_obj, write_obj
from conftest import FIX  # noqa: E402  (shared test paths)

WAVE = str(FIX / "wave_roof.step")
OLD = b"an old good file: must stay as it is\n"


# ----------------------------------------------------------------------------- helpers
def main(capfd, *args, cwd=None):
    """``pqcad.cli.main(args)`` in this process (in ``cwd``): returncode, stdout, stderr."""
    os.environ.pop("PQCAD_DEBUG", None)
    here = os.getcwd()
    try:
        if cwd is not None:
            os.chdir(cwd)
        code = cli.main([str(a) for a in args])
    finally:
        os.chdir(here)
    o, e = capfd.readouterr()
    return SimpleNamespace(returncode=code, stdout=o, stderr=e)


def _no_bigger_files(limit):
    def preexec():  # the OS refuses a write past ``limit`` bytes (EFBIG), as a full disk refuses one
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    return preexec


def run_full(cwd, limit, *args):
    """``python -m pqcad.cli args`` in ``cwd`` where no file may grow past ``limit`` bytes."""
    env = {k: v for k, v in os.environ.items() if k != "PQCAD_DEBUG"}
    return subprocess.run([sys.executable, "-m", "pqcad.cli", *map(str, args)], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=300, preexec_fn=_no_bigger_files(limit))


def snapshot(folder: Path) -> dict:
    """Every file of ``folder`` (dot files, i.e. temporaries, included): name -> sha256."""
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir()) if p.is_file()}


def one_error_line(r, *words) -> str:
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    assert "Traceback" not in r.stderr and "Traceback" not in r.stdout
    lines = r.stderr.strip().splitlines()
    assert lines and lines[-1].startswith("pqcad: "), r.stderr
    for w in words:
        assert w in lines[-1], (w, lines[-1])
    return lines[-1]


def old_files(folder: Path, *names) -> dict:
    for n in names:
        (folder / n).write_bytes(OLD)
    return snapshot(folder)


@pytest.fixture(scope="module")
def meshes(tmp_path_factory):
    """A topology mesh of the wave roof (6 m, laid for 0 levels), it subdivided once (320
    quads, rp 2.4 %) and that planarised to 1 % on the roof: paths in a folder of their own."""
    d = tmp_path_factory.mktemp("meshes")
    for args in (["topology", WAVE, "--panel-size", "6m", "--levels", "0", "-o", d / "crude.obj"],
                 ["subdivide", d / "crude.obj", "--surface", WAVE, "--levels", "1", "-o", d / "quads.obj", "-q"],
                 ["planarize", d / "quads.obj", "--surface", WAVE, "--tolerance", "1%", "-o", d / "planar.obj", "-q"]):
        assert cli.main([str(a) for a in args]) == 0
    return SimpleNamespace(crude=d / "crude.obj", quads=d / "quads.obj", planar=d / "planar.obj")


def _copy(src: Path, folder: Path) -> Path:
    (folder / src.name).write_bytes(src.read_bytes())
    return folder / src.name


# ----------------------------------------------------------------------------- case 7: one file, two flags
@pytest.mark.parametrize("command", [
    pytest.param(["lpc", WAVE, "-o", "x.step", "--png", "x.step"], id="lpc-o-png"),
    pytest.param(["lpc", WAVE, "-o", "x.step", "--json", "./x.step"], id="lpc-o-json-dot"),
    pytest.param(["lpc", WAVE, "--json", "x.json", "--png", "d/../x.json"], id="lpc-json-png-dotdot"),
    pytest.param(["lpc", WAVE, "-o", "x.step", "--png", "link/x.step"], id="lpc-linked-folder"),
    pytest.param(["topology", WAVE, "--panel-size", "6m", "-o", "c.obj", "--png", "c.obj"], id="topology"),
    pytest.param(["planarize", "{quads}", "--tolerance", "1%", "-o", "a.obj", "--log", "a.obj"], id="planarize-log"),
    pytest.param(["planarize", "{quads}", "--tolerance", "1%", "-o", "a.obj", "--png", "./a.obj"], id="planarize-png"),
    pytest.param(["planarize", "{quads}", "--tolerance", "1%", "-o", "a.obj", "--log", "a.NOT-REACHED.obj"],
                 id="planarize-not-reached-name"),
])
def test_two_flags_naming_one_file_are_refused_before_any_work(capfd, tmp_path, meshes, command):
    (tmp_path / "d").mkdir()
    (tmp_path / "link").symlink_to(".")
    command = [str(meshes.quads) if a == "{quads}" else a for a in command]
    existing = old_files(tmp_path, "x.step", "a.obj")  # an old output stays too
    r = main(capfd, *command, cwd=tmp_path)
    line = one_error_line(r, "two outputs name one file")
    flags = [a for a in command if a.startswith("-") and a not in ("--panel-size", "--tolerance")]
    assert all(f in line for f in flags), line  # both flags named
    assert r.stderr.strip().count("\n") == 0, r.stderr  # one line: no progress line, so no work
    assert r.stdout == ""
    assert snapshot(tmp_path) == existing


# ----------------------------------------------------------------------------- case 4: a full disk, late
def test_lpc_full_disk_leaves_the_old_set(tmp_path):
    existing = old_files(tmp_path, "x.step", "x.json", "x.png")
    r = run_full(tmp_path, 100_000, "lpc", WAVE, "-o", "x.step", "--json", "x.json", "--png", "x.png")
    one_error_line(r)  # the STEP (186 kB) or the JSON (920 kB) is refused by the OS
    assert snapshot(tmp_path) == existing  # all old, nothing new beside them, no temporary


def test_lpc_full_disk_creates_nothing(tmp_path):
    """The small PNG and STEP would fit, the JSON does not: none of the three lands."""
    r = run_full(tmp_path, 400_000, "lpc", WAVE, "-o", "x.step", "--json", "x.json", "--png", "x.png")
    one_error_line(r, "x.json", "File too large")  # the output named, not its temporary
    assert snapshot(tmp_path) == {}


def test_topology_full_disk_leaves_the_old_mesh(tmp_path):
    """The OBJ (7 kB) is written, then the PNG (130 kB) is refused: the old OBJ stays."""
    existing = old_files(tmp_path, "c.obj")
    r = run_full(tmp_path, 50_000, "topology", WAVE, "--panel-size", "6m", "--levels", "0", "-o", "c.obj",
                 "--png", "c.png")
    one_error_line(r, "c.png", "File too large")
    assert snapshot(tmp_path) == existing


def test_subdivide_full_disk_leaves_the_old_mesh(tmp_path, meshes):
    crude = _copy(meshes.crude, tmp_path)
    existing = old_files(tmp_path, "s.obj")
    r = run_full(tmp_path, 10_000, "subdivide", crude.name, "--surface", WAVE, "--levels", "1", "-o", "s.obj")
    one_error_line(r, "s.obj", "File too large")
    assert snapshot(tmp_path) == existing


def test_planarize_full_disk_leaves_the_old_set(tmp_path, meshes):
    """OBJ (27 kB) and log fit, the convergence plot (60 kB) does not: none lands."""
    quads = _copy(meshes.quads, tmp_path)
    existing = old_files(tmp_path, "a.obj", "a.csv", "a.png")
    r = run_full(tmp_path, 40_000, "planarize", quads.name, "--surface", WAVE, "--tolerance", "1%", "-o", "a.obj",
                 "--log", "a.csv", "--png", "a.png")
    one_error_line(r, "a.png", "File too large")
    assert snapshot(tmp_path) == existing


def test_planarize_writes_the_whole_set(capfd, tmp_path, meshes):
    """With room, the set lands whole (no temporary), and a not-reached run writes its own
    name without touching the good result; planarising the NOT-REACHED file into the good
    name again is allowed (the not-reached name is an input, refused only if missed again)."""
    r = main(capfd, "planarize", meshes.quads, "--surface", WAVE, "--tolerance", "1%", "-o", "a.obj",
             "--log", "a.csv", "--png", "a.png", "-q", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    good = snapshot(tmp_path)
    assert set(good) == {"a.obj", "a.csv", "a.png"}
    r = main(capfd, "planarize", meshes.quads, "--surface", WAVE, "--tolerance", "0.01%", "--max-iter", "1",
             "-o", "a.obj", "-q", cwd=tmp_path)
    assert r.returncode == 3, r.stderr
    now = snapshot(tmp_path)
    assert set(now) == set(good) | {"a.NOT-REACHED.obj"} and all(now[k] == v for k, v in good.items())
    r = main(capfd, "planarize", tmp_path / "a.NOT-REACHED.obj", "--surface", WAVE, "--tolerance", "1%",
             "-o", tmp_path / "a.obj", "-q")
    assert r.returncode == 0, r.stderr
    assert set(snapshot(tmp_path)) == set(now)


# ----------------------------------------------------------------------------- case 5: the levels used
def test_topology_says_the_levels_it_laid_and_subdivide_warns(capfd, tmp_path):
    from pqcad import pipeline

    p = pipeline.TopologyParams.parse({"surface": WAVE, "panel_size": "6m", "levels": 1, "output": tmp_path / "c.obj"})
    lines = []
    r = pipeline.topology(p, log=lines.append)
    assert (r.levels, r.levels_asked) == (0, 1)  # no 12 m crude cell fits: laid at the panels
    assert any("laid out for 0 subdivision level(s), not the 1 asked" in x and "--levels 0" in x for x in lines), lines
    head = [x for x in (tmp_path / "c.obj").read_text().splitlines() if x.startswith("#")]
    assert "# pqcad topology: levels 0 (1 asked), panel size 6 m" in head
    assert any("levels 0 (1 asked)" in x for x in head) and not any("levels 1," in x for x in head)

    r = main(capfd, "subdivide", tmp_path / "c.obj", "--surface", WAVE, "--levels", "1", "-o", tmp_path / "s.obj")
    assert r.returncode == 0, r.stderr
    warn = [x for x in r.stderr.splitlines() if x.startswith("warning:")]
    assert len(warn) == 1 and "laid out for 0 subdivision level(s)" in warn[0] and "--levels 1" in warn[0], r.stderr
    assert "panels of about 3 m, not 6 m" in warn[0]
    r = main(capfd, "subdivide", tmp_path / "c.obj", "--surface", WAVE, "--levels", "0", "-o", tmp_path / "s0.obj")
    assert r.returncode == 0 and "warning" not in r.stderr, r.stderr
    _, F = read_obj(tmp_path / "s0.obj")
    assert len(F) == 80  # 80 panels of 6 m


# ----------------------------------------------------------------------------- case 9: panels on the surface
@pytest.mark.parametrize("how", ["100m-off", "mm-as-m"])
def test_panels_refuses_a_mesh_off_the_surface(capfd, tmp_path, meshes, how):
    V, F = read_obj(meshes.planar)
    if how == "100m-off":
        V = V + [0.0, 0.0, 100.0]
        write_obj(tmp_path / "m.obj", V, F, unit="m")
    else:  # millimetres without a unit line: read as metres
        write_obj(tmp_path / "m.obj", V * 1000.0, F)
    existing = old_files(tmp_path, "p.step")
    r = main(capfd, "panels", tmp_path / "m.obj", "--surface", WAVE, "--thickness", "10mm", "--tolerance", "1%",
             "-o", tmp_path / "p.step", "--schedule", tmp_path / "p.csv")
    one_error_line(r, str(tmp_path / "m.obj"), "from the surface", "wrong surface, face or unit")
    assert r.stdout == ""
    assert snapshot(tmp_path) == existing


def test_panels_on_the_surface_still_works(capfd, tmp_path, meshes):
    r = main(capfd, "panels", meshes.planar, "--surface", WAVE, "--thickness", "10mm", "--tolerance", "1%",
             "-o", tmp_path / "p.step", "--schedule", tmp_path / "p.csv", "-q")
    assert r.returncode == 0, r.stderr
    assert set(snapshot(tmp_path)) == {"p.step", "p.csv"}
