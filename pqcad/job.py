"""A job's output folder as one transaction (``pqcad panelize -o OUTDIR``).

OUTDIR always holds one whole run: the previous one until the new run has succeeded (or
ended NOT-REACHED / panels rejected, exit 3), then the new one. :class:`Job`:

1. checks OUTDIR before any work (:func:`check_outdir`): absent, or a folder holding a
   pqcad run (its ``report.json`` and the files it lists) -- a file, a device, a symbolic
   link or a folder of other files is refused (exit 2) rather than replaced;
2. takes the lock ``OUTDIR.lock`` beside it (``fcntl.flock``; opened without following a
   symbolic link, which is refused): a second run on the same OUTDIR is refused (exit 2)
   while the first runs. The lock file holds the run's pid and its *journal*: a line
   ``staging NAME`` before the staging folder is made, ``old NAME`` before OUTDIR is
   renamed aside in the swap;
3. removes what a killed run left: only the folders its journal (the lock file it left)
   names (an old run whose swap was cut short is put back). A folder that merely looks like
   a leftover (``OUTDIR.old-1``, a user's backup) is never removed or renamed;
4. gives the run an empty staging folder ``OUTDIR.staging-<pid>`` to write into;
5. at the end: on success swaps it in (OUTDIR -> ``OUTDIR.old-<pid>``, staging ->
   OUTDIR, the old one removed, with SIGINT/SIGTERM held back meanwhile); on any error or
   interruption removes the staging folder, leaving OUTDIR as it was (not created if it
   did not exist).

:meth:`Job.manifest` lists every output's name, size and SHA-256 for ``report.json``.
:func:`handle_signals` makes SIGINT and SIGTERM raise :class:`Interrupted` (exit 130 / 143)
so that the clean-up above runs.
"""
from __future__ import annotations

import contextlib
import errno
import fcntl
import hashlib
import json
import os
import shutil
import signal
import stat
import sys
from pathlib import Path

from pqcad.errors import InputError
from pqcad.run_state import LANDED
from pqcad.io_util import signals_held as _signals_held

STAGING, OLD, LOCK = ".staging-", ".old-", ".lock"
ALWAYS_ALLOWED = ("report.json", "report.html", "NOT-REACHED.txt")  # pqcad files an older report may not list


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM arrived: exit code 128 + the signal number (130, 143)."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum
        self.exit_code = 128 + signum


_PENDING: list = []  # signals whose Interrupted was raised, while handle_signals is active


@contextlib.contextmanager
def handle_signals():
    """SIGINT and SIGTERM raise :class:`Interrupted` inside the block (main thread only).

    A signal that lands inside a weakref callback or a ``__del__`` (an import's module lock,
    a collected OpenCascade handle) raises where Python can only print the exception and go
    on; such a swallowed :class:`Interrupted` is kept (no traceback printed) and raised again
    by :func:`check_interrupted`: at the next step, and before a job's outputs land."""
    def raise_interrupted(signum, frame):
        if LANDED:  # the outputs are in place: the run is finished, whatever comes now
            return
        _PENDING.append(signum)
        raise Interrupted(signum)

    default_hook = sys.unraisablehook

    def unraisable(u):
        if not isinstance(u.exc_value, Interrupted):
            default_hook(u)

    old = {}
    LANDED.clear()
    try:
        for sig in (signal.SIGINT, signal.SIGTERM):
            old[sig] = signal.signal(sig, raise_interrupted)
    except ValueError:  # not the main thread: leave the handlers alone
        pass
    if old:
        sys.unraisablehook = unraisable
    try:
        yield
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)
        if old:
            sys.unraisablehook = default_hook
            _PENDING.clear()


def pending_signal() -> int | None:
    """The first SIGINT / SIGTERM raised inside :func:`handle_signals`, or None."""
    return _PENDING[0] if _PENDING else None


def check_interrupted() -> None:
    """Raise :class:`Interrupted` for a SIGINT / SIGTERM that arrived and was swallowed (see
    :func:`handle_signals`); nothing otherwise."""
    if _PENDING:
        raise Interrupted(_PENDING[0])


def _read_report(folder: Path):
    try:
        rep = json.loads((folder / "report.json").read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(rep, dict) or "pqcad" not in (rep.get("versions") or {}):
        return None
    return rep


def check_outdir(outdir, inputs=()) -> Path:
    """Refuse an output folder pqcad must not replace; nothing is created (exit 2).

    Refused: a file, a device or other special file, a symbolic link, a mount point, a folder holding
    files that are not one pqcad run (no pqcad ``report.json``, or files it does not list),
    a folder holding one of the ``inputs``, a path below a file, a parent not writable.
    """
    out = Path(outdir)
    try:
        st = os.lstat(out)
    except FileNotFoundError:
        st = None
    except NotADirectoryError:
        st = None
    if st is not None:
        if stat.S_ISLNK(st.st_mode):
            raise InputError("the output folder is a symbolic link: give the folder itself", out)
        if stat.S_ISREG(st.st_mode):
            raise InputError("the output folder is a file", out)
        if not stat.S_ISDIR(st.st_mode):
            raise InputError("the output folder is a device or special file, not a folder", out)
        if os.path.ismount(out):  # the swap renames the folder: a mount point cannot be renamed
            raise InputError("the output folder is a mount point, which pqcad cannot replace as a whole: "
                             "give a folder inside it", out)
        _check_replaceable(out)
    real = os.path.realpath(os.path.abspath(out))
    for q in inputs:
        if q is not None and os.path.realpath(os.path.abspath(q)).startswith(real + os.sep):
            raise InputError(f"the input {q} is inside the output folder, which is replaced as a whole: "
                             f"choose another output folder", out)
    anc = Path(os.path.abspath(out)).parent
    while not os.path.lexists(anc):
        anc = anc.parent
    if not anc.is_dir():
        raise InputError(f"cannot create the output folder: {anc} is a file, not a folder", out)
    if not os.access(anc, os.W_OK | os.X_OK):
        raise InputError(f"cannot create the output folder: {anc} is not writable", out)
    return out


def _check_replaceable(out: Path) -> None:
    names = sorted(os.listdir(out))
    if not names:
        return
    rep = _read_report(out)
    if rep is None:
        raise InputError(f"the output folder holds files that are not a pqcad run (e.g. {names[0]}): "
                         "refusing to replace them; choose another or an empty folder", out)
    listed = set(rep.get("outputs") or ()) | {m["name"] for m in rep.get("manifest") or ()} | set(ALWAYS_ALLOWED)
    stray = [n for n in names if n not in listed]
    if stray:
        raise InputError(f"the output folder holds {stray[0]}, which the pqcad run there did not write: "
                         "refusing to replace it; move it away or choose another folder", out)


def _journal(text: str) -> list:
    """``[(kind, name)]`` of a lock file's journal lines (``staging NAME``, ``old NAME``), the
    names plain (no path separator, no ``..``); other lines (the pid) are skipped."""
    out = []
    for line in text.splitlines():
        kind, _, name = line.strip().partition(" ")
        if kind in ("staging", "old") and name and "/" not in name and name not in (".", ".."):
            out.append((kind, name))
    return out


def file_digest(path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


class Job:
    """The output folder of one run, written as a whole (see the module docstring).

    Parameters
    ----------
    outdir : the final output folder
    inputs : input files (refused inside ``outdir``)

    ``with Job(out) as job:`` write into ``job.path``; the swap happens when the block
    ends without an exception.
    """

    def __init__(self, outdir, inputs=()):
        self.final = Path(os.path.abspath(check_outdir(outdir, inputs)))  # "." and "out/" too
        self.name = self.final.name
        self.parent = self.final.parent
        self.pid = os.getpid()
        self.path = self.parent / f"{self.name}{STAGING}{self.pid}"
        self.lock_path = self.parent / f"{self.name}{LOCK}"
        self._lock_fd = None
        self._stale = []
        self._made = []

    # ------------------------------------------------------------------ lock
    def _lock(self) -> None:
        while True:
            try:
                fd = os.open(self.lock_path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o644)
            except OSError as exc:
                if exc.errno == errno.ELOOP:
                    raise InputError(f"the lock {self.lock_path} is a symbolic link, not pqcad's: remove it",
                                     self.final) from None
                raise
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as exc:
                if exc.errno not in (errno.EAGAIN, errno.EACCES):
                    os.close(fd)
                    raise
                other = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
                os.close(fd)
                raise InputError(f"another pqcad run (pid {other}) is writing this folder (lock "
                                 f"{self.lock_path}): wait for it or choose another folder", self.final) from None
            try:  # the file may have been removed by the run that held it: lock the current one
                same = os.fstat(fd).st_ino == os.stat(self.lock_path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                self._stale = _journal(os.pread(fd, 1 << 16, 0).decode(errors="replace"))
                os.ftruncate(fd, 0)
                os.pwrite(fd, f"{self.pid}\n".encode(), 0)
                self._lock_fd = fd
                return
            os.close(fd)

    def _note(self, kind: str, path: Path) -> None:
        """Add ``kind NAME`` to the journal in the lock file (flushed) before making ``path``."""
        line = f"{kind} {path.name}\n".encode()
        os.pwrite(self._lock_fd, line, os.fstat(self._lock_fd).st_size)
        os.fsync(self._lock_fd)

    def _unlock(self) -> None:
        if self._lock_fd is None:
            return
        with contextlib.suppress(OSError):
            os.unlink(self.lock_path)
        os.close(self._lock_fd)
        self._lock_fd = None

    # ------------------------------------------------------------------ stale folders
    def _clean_stale(self) -> None:
        """What a killed run left, as the journal of its lock file names it (its staging folder,
        an old run not yet removed or put back); nothing else.

        Called with the lock held: no other run on this folder is alive, so all are stale.
        """
        for kind, name in self._stale:
            p = self.parent / name
            if not p.is_dir() or p.is_symlink():
                continue
            if kind == "old" and not os.path.lexists(self.final):
                os.rename(p, self.final)  # the swap was cut between its two renames
            else:
                shutil.rmtree(p, ignore_errors=True)

    # ------------------------------------------------------------------ context
    def __enter__(self) -> "Job":
        missing = []
        p = self.parent
        while not p.exists():
            missing.append(p)
            p = p.parent
        try:
            for p in reversed(missing):
                p.mkdir()
                self._made.append(p)
            self._lock()
            self._clean_stale()
            self._note("staging", self.path)
            self.path.mkdir()
        except BaseException as exc:
            self._cleanup()
            if isinstance(exc, OSError):
                raise InputError(f"cannot prepare the output folder: {exc.strerror or exc}", self.final) from None
            raise
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        with _signals_held():
            if exc_type is None and not _PENDING:  # (pending: an interruption swallowed, nothing lands)
                try:
                    self._swap()
                except OSError as e:
                    self._cleanup()
                    raise InputError(f"cannot replace the output folder: {e.strerror or e}", self.final) from None
                LANDED.append(True)  # signals held until here: none can turn the finished run into "interrupted"
            self._cleanup()
        if exc_type is None:
            check_interrupted()
        return False

    def _swap(self) -> None:
        old = self.parent / f"{self.name}{OLD}{self.pid}"
        had = os.path.lexists(self.final)
        if had:
            self._note("old", old)
            os.rename(self.final, old)
        os.rename(self.path, self.final)
        fd = os.open(self.parent, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        if had:
            shutil.rmtree(old, ignore_errors=True)
        self._made = []

    def _cleanup(self) -> None:
        shutil.rmtree(self.path, ignore_errors=True)
        self._unlock()
        for p in reversed(self._made):  # folders made for this run only
            with contextlib.suppress(OSError):
                p.rmdir()
        self._made = []

    # ------------------------------------------------------------------ manifest
    def manifest(self, exclude=("report.json",)) -> list:
        """Every file in the staging folder: ``[{"name", "size", "sha256"}]`` sorted by name."""
        out = []
        for root, dirs, files in os.walk(self.path):
            dirs.sort()
            for f in files:
                p = Path(root) / f
                name = p.relative_to(self.path).as_posix()
                if name in exclude:
                    continue
                out.append({"name": name, "size": p.stat().st_size, "sha256": file_digest(p)})
        return sorted(out, key=lambda m: m["name"])
