"""Step 4 through its one entry point and its command: fast against DR on a real roof."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import pqcad.api as api
from pqcad.cad import load_surface
from pqcad.errors import InputError
from pqcad.mesh.io import read_obj, write_obj
from pqcad.mesh.metrics import relative_planarity
from pqcad.planarize import planarize
from conftest import pqcad_run  # noqa: E402  (pqcad in this process)

ROOT = Path(__file__).resolve().parents[1]
FIX = ROOT / "fixtures"


@pytest.fixture(scope="module")
def roof_mesh():
    s = load_surface(FIX / "wave_roof.step")
    mesh = api.subdivide(api.topology(s, panel_size=1.2, levels=2, layout="grid"), s, levels=2)
    return s, mesh


@pytest.mark.slow
def test_fast_stays_on_the_surface_where_dr_leaves_it(roof_mesh):
    """About 2,300 subdivided wave-roof faces to rp 0.1 %: the fast solver's largest
    distance to the design surface is at most a fifth of the DR's."""
    s, mesh = roof_mesh
    assert 1800 <= len(mesh.F) <= 2800
    fast = planarize(mesh.V, mesh.F, 1e-3, method="fast", surface=s)
    # DR without a deviation limit (by default it stops where it leaves the surface)
    dr = planarize(mesh.V, mesh.F, 1e-3, method="dr", surface=s, max_iter=20000, max_deviation=math.inf)
    for r in (fast, dr):
        assert r.converged and relative_planarity(r.V, r.F).max() <= 1e-3 * (1 + 1e-9)
    print(f"max distance: fast {fast.max_surface_distance:.4g} m ({fast.iterations} it, {fast.seconds:.2f} s), "
          f"DR {dr.max_surface_distance:.4g} m ({dr.iterations} cycles, {dr.seconds:.2f} s)")
    assert fast.max_surface_distance <= 0.2 * dr.max_surface_distance
    # deterministic
    again = planarize(mesh.V, mesh.F, 1e-3, method="fast", surface=s)
    assert np.array_equal(again.V, fast.V)


def test_bad_tolerances_and_methods(roof_mesh):
    s, mesh = roof_mesh
    for tol in (0.0, -1.0, float("nan")):
        with pytest.raises(InputError, match="tolerance"):
            planarize(mesh.V, mesh.F, tol)
    with pytest.raises(InputError, match="unknown method"):
        planarize(mesh.V, mesh.F, 0.01, method="magic")
    with pytest.raises(InputError):
        planarize(mesh.V, mesh.F, 0.01, fixed=np.ones(len(mesh.V), bool))  # nothing can move


def test_cli_planarize(tmp_path, roof_mesh):
    s, mesh = roof_mesh
    src = tmp_path / "mesh.obj"
    write_obj(src, mesh.V, mesh.F)
    run = lambda *a: pqcad_run("planarize", *a)  # noqa: E731
    out = tmp_path / "planar.obj"
    p = run(src, "--surface", FIX / "wave_roof.step", "--tolerance", "0.2%", "-o", out, "--log", tmp_path / "l.csv")
    assert p.returncode == 0, p.stderr
    V, F = read_obj(out)
    assert relative_planarity(V, F).max() <= 0.002 * (1 + 1e-9)
    assert "relative_planarity" in p.stdout and (tmp_path / "l.csv").read_text().startswith("iteration")
    # a target out of reach with a tiny cycle cap: exit 3, the best result under a name saying so
    out2 = tmp_path / "p2.obj"
    p = run(src, "--tolerance", "0.0001%", "--method", "dr", "--max-iter", "3", "-o", out2, "-q")
    assert p.returncode == 3 and not out2.exists() and (tmp_path / "p2.NOT-REACHED.obj").exists()
    p = run(src, "--tolerance", "0%", "-o", tmp_path / "p3.obj")
    assert p.returncode == 2 and p.stderr.startswith("pqcad: ") and "Traceback" not in p.stderr


def test_run_settings_as_keywords_or_as_one_object_give_the_same_run():
    """The run settings (:class:`SolveSettings`) given as keywords or as ``settings=`` give
    the same mesh; a keyword neither they nor the method know is refused."""
    from pqcad.planarize import SolveSettings

    rng = np.random.default_rng(3)
    u, v = np.meshgrid(np.linspace(0, 4, 9), np.linspace(0, 3, 7), indexing="ij")
    V = np.column_stack([u.ravel(), v.ravel(), 0.1 * (u * v).ravel() + 0.02 * rng.standard_normal(u.size)])
    idx = np.arange(u.size).reshape(u.shape)
    F = np.column_stack([idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()])
    fixed = np.zeros(len(V), bool)
    fixed[[0, 8]] = True
    a = planarize(V, F, 1e-3, fixed=fixed, max_iter=7)
    b = planarize(V, F, 1e-3, settings=SolveSettings(fixed=fixed, max_iter=7))
    assert a.iterations == b.iterations <= 7
    assert np.array_equal(a.V, b.V)
    assert np.array_equal(a.V[fixed], V[fixed])
    with pytest.raises((TypeError, InputError)):
        planarize(V, F, 1e-3, max_iterations=7)
