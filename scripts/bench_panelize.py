#!/usr/bin/env python
"""End-to-end benchmark of ``pqcad panelize``: per-step seconds and peak memory, one row per job.

Jobs (issue 15): the default wave roof at 1.5 m and at 0.5 m panels (about 11,000 panels),
a court roof (fixtures/court_roof.step, 2 m panels) and the largest real fixture face
(the face with most poles in fixtures/real, panel 1/30 of its size). Each job
runs in its own process, one after the other, so the peak memory is its own.

Run from the project root:  python scripts/bench_panelize.py [--quick] [--only NAME]
"""
from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
REAL = ROOT / "fixtures" / "real"
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_kernel import machine  # noqa: E402

STEPS = ("surface", "lpc", "topology", "subdivide", "planarize", "panels", "pictures")


def largest_real_face():
    """(path, face, panel) of the real fixture face with the most poles, or None."""
    from pqcad.cad import list_faces, load_surface

    best = None
    for p in sorted(REAL.glob("*")):
        if p.suffix.lower() not in {".step", ".stp", ".iges", ".igs"}:
            continue
        try:
            faces = list_faces(p)["faces"]
        except Exception:
            continue
        for f in faces:
            n = (f.get("poles") or [0, 0])[0] * (f.get("poles") or [0, 0])[1]
            if best is None or n > best[0]:
                best = (n, p, f["index"])
    if best is None:
        return None
    s = load_surface(best[1], best[2])
    return best[1], best[2], repr(s.size / 30.0)


def jobs(quick):
    roof = ROOT / "fixtures" / "wave_roof.step"
    out = [("wave roof 1.5 m", roof, None, "1.5m", "1%")]
    if quick:
        return out
    out.append(("wave roof 0.5 m", roof, None, "0.5m", "1%"))
    out.append(("court roof 2 m", ROOT / "fixtures" / "court_roof.step", None, "2m", "1%"))
    real = largest_real_face() if REAL.is_dir() else None
    if real:
        out.append((f"{real[0].name} face {real[1]}", real[0], real[1], real[2], "1%"))
    return out


def run(path, face, panel, tol):
    """One panelize run in a fresh process; (report, seconds, STEP bytes, exit code)."""
    out = Path(tempfile.mkdtemp(prefix="pqcad-bench-")) / "o"
    cmd = [sys.executable, "-m", "pqcad.cli", "panelize", str(path), "-o", str(out), "--panel-size", panel,
           "--tolerance", tol, "-q"] + (["--face", str(face)] if face is not None else [])
    try:
        code = subprocess.run(cmd, capture_output=True, text=True).returncode
        rep = json.loads((out / "report.json").read_text()) if (out / "report.json").exists() else None
        step = next((f for f in out.glob("panels*.step")), None) if out.exists() else None
        return rep, (step.stat().st_size if step else 0), code
    finally:
        shutil.rmtree(out.parent, ignore_errors=True)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="only the 1.5 m roof")
    ap.add_argument("--only", help="only the jobs whose name contains this")
    args = ap.parse_args()
    print(f"machine: {machine()}")
    print(f"{'job':34s} {'panels':>6s} {'exit':>4s} " + " ".join(f"{s[:9]:>9s}" for s in STEPS)
          + f" {'total':>7s} {'step1 %':>7s} {'peak MB':>7s} {'STEP MB':>7s} {'KB/pan':>6s} {'max rp':>7s}")
    for name, path, face, panel, tol in jobs(args.quick):
        if args.only and args.only not in name:
            continue
        rep, size, code = run(path, face, panel, tol)
        if rep is None:
            print(f"{name:34s} no report (exit {code})")
            continue
        t, n = rep["timings_s"], rep["panels"]["count"]
        peak = max(t.get("peak_mb", {}).values() or [0])
        print(f"{name:34s} {n:6d} {code:4d} " + " ".join(f"{t.get(s, 0):9.2f}" for s in STEPS)
              + f" {t['total']:7.1f} {100 * t.get('lpc', 0) / t['total']:7.1f} {peak:7.0f} {size / 1e6:7.1f}"
              + f" {size / 1e3 / max(n, 1):6.1f} {100 * rep['planar']['relative_planarity']['max']:6.2f}%")


if __name__ == "__main__":
    main()
