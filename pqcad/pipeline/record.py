"""What a job records: per-step seconds and peak memory, versions, summaries for report.json."""
from __future__ import annotations

import contextlib
import platform
import resource
import time
from dataclasses import dataclass, field
from pathlib import Path

from pqcad import __version__
from pqcad.fabricate.panels import reject_summary
from pqcad.job import check_interrupted


def _peak_rss_bytes() -> int:
    """Peak resident memory of this process so far (VmHWM; ru_maxrss where /proc is absent)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return int(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss) * 1024


def _reset_peak() -> bool:
    """Reset the peak resident memory (Linux ``clear_refs`` 5) so each step gets its own peak."""
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


class Ticker:
    """Progress inside a long step: ``tick(message)`` logs ``message`` (indented like the
    step's other lines) when ``every`` seconds have passed since the last line or the start,
    and is silent otherwise (a step over hundreds of faces says where it is every few seconds;
    a short one says nothing more)."""

    def __init__(self, log, every: float = 5.0, indent: str = "      "):
        self.log, self.every, self.indent = log, float(every), indent
        self.last = time.perf_counter()

    def __call__(self, message: str) -> None:
        now = time.perf_counter()
        if self.log is not None and now - self.last >= self.every:
            self.last = now
            self.log(f"{self.indent}{message}")


@dataclass
class StepRecord:
    """One step of a job: its name, wall seconds and peak resident memory during it."""

    name: str
    seconds: float
    peak_bytes: int


@dataclass
class StepClock:
    """Times the steps of a job and the peak memory of each (``with clock.step("lpc"):``)."""

    log: object = None
    steps: list = field(default_factory=list)
    start: float = field(default_factory=time.perf_counter)

    @contextlib.contextmanager
    def step(self, name: str, title: str | None = None, number: str | None = None):
        check_interrupted()  # a signal swallowed in the step before: stop here
        if self.log and title:
            self.log(f"[{number}] {title}" if number else title)
        _reset_peak()
        t = time.perf_counter()
        try:
            yield
        finally:
            self.steps.append(StepRecord(name, time.perf_counter() - t, _peak_rss_bytes()))

    @property
    def total(self) -> float:
        return time.perf_counter() - self.start

    def table(self) -> str:
        """The per-step table printed at the end of a run: seconds, share of the total, peak MB."""
        total = max(self.total, 1e-9)
        rows = [f"  {'step':12s} {'seconds':>9s} {'share':>6s} {'peak MB':>8s}"]
        for s in self.steps:
            rows.append(f"  {s.name:12s} {s.seconds:9.2f} {100 * s.seconds / total:5.1f}% {s.peak_bytes / 1e6:8.0f}")
        rows.append(f"  {'total':12s} {total:9.2f} {'':>6s} {max((s.peak_bytes for s in self.steps), default=0) / 1e6:8.0f}")
        return "\n".join(rows)

    def to_dict(self) -> dict:
        """``{"steps": [{name, seconds, peak_mb}], "total": seconds}`` for report.json."""
        return {"steps": [{"name": s.name, "seconds": round(s.seconds, 3), "peak_mb": round(s.peak_bytes / 1e6, 1)}
                          for s in self.steps], "total": round(self.total, 3)}


def versions() -> dict:
    """The versions a report was made with."""
    import numpy
    import scipy

    from pqcad.cad import OCP_VERSION

    return {"pqcad": __version__, "python": platform.python_version(), "numpy": numpy.__version__,
            "scipy": scipy.__version__, "OCP": OCP_VERSION, "machine": platform.machine()}


def rejects_section(P, n_faces) -> dict:
    """The rejects section of report.json: count, file, counts per reason and every face."""
    by = {}
    for r in P.rejects:
        by[r["reason"]] = by.get(r["reason"], 0) + 1
    return {"count": len(P.rejects), "of_faces": int(n_faces),
            "file": Path(P.rejects_file).name if P.rejects_file else None,
            "by_reason": by, "summary": reject_summary(P.rejects), "faces": [dict(r) for r in P.rejects]}


def summary(report: dict) -> dict:
    """The maxima and means worth a line in report.json."""
    out = {k: report[k] for k in ("n_vertices", "n_faces", "face_sizes")}
    for key, sm in report["metrics"].items():
        if sm.get("count"):
            out[key] = {"max": sm["max"], "mean": sm["mean"], "p95": sm.get("p95")}
    return out


def collect_timings(report: dict) -> dict:
    """Move every time measured in ``report`` into ``report["timings_s"]`` (in place).

    Keys named ``seconds`` or ending in ``_s`` (``read_s``, ``times_s``, ...) anywhere in
    the report go to ``timings_s`` under their dotted path (``"planarize.seconds"``), so
    that the rest of report.json is the same for the same input and parameters.
    """
    timings = report.setdefault("timings_s", {})

    def walk(d, prefix):
        for k in list(d):
            v = d[k]
            if k == "seconds" or k.endswith("_s"):
                del d[k]
                if isinstance(v, dict):
                    timings.update({f"{prefix}{k}.{kk}": vv for kk, vv in v.items()})
                else:
                    timings[prefix + k] = v
            elif isinstance(v, dict):
                walk(v, f"{prefix}{k}.")

    for k, v in report.items():
        if k != "timings_s" and isinstance(v, dict):
            walk(v, k + ".")
    return timings
