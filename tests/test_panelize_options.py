"""``pqcad panelize`` hands every panel option to step 5 as ``pqcad panels`` does (one
``panel_options`` for both): density, sheet and the design surface are not dropped."""
from __future__ import annotations

import json

import pytest

from conftest import FIX  # noqa: E402  (shared test paths)
from conftest import pqcad_run  # noqa: E402  (pqcad in this process)

JOB = [str(FIX / "wave_roof.step"), "--panel-size", "6m", "--levels", "1", "-q"]


def _panelize(out, *args):
    return pqcad_run("panelize", *JOB, "-o", str(out), *args)


def test_density_sheet_and_design_surface_reach_the_panels(tmp_path):
    """Steel (7850 kg/m^3): every panel's mass is its volume times the density; the design
    surface is in panels.step; an 8 x 10 m sheet takes every 6 m panel."""
    out = tmp_path / "steel"
    r = _panelize(out, "--density", "7850", "--sheet", "8mx10m", "--include-surface")
    assert r.returncode == 0, r.stderr
    sched = json.loads((out / "schedule.json").read_text())
    assert sched["density_kg_m3"] == 7850.0
    for p in sched["panels"]:
        assert p["mass_kg"] == pytest.approx(p["volume"] * 7850.0, rel=1e-9)
    rep = json.loads((out / "report.json").read_text())
    assert rep["panels"]["verified"]["design_surface"] is True


def test_a_sheet_too_small_for_the_panels_is_refused_with_nothing_written(tmp_path):
    """A 4 x 8 m sheet cannot take a 6 m panel: exit 2 before any work (issue 29), one line
    naming the sheet, no job folder left."""
    out = tmp_path / "small"
    r = _panelize(out, "--sheet", "4mx8m")
    assert r.returncode == 2
    line = r.stderr.strip().splitlines()[-1]
    assert line.startswith("pqcad: ") and "--sheet 4m x 8m" in line and "smaller than a panel" in line
    assert "Traceback" not in r.stderr
    assert not out.exists()
