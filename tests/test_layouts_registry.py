"""The crude-mesh layouts are a registry (issue 28, :mod:`pqcad.topology.layouts`).

Every registered layout is offered by the command line and accepted by the parameter
check; an unknown one exits 2 with one line naming it; a layout registered from outside
(here a toy one, the iso grid) works through ``crude_mesh`` and ``pqcad topology`` and is
gone once removed; ``pqcad topology --layout auto`` makes the crude mesh ``pqcad panelize``
makes (both through the ``auto`` entry: the candidates compared after subdivision).
"""
from __future__ import annotations

import ast
import contextlib

import numpy as np
import pytest

from pqcad import cli
from pqcad.errors import InputError
from pqcad.mesh import Mesh
from pqcad.mesh.io import read_obj
from pqcad.pipeline import params
from pqcad.topology import iso_grid_layout
from pqcad.topology.auto import crude_mesh
from pqcad.topology.layouts import LAYOUTS, Layout, layout_names, register, unregister
from conftest import FIX, ROOT  # noqa: E402  (shared test paths)

ROOF = str(FIX / "wave_roof.step")


def _help(capsys, command) -> str:
    assert cli.main([command, "--help"]) == 0
    return " ".join(capsys.readouterr().out.split())  # argparse wraps lines


def _toy_build(surface, panel_size, levels, **options):
    V, F, uv = iso_grid_layout(surface, panel_size, levels)
    return Mesh(V, F, uv, {"ran": "toy", "why": "the toy layout of a test"})


@contextlib.contextmanager
def _toy():
    """The layout ``toy`` (the iso grid) registered while the block runs, removed after it."""
    register(Layout("toy", "the iso grid (a test's toy layout)", _toy_build))
    try:
        yield LAYOUTS["toy"]
    finally:
        unregister("toy")


def test_the_built_in_layouts_are_registered():
    assert list(LAYOUTS)[:4] == ["auto", "grid", "lpc", "bottom-up"]
    assert LAYOUTS["auto"].choose is not None and LAYOUTS["lpc"].network
    assert [n for n, lay in LAYOUTS.items() if lay.shell] == ["auto", "grid"]
    assert [n for n, lay in LAYOUTS.items() if lay.bottom_up] == ["bottom-up"]


def test_every_layout_is_offered_by_the_cli_and_accepted_by_params(capsys, tmp_path):
    topo_help, panelize_help = _help(capsys, "topology"), _help(capsys, "panelize")
    assert "--layout {" + ",".join(layout_names(topology=True)) + "}" in topo_help
    assert "--layout {" + ",".join(LAYOUTS) + "}" in panelize_help
    for name, lay in LAYOUTS.items():
        assert f"{name}: {' '.join(lay.help.split())}" in panelize_help
        p = params.PanelizeParams.parse({"surface": ROOF, "outdir": str(tmp_path / "run"), "layout": name})
        assert p.layout == name
        raw = {"surface": ROOF, "panel_size": "6m", "output": str(tmp_path / "c.obj"), "layout": name}
        if lay.bottom_up:  # a panelize method: pqcad topology neither offers nor takes it
            assert f"{name}:" not in topo_help
            with pytest.raises(InputError, match="panelize method"):
                params.TopologyParams.parse(raw)
        else:
            assert f"{name}: {' '.join(lay.help.split())}" in topo_help
            assert params.TopologyParams.parse(raw).layout == name


@pytest.mark.parametrize("command", ["topology", "panelize"])
def test_an_unknown_layout_exits_2_with_one_line_naming_it(capsys, tmp_path, command):
    out = ["-o", str(tmp_path / ("c.obj" if command == "topology" else "run"))]
    size = ["--panel-size", "6m"] if command == "topology" else []
    assert cli.main([command, ROOF, *size, *out, "--layout", "nosuch"]) == 2
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if "nosuch" in ln]
    assert len(lines) == 1 and lines[0].startswith("pqcad: ") and "Traceback" not in err, err
    assert not (tmp_path / "c.obj").exists() and not (tmp_path / "run").exists()


def test_an_unknown_layout_in_python_names_the_registered_ones(wave_roof, tmp_path):
    import re

    from pqcad.topology.layouts import layout_names

    names = list(layout_names())
    assert names[:4] == ["auto", "grid", "lpc", "bottom-up"] and "patches" in names
    listed = ", ".join(names[:-1]) + " or " + names[-1]
    with pytest.raises(InputError, match="^" + re.escape(f"unknown layout 'nosuch' ({listed})") + "$"):
        crude_mesh(wave_roof, 6.0, 1, layout="nosuch")
    with pytest.raises(InputError, match="^" + re.escape(f"--layout must be one of {', '.join(names)}, got 'nosuch'")
                       + "$"):
        params.PanelizeParams.parse({"surface": ROOF, "outdir": str(tmp_path / "run"), "layout": "nosuch"})


def test_a_name_is_registered_once():
    with pytest.raises(ValueError, match="registered already"):
        register(Layout("grid", "another grid", _toy_build))
    with pytest.raises(ValueError, match="one word"):
        register(Layout("two words", "no", _toy_build))
    assert LAYOUTS["grid"].help == "the iso-parametric grid, spaced by arclength"


def test_a_registered_layout_works_through_crude_mesh_and_the_cli(capsys, tmp_path, wave_roof):
    V, F, _ = iso_grid_layout(wave_roof, 6.0, 1)
    obj = tmp_path / "toy.obj"
    with _toy():
        m = crude_mesh(wave_roof, 6.0, 1, layout="toy")
        assert np.array_equal(m.V, V) and np.array_equal(m.F, F)
        assert m.info["layout"] == "toy" and m.info["ran"] == "toy" and m.info["crude_edge"] == 12.0
        assert "toy: the iso grid" in _help(capsys, "topology")
        assert params.PanelizeParams.parse({"surface": ROOF, "outdir": str(tmp_path / "run"), "layout": "toy"})
        code = cli.main(["topology", ROOF, "--panel-size", "6m", "--levels", "1", "--layout", "toy", "-o", str(obj)])
        run = capsys.readouterr()
        assert code == 0 and run.out.startswith(f"{obj}: "), run.err
        V2, F2 = read_obj(obj)
        assert np.allclose(V2, V, rtol=0, atol=1e-9) and np.array_equal(F2, F)
    assert "toy" not in LAYOUTS and "toy" not in _help(capsys, "topology")
    assert cli.main(["topology", ROOF, "--panel-size", "6m", "--layout", "toy", "-o", str(tmp_path / "x.obj")]) == 2
    assert "invalid choice: 'toy'" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.parametrize("layout", layout_names(topology=True))
@pytest.mark.parametrize("fixture,panel", [("wave_roof", "6m"), ("court_roof", "8m")])
def test_topology_and_panelize_write_the_same_crude_mesh(tmp_path, capsys, layout, fixture, panel):
    """``pqcad topology --layout X`` and ``pqcad panelize --layout X`` give byte-identical
    crude.obj for every registered layout (one step function, one writer), on two fixtures.
    (``auto`` used to be the curvature-aligned lattice alone in ``topology`` and its
    comparison with the grid in ``panelize``: the same flag, two crude meshes.) The target is
    loose (5 %) so that no recovery of step 4 lays another layout; the LPC network is coarse at
    these sizes (its job may end at exit 3 with faces rejected: the crude mesh is the same)."""
    surface = str(FIX / f"{fixture}.step")
    topo = tmp_path / "crude.obj"
    assert cli.main(["topology", surface, "--panel-size", panel, "--levels", "1", "--layout", layout,
                     "-o", str(topo)]) == 0
    assert cli.main(["panelize", surface, "--panel-size", panel, "--levels", "1", "--layout", layout,
                     "--tolerance", "5%", "-o", str(tmp_path / "run"), "-q"]) in (0, 3), capsys.readouterr().err
    assert topo.read_bytes() == (tmp_path / "run" / "crude.obj").read_bytes()


def test_the_freecad_macro_offers_only_registered_layouts():
    """The macro runs in FreeCAD's own Python and never imports pqcad: its list is its own,
    but every name on it must be one pqcad panelize takes."""
    tree = ast.parse((ROOT / "scripts" / "freecad" / "PQPanelize.FCMacro").read_text(encoding="utf-8"))
    found = [ast.literal_eval(n.value) for n in tree.body if isinstance(n, ast.Assign)
             and any(isinstance(t, ast.Name) and t.id == "LAYOUTS" for t in n.targets)]
    assert len(found) == 1 and found[0] and set(found[0]) <= set(LAYOUTS), found
