"""panels.ifc (issue 29): IFC4 through IfcOpenShell, read back with IfcOpenShell itself:
schema validation with its WHERE rules, one IfcPlate per panel with the schedule's ids and
types, the model's unit, every plate where its panel is and of the STEP solid's volume
(OpenCascade's), IfcMembers along the edges; the CLI and bad input."""
from __future__ import annotations

import csv
import json

import ifcopenshell
import ifcopenshell.geom
import ifcopenshell.util.element as uel
import ifcopenshell.util.shape as ushape
import ifcopenshell.util.unit as uunit
import ifcopenshell.validate as ival
import numpy as np
import pytest
from OCP.BRepGProp import BRepGProp
from OCP.GProp import GProp_GProps

from pqcad import cli
from pqcad.cad.panels import write_panels_step
from pqcad.cad.xcaf import read_named_step
from pqcad.fabricate.ifc import verify_ifc, write_ifc
from pqcad.fabricate.panels import PanelOptions, build_panels
from pqcad.mesh import edges
from pqcad.mesh.io import write_obj
from pqcad.units import METRES_PER_UNIT
from conftest import pqcad_run  # noqa: E402  (pqcad in this process)


def curved_pq_mesh(n=5, m=4, h=1.5):
    """A translational paraboloid (every quad a planar trapezoid-like parallelogram), metres."""
    x, y = (np.arange(n + 1) - n / 2) * h, (np.arange(m + 1) - m / 2) * h
    a = np.c_[x, np.zeros_like(x), x ** 2 / 40]
    b = np.c_[np.zeros_like(y), y, y ** 2 / 30]
    V = (a[:, None] + b[None]).reshape(-1, 3)
    idx = np.arange((n + 1) * (m + 1)).reshape(n + 1, m + 1)
    F = np.c_[idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()]
    return V, F


def _strict_errors(path):
    log = ival.json_logger()
    ival.validate(ifcopenshell.open(str(path)), log, express_rules=True)
    return [s for s in log.statements if s.get("level", "error") == "error"]


def _occ_volume(shape):
    g = GProp_GProps()
    BRepGProp.VolumeProperties_s(shape, g)
    return g.Mass()


def _geometry(f, world=False):
    s = ifcopenshell.geom.settings()
    if world:
        s.set("use-world-coords", True)
    return {el.Tag: ifcopenshell.geom.create_shape(s, el).geometry for el in f.by_type("IfcPlate")}


@pytest.mark.parametrize("edges_kind", ["square", "mitre"])
def test_plates_validate_sit_on_their_panels_and_match_the_step_volumes(tmp_path, edges_kind):
    V, F = curved_pq_mesh()
    P = build_panels(V, F, 0.024, PanelOptions(edges=edges_kind, gap=0.004))
    names = [f"T{i % 3}" for i in range(P.count)]
    ifc = tmp_path / "p.ifc"
    info = write_ifc(ifc, P, "m", types=names)
    assert info["plates"] == P.count and not _strict_errors(ifc)
    f = ifcopenshell.open(str(ifc))
    assert f.schema == "IFC4" and uunit.calculate_unit_scale(f) == 1.0
    plates = f.by_type("IfcPlate")
    assert sorted(p.Tag for p in plates) == sorted(P.ids)
    assert {p.Tag: p.ObjectType for p in plates} == dict(zip(P.ids, names))
    # every plate in one assembly in the storey under site and building under the project
    asm = f.by_type("IfcElementAssembly")
    assert len(asm) == 1 and all(uel.get_aggregate(p) == asm[0] for p in plates)
    assert uel.get_container(asm[0]).is_a("IfcBuildingStorey")
    # the geometry where the panel is: every corner of both caps is a vertex of the plate
    world = _geometry(f, world=True)
    for i, tag in enumerate(P.ids):
        X = np.asarray(world[tag].verts).reshape(-1, 3)
        C = np.r_[P.bottom[i, :P.sizes[i]], P.top[i, :P.sizes[i]]]
        assert np.linalg.norm(X[:, None] - C[None], axis=2).min(axis=0).max() < 1e-9
    # volumes: IfcOpenShell's geometry engine against OpenCascade's of the STEP solids
    step = tmp_path / "p.step"
    write_panels_step(step, P, "m")
    occ = {it.name: _occ_volume(it.shape) for it in read_named_step(step)[0]}
    for tag, g in _geometry(f).items():
        assert ushape.get_volume(g) == pytest.approx(occ[tag], rel=1e-6)
    # the quantities and properties a BIM tool lists
    p0 = next(p for p in plates if p.Tag == P.ids[0])
    q = uel.get_psets(p0)
    assert q["Qto_PlateBaseQuantities"]["NetVolume"] == pytest.approx(P.volume[0], rel=1e-12)
    assert q["Qto_PlateBaseQuantities"]["NetArea"] == pytest.approx(P.area[0], rel=1e-12)
    assert q["Pset_pqcadPanel"]["PanelId"] == P.ids[0] and q["Pset_pqcadPanel"]["Type"] == "T0"
    assert verify_ifc(ifc, P, "m")["max_volume_error"] < 1e-9


@pytest.mark.parametrize("unit", ["mm", "ft", "in"])
def test_the_model_unit_is_the_files(tmp_path, unit):
    k = 1.0 / METRES_PER_UNIT[unit]
    V, F = curved_pq_mesh()
    P = build_panels(V * k, F, 0.024 * k)
    ifc = tmp_path / "p.ifc"
    write_ifc(ifc, P, unit)
    f = ifcopenshell.open(str(ifc))
    assert uunit.calculate_unit_scale(f) == pytest.approx(METRES_PER_UNIT[unit], rel=1e-12)
    vol_m3 = sum(ushape.get_volume(g) for g in _geometry(f).values())  # the engine works in metres
    assert vol_m3 == pytest.approx(P.volume.sum() * METRES_PER_UNIT[unit] ** 3, rel=1e-6)
    assert not _strict_errors(ifc)


def test_zero_thickness_plates_and_members_along_every_edge(tmp_path):
    V, F = curved_pq_mesh(3, 3)
    P = build_panels(V, F, 0.0)
    ifc = tmp_path / "p.ifc"
    info = write_ifc(ifc, P, "m", members=(0.06, 0.12))
    f = ifcopenshell.open(str(ifc))
    assert len(f.by_type("IfcPlate")) == P.count
    assert len(f.by_type("IfcMember")) == info["members"] == len(edges(F))
    s = ifcopenshell.geom.settings()
    for m in f.by_type("IfcMember")[:5]:  # a 60 x 120 mm bar as long as its edge
        a, b = map(int, m.Name.split()[1].split("-"))
        vol = ushape.get_volume(ifcopenshell.geom.create_shape(s, m).geometry)
        assert vol == pytest.approx(0.06 * 0.12 * np.linalg.norm(V[a] - V[b]), rel=1e-9)
    assert not _strict_errors(ifc)


def test_the_same_panels_give_the_same_bytes(tmp_path):
    V, F = curved_pq_mesh()
    P = build_panels(V, F, 0.01)
    write_ifc(tmp_path / "a.ifc", P, "m")
    write_ifc(tmp_path / "b.ifc", P, "m")
    assert (tmp_path / "a.ifc").read_bytes() == (tmp_path / "b.ifc").read_bytes()


def test_pqcad_panels_writes_the_ifc_with_the_schedule_types(tmp_path):
    V, F = curved_pq_mesh()
    obj = tmp_path / "m.obj"
    write_obj(obj, V, F, unit="m")
    out = tmp_path / "p.step"
    code = cli.main(["panels", str(obj), "--thickness", "20mm", "-o", str(out), "--schedule", str(tmp_path / "s.csv"),
                     "--ifc", str(tmp_path / "p.ifc"), "--members", "50x100mm", "-q"])
    assert code == 0
    f = ifcopenshell.open(str(tmp_path / "p.ifc"))
    rows = [r for r in csv.DictReader(open(tmp_path / "s.csv")) if r["id"] != "TOTAL"]
    assert {p.Tag: p.ObjectType for p in f.by_type("IfcPlate")} == {r["id"]: r["type"] for r in rows}
    assert len({r["type"] for r in rows}) < len(rows)  # the paraboloid's symmetry repeats panels
    assert len(f.by_type("IfcMember")) == len(edges(F))


@pytest.mark.parametrize("extra, what", [(["--members", "0x100mm"], "--members"), (["--members", "60mm"], "--members"),
                                         (["--type-tolerance", "0"], "--type-tolerance"),
                                         (["--type-tolerance=-2mm"], "--type-tolerance")])
def test_bad_ifc_options_exit_2_and_write_nothing(tmp_path, extra, what):
    V, F = curved_pq_mesh()
    obj = tmp_path / "m.obj"
    write_obj(obj, V, F, unit="m")
    r = pqcad_run("panels", str(obj), "--thickness", "20mm", "-o",
                        str(tmp_path / "p.step"), "--ifc", str(tmp_path / "p.ifc"), *extra)
    assert r.returncode == 2 and what in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert sorted(x.name for x in tmp_path.iterdir()) == ["m.obj"]


def test_the_default_job_writes_panels_ifc_that_validates(tmp_path):
    out = tmp_path / "o"
    assert cli.main(["panelize", "-o", str(out), "-q", "--panel-size", "3m"]) == 0
    rep = json.loads((out / "report.json").read_text())
    assert "panels.ifc" in rep["outputs"] and rep["panels"]["verified"]["ifc"]["plates"] == rep["panels"]["count"]
    f = ifcopenshell.open(str(out / "panels.ifc"))
    log = ival.json_logger()
    ival.validate(f, log)
    assert not [s for s in log.statements if s.get("level", "error") == "error"]
    sched = json.loads((out / "schedule.json").read_text())["panels"]
    assert {p.Tag: p.ObjectType for p in f.by_type("IfcPlate")} == {r["id"]: r["type"] for r in sched}
    vol = {r["id"]: r["volume"] for r in sched}
    for tag, g in _geometry(f).items():
        assert ushape.get_volume(g) == pytest.approx(vol[tag], rel=1e-6)
    r = rep["repetition"]
    assert 1 <= r["panel_types"] <= r["panels"] == rep["panels"]["count"] and r["node_types"] >= 1
    assert (out / "types.png").stat().st_size > 0


def test_a_mesh_with_rejected_faces_gives_one_plate_per_accepted_panel(tmp_path):
    """Faces that cannot become panels (tests/test_degrade.py's mesh: a degenerate face and a
    bow-tie) are left out of the IFC as of the STEP; its members follow the accepted faces."""
    import sys as _sys

    _sys.path.insert(0, str(__import__("pathlib").Path(__file__).parent))
    from test_degrade import bad_mesh

    V, F, expect = bad_mesh()
    P = build_panels(V, F, 0.01, rejects=True)
    assert P.count == len(F) - len(expect)
    ifc = tmp_path / "p.ifc"
    write_ifc(ifc, P, "m", members=(0.05, 0.1))
    f = ifcopenshell.open(str(ifc))
    assert sorted(p.Tag for p in f.by_type("IfcPlate")) == sorted(P.ids)
    assert len(f.by_type("IfcMember")) == len(edges(P.F))
    assert verify_ifc(ifc, P, "m")["volumes_checked"] == P.count and not _strict_errors(ifc)
