"""The registry of the panels job's outputs (issue 28): a writer registered once is a flag of
``pqcad panels``, a file of every ``panelize`` job and of ``write_panels``, written into the
job's one set (before the STEP if it says so, else after the STEP verified); nothing else is
touched to add a format. Real panels, real STEP files read back by OpenCascade."""
from __future__ import annotations

import json

import pytest

from pqcad import cli
from pqcad.errors import InputError
from pqcad.fabricate import (PanelOutputs, Writer, register_writer, run_panels, unregister_writer, write_panels,
                             writer_names)
from pqcad.mesh.io import write_obj
from conftest import cube  # noqa: E402  (shared test meshes)


def _count(ctx, path):
    """A toy format: the panel count and every id, one a line."""
    P = ctx.panels
    path.write_text(f"{P.count}\n" + "\n".join(P.ids) + "\n")
    return {"panels": P.count}


@pytest.fixture
def toy():
    w = register_writer(Writer("count", "{stem}.count.txt", "COUNT.txt", "the panel count and ids", _count))
    yield w
    unregister_writer("count")


def _flags(argv):
    sub = next(a for a in cli.build_parser(argv)._actions if a.dest == "command").choices["panels"]
    return {o for a in sub._actions for o in a.option_strings}


def test_the_built_in_writers_are_registered_in_order():
    assert writer_names() == ("dxf", "schedule", "json", "ifc")
    assert {"--dxf", "--schedule", "--json", "--ifc"} <= _flags(["panels"])
    with pytest.raises(InputError, match="unknown output"):
        PanelOutputs("p.step", {"pdf": "p.pdf"})
    with pytest.raises(InputError, match="taken"):
        register_writer(Writer("ifc", "x.ifc", "X", "again", _count))


def test_a_registered_writer_is_a_flag_and_writes_in_the_set(tmp_path, toy):
    """The toy writer: ``pqcad panels --count`` (in-process, the registry this test filled) writes
    it beside a STEP that reads back; ``write_panels`` and ``run_panels`` take it by name."""
    V, F = cube()
    write_obj(tmp_path / "cube.obj", V, F, unit="m")
    assert "--count" in _flags(["panels"]) and "--count" in _flags(None)
    assert "--count" not in _flags(["planarize"])  # another command's parse leaves the registry alone
    code = cli.main(["panels", str(tmp_path / "cube.obj"), "--thickness", "10mm", "-o", str(tmp_path / "p.step"),
                     "--count", str(tmp_path / "c.txt"), "-q"])
    assert code == 0
    lines = (tmp_path / "c.txt").read_text().split()
    assert lines[0] == "6" and len(lines) == 7
    from pqcad.cad.panels import verify_step

    P, _, check, _ = run_panels(V, F, PanelOutputs(tmp_path / "q.step", {"count": tmp_path / "q.txt"}), 0.01, "m")
    assert check["count"] == {"panels": 6} and verify_step(tmp_path / "q.step", P, unit="m")["ok"]
    write_panels((V, F), tmp_path / "r.step", "5mm", count=tmp_path / "r.txt", schedule=tmp_path / "r.csv")
    assert (tmp_path / "r.txt").read_text().split()[0] == "6" and (tmp_path / "r.csv").exists()


def test_a_first_writer_refusing_leaves_nothing(tmp_path):
    """A writer marked ``first`` runs before the STEP: its refusal (bad input) ends the command
    with exit 2 and no file of the set written."""
    def refuse(ctx, path):
        raise InputError(f"{path.name}: refused by the test writer")

    register_writer(Writer("nope", "nope.txt", "NOPE", "refuses", refuse, first=True))
    try:
        V, F = cube()
        write_obj(tmp_path / "cube.obj", V, F, unit="m")
        code = cli.main(["panels", str(tmp_path / "cube.obj"), "--thickness", "10mm", "-o", str(tmp_path / "p.step"),
                         "--schedule", str(tmp_path / "p.csv"), "--nope", str(tmp_path / "n.txt"), "-q"])
    finally:
        unregister_writer("nope")
    assert code == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cube.obj"]


@pytest.mark.slow
def test_a_registered_writer_is_a_file_of_every_panelize_job(tmp_path, toy):
    """``panelize`` writes every registered output into its folder, named by the STEP's stem,
    listed in report.json's outputs."""
    from pqcad import pipeline

    out = tmp_path / "o"
    r = pipeline.panelize_files(None, out, panel_size="6m", tolerance="2%", levels=0)
    stem = "panels" if r.ok else "panels.NOT-REACHED"
    f = out / f"{stem}.count.txt"
    assert f.exists() and int(f.read_text().split()[0]) == r.panels
    rep = json.loads((out / "report.json").read_text())
    assert f.name in rep["outputs"] and rep["panels"]["verified"]["count"] == {"panels": r.panels}
