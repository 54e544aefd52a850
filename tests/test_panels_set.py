"""``pqcad panels`` writes its outputs as one set (issue 31, cases 3, 4 and 7): a failed
verification leaves the previous set as it was, never a bad file over a good one; two flags
naming one file are refused before any work."""
from __future__ import annotations

import hashlib

from pqcad.mesh.io import write_obj
from conftest import cube  # noqa: E402  (shared test meshes)
from conftest import pqcad_run  # noqa: E402  (pqcad in this process)


def _panels(tmp_path, *args):
    return pqcad_run("panels", str(tmp_path / "cube.obj"), *args, cwd=tmp_path)


def _digests(tmp_path, names):
    return {n: hashlib.sha256((tmp_path / n).read_bytes()).hexdigest() for n in names}


def test_a_failed_run_leaves_the_previous_set_untouched(tmp_path):
    V, F = cube()
    write_obj(tmp_path / "cube.obj", V, F, unit="m")
    outs = ["p.step", "p.csv", "p.dxf"]
    r = _panels(tmp_path, "--thickness", "10mm", "-o", "p.step", "--schedule", "p.csv", "--dxf", "p.dxf")
    assert r.returncode == 0, r.stderr
    before = _digests(tmp_path, outs)
    r = _panels(tmp_path, "--thickness", "1e300m", "-o", "p.step", "--schedule", "p.csv", "--dxf", "p.dxf")
    assert r.returncode != 0 and "Traceback" not in r.stderr
    assert r.stderr.strip().splitlines()[-1].startswith("pqcad: ")
    assert _digests(tmp_path, outs) == before  # the good set, byte for byte
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["cube.obj", *outs])  # no temporary left


def test_two_flags_naming_one_file_are_refused_before_any_work(tmp_path):
    V, F = cube()
    write_obj(tmp_path / "cube.obj", V, F, unit="m")
    r = _panels(tmp_path, "--thickness", "10mm", "-o", "p.step", "--schedule", "p.step")
    assert r.returncode == 2
    line = r.stderr.strip().splitlines()[-1]
    assert line.startswith("pqcad: ") and "two outputs name one file" in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cube.obj"]
