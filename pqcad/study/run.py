"""Running a study: each job a Dask task that runs ``pqcad panelize`` in a subprocess and
writes the job's record (:func:`run_job`); the local cluster or a running one
(:func:`_connect`); :func:`run_study`, the front door."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

from pqcad.errors import InputError
from pqcad.io_util import write_json
from pqcad.job import file_digest
from pqcad.pipeline.params import whole
from pqcad.study.output import write_outputs
from pqcad.study.plan import RECORDS, StudyJob, StudyProgress, plan_study, reusable, row

CONNECT_TIMEOUT = 5.0  # seconds to reach a Dask scheduler (and for it to have a worker)


def _die_with_parent(libc):
    """In the job's subprocess: SIGTERM when the worker that started it dies (Linux), so a
    closed or killed cluster leaves no job running (panelize then removes its staging folder)."""
    def pre():
        if libc is not None:
            libc.prctl(1, int(signal.SIGTERM))  # PR_SET_PDEATHSIG
    return pre


def _message(code: int, out: str, err: str) -> str:
    if code == 0:
        return ""
    lines = [x.strip() for x in err.splitlines() if x.strip()]
    mine = [x for x in lines if x.startswith("pqcad: ") and not x.startswith("pqcad: warning:")]
    if mine:
        return mine[-1][len("pqcad: "):]
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    stdout = [x.strip() for x in out.splitlines() if x.strip()]
    if code == 3 and stdout:
        return stdout[-1].split(": ", 1)[-1].split(";", 1)[0]
    return lines[-1] if lines else f"exit code {code}"


def run_job(job: StudyJob) -> dict:
    """Run one job in a subprocess (``sys.executable -m pqcad.cli panelize ...``), write its
    record; returns the record. Never raises for a failed job."""
    libc = None
    if sys.platform.startswith("linux"):
        import ctypes

        try:
            libc = ctypes.CDLL(None, use_errno=True)
        except OSError:
            libc = None
    t0 = time.monotonic()
    try:
        p = subprocess.run([sys.executable, "-m", "pqcad.cli", *job.argv()], stdin=subprocess.DEVNULL,
                           capture_output=True, text=True, errors="replace", preexec_fn=_die_with_parent(libc))
        code, out, err = p.returncode, p.stdout, p.stderr
    except OSError as exc:
        code, out, err = 1, "", f"pqcad: cannot start the job: {exc}"
    report = Path(job.folder) / "report.json"
    rec = {"params": job.params(), "exit_code": code, "message": _message(code, out, err),
           "seconds": round(time.monotonic() - t0, 3),
           "report_sha256": file_digest(report) if code in (0, 3) and report.is_file() else None,
           "stdout": out.strip().splitlines()[-1:], "stderr": err.strip().splitlines()[-20:]}
    Path(job.record).parent.mkdir(parents=True, exist_ok=True)
    write_json(job.record, rec)
    return rec


# ----------------------------------------------------------------------------- the cluster
def _connect(scheduler, n_jobs: int, workers: int | None):
    """``(client, close)``: the given Client, a running scheduler's (reached within
    :data:`CONNECT_TIMEOUT`) or a new local cluster on 127.0.0.1 (none when no job runs)."""
    import logging

    from distributed import Client, LocalCluster

    if scheduler is not None and not isinstance(scheduler, str):
        return scheduler, lambda: None  # a distributed.Client the caller owns
    if scheduler and scheduler != "local":
        try:
            client = Client(scheduler, timeout=CONNECT_TIMEOUT, set_as_default=False)
        except (OSError, TimeoutError, ValueError, TypeError) as exc:
            raise InputError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from None
        try:
            client.wait_for_workers(1, timeout=CONNECT_TIMEOUT)
        except (OSError, TimeoutError) as exc:
            client.close()
            raise InputError(f"the Dask scheduler at {scheduler} has no worker ({exc})") from None
        return client, client.close
    if n_jobs == 0:
        return None, lambda: None
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    n = max(1, min(workers or cores, n_jobs))
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                           dashboard_address=None, memory_limit=0, silence_logs=logging.CRITICAL)
    client = Client(cluster, set_as_default=False)

    def close():
        client.close()
        cluster.close()
    return client, close


def _run(client, todo, progress, total: int, reused: int, failed: int) -> dict:
    """Submit the jobs ``todo``; ``{name: row}`` as they finish, ``progress`` told each time."""
    from distributed import as_completed

    slots = max(1, sum(client.nthreads().values()))
    t0, rows = time.monotonic(), {}
    futures = {client.submit(run_job, j, key=f"pqcad-study-{j.name}-{uuid.uuid4().hex[:8]}", pure=False): j
               for j in todo}
    if progress:
        progress(StudyProgress(total, reused, min(slots, len(todo)), failed, reused, None))
    for fut in as_completed(list(futures), loop=client.loop):
        job = futures.pop(fut)
        try:
            r = row(job, fut.result(), True)
        except Exception as exc:  # the Dask task itself failed (a worker lost, KilledWorker)
            r = row(job, None, True, f"the Dask task failed: {type(exc).__name__}: {' '.join(str(exc).split())}")
        rows[job.name] = r
        failed += r.failed
        if progress:
            k, left = len(rows), len(futures)
            progress(StudyProgress(total, reused + k, min(slots, left), failed, reused,
                                   (time.monotonic() - t0) / k * left))
    return rows


def run_study(files=None, panel_sizes="1.5m", tolerances="1%", layouts="auto", outdir="study", face=None,
              scheduler=None, workers=None, options=None, progress=None) -> list:
    """Run the grid files x panel sizes x tolerances x layouts; returns the :class:`StudyRow`
    list in grid order (and writes study.csv, .json, .png, .html into ``outdir``).

    ``scheduler``: ``"local"`` (a local cluster of ``workers`` processes, default one per
    core, at most one per job to run, on 127.0.0.1, closed at the end), a scheduler address
    (``tcp://host:8786``) or a ``distributed.Client``; None: ``$DASK_SCHEDULER_ADDRESS``
    when set, else local. ``options``: fixed panelize options of
    :data:`OPTIONS` (``{"thickness": "24mm"}``). ``progress(StudyProgress)``: told as jobs end.
    Raises :class:`InputError` (exit 2) before any job runs, nothing created.
    """
    t0 = time.monotonic()
    workers = whole(workers, "--workers", 1)
    if scheduler is None:
        scheduler = os.environ.get("DASK_SCHEDULER_ADDRESS") or "local"
    plan = plan_study(files, panel_sizes, tolerances, layouts, outdir, face, options)
    kept = {j.name: reusable(j) for j in plan.jobs}
    todo = [j for j in plan.jobs if kept[j.name] is None]
    client, close = _connect(scheduler, len(todo), workers)
    try:
        plan.outdir.mkdir(parents=True, exist_ok=True)
        (plan.outdir / RECORDS).mkdir(exist_ok=True)
        rows = {j.name: row(j, kept[j.name], False) for j in plan.jobs if kept[j.name] is not None}
        if todo:
            rows.update(_run(client, todo, progress, len(plan.jobs), len(rows), 0))
        elif progress:
            progress(StudyProgress(len(plan.jobs), len(rows), 0, 0, len(rows), 0.0))
        where = ("without a cluster (every job reused)" if client is None
                 else f"on the Dask cluster at {client.scheduler.address}" if scheduler != "local"
                 else f"on a local Dask cluster of {len(client.nthreads())} worker(s)")
    finally:
        close()
    rows = [rows[j.name] for j in plan.jobs]
    write_outputs(plan, rows, where, time.monotonic() - t0)
    return rows

