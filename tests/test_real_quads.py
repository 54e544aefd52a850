"""A real hull at 1/30 of its size with no quad split (``--split-quads 0``): the default
layout reaches 1 % within 5 % of the panel of the surface. (Its pointed ends keep the
lattice ring's triangles; the BladeX blade at exactly 1/30 still ends at exit 3 this way:
issue 26's anisotropic sizes are what it needs.)"""
from __future__ import annotations

import json

import pytest

import pqcad
from pqcad.mesh.io import read_obj
from pqcad.mesh.metrics import relative_planarity
from conftest import REAL  # noqa: E402  (shared test paths)
from conftest import pqcad_run  # noqa: E402  (pqcad in this process)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["hullmod_rhino_hull.igs"])
def test_real_face_no_quad_split_at_one_percent(tmp_path, name):
    s = pqcad.load(REAL / name)
    panel = s.size / 30.0
    out = tmp_path / "o"
    r = pqcad_run("panelize", str(REAL / name), "-o", str(out),
                        "--panel-size", repr(panel), "--tolerance", "1%", "--split-quads", "0", "--thickness", "0",
                        "-q")
    assert r.returncode == 0, r.stderr
    rep = json.loads((out / "report.json").read_text())
    V, F = read_obj(out / "planar.obj")[:2]
    Fs = read_obj(out / "subdivided.obj")[1]
    assert len(F) == len(Fs) and ((F >= 0).sum(axis=1) == (Fs >= 0).sum(axis=1)).all()  # every face as laid
    assert "split" not in rep["planarize"] and rep.get("rejects", {}).get("count", 0) == 0
    assert relative_planarity(V, F).max() <= 0.01 * (1 + 1e-9)
    assert s.closest_point(V).distance.max() <= 0.05 * panel
