"""Step 4 is stable in the last bits (issue 32, item 5): a perturbation of the input mesh at
the 1e-12 relative level changes neither the status nor the metrics beyond 1e-6, on the
wave roof, the court roof and the hullmod hull at 1/30 of its size (a hard face whose
subdivided pole has a quad with three corners nearly on a line: its Jacobian row once
made the solve diverge, and the last bits chose the route)."""
from __future__ import annotations

import numpy as np
import pytest

from pqcad import api
from pqcad.cad import load_surface
from pqcad.mesh.metrics import relative_planarity
from pqcad.planarize import planarize

from conftest import FIX, REAL

CASES = [
    pytest.param(FIX / "wave_roof.step", 1.5, id="wave-roof"),
    pytest.param(FIX / "court_roof.step", 1.5, id="court-roof"),
    pytest.param(REAL / "hullmod_rhino_hull.igs", None, id="hullmod-1/30", marks=pytest.mark.slow),
]


@pytest.mark.parametrize("path,panel", CASES)
def test_a_1e12_perturbation_changes_nothing_beyond_1e6(path, panel):
    s = load_surface(path)
    panel = panel if panel is not None else s.size / 30.0
    m = api.subdivide(api.topology(s, panel, 2), s, levels=2)
    rng = np.random.default_rng(11)
    runs = []
    for k in range(2):
        V = m.V if k == 0 else m.V * (1.0 + 1e-12 * rng.standard_normal(m.V.shape))
        r = planarize(V, m.F, 0.01, surface=s)
        runs.append((r.converged, float(relative_planarity(r.V, r.F).max()),
                     float(s.closest_point(r.V).distance.max()), r.V))
    for conv, rp, dist, V in runs[1:]:
        assert conv == runs[0][0]
        assert abs(rp - runs[0][1]) <= 1e-6 * runs[0][1]
        assert abs(dist - runs[0][2]) <= 1e-6 * panel
        assert np.abs(V - runs[0][3]).max() <= 1e-6 * panel
