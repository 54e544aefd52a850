"""Every subcommand checks every parameter once, before any work (pqcad.pipeline.params).

A bad value (negative, zero where meaningless, not a number, an unknown unit) exits 2 with
one line naming the option, within the parameter check, with nothing created. (How fast
that is belongs to the benchmarks: no test asserts wall-clock time.) The frozen parameter objects convert lengths once the unit is known.
"""
from __future__ import annotations

import dataclasses
import os
import time

import pytest

from pqcad import cli
from pqcad.errors import InputError
from pqcad.pipeline import params
from conftest import FIX  # noqa: E402  (shared test paths)

ROOF = str(FIX / "wave_roof.step")

BAD = {
    "info": [("--crease", "-1"), ("--crease", "abc"), ("--crease", "200")],
    "topology": [("--panel-size", v) for v in ("-1", "0", "abc", "2zz", "nan")] + [("--levels", "-1")],
    "lpc": [("--step", "0"), ("--step", "-0.1"), ("--spacing", "abc"), ("--spacing", "3zz"), ("--seed-grid", "1"),
            ("--grow", "-1"), ("--grow-alpha", "nan"), ("--grow-alpha", "-2"), ("--steps", "0"), ("--grow-h", "-1m")],
    "subdivide": [("--levels", "-1"), ("--smooth", "-2")],
    "planarize": [("--tolerance", v) for v in ("0", "-1%", "abc", "2zz")]
    + [("--max-iter", "0"), ("--max-iter", "-5"), ("--max-deviation", "-1cm"), ("--max-deviation", "0%")],
    "panels": [("--thickness", "-1mm"), ("--thickness", "abc"), ("--gap", "-10mm"), ("--gap", "3zz"),
               ("--density", "-5"), ("--density", "abc"), ("--sheet", "3x"), ("--sheet", "axb"),
               ("--tolerance", "-1mm")],
    "panelize": [("--split-quads", v) for v in ("-5%", "150%", "abc", "2")],
}
CASES = [(cmd, o, v) for cmd, rows in BAD.items() for o, v in rows]


def _args(cmd, mesh, out):
    if cmd == "info":
        return ["info", ROOF, "--shell"]
    if cmd in ("topology", "lpc"):
        base = [cmd, ROOF, "-o", str(out / ("x.obj" if cmd == "topology" else "x.step"))]
        return base + (["--panel-size", "6m"] if cmd == "topology" else [])
    if cmd == "panelize":
        return [cmd, ROOF, "-o", str(out / "run")]
    extra = {"planarize": ["--tolerance", "1%"], "panels": ["--thickness", "24mm"]}.get(cmd, [])
    return [cmd, str(mesh), "--surface", ROOF, "-o", str(out / ("x.step" if cmd == "panels" else "x.obj"))] + extra


@pytest.mark.parametrize("cmd,option,value", CASES, ids=[f"{c} {o}={v}" for c, o, v in CASES])
def test_bad_parameter_exits_2_before_any_work(capsys, tmp_path, cmd, option, value):
    mesh = tmp_path / "m.obj"
    mesh.write_text("# unit: m\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n")
    out = tmp_path / "out"
    out.mkdir()
    code = cli.main(_args(cmd, mesh, out) + [f"{option}={value}"])
    err = capsys.readouterr().err
    assert code == 2, err
    last = err.strip().splitlines()[-1]
    assert last.startswith("pqcad: ") and "Traceback" not in err
    assert option in err or "argument" in err, err
    assert os.listdir(out) == [] and sorted(os.listdir(tmp_path)) == ["m.obj", "out"]


def test_parameters_are_frozen_and_convert_once_the_unit_is_known(tmp_path):
    p = params.PanelizeParams.parse({"surface": ROOF, "outdir": tmp_path / "o", "panel_size": "1500mm",
                                     "thickness": "1in", "gap": 0.01, "tolerance": "2mm", "max_deviation": "2.5%"})
    assert p.panel_size.to("m") == pytest.approx(1.5) and p.panel_size.to("mm") == pytest.approx(1500.0)
    assert p.panel.thickness.to("mm") == pytest.approx(25.4)
    assert p.panel.gap.to("m") == 0.01 and p.panel.gap.to("mm") == 0.01  # a bare number is in the model unit
    assert p.tolerance.kind == "absolute" and p.tolerance.value("mm") == pytest.approx(2.0)
    assert p.max_deviation.to("m", 1.5) == pytest.approx(0.0375)
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.levels = 3
    with pytest.raises(InputError, match="--method"):
        params.PanelizeParams.parse({"surface": ROOF, "outdir": tmp_path / "o", "method": "shapeup"})
    with pytest.raises(InputError, match="file not found"):
        params.PanelizeParams.parse({"surface": tmp_path / "none.step", "outdir": tmp_path / "o"})
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("argv, cls", [
    (["panelize"], params.PanelizeParams),
    (["topology", str(FIX / "wave_roof.step"), "--panel-size", "3m", "-o", "c.obj"], params.TopologyParams),
    (["lpc", str(FIX / "wave_roof.step")], params.LpcParams),
])
def test_command_line_and_python_defaults_are_the_same(tmp_path, monkeypatch, argv, cls):
    """One table of defaults (pqcad.defaults): the command line with no options and Python
    with no keywords give the same checked parameters."""
    monkeypatch.chdir(tmp_path)
    args = cli.build_parser(argv).parse_args(argv)
    raw = {k: v for k, v in vars(args).items() if k != "func"}
    given = {"panelize": {}, "topology": {"surface": raw.get("surface"), "panel_size": "3m", "output": "c.obj"},
             "lpc": {"surface": raw.get("surface")}}[argv[0]]
    if argv[0] == "panelize":
        raw["outdir"] = args.output
    assert cls.parse(raw) == cls.parse(given)
