"""Issue 31, input files and signals: a STEP with a block lost in the middle (case 10), a
valid IGES ending in a DOS end-of-file byte (case 16), SIGINT / SIGTERM from the first
second (while numpy, scipy and OpenCascade load) and after the run's outputs landed (case
12). Real files, the real command in a subprocess; outcomes only: the exit code, one line,
what is left on disk."""
from __future__ import annotations

import signal
import subprocess
import sys
import time

import pytest

from conftest import FIX


def _pqcad(*args, **kw):
    return subprocess.run([sys.executable, "-m", "pqcad.cli", *map(str, args)], capture_output=True, text=True,
                          timeout=600, **kw)


def test_a_step_with_a_block_lost_in_the_middle_is_refused(tmp_path):
    lines = (FIX / "wave_roof.step").read_text().splitlines(keepends=True)
    damaged = tmp_path / "roof.step"
    damaged.write_text("".join(lines[:40] + lines[60:]))  # 20 lines of entities gone, the end marker kept
    for cmd in (["info", damaged], ["panelize", damaged, "-o", tmp_path / "out", "--panel-size", "6m"]):
        r = _pqcad(*cmd)
        errors = [x for x in r.stderr.splitlines() if x.startswith("pqcad:")]
        assert r.returncode == 2 and len(errors) == 1 and "Traceback" not in r.stderr
        assert str(damaged) in errors[0] and "damaged STEP file" in errors[0] and "missing" in errors[0]
    assert not (tmp_path / "out").exists()


def test_a_hash_inside_a_name_is_no_reference(tmp_path):
    text = (FIX / "wave_roof.step").read_text().replace("PRODUCT('Open CASCADE STEP translator 7.9 4'",
                                                          "PRODUCT('roof #99999 (site #7)'", 1)
    assert "#99999" in text
    path = tmp_path / "named.step"
    path.write_text(text)
    r = _pqcad("info", path)
    assert r.returncode == 0, r.stderr


def test_an_iges_ending_in_a_dos_end_of_file_byte_reads(tmp_path):
    path = tmp_path / "roof.iges"
    path.write_bytes((FIX / "wave_roof.iges").read_bytes() + b"\x1a")
    r = _pqcad("info", path)
    assert r.returncode == 0 and "1 face(s)" in r.stdout, r.stderr
    cut = tmp_path / "cut.iges"  # still refused: the terminate record gone, a Ctrl-Z after the cut
    cut.write_bytes(b"".join((FIX / "wave_roof.iges").read_bytes().splitlines(keepends=True)[:-1]) + b"\x1a")
    r = _pqcad("info", cut)
    assert r.returncode == 2 and "truncated IGES file" in r.stderr


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
@pytest.mark.parametrize("delay", [0.2, 1.0])
def test_a_signal_in_the_first_seconds_exits_130_or_143_leaving_nothing(tmp_path, sig, delay):
    out = tmp_path / "out"
    p = subprocess.Popen([sys.executable, "-m", "pqcad.cli", "panelize", "-o", str(out), "--panel-size", "6m",
                          "-q"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    time.sleep(delay)
    p.send_signal(sig)
    _, err = p.communicate(timeout=300)
    if p.returncode == 0:  # the job finished before the signal came (a fast machine): nothing to check
        return
    assert p.returncode in (128 + sig, -sig), err  # -sig: killed before Python ran a line of pqcad
    assert "Traceback" not in err and "internal error" not in err
    assert sorted(x.name for x in tmp_path.iterdir()) == []  # no folder, staging, lock or temporary


def test_a_signal_after_the_outputs_landed_keeps_the_exit_status(tmp_path):
    out = tmp_path / "out"
    p = subprocess.Popen([sys.executable, "-m", "pqcad.cli", "panelize", "-o", str(out), "--panel-size", "6m"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    for line in p.stdout:  # "<out>: ok; ..." is printed once the folder is in place
        if ": ok;" in line:
            p.send_signal(signal.SIGINT)
            p.send_signal(signal.SIGTERM)
            break
    p.communicate(timeout=300)
    assert p.returncode == 0
    assert (out / "panels.step").exists() and (out / "report.json").exists()


def test_an_output_folder_that_is_a_mount_point_is_refused_before_work(tmp_path):
    """Case 15: the job swaps its folder in by renaming, which a mount point refuses; said at
    once, not after the job (``/`` is a mount point on every machine)."""
    r = _pqcad("panelize", "-o", "/", "--panel-size", "6m", cwd=tmp_path)
    errors = [x for x in r.stderr.splitlines() if x.startswith("pqcad:")]
    assert r.returncode == 2 and len(errors) == 1 and "mount point" in errors[0]
    assert "[1/6]" not in r.stderr  # before step 0


@pytest.mark.parametrize("how", ["100 m off", "in mm, no unit line"])
def test_a_topology_mesh_off_the_surface_is_refused_before_work(tmp_path, how):
    """Case 9: ``panelize --topology`` with a crude mesh that does not lie on the surface (the
    wrong file, or mm read as m): refused as ``subdivide`` refuses it, before step 1."""
    crude = tmp_path / "crude.obj"
    assert _pqcad("topology", FIX / "wave_roof.step", "--panel-size", "6m", "--levels", "0", "-o", crude).returncode == 0
    rows = []
    for line in crude.read_text().splitlines():
        if line.startswith("v "):
            x, y, z = map(float, line.split()[1:4])
            x, y, z = (x, y, z + 100.0) if how == "100 m off" else (1000 * x, 1000 * y, 1000 * z)
            rows.append(f"v {x!r} {y!r} {z!r}")
        elif not line.startswith("# unit"):
            rows.append(line)
    crude.write_text("\n".join(rows) + "\n")
    out = tmp_path / "out"
    r = _pqcad("panelize", FIX / "wave_roof.step", "--topology", crude, "-o", out, "--panel-size", "6m", "--levels", "0")
    errors = [x for x in r.stderr.splitlines() if x.startswith("pqcad:")]
    assert r.returncode == 2 and len(errors) == 1 and "crude.obj" in errors[0] and "from the surface" in errors[0]
    assert "[2/6]" not in r.stderr and not out.exists()


def test_a_file_name_the_system_refuses_is_bad_input(tmp_path):
    """Case 13: a 300-character name (beyond the file system's 255): exit 2, one line, not an internal error."""
    long = tmp_path / ("a" * 300)
    for cmd in (["info", f"{long}.step"], ["panelize", "-o", long, "--panel-size", "6m"]):
        r = _pqcad(*cmd)
        errors = [x for x in r.stderr.splitlines() if x.startswith("pqcad:")]
        assert r.returncode == 2 and len(errors) == 1 and "internal error" not in r.stderr and "Traceback" not in r.stderr
    assert list(tmp_path.iterdir()) == []
