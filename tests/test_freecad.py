"""The FreeCAD macro scripts/freecad/PQPanelize.FCMacro, in a real FreeCAD (Debian 0.20).

FreeCAD runs in its own processes, as a user runs it: headless with ``freecadcmd`` and the
GUI under ``xvfb-run``. Each run gets its own HOME; parameters go by environment variables
(freecadcmd takes no script arguments and exits 0 whatever the script did, so a driver
script writes its findings to a JSON file, read here, and ends with ``os._exit``). The macro
runs the ``pqcad`` of this venv (PQCAD_CMD) in a separate process. Small jobs: the wave roof
with 4 m panels and one subdivision level.

What is checked inside FreeCAD: the "PQ panels" group, one Part::Feature per panel labelled
by the STEP name (P-0001 ...), as many as report.json counts, every face a Part.Plane, valid
solids on the roof (in mm: FreeCAD's unit); on a clash with an earlier run the labels get a
" (2)" suffix; exit code 3 (tolerance not reached) still imports the NOT-REACHED panels;
pqcad's rejects as red outlines at the centres report.json gives; a lone face of a STEP
(the hypar fixture); errors (no face, pqcad missing, panel size 0: not remembered) in one line.
In the GUI (Xvfb): the Task panel, colours of the view objects against pqcad's ramp of the
schedule's planarity (computed here), one undo step. The 1,280 panels of the roof at 1.5 m
(the macro's own time, event-loop stalls) are measured by ``scripts/bench_freecad.py``, not
here. PQOpenPanels.py, the way to open panels.step in FreeCAD 0.20, is checked on its own.

The tests skip, saying why, only where FreeCAD is not installed (``freecadcmd`` not on PATH):
``apt-get install -y --no-install-recommends freecad xvfb xauth``.
"""
import json
import os
import re
import shlex
import shutil
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from conftest import ROOT  # noqa: E402  (shared test paths)

MACRO = ROOT / "scripts" / "freecad" / "PQPanelize.FCMacro"
WAVE_STEP = ROOT / "fixtures" / "wave_roof.step"
FREECADCMD = shutil.which("freecadcmd")

pytestmark = pytest.mark.skipif(
    FREECADCMD is None,
    reason="FreeCAD not found (no freecadcmd on PATH): "
           "apt-get install -y --no-install-recommends freecad xvfb xauth")

SMALL = {"PQCAD_PANEL_SIZE": "4m", "PQCAD_LEVELS": "1", "PQCAD_TOLERANCE": "1%", "PQCAD_THICKNESS": "24mm",
         "PQCAD_LAYOUT": "grid"}
OPEN_PANELS = ROOT / "scripts" / "freecad" / "PQOpenPanels.py"
# a lone anticlastic B-spline face (one face, no shell joining it to others), metres: 16 m x 16 m
LONE = ROOT / "fixtures" / "hyperbolic_paraboloid.step"
# the wave roof in FreeCAD's mm: 120 m x 24 m, z 3.73 .. 9.86 m
ROOF_BOX = ((0.0, -12000.0, 3731.0), (120000.0, 12000.0, 9855.0))


def pqcad_cmd():
    """The pqcad of the Python running the tests (this checkout), else pqcad on PATH."""
    here = Path(sys.executable).parent / "pqcad"
    if here.is_file():
        return str(here)
    found = shutil.which("pqcad")
    assert found, "pqcad is not installed beside this Python nor on PATH"
    return found


def fc_env(tmp_path, **extra):
    """A clean environment for FreeCAD: own HOME and TMPDIR (the macro's temporary folders are
    the test's alone, not another test's running beside it), no Python/library overrides, no
    stray PQCAD_*."""
    drop = ("PYTHONHOME", "PYTHONPATH", "LD_LIBRARY_PATH")
    env = {k: v for k, v in os.environ.items() if k not in drop and not k.startswith("PQCAD_")}
    home, tmp = tmp_path / "home", fc_tmp(tmp_path)
    home.mkdir(exist_ok=True)
    tmp.mkdir(exist_ok=True)
    env.update(HOME=str(home), TMPDIR=str(tmp), PQCAD_CMD=pqcad_cmd(), QTWEBENGINE_DISABLE_SANDBOX="1")
    env.update({k: str(v) for k, v in extra.items()})
    return env


def fc_tmp(tmp_path) -> Path:
    """The TMPDIR :func:`fc_env` gives FreeCAD (and the pqcad it runs)."""
    return tmp_path / "tmp"


def run_fc(argv, env, timeout=120):
    t = time.monotonic()
    p = subprocess.run(argv, check=False, env=env, capture_output=True, timeout=timeout, cwd=env["HOME"])
    out = p.stdout.decode("utf-8", "replace")
    err = p.stderr.decode("utf-8", "replace")
    return p.returncode, out, err, time.monotonic() - t


def tail(text, n=3000):
    return text[-n:]


def step_names(path):
    return re.findall(r"PRODUCT\s*\(\s*'([^']*)'", Path(path).read_text(encoding="latin-1"))


# ----------------------------------------------------------------------------- driver code
# Runs inside FreeCAD: collects what a group of panels looks like, as plain JSON.
COLLECT = textwrap.dedent("""
    import json, os, sys, traceback
    import FreeCAD, Part

    def collect(doc, label):
        groups = [o for o in doc.Objects if o.Label == label]
        if not groups:
            return None
        g = groups[0]
        panels = []
        for o in g.Group:
            s = o.Shape
            panels.append({
                "label": o.Label, "type": o.TypeId, "panel_name": getattr(o, "PanelName", None),
                "solids": len(s.Solids), "valid": s.isValid(), "volume": s.Volume,
                "faces": len(s.Faces),
                "planar_faces": sum(isinstance(f.Surface, Part.Plane) for f in s.Faces),
                "bbox": [s.BoundBox.XMin, s.BoundBox.YMin, s.BoundBox.ZMin,
                         s.BoundBox.XMax, s.BoundBox.YMax, s.BoundBox.ZMax],
            })
        return {"label": g.Label, "type": g.TypeId, "status": getattr(g, "Status", None),
                "count_property": getattr(g, "PanelCount", None), "report": getattr(g, "Report", None),
                "panels_file": getattr(g, "PanelsFile", None), "source": getattr(g, "Source", None),
                "panels": panels}

    def run_macro(env):
        os.environ.update(env)
        g = {"__name__": "__main__", "__file__": MACRO}
        with open(MACRO, encoding="utf-8") as fh:
            exec(compile(fh.read(), MACRO, "exec"), g)
        return g.get("PQCAD_RESULT")

    def finish(result):
        with open(os.environ["PQCAD_TEST_RESULT"], "w") as fh:
            json.dump(result, fh, indent=1)
        sys.stdout.flush()
        sys.stderr.flush()
        import ctypes
        ctypes.CDLL(None).fflush(None)  # C stdio too: FreeCAD's Console writes there
        os._exit(0)
    """)


def write_driver(tmp_path, body):
    path = tmp_path / "driver.py"
    path.write_text(f"MACRO = {str(MACRO)!r}\nWAVE = {str(WAVE_STEP)!r}\n" + COLLECT + textwrap.dedent(body))
    return path


def read_result(tmp_path, rc, out, err):
    res_path = tmp_path / "result.json"
    assert res_path.is_file(), f"the FreeCAD driver wrote no result (rc {rc})\n{tail(out)}\n{tail(err)}"
    res = json.loads(res_path.read_text())
    assert "error" not in res, res["error"] + "\n" + tail(out)
    return res


def reopen_group(tmp_path, saved, label):
    """Open a saved FreeCAD document in a second freecadcmd and collect the group ``label``.

    Returns
    -------
    the collected group, and the seconds the second freecadcmd took
    """
    driver = write_driver(tmp_path, f"""
        res = {{}}
        try:
            doc = FreeCAD.openDocument({str(saved)!r})
            res["group"] = collect(doc, {label!r})
        except Exception:
            res["error"] = traceback.format_exc()
        finish(res)
        """)
    rc, out, err, secs = run_fc([FREECADCMD, str(driver)], fc_env(tmp_path, PQCAD_TEST_RESULT=tmp_path / "result.json"))
    return read_result(tmp_path, rc, out, err)["group"], secs


def check_group(group, outdir, label="PQ panels", suffix="", status="ok"):
    """The group in FreeCAD against report.json and the STEP file pqcad wrote."""
    report = json.loads((outdir / "report.json").read_text())
    assert report["status"] == status
    step = outdir / report["panels"]["file"]
    names = step_names(step)
    n = report["panels"]["count"]
    assert group is not None, f"no group {label!r} in the document"
    assert group["label"] == label and group["type"] == "App::DocumentObjectGroup"
    assert group["status"] == status and group["count_property"] == n
    assert group["report"] == str(outdir / "report.json") and group["panels_file"] == str(step)
    panels = group["panels"]
    assert len(panels) == n == len(names) > 50
    assert [p["label"] for p in panels] == [nm + suffix for nm in names]
    assert [p["panel_name"] for p in panels] == names
    assert names[0] == "P-0001" and all(re.fullmatch(r"P-\d{4}", nm) for nm in names)
    (x0, y0, z0), (x1, y1, z1) = ROOF_BOX
    slack = 200.0  # mm: thickness 24 mm plus the distance of the panels to the roof
    for p in panels:
        assert p["type"] == "Part::Feature" and p["solids"] == 1 and p["valid"], p
        assert p["faces"] >= 6 and p["planar_faces"] == p["faces"], p  # every face a Part.Plane
        assert p["volume"] > 0
        bx = p["bbox"]
        assert x0 - slack <= bx[0] and bx[3] <= x1 + slack and y0 - slack <= bx[1] and bx[4] <= y1 + slack
        assert z0 - slack <= bx[2] and bx[5] <= z1 + slack, bx
        assert 2000.0 < max(bx[3] - bx[0], bx[4] - bx[1]) < 12000.0, bx  # about 4 m panels, in mm
    return report


# ----------------------------------------------------------------------------- headless
@pytest.mark.slow
def test_headless_in_process(tmp_path):
    """freecadcmd: a B-spline face in a document, the macro twice, checked in the same process.

    Run 1: the group "PQ panels" of P-0001 ... Run 2 (PQCAD_MAX_ITER=1: tolerance not
    reached, exit 3): the NOT-REACHED panels, in "PQ panels (2)" with labels "P-0001 (2)" ...
    since run 1 holds the plain names.
    """
    out1, out2 = tmp_path / "out1", tmp_path / "out2"
    driver = write_driver(tmp_path, f"""
        res = {{}}
        try:
            doc = FreeCAD.newDocument("Roof")
            shape = Part.Shape()
            shape.read(WAVE)
            roof = doc.addObject("Part::Feature", "Roof")
            roof.Shape = shape
            doc.recompute()
            res["surface"] = type(roof.Shape.Faces[0].Surface).__name__
            base = {{"PQCAD_DOC": doc.Name, "PQCAD_OBJECT": "Roof", "PQCAD_FACE": "Face1"}}
            res["code1"] = run_macro(dict(base, PQCAD_OUTDIR={str(out1)!r}))
            res["group1"] = collect(doc, "PQ panels")
            res["code2"] = run_macro(dict(base, PQCAD_OUTDIR={str(out2)!r}, PQCAD_TOLERANCE="0.01%",
                                          PQCAD_MAX_ITER="1"))
            res["group2"] = collect(doc, "PQ panels (2)")
            res["labels"] = len(doc.Objects)
        except Exception:
            res["error"] = traceback.format_exc()
        finish(res)
        """)
    rc, out, err, secs = run_fc([FREECADCMD, str(driver)],
                                fc_env(tmp_path, PQCAD_TEST_RESULT=tmp_path / "result.json", **SMALL))
    res = read_result(tmp_path, rc, out, err)
    assert res["surface"] == "BSplineSurface"
    assert res["code1"] == 0, tail(out) + tail(err)
    rep1 = check_group(res["group1"], out1)
    assert res["group1"]["source"] == "Roof.Face1"
    assert f"report: {out1 / 'report.html'}" in out
    assert res["code2"] == 3, tail(out) + tail(err)
    rep2 = check_group(res["group2"], out2, label="PQ panels (2)", suffix=" (2)", status="tolerance not reached")
    assert rep2["panels"]["file"] == "panels.NOT-REACHED.step"
    assert "NOT reached" in out + err
    assert res["labels"] == 1 + 2 + rep1["panels"]["count"] + rep2["panels"]["count"]
    assert "Traceback" not in out + err
    print(f"headless in-process: {secs:.1f} s for two runs")


def test_headless_standalone_saves(tmp_path):
    """`freecadcmd PQPanelize.FCMacro` alone: opens a STEP (PQCAD_DOC), exits 0, saves (PQCAD_SAVE);
    PQCAD_CMD as a command line ("python -m pqcad.cli").

    The saved document is opened again in a second freecadcmd and checked there.
    """
    outdir, saved = tmp_path / "out", tmp_path / "roof-panels.FCStd"
    env = fc_env(tmp_path, PQCAD_DOC=WAVE_STEP, PQCAD_OUTDIR=outdir, PQCAD_SAVE=saved, **SMALL)
    env["PQCAD_CMD"] = shlex.join([sys.executable, "-m", "pqcad.cli"])  # a command line works too
    rc, out, err, secs = run_fc([FREECADCMD, str(MACRO)], env)
    assert rc == 0, f"rc {rc}\n{tail(out)}\n{tail(err)}"
    assert f"report: {outdir / 'report.html'}" in out and saved.is_file()
    assert "Traceback" not in out + err
    group, secs2 = reopen_group(tmp_path, saved, "PQ panels")
    check_group(group, outdir)
    print(f"headless standalone: {secs:.1f} s, re-open {secs2:.1f} s")


@pytest.mark.parametrize("case", ["bad-panel-size", "panel-size-0", "no-pqcad", "bad-face", "no-face"])
def test_headless_errors(tmp_path, case):
    """Failures: exit code passed on, one clear line on stderr, no traceback, nothing imported."""
    extra = dict(SMALL, PQCAD_DOC=WAVE_STEP, PQCAD_OUTDIR=tmp_path / "out", PQCAD_SAVE=tmp_path / "saved.FCStd")
    if case == "bad-panel-size":
        extra["PQCAD_PANEL_SIZE"] = "banana"
        want = ["pqcad failed on wave_roof.Face1 (exit code 2): pqcad:", "--panel-size", "banana"]
    elif case == "panel-size-0":
        extra["PQCAD_PANEL_SIZE"] = "0"
        want = ["panel size must be greater than 0", "'0'"]
    elif case == "no-face":
        extra.pop("PQCAD_DOC")  # no document, nothing selected (headless has no selection)
        want = ["no document: open one, or set PQCAD_DOC"]
    elif case == "no-pqcad":
        extra["PQCAD_CMD"] = str(tmp_path / "no" / "pqcad")
        want = ["pqcad not found", str(tmp_path / "no" / "pqcad"), "PQCAD_CMD"]
    else:
        extra["PQCAD_FACE"] = "Face7"
        want = ["PQCAD_FACE must be Face1 .. Face1", "Face7"]
    env = fc_env(tmp_path, **extra)
    rc, out, err, _ = run_fc([FREECADCMD, str(MACRO)], env)
    assert rc == 2, f"rc {rc}\n{tail(out)}\n{tail(err)}"
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("PQPanelize: "), err
    for w in want:
        assert w in lines[0], (w, lines[0])
    assert "Traceback" not in out + err
    assert not (tmp_path / "saved.FCStd").exists()  # nothing to save: the macro stopped
    assert not (tmp_path / "out").exists()  # a failed run leaves no folder behind


def ramp(ratio):
    """pqcad's planarity colour ramp (pqcad.mesh.metrics.planarity_colors), computed here: 0 green,
    1/2 yellow, >= 1 red."""
    t = min(max(ratio, 0.0), 1.0)
    return (min(255, round(510 * t)) / 255, min(255, round(510 * (1 - t))) / 255, 0.0)


def expected_colours(outdir, rel_tol=0.01):
    """Each panel's colour from schedule.json's relative planarity and a relative tolerance."""
    rows = json.loads((outdir / "schedule.json").read_text())["panels"]
    return {r["id"]: (1.0, 0.0, 0.0) if r.get("flagged") else ramp(r["planarity_rel"] / rel_tol) for r in rows}


@pytest.mark.slow
def test_headless_lone_face_and_rejects(tmp_path):
    """PQCAD_DOC=a one-face STEP (the hypar): the lone B-spline face (not in a shell) is found and panelled; the
    wave roof at 6 m (auto layout, one level): pqcad's rejects as red outlines in 'PQ rejects',
    at the centres report.json lists, with the hint and the FreeCAD face named; then panel
    size 0: exit 2 and the values of the good run stay remembered."""
    out1, out2 = tmp_path / "lone", tmp_path / "rej"
    driver = write_driver(tmp_path, f"""
        res = {{}}
        try:
            res["code1"] = run_macro({{"PQCAD_DOC": {str(LONE)!r}, "PQCAD_OUTDIR": {str(out1)!r},
                                       "PQCAD_PANEL_SIZE": "2m", "PQCAD_LAYOUT": "grid"}})
            doc = FreeCAD.ActiveDocument
            src = [o for o in doc.Objects if o.isDerivedFrom("Part::Feature") and o.Shape.Faces
                   and "PQ" not in o.Label and not o.Label.startswith("P-")][0]
            res["lone_label"] = src.Label
            res["lone_faces"] = len(src.Shape.Faces)
            res["group1"] = collect(doc, "PQ panels")
            doc2 = FreeCAD.newDocument("Roof")
            shape = Part.Shape()
            shape.read(WAVE)
            roof = doc2.addObject("Part::Feature", "Roof")
            roof.Shape = shape
            doc2.recompute()
            base = {{"PQCAD_DOC": doc2.Name, "PQCAD_OBJECT": "Roof", "PQCAD_FACE": "Face1",
                    "PQCAD_PANEL_SIZE": "6m", "PQCAD_LAYOUT": "auto", "PQCAD_LEVELS": "1"}}
            res["code2"] = run_macro(dict(base, PQCAD_OUTDIR={str(out2)!r}))
            res["group2"] = collect(doc2, "PQ panels")
            rg = [o for o in doc2.Objects if o.Label == "PQ rejects"]
            res["rejects"] = [{{"reasons": list(o.Reasons), "wires": [[list(v.Point) for v in w.OrderedVertexes]
                                                                    for w in o.Shape.Wires]}}
                              for o in (rg[0].Group if rg else [])]
            os.environ.pop("PQCAD_LAYOUT")
            os.environ.pop("PQCAD_LEVELS")
            res["code3"] = run_macro(dict(base, PQCAD_PANEL_SIZE="0", PQCAD_OUTDIR={str(tmp_path / 'zero')!r}))
            p = FreeCAD.ParamGet("User parameter:BaseApp/Preferences/Macros/PQPanelize")
            res["remembered"] = {{k: p.GetString(k, "") for k in ("panel_size", "layout", "levels")}}
        except Exception:
            res["error"] = traceback.format_exc()
        finish(res)
        """)
    env = fc_env(tmp_path, PQCAD_TEST_RESULT=tmp_path / "result.json", PQCAD_TOLERANCE="1%", PQCAD_THICKNESS="5mm")
    rc, out, err, secs = run_fc([FREECADCMD, str(driver)], env, timeout=180)
    res = read_result(tmp_path, rc, out, err)
    assert res["lone_faces"] == 1
    # the hypar's grid quads lie between its rulings (its parameter lines), each a warped
    # patch no flat quad fits to 1 % (rp ~12 %): exit 3, the NOT-REACHED panels still imported
    assert res["code1"] == 3, tail(out) + tail(err)
    rep1 = json.loads((out1 / "report.json").read_text())
    assert rep1["status"] == "tolerance not reached" and (out1 / "panels.NOT-REACHED.step").exists()
    assert res["group1"] is not None and len(res["group1"]["panels"]) == rep1["panels"]["count"] > 0
    assert res["group1"]["source"] == res["lone_label"] + ".Face1"
    rep2 = json.loads((out2 / "report.json").read_text())
    rj = rep2["rejects"]
    if rj["count"]:  # pqcad rejected faces: exit 3, outlines where report.json says
        assert res["code2"] == 3 and rep2["status"] == "panels rejected"
        assert len(res["rejects"]) == 1
        wires, reasons = res["rejects"][0]["wires"], res["rejects"][0]["reasons"]
        assert len(wires) == len(reasons) == rj["count"]
        assert reasons == [f["reason"] for f in rj["faces"]]
        unit = 1000.0 if rep2["params"]["unit"] == "m" else 1.0  # report in the file's unit, FreeCAD mm
        for w, f in zip(wires, rj["faces"]):
            centre = [sum(p[k] for p in w) / len(w) for k in range(3)]
            assert all(abs(c - unit * fc) < 1e-3 * unit for c, fc in zip(centre, f["centre"])), (centre, f)
        assert "could not make panels here: try a larger panel size or another layout" in err
        assert "Face1 of Roof" in err and "PQ rejects" in err
    else:
        assert res["code2"] == 0 and res["rejects"] == []
    assert len(res["group2"]["panels"]) == rep2["panels"]["count"]
    assert res["code3"] == 2 and "panel size must be greater than 0" in err
    assert res["remembered"] == {"panel_size": "6m", "layout": "auto", "levels": "1"}
    assert not (tmp_path / "zero").exists()
    assert "Traceback" not in out + err
    print(f"headless lone face + rejects: {secs:.1f} s")


@pytest.mark.slow
def test_open_panels_helper(tmp_path):
    """scripts/freecad/PQOpenPanels.py, the documented way to open panels.step in FreeCAD 0.20
    (no Import.insert crash): headless into a saved document, re-opened and checked, names in
    the STEP's order, volumes as report.json's; its convert mode: colours as pqcad's ramp of
    the schedule's planarity."""
    outdir = tmp_path / "pq"
    p = subprocess.run([pqcad_cmd(), "panelize", "-o", str(outdir), "--panel-size", "6m", "--levels", "1",
                        "--layout", "grid", "-q"], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    step, saved, brep = outdir / "panels.step", tmp_path / "panels.FCStd", tmp_path / "panels.brep"
    env = fc_env(tmp_path, PQ_PANELS_STEP=step, PQ_PANELS_SAVE=saved)
    rc, out, err, secs = run_fc([FREECADCMD, str(OPEN_PANELS)], env)
    assert rc == 0 and saved.is_file(), tail(out) + tail(err)
    rc, out, err, _ = run_fc([FREECADCMD, str(OPEN_PANELS)], fc_env(tmp_path, PQ_PANELS_STEP=step,
                                                                      PQ_PANELS_BREP=brep))
    assert rc == 0, tail(out) + tail(err)
    group, _ = reopen_group(tmp_path, saved, "panels.step")
    report = json.loads((outdir / "report.json").read_text())
    names = step_names(step)
    panels = group["panels"]
    assert [q["label"] for q in panels] == [q["panel_name"] for q in panels] == names
    assert len(names) == report["panels"]["count"]
    volumes = [r["volume"] for r in json.loads((outdir / "schedule.json").read_text())["panels"]]
    for q, vol in zip(panels, volumes):  # m^3 -> mm^3
        assert q["solids"] == 1 and q["valid"] and abs(q["volume"] - vol * 1e9) < 1e-6 * vol * 1e9
    info = json.loads(Path(str(brep) + ".json").read_text())
    want = expected_colours(outdir)
    assert info["names"] == names
    for n, c in zip(info["names"], info["colours"]):
        assert max(abs(a - b) for a, b in zip(c, want[n])) < 1.5 / 255, (n, c, want[n])
    print(f"PQOpenPanels: {secs:.1f} s")


# ----------------------------------------------------------------------------- GUI
GUI_DRIVER = """
    import time
    import FreeCADGui
    from PySide import QtCore, QtGui
    seen, last, tasks = [], [], []
    stall = {"max": 0.0, "last": None, "on": False}

    def tick():  # a timer in FreeCAD's event loop: the longest gap between two ticks
        now = time.monotonic()
        if stall["on"] and stall["last"] is not None:
            stall["max"] = max(stall["max"], now - stall["last"])
        stall["last"] = now

    def watch():  # modal windows and the Task panel the macro opens
        w = QtGui.QApplication.activeModalWidget()
        if w is not None and (not last or last[-1] is not w):
            last.append(w)
            seen.append({"name": w.objectName(), "title": w.windowTitle(),
                         "text": w.labelText() if hasattr(w, "labelText") else
                                 (w.text() if hasattr(w, "text") else "")})
        if CANCEL and w is not None and w.objectName() == "PQPanelizeProgress" and "pqcad" in w.labelText():
            CANCEL.pop()
            w.cancel()  # the user presses Cancel while pqcad runs
        t = FreeCADGui.getMainWindow().findChild(QtGui.QWidget, "PQPanelizeTask")
        if t is not None and t.isVisible() and not any(x["id"] == id(t) for x in tasks):
            fields = {e.objectName(): e.text() for e in t.findChildren(QtGui.QLineEdit) if e.objectName()}
            fields.update({c.objectName(): c.currentText() for c in t.findChildren(QtGui.QComboBox)})
            sel = [(s.ObjectName, list(s.SubElementNames)) for s in FreeCADGui.Selection.getSelectionEx()]
            tasks.append({"id": id(t), "fields": fields, "selection": sel})

    def run_gui_macro(env, then):
        '''Run the macro as a macro command, wait (events flowing) for its result file.'''
        for k in [k for k in os.environ if k.startswith("PQCAD_") and k not in KEEP]:
            del os.environ[k]
        os.environ.update(env)
        rf = os.path.join(os.environ["HOME"], "macro-result.json")
        if os.path.exists(rf):
            os.remove(rf)
        os.environ["PQCAD_RESULT_FILE"] = rf
        cmd = FreeCADGui.Command.createCustomCommand(MACRO, "PQ Panelize")
        t0 = time.monotonic()
        stall["on"], stall["last"], stall["max"] = True, time.monotonic(), 0.0
        FreeCADGui.runCommand(cmd)

        def poll():
            if os.path.exists(rf) and QtGui.QApplication.activeModalWidget() is None:
                stall["on"] = False
                with open(rf) as fh:
                    r = json.load(fh)
                r["seconds"] = time.monotonic() - t0
                r["stall"] = stall["max"]
                r["seen"] = list(seen)
                r["tasks"] = [dict(x, id=None) for x in tasks]
                del seen[:], tasks[:]
                try:
                    then(r)
                except Exception:
                    finish({"error": traceback.format_exc()})
            else:
                QtCore.QTimer.singleShot(100, poll)
        QtCore.QTimer.singleShot(100, poll)

    def roof_doc():
        doc = FreeCAD.newDocument("Roof")
        shape = Part.Shape()
        shape.read(WAVE)
        roof = doc.addObject("Part::Feature", "Roof")
        roof.Shape = shape
        doc.recompute()
        FreeCADGui.SendMsgToActiveView("ViewFit")
        return doc

    def colours(doc, label):
        g = [o for o in doc.Objects if o.Label == label][0]
        return {o.PanelName: list(o.ViewObject.ShapeColor)[:3] for o in g.Group}

    def watchdog():
        rv = FreeCADGui.getMainWindow().findChild(QtGui.QTextEdit, "Report view")
        finish({"error": "timed out in the GUI; windows seen: " + json.dumps(seen) + "; Report view: "
                + (rv.toPlainText()[-3000:] if rv is not None else "")})

    KEEP = ("PQCAD_TEST_RESULT", "PQCAD_CMD", "PQCAD_AUTO_ACCEPT")
    CANCEL = []
    ticker = QtCore.QTimer()
    ticker.timeout.connect(tick)
    ticker.start(20)
    watcher = QtCore.QTimer()
    watcher.timeout.connect(watch)
    watcher.start(50)
    QtCore.QTimer.singleShot(int(os.environ.get("PQCAD_TEST_WATCHDOG", "150")) * 1000, watchdog)
    """


def run_gui(tmp_path, body, timeout, **env):
    freecad, xvfb = shutil.which("freecad"), shutil.which("xvfb-run")
    assert freecad and xvfb, ("freecadcmd is installed but not the FreeCAD GUI or xvfb-run: "
                              "apt-get install -y --no-install-recommends freecad xvfb xauth")
    driver = write_driver(tmp_path, textwrap.dedent(GUI_DRIVER) + textwrap.dedent(body))
    env = fc_env(tmp_path, PQCAD_TEST_RESULT=tmp_path / "result.json", PQCAD_AUTO_ACCEPT="1",
                 PQCAD_TEST_WATCHDOG=timeout - 20, **env)
    rc, out, err, secs = run_fc([xvfb, "-a", "-s", "-screen 0 1280x1024x24", freecad, str(driver)], env,
                                timeout=timeout)
    return read_result(tmp_path, rc, out, err), out, err, secs


@pytest.mark.slow
def test_gui_small_cases(tmp_path):
    """The GUI under Xvfb, one session: no selection (an error box, nothing added); pqcad
    missing (a clear message, nothing added); panel size 0 (refused, not remembered); Cancel
    while pqcad runs (nothing added, no temp folder left); a
    selected face: the Task panel shows the values and keeps the face selected, the panels
    come in named and coloured as the schedule says, one undo step; a lone-face STEP."""
    out1 = tmp_path / "out1"
    res, out, err, secs = run_gui(tmp_path, f"""
        res = {{}}

        def step1():
            doc = roof_doc()
            res["doc"] = doc.Name
            FreeCADGui.Selection.clearSelection()
            run_gui_macro({{}}, step2)

        def step2(r):
            res["no_selection"] = r
            doc = FreeCAD.getDocument(res["doc"])
            res["labels_nosel"] = [o.Label for o in doc.Objects]
            FreeCADGui.Selection.addSelection(doc.Name, "Roof", "Face1")
            run_gui_macro({{"PQCAD_CMD": {str(tmp_path / 'no' / 'pqcad')!r}}}, step3)

        def step3(r):
            res["no_pqcad"] = r
            os.environ["PQCAD_CMD"] = {pqcad_cmd()!r}
            run_gui_macro({{"PQCAD_PANEL_SIZE": "0"}}, step4)

        def step4(r):
            res["zero"] = r
            p = FreeCAD.ParamGet("User parameter:BaseApp/Preferences/Macros/PQPanelize")
            res["remembered_zero"] = p.GetString("panel_size", "")
            CANCEL.append(1)
            run_gui_macro({{"PQCAD_PANEL_SIZE": "6m", "PQCAD_LEVELS": "1"}}, step4b)

        def step4b(r):
            res["cancel"] = r
            doc = FreeCAD.getDocument(res["doc"])
            res["labels_cancel"] = [o.Label for o in doc.Objects]
            res["undo_before"] = doc.UndoCount
            env = {{"PQCAD_PANEL_SIZE": "6m", "PQCAD_LEVELS": "1", "PQCAD_LAYOUT": "grid",
                    "PQCAD_OUTDIR": {str(out1)!r}, "PQCAD_HIDE_SOURCE": "1"}}
            run_gui_macro(env, step5)

        def step5(r):
            res["run"] = r
            doc = FreeCAD.getDocument(res["doc"])
            res["group"] = collect(doc, "PQ panels")
            res["colours"] = colours(doc, "PQ panels")
            res["roof_visible"] = doc.getObject("Roof").ViewObject.Visibility
            res["undo_after"] = doc.UndoCount
            p = FreeCAD.ParamGet("User parameter:BaseApp/Preferences/Macros/PQPanelize")
            res["remembered"] = p.GetString("panel_size", "")
            doc.undo()
            res["after_undo"] = [o.Label for o in doc.Objects]
            FreeCADGui.Selection.clearSelection()
            run_gui_macro({{"PQCAD_DOC": {str(LONE)!r}, "PQCAD_PANEL_SIZE": "2m", "PQCAD_LAYOUT": "grid",
                            "PQCAD_THICKNESS": "5mm", "PQCAD_OUTDIR": {str(tmp_path / 'lone')!r}}}, step6)

        def step6(r):
            res["lone"] = r
            res["lone_group"] = collect(FreeCAD.ActiveDocument, "PQ panels")
            finish(res)

        QtCore.QTimer.singleShot(0, step1)
        """, timeout=150)
    nosel = res["no_selection"]
    assert nosel["code"] == 2 and "select a face first" in nosel["message"], nosel
    assert [s["name"] for s in nosel["seen"]] == ["PQPanelizeMessage"] and res["labels_nosel"] == ["Roof"]
    nop = res["no_pqcad"]
    assert nop["code"] == 2 and "pqcad not found" in nop["message"] and "PQCAD_CMD" in nop["message"], nop
    zero = res["zero"]
    assert zero["code"] == 2 and "panel size must be greater than 0" in zero["message"], zero
    assert res["remembered_zero"] != "0"
    cancel = res["cancel"]
    assert cancel["code"] == 1 and cancel["message"] == "pqcad cancelled" and res["labels_cancel"] == ["Roof"]
    assert not [p for p in fc_tmp(tmp_path).glob("pqcad-Roof-Face1-*")
                if p.stat().st_mtime > time.time() - 120]  # the cancelled run left no temp folder
    run = res["run"]
    assert run["code"] == 0, run
    task = run["tasks"][0]
    assert task["fields"]["panel_size"] == "6m" and task["fields"]["layout"] == "grid"
    assert task["fields"]["outdir"] == str(out1) and task["fields"]["command"] == pqcad_cmd()
    assert task["selection"] == [["Roof", ["Face1"]]]  # the face stays selected under the Task panel
    assert "PQPanelizeProgress" in [s["name"] for s in run["seen"]]
    assert res["remembered"] == "6m"
    g = res["group"]
    report = json.loads((out1 / "report.json").read_text())
    assert len(g["panels"]) == report["panels"]["count"] and g["status"] == "ok"
    assert [q["label"] for q in g["panels"]] == step_names(out1 / "panels.step")
    want = expected_colours(out1)
    assert set(res["colours"]) == set(want)
    for n, c in res["colours"].items():
        assert max(abs(a - b) for a, b in zip(c, want[n])) < 1.5 / 255, (n, c, want[n])
    assert res["roof_visible"] is False
    assert res["undo_after"] == res["undo_before"] + 1 and res["after_undo"] == ["Roof"]
    # the hypar's 2 m grid does not reach 1 % (its quads warped between the rulings): exit 3,
    # the NOT-REACHED panels imported all the same
    assert res["lone"]["code"] == 3 and res["lone_group"]["panels"], res["lone"]
    rep_lone = json.loads((tmp_path / "lone" / "report.json").read_text())
    assert rep_lone["status"] == "tolerance not reached"
    assert len(res["lone_group"]["panels"]) == rep_lone["panels"]["count"]
    print(f"GUI small cases: {secs:.1f} s")


def test_macro_header():
    """FreeCAD's macro conventions (Addon Manager): the fields, __Files__ = the helpers only."""
    import ast
    tree = ast.parse(MACRO.read_text(encoding="utf-8"))
    head = {t.id: ast.literal_eval(n.value) for n in tree.body if isinstance(n, ast.Assign)
            for t in n.targets if isinstance(t, ast.Name) and t.id.startswith("__")}
    for key in ("__Name__", "__Comment__", "__Author__", "__Version__", "__Date__", "__License__", "__Web__",
                "__Wiki__", "__Icon__", "__Help__", "__Status__", "__Requires__", "__Communication__", "__Files__"):
        assert key in head, key
    assert "__Title__" not in head and head["__Name__"] == "PQ Panelize"
    assert re.fullmatch(r"\d{4}-\d{2}-\d{2}", head["__Date__"]) and head["__License__"] == "MIT"
    files = [f.strip() for f in head["__Files__"].split(",")]
    assert MACRO.name not in files and files == ["PQOpenPanels.py"]
    assert all((MACRO.parent / f).is_file() for f in files)
