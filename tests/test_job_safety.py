"""The job folder never touches what is not pqcad's (issue 31, data loss 1 and 2): a folder
that only looks like a leftover is never removed or renamed; a lock that is a symbolic link
is refused, its target unchanged; what a killed run left, as its lock's journal names it, is
cleaned up."""
from __future__ import annotations

import json
import os
import subprocess
import sys

from pqcad.job import Job
from conftest import FIX  # noqa: E402  (shared test paths)

JOB = [str(FIX / "wave_roof.step"), "--panel-size", "6m", "--levels", "1", "--layout", "grid", "-q"]


def _panelize(out):
    return subprocess.run([sys.executable, "-m", "pqcad.cli", "panelize", *JOB, "-o", str(out)],
                          capture_output=True, text=True, timeout=600)


def _precious(folder):
    folder.mkdir()
    (folder / "backup.txt").write_text("precious")
    return folder


def test_a_users_folder_beside_the_output_is_never_removed_or_renamed(tmp_path):
    """``out.old-1`` beside a run, ``out.old-2024`` and ``out.staging-7`` with no ``out`` yet:
    both runs end at exit 0 and every one of the user's folders is as it was."""
    first = _precious(tmp_path / "out.old-2024")
    staging = _precious(tmp_path / "out.staging-7")
    r = _panelize(tmp_path / "out")
    assert r.returncode == 0, r.stderr
    assert (first / "backup.txt").read_text() == "precious" and (staging / "backup.txt").read_text() == "precious"
    assert json.loads((tmp_path / "out" / "report.json").read_text())["status"] == "ok"
    second = _precious(tmp_path / "out.old-1")
    r = _panelize(tmp_path / "out")
    assert r.returncode == 0, r.stderr
    for f in (first, staging, second):
        assert (f / "backup.txt").read_text() == "precious"
    assert sorted(os.listdir(tmp_path)) == ["out", "out.old-1", "out.old-2024", "out.staging-7"]


def test_a_lock_that_is_a_symbolic_link_is_refused_and_its_target_untouched(tmp_path):
    victim = tmp_path / "victim.txt"
    victim.write_text("mine")
    os.symlink(victim, tmp_path / "out.lock")
    r = _panelize(tmp_path / "out")
    assert r.returncode == 2
    line = r.stderr.strip().splitlines()[-1]
    assert line.startswith("pqcad: ") and "symbolic link" in line and "Traceback" not in r.stderr
    assert victim.read_text() == "mine" and not (tmp_path / "out").exists()


def test_what_a_killed_run_left_is_cleaned_as_its_journal_says(tmp_path):
    """A run killed in its swap left ``out.old-<pid>`` (the previous run, renamed aside) and its
    staging folder, both named in the lock file it left: the next run puts the old run back,
    removes the staging folder, and leaves a look-alike the journal does not name."""
    old = tmp_path / "out.old-999999"
    old.mkdir()
    (old / "a.txt").write_text("old run")
    (old / "report.json").write_text(json.dumps({"versions": {"pqcad": "x"}, "outputs": ["a.txt"]}))
    (tmp_path / "out.staging-999999").mkdir()
    look_alike = _precious(tmp_path / "out.staging-888888")
    (tmp_path / "out.lock").write_text("999999\nstaging out.staging-999999\nold out.old-999999\n")
    with Job(tmp_path / "out") as job:
        assert (tmp_path / "out" / "a.txt").read_text() == "old run"  # put back on start-up
        (job.path / "b.txt").write_text("new run")
    assert sorted(os.listdir(tmp_path)) == ["out", "out.staging-888888"]
    assert os.listdir(tmp_path / "out") == ["b.txt"] and (look_alike / "backup.txt").read_text() == "precious"
