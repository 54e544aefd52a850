"""Design studies (``pqcad study``, :mod:`pqcad.study`): real Dask, real panelize jobs, no mocks.

Every scheduler and worker a test starts listens on 127.0.0.1 and is stopped by the test
(fixtures with teardown, also on failure): a ``distributed.LocalCluster`` of worker
processes, and ``dask scheduler`` / ``dask worker`` processes (each in its own process
group, stopped by that group's id) for the external cluster.
"""
from __future__ import annotations

import csv
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from pqcad.study import RECORDS, StudyRow, pareto, run_study

ROOT = Path(__file__).resolve().parents[1]
WAVE = ROOT / "fixtures" / "wave_roof.step"
NAMES = [f"wave_roof--panel-size-{s}--tolerance-{t}--layout-auto" for s in ("6m", "8m") for t in ("1%", "2%")]
#: the columns that must agree between two runs of one study (not the seconds, not the folder)
SAME = ("job", "file", "panel_size", "tolerance", "layout", "exit_code", "status", "panels", "quads_split", "max_rp",
        "max_distance", "unit", "panel_types", "message")


def study_cli(*args, env=None, timeout=600):
    """``python -m pqcad.cli study ARGS`` in a subprocess: the CompletedProcess."""
    e = {k: v for k, v in os.environ.items() if k != "DASK_SCHEDULER_ADDRESS"}
    e.update(env or {})
    return subprocess.run([sys.executable, "-m", "pqcad.cli", "study", *map(str, args)], capture_output=True,
                          text=True, env=e, timeout=timeout, cwd=ROOT)


def table(rows) -> list:
    return [{k: getattr(r, k) for k in SAME} for r in rows]


def read_csv(path) -> list:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def check_against_reports(out: Path, rows) -> None:
    """Every row is its job's report.json; study.csv and study.json hold the same rows."""
    for r in rows:
        folder = Path(r.folder)
        assert folder.parent == out and folder.name == r.job
        rep = json.loads((folder / "report.json").read_text())
        assert rep["status"] == r.status == "ok" and r.exit_code == 0 and r.reached
        assert (folder / "panels.step").is_file() and not list(out.glob(r.job + ".staging-*"))
        assert r.panels == rep["panels"]["count"] == rep["panels"]["verified"]["count"]
        assert r.max_rp == rep["planar"]["relative_planarity"]["max"]
        assert r.max_distance == rep["planar"]["surface_distance"]["max"]
        assert r.panel_types == rep["repetition"]["panel_types"]
        assert r.quads_split == rep["planarize"].get("split", {}).get("quads", 0)
        assert r.unit == rep["params"]["unit"] == "m" and rep["params"]["layout"] == r.layout
        assert rep["params"]["panel_size"] == float(r.panel_size.rstrip("m"))
        assert rep["params"]["tolerance"] == {"kind": "relative", "value": float(r.tolerance.rstrip("%")) / 100}
    doc = json.loads((out / "study.json").read_text())
    assert doc["rows"] == [r.to_dict() for r in rows]
    assert doc["study"]["files"][0]["path"] == str(WAVE)
    got = read_csv(out / "study.csv")
    assert [g["job"] for g in got] == [r.job for r in rows]
    for g, r in zip(got, rows):
        assert int(g["panels"]) == r.panels and g["status"] == r.status
        assert float(g["max_rp"]) == pytest.approx(r.max_rp, rel=1e-8)
        assert float(g["max_distance"]) == pytest.approx(r.max_distance, rel=1e-8)
    assert (out / "study.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    html = (out / "study.html").read_text()
    assert "study.png" in html and all(r.job in html for r in rows)


# ----------------------------------------------------------------------------- clusters
@pytest.fixture(scope="module")
def local_study(tmp_path_factory):
    """The 2 x 2 study (wave roof, 6m,8m x 1%,2%) through a real LocalCluster of two worker
    processes on 127.0.0.1: ``(study folder, rows, addresses the cluster listened on)``."""
    from distributed import Client, LocalCluster

    out = tmp_path_factory.mktemp("local") / "study"
    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                           dashboard_address=None, memory_limit=0)
    try:
        with Client(cluster, set_as_default=False) as client:
            addresses = [cluster.scheduler_address, *client.nthreads()]
            rows = run_study(WAVE, "6m,8m", "1%,2%", outdir=out, scheduler=client)
    finally:
        cluster.close()
    return out, rows, addresses


@pytest.fixture
def dask_cluster(tmp_path):
    """A running Dask cluster the test starts: ``dask scheduler`` on 127.0.0.1 (a free port,
    read from its scheduler file) and ``dask worker`` (two processes of one thread), each in
    its own process group; stopped on teardown. Yields the scheduler's address."""
    from distributed import Client

    dask = Path(sys.executable).with_name("dask")
    sched_file, log = tmp_path / "scheduler.json", open(tmp_path / "cluster.log", "w")
    procs = []

    def start(*args):
        procs.append(subprocess.Popen([str(dask), *args], stdin=subprocess.DEVNULL, stdout=log, stderr=log,
                                      start_new_session=True))

    try:
        start("scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard", "--scheduler-file", str(sched_file))
        deadline = time.monotonic() + 60
        while not sched_file.exists() or not sched_file.read_text().strip():
            assert time.monotonic() < deadline and procs[0].poll() is None, "the dask scheduler did not start"
            time.sleep(0.1)
        address = json.loads(sched_file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        start("worker", address, "--host", "127.0.0.1", "--nworkers", "2", "--nthreads", "1", "--no-dashboard",
              "--memory-limit", "0")
        with Client(address, set_as_default=False, timeout=30) as client:
            client.wait_for_workers(2, timeout=90)
            assert all(w.startswith("tcp://127.0.0.1:") for w in client.nthreads())
        yield address
    finally:
        for p in reversed(procs):  # the workers, then the scheduler: each by its own process group
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
            try:
                p.wait(30)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(10)
        log.close()


@pytest.mark.slow
def test_a_2x2_study_on_a_local_cluster(local_study):
    out, rows, addresses = local_study
    assert all(a.startswith("tcp://127.0.0.1:") for a in addresses)
    assert [r.job for r in rows] == NAMES and all(isinstance(r, StudyRow) for r in rows)
    assert all(r.ran and not r.reused and r.message == "" for r in rows)
    assert sorted(p.name for p in out.iterdir() if p.is_dir() and p.name != RECORDS) == sorted(NAMES)
    check_against_reports(out, rows)
    with pytest.raises(Exception):  # frozen
        rows[0].panels = 1
    # the smaller panels are more panels; a looser tolerance never needs more of them
    by = {(r.panel_size, r.tolerance): r for r in rows}
    assert by["6m", "1%"].panels > by["8m", "1%"].panels and by["6m", "1%"].max_rp <= 0.01 < by["6m", "2%"].max_rp


@pytest.mark.slow
def test_the_same_study_on_a_running_cluster(local_study, dask_cluster, tmp_path):
    out = tmp_path / "study"
    r = study_cli(WAVE, "--panel-size", "6m", "--tolerance", "1%,2%", "--scheduler", dask_cluster, "-o", out)
    assert r.returncode == 0, r.stderr
    assert f"the Dask cluster at {dask_cluster}" in (out / "study.json").read_text()
    doc = json.loads((out / "study.json").read_text())
    rows = [StudyRow(**{k: v for k, v in d.items() if k != "reused"}) for d in doc["rows"]]
    check_against_reports(out, rows)
    assert table(rows) == table([x for x in local_study[1] if x.panel_size == "6m"])  # same rows, same numbers
    assert doc["summary"]["ran"] == 2 and doc["summary"]["exit_code"] == 0


# ----------------------------------------------------------------------------- resume
@pytest.mark.slow
def test_a_study_resumes_where_it_stopped(tmp_path):
    out = tmp_path / "study"
    first = run_study(WAVE, "6m,8m", "2%", outdir=out, scheduler="local", workers=2)
    assert all(r.ran for r in first) and [r.exit_code for r in first] == [0, 0]
    keep, gone = (Path(r.folder) for r in first)
    before = {p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in keep.iterdir()}
    import shutil

    shutil.rmtree(gone)
    r = study_cli(WAVE, "--panel-size", "6m,8m", "--tolerance", "2%", "-o", out)
    assert r.returncode == 0, r.stderr
    rows = {d["job"]: d for d in json.loads((out / "study.json").read_text())["rows"]}
    assert rows[keep.name]["ran"] is False and rows[keep.name]["reused"] is True
    assert rows[gone.name]["ran"] is True and rows[gone.name]["reused"] is False
    assert {p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in keep.iterdir()} == before
    assert (gone / "report.json").is_file() and (gone / "panels.step").is_file()
    assert table([StudyRow(**{k: v for k, v in d.items() if k != "reused"}) for d in rows.values()]) == table(first)
    csv_rows = {c["job"]: c for c in read_csv(out / "study.csv")}
    assert (csv_rows[keep.name]["ran"], csv_rows[gone.name]["ran"]) == ("False", "True")
    assert "1 ran, 1 reused" in r.stdout

    # a third run reuses both (no cluster at all); another input file is another run
    again = run_study(WAVE, "6m,8m", "2%", outdir=out, scheduler="local")
    assert [x.reused for x in again] == [True, True] and table(again) == table(first)
    rec = json.loads((out / RECORDS / f"{keep.name}.json").read_text())
    assert rec["params"]["input_sha256"] == json.loads((out / "study.json").read_text())["study"]["files"][0]["sha256"]


# ----------------------------------------------------------------------------- failed jobs
def _listening(pid: int) -> list:
    """The TCP addresses the process ``pid`` and its children listen on."""
    import psutil

    out = []
    try:
        procs = [psutil.Process(pid), *psutil.Process(pid).children(recursive=True)]
    except psutil.NoSuchProcess:
        return out
    for p in procs:
        try:
            conns = p.net_connections(kind="tcp") if hasattr(p, "net_connections") else p.connections(kind="tcp")
        except (psutil.NoSuchProcess, psutil.AccessDenied):
            continue
        out += [c.laddr.ip for c in conns if c.status == psutil.CONN_LISTEN]
    return out


def test_failed_and_killed_jobs_are_rows(tmp_path):
    """Three jobs: 6 m (finishes), 500 m (refused by panelize: larger than the surface) and
    8 m, whose panelize subprocess the test kills once it is writing: two failed rows with
    their exit codes and messages, the other finished, exit 3."""
    out = tmp_path / "study"
    killed = "wave_roof--panel-size-8m--tolerance-2%--layout-auto"
    e = {k: v for k, v in os.environ.items() if k != "DASK_SCHEDULER_ADDRESS"}
    study = subprocess.Popen([sys.executable, "-m", "pqcad.cli", "study", str(WAVE), "--panel-size", "6m,500m,8m",
                              "--tolerance", "2%", "-o", str(out), "-j", "2"], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True, env=e, cwd=ROOT)
    try:
        deadline, pid, hosts = time.monotonic() + 300, None, set()
        while pid is None:
            assert time.monotonic() < deadline and study.poll() is None, "the killed job never started writing"
            hosts.update(_listening(study.pid))
            staging = list(out.glob(killed + ".staging-*")) if out.is_dir() else []
            if staging:  # the staging folder is named by the panelize process's id
                pid = int(staging[0].name.rsplit("-", 1)[1])
            time.sleep(0.05)
        os.kill(pid, signal.SIGKILL)
        stdout, stderr = study.communicate(timeout=600)
    finally:
        if study.poll() is None:
            study.kill()
            study.communicate()
    assert study.returncode == 3, stderr
    assert hosts and hosts <= {"127.0.0.1"}, hosts
    rows = {d["job"]: d for d in json.loads((out / "study.json").read_text())["rows"]}
    ok, refused, dead = (rows[f"wave_roof--panel-size-{s}--tolerance-2%--layout-auto"] for s in ("6m", "500m", "8m"))
    assert ok["exit_code"] == 0 and ok["status"] == "ok" and ok["panels"] == 80 and ok["message"] == ""
    assert refused["exit_code"] == 2 and refused["status"] == "failed" and refused["panels"] is None
    assert "larger than the surface" in refused["message"] and "\n" not in refused["message"]
    assert dead["exit_code"] == -signal.SIGKILL and dead["status"] == "failed"
    assert dead["message"] == "killed by SIGKILL"
    assert not (out / refused["job"]).exists() and not (out / dead["job"]).exists()
    assert "FAILED (exit 2)" in stdout and "FAILED (exit -9)" in stdout and "1 reached, 0 missed, 2 failed" in stdout
    assert "study: 3 of 3 done, 0 running, 2 failed" in stderr
    csv_rows = {c["job"]: c for c in read_csv(out / "study.csv")}
    assert csv_rows[dead["job"]]["exit_code"] == "-9" and csv_rows[refused["job"]]["panels"] == ""


# ----------------------------------------------------------------------------- bad input
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize("args, says", [
    (["--panel-size", ""], "--panel-size: an empty value"),
    (["--panel-size", "1m,,2m"], "--panel-size: an empty value in '1m,,2m'"),
    (["--panel-size", "1.5m,1.5m"], "1.5m and 1.5m are the same value"),
    (["--panel-size", "1500mm,1.5m"], "1500mm and 1.5m are the same value"),
    (["--tolerance", "1%,2%,1.0%"], "1% and 1.0% are the same value"),
    (["--layout", "auto,grid,auto"], "--layout: auto is given twice"),
    (["--layout", "auto,nope"], "--layout must be one of"),
    (["--panel-size", "1.5,1.5m"], "with a unit or none"),
    (["--scheduler", "tcp://127.0.0.1:{port}"], "cannot reach the Dask scheduler at tcp://127.0.0.1:"),
    (["DASK_SCHEDULER_ADDRESS=tcp://127.0.0.1:{port}"], "cannot reach the Dask scheduler at tcp://127.0.0.1:"),
], ids=["empty", "empty-inside", "twice", "twice-in-other-units", "tolerance-twice", "layout-twice", "layout-unknown",
        "bare-and-unit", "unreachable-scheduler", "unreachable-from-environment"])
def test_bad_input_is_one_line_exit_2_nothing_created(tmp_path, args, says):
    port = _free_port()  # nothing listens there
    args = [a.format(port=port) for a in args]
    env = dict(a.split("=", 1) for a in args if a.startswith("DASK_"))
    args = [a for a in args if not a.startswith("DASK_")]
    r = study_cli(WAVE, *args, "-o", tmp_path / "study", env=env)
    assert r.returncode == 2
    lines = r.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("pqcad: ") and says in lines[0], r.stderr
    assert r.stdout == "" and list(tmp_path.iterdir()) == []


def test_the_grid_and_the_pareto_front(tmp_path):
    """The job names and checks from Python, without a job run: the names are the
    parameters in safe characters, a file's stem (its name where two files share the stem);
    two files of one name are refused."""
    from pqcad.errors import InputError
    from pqcad.study import plan_study

    plan = plan_study([WAVE], "1.2m, 1.5m", "1%,2mm", "auto,grid", outdir=tmp_path / "s", face="0")
    assert [j.name for j in plan.jobs][:3] == ["wave_roof--panel-size-1.2m--tolerance-1%--layout-auto",
                                               "wave_roof--panel-size-1.2m--tolerance-1%--layout-grid",
                                               "wave_roof--panel-size-1.2m--tolerance-2mm--layout-auto"]
    assert len(plan.jobs) == 8 and not (tmp_path / "s").exists()
    assert plan.jobs[0].argv()[-4:] == ["auto", "--face", "0", "-q"]
    twin = tmp_path / "other" / "wave_roof.step"
    twin.parent.mkdir()
    twin.write_bytes(WAVE.read_bytes())
    with pytest.raises(InputError, match="give one job name"):
        plan_study([WAVE, twin], "6m", outdir=tmp_path / "s")
    both = plan_study([WAVE, WAVE.with_suffix(".iges")], "6m", outdir=tmp_path / "s")
    assert [j.name for j in both.jobs] == ["wave_roof.step--panel-size-6m--tolerance-1%--layout-auto",
                                           "wave_roof.iges--panel-size-6m--tolerance-1%--layout-auto"]
    assert both.jobs[0].input_sha256 != both.jobs[1].input_sha256
    assert pareto([(80, 0.02), (80, 0.03), (64, 0.032), (64, 0.07), (50, 0.1)]) == [4, 2, 0]
