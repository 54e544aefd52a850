"""Bad fabrication input (issue 29): a sheet smaller than the panels, a negative gap, a
type tolerance of zero: one clear line, exit 2, nothing written, the line naming the
output the user gave (never a temporary)."""
from __future__ import annotations


import numpy as np
import pytest

from pqcad.mesh.io import write_obj
from conftest import pqcad_run  # noqa: E402  (pqcad in this process)


def _run(*args):
    return pqcad_run(*map(str, args))


def _grid(tmp_path, h=1.5):
    x = np.arange(5) * h
    X, Y = np.meshgrid(x, x, indexing="ij")
    V = np.c_[X.ravel(), Y.ravel(), np.zeros(X.size)]
    i = np.arange(25).reshape(5, 5)
    F = np.c_[i[:-1, :-1].ravel(), i[1:, :-1].ravel(), i[1:, 1:].ravel(), i[:-1, 1:].ravel()]
    obj = tmp_path / "flat.obj"
    write_obj(obj, V, F, unit="m")
    return obj


def test_panelize_refuses_a_sheet_smaller_than_the_panel_before_any_work(tmp_path):
    out = tmp_path / "job"
    r = _run("panelize", "-o", out, "--panel-size", "3m", "--sheet", "2mx6m")
    errors = [x for x in r.stderr.splitlines() if x.startswith("pqcad:")]  # the rest is step 0's progress
    assert r.returncode == 2 and len(errors) == 1 and "--sheet" in errors[0] and "smaller than a panel" in errors[0]
    assert "Traceback" not in r.stderr
    assert not out.exists()


def test_panels_names_the_dxf_it_was_given_when_a_part_does_not_fit(tmp_path):
    obj = _grid(tmp_path)
    dxf = tmp_path / "cut.dxf"
    r = _run("panels", obj, "--thickness", "10mm", "-o", tmp_path / "p.step", "--dxf", dxf, "--ifc",
             tmp_path / "p.ifc", "--sheet", "1000x1000mm")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    assert f"{dxf}:" in r.stderr and "do not fit" in r.stderr and "P-0001" in r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["flat.obj"]  # no output, no temporary


@pytest.mark.parametrize("extra, what", [(["--gap=-1mm"], "--gap"), (["--type-tolerance", "0mm"], "--type-tolerance"),
                                         (["--sheet", "3mx"], "--sheet")])
def test_negative_gap_zero_tolerance_bad_sheet(tmp_path, extra, what):
    obj = _grid(tmp_path)
    r = _run("panels", obj, "--thickness", "10mm", "-o", tmp_path / "p.step", "--ifc", tmp_path / "p.ifc", *extra)
    assert r.returncode == 2 and what in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["flat.obj"]
