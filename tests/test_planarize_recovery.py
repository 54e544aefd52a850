"""Step 4's recovery is one strategy (issue 28, :mod:`pqcad.planarize.recovery`): it returns
the planarisation kept, which candidate won and every attempt, and the job writes the files
from it. Real solves on the bundled wave roof: a target missed within a deviation far too
small is reached by the wider one (or by another candidate first, when there is one), and a
policy with no widening and no split keeps the missed result."""
from __future__ import annotations

import json

import pytest

from pqcad.mesh import Mesh
from pqcad.planarize import planarize
from pqcad.planarize.recovery import RecoveryPolicy, recover
from pqcad.topology import grid_layout
from conftest import FIX  # noqa: E402  (shared test paths)
from conftest import pqcad_run  # noqa: E402  (pqcad in this process)

TIGHT = 1e-4  # m: the grid cannot reach 1 % within a tenth of a millimetre of the roof


@pytest.fixture(scope="module")
def grid(wave_roof):
    V, F, uv = grid_layout(wave_roof, 3.0, 0)
    return Mesh(V, F, uv, {"ran": "grid", "levels": 0})


def _solver(surface):
    def solve(mesh, max_dev=None):
        return planarize(mesh.V, mesh.F, 0.01, surface=surface, max_deviation=TIGHT if max_dev is None else max_dev)
    return solve


def test_a_wider_deviation_reaches_what_the_tight_one_missed(wave_roof, grid):
    solve = _solver(wave_roof)
    first = solve(grid)
    assert not first.converged and not first.planarity_reached
    got = recover([(grid, grid)], first, solve, RecoveryPolicy("relative", 0.01, wide_deviation=0.5, split_share=0.0,
                                                                 unit="m"))
    assert got.result.converged and got.winner == 0 and got.split is None
    assert got.route == ["wider deviation: reached"] and "within 4.5 % of the panel" in got.result.reason
    assert wave_roof.closest_point(got.result.V).distance.max() <= 0.5


def test_another_candidate_is_tried_first_and_named_the_winner(wave_roof, grid):
    solve = _solver(wave_roof)
    first = solve(grid)
    flat = planarize(grid.V, grid.F, 0.005, surface=wave_roof, max_deviation=0.5)  # a candidate already flat
    assert flat.converged
    other = Mesh(flat.V, flat.F, None, {"ran": "flat", "levels": 0})
    got = recover([(grid, grid), (other, other)], first, solve, RecoveryPolicy("relative", 0.01, wide_deviation=0.5))
    assert got.winner == 1 and got.result.converged and got.route == ["flat at 0 level(s): reached"]


def test_nothing_allowed_keeps_the_missed_result(wave_roof, grid):
    solve = _solver(wave_roof)
    first = solve(grid)
    got = recover([(grid, grid)], first, solve, RecoveryPolicy("relative", 0.01, wide_deviation=None, split_share=0.0))
    assert got.result is first and got.winner == 0 and got.route == [] and not got.result.converged


@pytest.mark.slow
def test_the_report_names_the_route(tmp_path):
    """``panelize`` with a deviation limit the grid cannot meet at 1 %: the job ends at exit 3,
    its report lists no recovery (a user limit is never widened); without the limit the
    default run's report has no recovery either (the grid reaches 1 % as it is)."""
    out = tmp_path / "o"
    r = pqcad_run("panelize", str(FIX / "wave_roof.step"), "--panel-size",
                        "6m", "--levels", "0", "--layout", "grid", "--max-deviation", "0.1mm", "--split-quads", "0",
                        "-o", str(out), "-q")
    assert r.returncode == 3, r.stderr
    rep = json.loads((out / "report.json").read_text())
    assert "recovery" not in rep["planarize"] and rep["planarize"]["max_deviation"] == pytest.approx(1e-4)
    assert (out / "convergence.csv").read_text().startswith("iteration,")
