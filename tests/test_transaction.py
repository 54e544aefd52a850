"""``pqcad panelize`` writes its folder as one transaction; every file through one writer.

Real runs of a small job (the wave roof, 6 m panels: about 80 panels, a few seconds):
interrupted by SIGINT, SIGTERM and SIGKILL at each of the six stages, the folder still holds
exactly the previous run (every manifest hash matching); a NOT-REACHED run replaces it as a
whole; a second run on the same folder is refused; bad parameters and bad output paths exit
2 before any work and create nothing; two runs give the same bytes.
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest

from pqcad import cli
from pqcad.errors import InputError
from pqcad.io_util import atomic_file, check_target, write_text
from conftest import ROOT  # noqa: E402  (shared test paths)

JOB = [str(ROOT / "fixtures" / "wave_roof.step"), "--panel-size", "6m"]


def cmd(out, *extra):
    return [sys.executable, "-m", "pqcad.cli", "panelize", *JOB, "-o", str(out), *map(str, extra)]


def env(hash_seed=None):
    e = {k: v for k, v in os.environ.items() if k != "PQCAD_DEBUG"}
    if hash_seed is not None:  # set orders change with it: outputs must not
        e["PYTHONHASHSEED"] = str(hash_seed)
    return e


def run(out, *extra, timeout=300, hash_seed=None):
    return subprocess.run(cmd(out, *extra), capture_output=True, text=True, timeout=timeout, env=env(hash_seed))


def main(capfd, *args):
    os.environ.pop("PQCAD_DEBUG", None)
    try:
        code = cli.main([str(a) for a in args])
    except SystemExit as exc:  # argparse: a value that is not a number
        code = exc.code
    o, e = capfd.readouterr()
    return SimpleNamespace(returncode=code, stdout=o, stderr=e)


def sha(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def files(out: Path) -> dict:
    return {p.name: sha(p) for p in sorted(out.iterdir())}


def check_whole_run(out: Path) -> dict:
    """The folder holds exactly the files of its report's manifest (plus report.json), hashes matching."""
    rep = json.loads((out / "report.json").read_text())
    man = {m["name"]: m for m in rep["manifest"]}
    assert "report.json" not in man
    assert set(os.listdir(out)) == set(man) | {"report.json"}
    for name, m in man.items():
        assert (out / name).stat().st_size == m["size"], name
        assert sha(out / name) == m["sha256"], name
    return rep


def leftovers(parent: Path, keep=("out",)) -> list:
    return sorted(n for n in os.listdir(parent) if n not in keep)


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    """One good run of the small job: (folder, {name: sha256})."""
    out = tmp_path_factory.mktemp("good") / "run"
    p = run(out, "-q", hash_seed=1)
    assert p.returncode == 0, p.stderr
    rep = check_whole_run(out)
    assert rep["status"] == "ok" and (out / "panels.step").exists()
    return out, files(out)


def copy_of(good, tmp_path) -> Path:
    out = tmp_path / "out"
    shutil.copytree(good[0], out)
    return out


def start_and_signal(out, stage: int, sig):
    """Start the job, send ``sig`` when the line ``[stage/6]`` appears; return (returncode, stderr)."""
    proc = subprocess.Popen(cmd(out), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env())
    seen = []
    try:
        for line in proc.stderr:
            seen.append(line)
            if line.startswith(f"[{stage}/6]"):
                proc.send_signal(sig)
                break
        _, rest = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return proc.returncode, "".join(seen) + rest


_SIGNALS = {"INT": signal.SIGINT, "TERM": signal.SIGTERM, "KILL": signal.SIGKILL}
# each signal at each of the six stages; the fast tier (-m "not slow") keeps one signal a stage,
# each signal twice (INT-1, TERM-2, KILL-3, INT-4, TERM-5, KILL-6)
_FAST = {("INT", 1), ("TERM", 2), ("KILL", 3), ("INT", 4), ("TERM", 5), ("KILL", 6)}


@pytest.mark.parametrize("sig,stage", [
    pytest.param(sig, stage, id=f"{name}-{stage}", marks=() if (name, stage) in _FAST else pytest.mark.slow)
    for name, sig in _SIGNALS.items() for stage in range(1, 7)])
def test_interrupted_run_leaves_the_old_run(good, tmp_path, sig, stage):
    out = copy_of(good, tmp_path)
    code, err = start_and_signal(out, stage, sig)
    if sig == signal.SIGKILL:
        assert code == -signal.SIGKILL
    else:
        assert code == 128 + sig, err
        assert err.strip().splitlines()[-1] in ("pqcad: interrupted", "pqcad: terminated")
        assert "Traceback" not in err
    assert files(out) == good[1]  # exactly the old run, byte for byte
    check_whole_run(out)
    if sig != signal.SIGKILL:
        assert leftovers(tmp_path) == []  # no staging folder, no lock, no temporary
        return
    # a killed run cannot clean up: the next run does, before its first step
    left = leftovers(tmp_path)
    assert all(n.startswith("out.staging-") or n == "out.lock" for n in left), left
    code, err = start_and_signal(out, 1, signal.SIGINT)
    assert code == 130, err
    assert leftovers(tmp_path) == [] and files(out) == good[1]


@pytest.mark.slow
def test_not_reached_replaces_the_whole_run(good, tmp_path):
    out = copy_of(good, tmp_path)
    p = run(out, "--tolerance", "0.0001%", "--max-iter", "1", "-q")
    assert p.returncode == 3, p.stderr
    rep = check_whole_run(out)  # only the new run's files remain
    assert rep["status"] == "tolerance not reached"
    names = set(os.listdir(out))
    assert {"panels.NOT-REACHED.step", "planar.NOT-REACHED.obj", "NOT-REACHED.txt"} <= names
    assert not names & {"panels.step", "planar.obj"}  # the good run's files are gone
    assert leftovers(tmp_path) == []
    # and a good run over it removes every NOT-REACHED file
    p = run(out, "-q")
    assert p.returncode == 0, p.stderr
    check_whole_run(out)
    assert not [n for n in os.listdir(out) if "NOT-REACHED" in n]
    now = files(out)
    assert set(now) == set(good[1]) and [n for n in now if now[n] != good[1][n]] == ["report.json"]


def test_second_run_on_the_same_folder_is_refused(good, tmp_path):
    out = copy_of(good, tmp_path)
    # the first run is a longer job (1 m panels, tens of seconds) than the small one, so that it
    # is still running (holding the lock) when the second has started and been refused
    long_job = [sys.executable, "-m", "pqcad.cli", "panelize", JOB[0], "--panel-size", "1m", "-o", str(out)]
    first = subprocess.Popen(long_job, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env())
    try:
        for line in first.stderr:
            if line.startswith("[1/6]"):  # the first run holds the lock
                break
        second = run(out, "-q")
        assert second.returncode == 2, second.stderr
        assert "another pqcad run" in second.stderr and f"pid {first.pid}" in second.stderr
        assert len(second.stderr.strip().splitlines()) == 1
        first.send_signal(signal.SIGINT)
        first.communicate(timeout=120)
    finally:
        if first.poll() is None:
            first.kill()
            first.wait()
    assert first.returncode == 130
    assert files(out) == good[1] and leftovers(tmp_path) == []


BAD = [
    ("--panel-size", v) for v in ("-6m", "0", "0m", "abc", "6furlongs", "nan", "1e999m")
] + [
    ("--tolerance", v) for v in ("-1%", "0%", "0", "-2mm", "abc%", "abc", "2parsecs")
] + [
    ("--thickness", v) for v in ("-24mm", "abc", "24zz", "inf")
] + [
    ("--gap", v) for v in ("-10mm", "abc", "3zz")
] + [
    ("--levels", v) for v in ("-1", "abc", "1.5")
] + [
    ("--max-iter", v) for v in ("-5", "0", "abc")
] + [
    ("--face", v) for v in ("-1", "abc")
]


@pytest.mark.parametrize("option,value", BAD, ids=[f"{o}={v}" for o, v in BAD])
def test_bad_parameter_exits_2_before_any_work(capfd, tmp_path, option, value):
    p = main(capfd, "panelize", *JOB, "-o", tmp_path / "out", f"{option}={value}")
    assert p.returncode == 2, p.stderr
    assert "[1/6]" not in p.stderr  # refused in the parameter check, before step 1
    assert p.stderr.strip().splitlines()[-1].startswith("pqcad: ") and "Traceback" not in p.stderr
    assert option in p.stderr or "argument" in p.stderr
    assert os.listdir(tmp_path) == []  # nothing created


def test_bad_output_paths_exit_2_and_touch_nothing(capfd, tmp_path):
    # a device node
    p = main(capfd, "panelize", *JOB, "-o", "/dev/null")
    assert p.returncode == 2 and "device" in p.stderr, p.stderr
    assert Path("/dev/null").is_char_device() and not os.path.exists("/dev/null.lock")
    # a path whose parent is a file
    f = tmp_path / "afile"
    f.write_text("mine")
    p = main(capfd, "panelize", *JOB, "-o", f / "out")
    assert p.returncode == 2 and "is a file" in p.stderr and "internal" not in p.stderr, p.stderr
    assert f.read_text() == "mine" and os.listdir(tmp_path) == ["afile"]
    # a folder of someone else's files is not replaced
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "thesis.docx").write_text("years of work")
    p = main(capfd, "panelize", *JOB, "-o", mine)
    assert p.returncode == 2 and "not a pqcad run" in p.stderr, p.stderr
    assert os.listdir(mine) == ["thesis.docx"] and sorted(os.listdir(tmp_path)) == ["afile", "mine"]
    # the single-file writers too: an OBJ at a device, below a file
    for target, words in (("/dev/null", "device"), (f / "x.obj", "is a file")):
        p = main(capfd, "topology", JOB[0], "--panel-size", "6m", "-o", target)
        assert p.returncode == 2 and words in p.stderr and "internal" not in p.stderr, p.stderr
    assert Path("/dev/null").is_char_device()


def test_one_writer_rules(tmp_path):
    src = tmp_path / "in.obj"
    src.write_text("v 0 0 0\n")
    hard = tmp_path / "hard.obj"
    os.link(src, hard)
    link = tmp_path / "link.obj"
    link.symlink_to(src)
    for target in (src, hard, tmp_path / "." / "in.obj"):  # by path and by inode
        with pytest.raises(InputError, match="input file"):
            write_text(target, "x", protect=[src])
    with pytest.raises(InputError, match="symbolic link"):
        write_text(link, "x")
    with pytest.raises(InputError, match="folder"):
        write_text(tmp_path, "x")
    with pytest.raises(InputError, match="device"):
        check_target("/dev/null")
    with pytest.raises(InputError, match="in.obj is a file"):
        write_text(src / "x.txt", "x")
    with pytest.raises(KeyboardInterrupt):  # an interrupted write leaves the old file, no temporary
        with atomic_file(tmp_path / "out.txt") as tmp:
            tmp.write_text("half")
            raise KeyboardInterrupt
    write_text(tmp_path / "out.txt", "whole")
    assert (tmp_path / "out.txt").read_text() == "whole" and src.read_text() == "v 0 0 0\n"
    assert sorted(os.listdir(tmp_path)) == ["hard.obj", "in.obj", "link.obj", "out.txt"]


DXF_SCRIPT = """
import sys
import numpy as np
from pqcad.fabricate.flat import write_dxf
from pqcad.fabricate.panels import build_panels
V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0, 0], [2, 1, 0]], float)
write_dxf(sys.argv[1], build_panels(V, np.array([[0, 1, 2, 3], [1, 4, 5, 2]]), 0.02), "m")
"""


def test_dxf_is_byte_stable(tmp_path):
    # seeds 1 and 4 put ezdxf's CLASS entries in different orders (a set of type names)
    for seed in (1, 4):
        subprocess.run([sys.executable, "-c", DXF_SCRIPT, str(tmp_path / f"{seed}.dxf")], check=True,
                       env=env(seed), timeout=120)
    a, b = (tmp_path / "1.dxf").read_bytes(), (tmp_path / "4.dxf").read_bytes()
    assert a == b
    lines = a.decode().splitlines()
    for var in ("$TDCREATE", "$TDUPDATE"):  # the fixed date, 2000-01-01 (Julian day 2451545)
        assert lines[lines.index(var) + 2] == "2451545.0"
    doc = __import__("ezdxf").readfile(tmp_path / "1.dxf")
    assert len(doc.modelspace().query("LWPOLYLINE[layer ? 'SHEET_[0-9]+']")) == 2


def test_two_runs_give_the_same_bytes(good, tmp_path):
    out = tmp_path / "again"
    p = run(out, "-q", hash_seed=4)
    assert p.returncode == 0, p.stderr
    a, b = files(good[0]), files(out)
    assert set(a) == set(b)
    differ = [n for n in a if a[n] != b[n]]
    assert differ == ["report.json"], differ  # OBJ, CSV, DXF, STEP, PNG, HTML: byte-identical
    ra, rb = (json.loads((d / "report.json").read_text()) for d in (good[0], out))
    ta, tb = ra.pop("timings_s"), rb.pop("timings_s")
    assert ra == rb and set(ta) == set(tb) and ta["total"] > 0
    assert not any(str(out) in json.dumps(r) or "staging" in json.dumps(r) for r in (ra, rb))


def test_failed_or_interrupted_first_run_creates_nothing(capfd, tmp_path):
    out = tmp_path / "new" / "deeper" / "out"
    # refused after the surface is read (a panel larger than the surface): exit 2
    p = main(capfd, "panelize", *JOB[:1], "--panel-size", "500m", "-o", out)
    assert p.returncode == 2 and "larger than the surface" in p.stderr, p.stderr
    assert os.listdir(tmp_path) == []
    # interrupted in step 1: no OUTDIR, no parent made for it, no staging, no lock
    code, err = start_and_signal(out, 2, signal.SIGTERM)
    assert code == 143, err
    assert os.listdir(tmp_path) == []


def test_a_swap_cut_between_its_renames_is_put_back(tmp_path):
    from pqcad.job import Job

    old = tmp_path / "out.old-999999"  # a run killed after OUTDIR -> OUTDIR.old-<pid>
    old.mkdir()
    (old / "a.txt").write_text("old run")
    (old / "report.json").write_text(json.dumps({"versions": {"pqcad": "x"}, "outputs": ["a.txt"]}))
    (tmp_path / "out.staging-999999").mkdir()
    # the lock it left names both in its journal (pqcad.job: only what a journal names is cleaned)
    (tmp_path / "out.lock").write_text("999999\nstaging out.staging-999999\nold out.old-999999\n")
    with pytest.raises(RuntimeError):
        with Job(tmp_path / "out"):
            assert (tmp_path / "out" / "a.txt").read_text() == "old run"  # put back on start-up
            raise RuntimeError("the run fails")
    assert sorted(os.listdir(tmp_path)) == ["out"] and (tmp_path / "out" / "a.txt").read_text() == "old run"
    with Job(tmp_path / "out") as job:
        write_text(job.path / "b.txt", "new run")
        man = job.manifest()
    assert man == [{"name": "b.txt", "size": 7, "sha256": hashlib.sha256(b"new run").hexdigest()}]
    assert sorted(os.listdir(tmp_path)) == ["out"] and os.listdir(tmp_path / "out") == ["b.txt"]


def test_a_signal_swallowed_in_a_destructor_still_stops_the_job(tmp_path, capfd):
    """SIGTERM landing inside a ``__del__`` (as inside an import's lock callback: Python prints
    such an exception and goes on): no traceback, the next step raises it again, and a job
    that got past its last step without noticing writes nothing (the old run stays)."""
    from pqcad.job import Interrupted, Job, check_interrupted, handle_signals
    from pqcad.pipeline.record import StepClock

    class Dropper:
        def __del__(self):
            os.kill(os.getpid(), signal.SIGTERM)
            for _ in range(1000):  # bytecodes inside __del__, where the handler runs
                pass

    old = tmp_path / "out"
    with Job(old) as job:
        write_text(job.path / "a.txt", "old run")
        write_text(job.path / "report.json", json.dumps({"versions": {"pqcad": "x"}, "outputs": ["a.txt"]}))
    with pytest.raises(Interrupted) as caught:
        with handle_signals():
            d = Dropper()
            del d  # the handler's Interrupted is raised in __del__ and swallowed
            with pytest.raises(Interrupted):
                with StepClock().step("lpc"):
                    pass
            with Job(old) as job:  # a job past its last step: nothing may land
                write_text(job.path / "b.txt", "new run")
    assert caught.value.exit_code == 143
    assert sorted(os.listdir(tmp_path)) == ["out"] and sorted(os.listdir(old)) == ["a.txt", "report.json"]
    assert "Traceback" not in capfd.readouterr().err
    check_interrupted()  # outside handle_signals: nothing pending any more
