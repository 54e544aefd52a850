#!/usr/bin/env python
"""``pqcad panelize`` on every file of fixtures/real (issue 11): one row per file.

Each file's largest freeform face (the default face), a panel size of about 1/30 of the
face's size (bounding-box diagonal), the default layout and tolerance. Prints exit code,
panels written, quads split into triangle pairs, rejects, max rp, max distance to the
surface over the panel size, the layout that ran, seconds and the last line printed. Run
from the project root:

    python scripts/bench_fixtures_real.py [--code DIR] [--timeout S] [--only NAME ...]

``--code DIR`` runs another copy of the pqcad sources (e.g. an exported older commit) for a
before/after table. Runs one job at a time.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
REAL = ROOT / "fixtures" / "real"


def panel_sizes(files):
    """Panel size (1/30 of the default face's bounding-box diagonal) and unit per file."""
    sys.path.insert(0, str(ROOT))
    from pqcad.cad import load_surface

    out = {}
    for f in files:
        try:
            s = load_surface(f)
            out[f] = (s.size / 30.0, s.unit)
        except Exception as exc:  # noqa: BLE001  (reported in the table)
            out[f] = (None, f"{type(exc).__name__}: {exc}")
    return out


def run_one(path, panel, code, timeout):
    outdir = Path(tempfile.mkdtemp(prefix="pqcad-real-"))
    env = dict(os.environ)
    flags = []
    if code:  # no site processing: the editable install of this checkout would win over PYTHONPATH
        import site

        env["PYTHONPATH"] = os.pathsep.join([str(code)] + site.getsitepackages())
        flags = ["-S"]
    cmd = [sys.executable, *flags, "-c", "import sys; from pqcad.cli import main; sys.exit(main())",
           "panelize", str(path), "-o", str(outdir), "--panel-size", repr(panel), "-q"]
    t = time.perf_counter()
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env, cwd=outdir)
        rc, msg = p.returncode, (p.stderr.strip().splitlines() or p.stdout.strip().splitlines() or [""])[-1]
    except subprocess.TimeoutExpired:
        rc, msg = "timeout", f"> {timeout} s"
    secs = time.perf_counter() - t
    row = {"panels": "-", "rejects": "-", "split": "-", "rp": "-", "dist": "-", "ran": "-"}
    rep = outdir / "report.json"
    if rep.exists():
        r = json.loads(rep.read_text())
        pl = r.get("planar", {})
        rp, dist = pl.get("relative_planarity", {}).get("max"), pl.get("surface_distance", {}).get("max")
        row = {"panels": r.get("panels", {}).get("count", "-"), "rejects": r.get("rejects", {}).get("count", 0),
               "split": r.get("planarize", {}).get("split", {}).get("quads", 0),
               "rp": "-" if rp is None else f"{100 * rp:.3g} %",
               "dist": "-" if dist is None else f"{100 * dist / panel:.2g} %",
               "ran": r.get("crude", {}).get("layout", {}).get("ran", "-")}
    return rc, row, secs, msg, outdir


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--code", help="folder holding the pqcad package to run (default: this one)")
    ap.add_argument("--timeout", type=float, default=400.0)
    ap.add_argument("--only", nargs="*", help="file names to run")
    args = ap.parse_args()
    files = sorted(p for p in REAL.iterdir() if p.suffix.lower() in (".step", ".stp", ".iges", ".igs"))
    if args.only:
        files = [f for f in files if f.name in args.only]
    sizes = panel_sizes(files)
    print("| file | panel | exit | panels | split quads | rejects | max rp | max distance / panel | layout | s | "
          "last line |", flush=True)
    print("|---|---|---|---|---|---|---|---|---|---|---|", flush=True)
    for f in files:
        panel, unit = sizes[f]
        if panel is None:
            print(f"| {f.name} | - | - | - | - | - | - | - | - | - | {unit} |", flush=True)
            continue
        rc, r, secs, msg, outdir = run_one(f, panel, args.code, args.timeout)
        print(f"| {f.name} | {panel:.3g} {unit} | {rc} | {r['panels']} | {r['split']} | {r['rejects']} | {r['rp']} | "
              f"{r['dist']} | {r['ran']} | {secs:.0f} | {msg[:150]} |", flush=True)


if __name__ == "__main__":
    main()
