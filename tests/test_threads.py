"""The same job gives the same result whatever the number of BLAS threads.

numpy's and scipy's BLAS (OpenBLAS here; MKL elsewhere) split sums over threads, and the
order of a floating-point sum can change its last bits; a solver that branches on such a
bit (a stagnation test, a guard, a layout ranking) could then end differently on a machine
with more cores. The court roof job (a hole, four star umbilics, the default layout's
comparison of candidates, the guarded solver: about 480 panels in a few seconds) runs with
one BLAS thread and with two, each in its own process: the same exit code, the same panel
count, and max rp and max distance to the surface equal within 1e-6 (relative).
(tests/test_transaction.py checks that two runs alike give the same bytes.)
"""
from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from conftest import FIX  # noqa: E402  (shared test paths)

JOB = [str(FIX / "court_roof.step"), "--panel-size", "4m", "--levels", "1", "--tolerance", "1%"]
THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def _run(out, threads):
    env = {k: v for k, v in os.environ.items() if k != "PQCAD_DEBUG"}
    env.update({k: str(threads) for k in THREAD_VARS})
    p = subprocess.run([sys.executable, "-m", "pqcad.cli", "panelize", *JOB, "-o", str(out), "-q"],
                       capture_output=True, text=True, timeout=300, env=env)
    rep = json.loads((out / "report.json").read_text())
    return p, rep


def test_court_roof_same_result_with_one_and_two_blas_threads(tmp_path):
    p1, r1 = _run(tmp_path / "t1", 1)
    p2, r2 = _run(tmp_path / "t2", 2)
    assert p1.returncode == 0, p1.stderr  # the job reaches 1 %
    assert p2.returncode == p1.returncode, p2.stderr
    assert r1["status"] == r2["status"]
    assert r1["panels"]["count"] == r2["panels"]["count"] and r1["panels"]["count"] > 0
    for key in ("relative_planarity", "surface_distance"):
        a, b = r1["planar"][key]["max"], r2["planar"][key]["max"]
        assert b == pytest.approx(a, rel=1e-6), (key, a, b)
