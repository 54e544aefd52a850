#!/usr/bin/env python
"""Shells of hundreds of faces (issue 26): ``pqcad panelize FILE --face all`` on the wave roof cut
into 50, 100, 200 and 400 separate B-spline patches (``scripts/shell_grid.py``).

The panel size gives each patch about 2.5 panels across (the square root of its area over
2.5). One row per size: the grid, the panel size, panels, the seconds of each step (from
report.json), the wall time of the whole command, its peak memory (``os.wait4``'s rusage of
the job's own process) and its exit code. Each job is its own process, one at a time. Run
from the project root:

    python scripts/bench_shell_scale.py [--sizes 50 100 200 400] [--stagger] [--code DIR]

``--stagger`` shifts every odd column by half a cell (T-junctions the layout must propagate);
``--code DIR`` runs the jobs with the pqcad package of another checkout (``DIR/pqcad``), for a
before / after comparison.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_kernel import machine  # noqa: E402
from shell_grid import grid_shape, patch_size, write_grid  # noqa: E402

STEPS = ("surface", "lpc", "topology", "subdivide", "planarize", "panels", "pictures")


def panel_for(n: int, m: int) -> float:
    """About 2.5 panels across a patch of the ``n x m`` grid, two significant digits (m)."""
    a, b = patch_size(n, m)
    p = math.sqrt(a * b) / 2.5
    return float(f"{p:.2g}")


def job_env(code=None) -> dict:
    """The environment of a job: this one, with ``code`` first on the path when given."""
    env = dict(os.environ)
    if code:
        env["PYTHONPATH"] = str(Path(code).resolve()) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def package_of(code, cwd) -> str:
    """Where the jobs' pqcad package comes from (a check that ``--code`` took)."""
    out = subprocess.run([sys.executable, "-c", "import pqcad; print(pqcad.__file__)"], env=job_env(code), cwd=cwd,
                         capture_output=True, text=True)
    return str(Path(out.stdout.strip()).parent) if out.returncode == 0 else f"(none: {out.stderr.strip()[-80:]})"


def run_job(step_file, panel: float, out, tolerance: str = "1%", code=None, timeout: float = 3600.0) -> dict:
    """One ``pqcad panelize --face all`` in its own process (started in the output's folder, so
    that ``-m`` does not put this checkout first on the path): exit code, wall seconds, peak MB,
    and from its report.json the step seconds, panels and max rp."""
    cmd = [sys.executable, "-m", "pqcad.cli", "panelize", str(step_file), "--face", "all",
           "--panel-size", f"{panel:g}m", "--tolerance", tolerance, "-o", str(out), "-q"]
    t = time.perf_counter()
    proc = subprocess.Popen(cmd, env=job_env(code), cwd=Path(out).parent, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)
    deadline = t + timeout
    while True:
        pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
        if pid:
            break
        if time.perf_counter() > deadline:
            proc.kill()
            pid, status, usage = os.wait4(proc.pid, 0)
            break
        time.sleep(0.2)
    code_ = os.waitstatus_to_exitcode(status)
    err = proc.stderr.read().decode(errors="replace").strip().splitlines()
    row = {"exit": code_, "wall": time.perf_counter() - t, "peak_mb": usage.ru_maxrss / 1024.0,
           "error": err[-1] if err and code_ else ""}
    rep = Path(out) / "report.json"
    if rep.exists():
        r = json.loads(rep.read_text())
        row.update(timings=r.get("timings_s", {}), panels=r.get("panels", {}).get("count"),
                   rp=r.get("planar", {}).get("relative_planarity", {}).get("max"))
    return row


def table_row(count, n, m, panel, r) -> str:
    t = r.get("timings", {})
    steps = " | ".join(f"{t[s]:.1f}" if s in t else "" for s in STEPS)
    rp = f"{100 * r['rp']:.2f}%" if r.get("rp") is not None else ""
    total = f"{t['total']:.1f}" if "total" in t else ""
    return (f"| {count} | {n} x {m} | {panel:g} m | {r.get('panels') or ''} | {rp} | {steps} | {total} | "
            f"{r['wall']:.1f} | {r['peak_mb']:.0f} | {r['exit']}{' ' + r['error'][:60] if r['error'] else ''} |")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", nargs="*", type=int, default=[50, 100, 200, 400])
    ap.add_argument("--stagger", action="store_true", help="odd columns shifted by half a cell")
    ap.add_argument("--code", help="a checkout whose pqcad package runs the jobs (default this one)")
    ap.add_argument("--tolerance", default="1%", help="the planarity target (default 1%%)")
    ap.add_argument("--timeout", type=float, default=3600.0, help="seconds per job before it is killed")
    a = ap.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="pqcad-shell-scale-"))
    print(machine())
    print(f"pqcad from {package_of(a.code, tmp)}; wave roof 120 m x 24 m{', staggered columns' if a.stagger else ''}; "
          f"tolerance {a.tolerance}")
    print("| patches | grid | panel | panels | max rp | " + " | ".join(STEPS) + " | total s | wall s | peak MB | exit |")
    print("|---" * (len(STEPS) + 9) + "|")
    try:
        for count in a.sizes:
            n, m = grid_shape(count)
            path = write_grid(tmp / f"grid_{count}.step", n, m, stagger=a.stagger)
            faces = n * m + (n // 2 if a.stagger else 0)
            panel = panel_for(n, m)
            r = run_job(path, panel, tmp / f"out_{count}", a.tolerance, a.code, a.timeout)
            print(table_row(faces, n, m, panel, r), flush=True)
            shutil.rmtree(tmp / f"out_{count}", ignore_errors=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
