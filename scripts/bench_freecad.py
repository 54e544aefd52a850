#!/usr/bin/env python
"""FreeCAD macro at scale (the FreeCAD issue): the default roof at 1.5 m (about 1,280 panels)
run through ``scripts/freecad/PQPanelize.FCMacro`` in the FreeCAD GUI under Xvfb, as a user
runs it (a face selected, the macro command, its Task panel accepted).

Prints one table: the macro's total seconds, pqcad's share (the separate ``pqcad`` process),
reading panels.step, adding the panels as view objects, the macro's own time (total minus
pqcad; target <= 30 s) and the longest stall of FreeCAD's event loop (target <= 1 s), and
checks what the tests check at small sizes: every panel a named solid, coloured by its
planarity, one undo step. Needs ``freecad``, ``freecadcmd`` and ``xvfb-run`` on PATH; the
drivers are those of ``tests/test_freecad.py``. Run from the project root:

    python scripts/bench_freecad.py [--panel-size 1.5m]

Exit 0 when both targets hold, 3 when one is missed, 2 when FreeCAD is missing.
"""
from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_kernel import machine  # noqa: E402

GUI_BODY = """
    res = {{}}

    def step1():
        doc = roof_doc()
        res["doc"] = doc.Name
        res["undo_before"] = doc.UndoCount
        FreeCADGui.Selection.addSelection(doc.Name, "Roof", "Face1")
        run_gui_macro({{"PQCAD_OUTDIR": {outdir!r}, "PQCAD_LAYOUT": "grid", "PQCAD_PANEL_SIZE": {panel!r}}}, step2)

    def step2(r):
        res["run"] = r
        doc = FreeCAD.getDocument(res["doc"])
        g = [o for o in doc.Objects if o.Label == "PQ panels"][0]
        res["names"] = [o.Label for o in g.Group]
        res["solids"] = sum(len(o.Shape.Solids) == 1 for o in g.Group)
        res["colours"] = colours(doc, "PQ panels")
        res["undo_after"] = doc.UndoCount
        doc.undo()
        res["after_undo"] = [o.Label for o in doc.Objects]
        finish(res)

    QtCore.QTimer.singleShot(0, step1)
    """


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--panel-size", default="1.5m")
    args = ap.parse_args(argv)
    if not all(shutil.which(x) for x in ("freecad", "freecadcmd", "xvfb-run")):
        print("bench_freecad: FreeCAD (freecad, freecadcmd) or xvfb-run is not on PATH: "
              "apt-get install -y --no-install-recommends freecad xvfb xauth", file=sys.stderr)
        return 2
    import test_freecad as tf  # the drivers of the tests: one FreeCAD session per run

    print(machine())
    with tempfile.TemporaryDirectory(prefix="pqcad-bench-freecad-") as tmp:
        tmp = Path(tmp)
        outdir = tmp / "out"
        res, _out, _err, secs = tf.run_gui(tmp, GUI_BODY.format(outdir=str(outdir), panel=args.panel_size),
                                           timeout=600)
        run = res["run"]
        t = run["times_s"]
        report = json.loads((outdir / "report.json").read_text())
        n = report["panels"]["count"]
        names_ok = res["names"] == tf.step_names(outdir / "panels.step") == [f"P-{i:04d}" for i in range(1, n + 1)]
        want = tf.expected_colours(outdir)
        colours_ok = all(max(abs(a - b) for a, b in zip(c, want[k])) < 1.5 / 255 for k, c in res["colours"].items())
        undo_ok = res["undo_after"] == res["undo_before"] + 1 and res["after_undo"] == ["Roof"]
    own = t["total"] - t["pqcad"]
    print(f"\nFreeCAD GUI, default roof at {args.panel_size}: {n} panels (exit {run['code']}), "
          f"{secs:.1f} s with FreeCAD's start")
    print("| macro total | pqcad | read panels.step | add view objects | macro's own (<= 30) | longest stall (<= 1) |")
    print("|---|---|---|---|---|---|")
    print(f"| {t['total']:.1f} s | {t['pqcad']:.1f} s | {t['read']:.1f} s | {t['objects']:.1f} s | "
          f"{own:.1f} s | {run['stall']:.2f} s |")
    print(f"named solids {res['solids']}/{n} ({'names match panels.step' if names_ok else 'NAMES DIFFER'}), "
          f"colours {'match the ramp' if colours_ok else 'DIFFER'}, one undo step: {undo_ok}")
    ok = run["code"] == 0 and res["solids"] == n and names_ok and colours_ok and undo_ok
    return 0 if ok and own <= 30.0 and run["stall"] <= 1.0 else 3


if __name__ == "__main__":
    sys.exit(main())
