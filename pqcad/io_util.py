"""The one writer: every file pqcad writes goes through :func:`atomic_file`.

Rules (the same for OBJ, PLY, CSV, JSON, HTML, PNG, DXF, STEP and IGES):

- the data go to a temporary file in the target's folder (``.<name>.<random>.tmp``), which
  is flushed to disk (``fsync``) and then renamed over the target: a reader sees the old
  file or the new one, never half of one, and an interrupted write leaves no temporary;
- the target must be absent or a regular file: a folder, a device node (``/dev/null``), a
  FIFO or a symbolic link is refused (a rename would replace the link, not what it points
  to), with :class:`pqcad.errors.InputError` naming the path (exit code 2);
- never over an input: paths in ``protect`` are compared with the target by resolved path
  and by inode (a hard link or another spelling of the same file is still protected);
- the target's folder must exist and be a folder (a parent that is a file is exit 2, not an
  internal error).
"""
from __future__ import annotations

import contextlib
import json
import os
import signal
import stat
import tempfile
from pathlib import Path

import numpy as np

from pqcad.errors import InputError, PqcadError
from pqcad.run_state import LANDED


def _default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer, np.bool_)):
        return o.item()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def same_file(a, b) -> bool:
    """True when paths ``a`` and ``b`` name one file (resolved path or device and inode)."""
    a, b = os.fspath(a), os.fspath(b)
    if os.path.realpath(os.path.abspath(a)) == os.path.realpath(os.path.abspath(b)):
        return True
    try:
        sa, sb = os.stat(a), os.stat(b)
    except OSError:
        return False
    return (sa.st_dev, sa.st_ino) == (sb.st_dev, sb.st_ino)


def check_target(path, protect=(), error=InputError) -> Path:
    """Refuse an output path before any work; return it as a :class:`~pathlib.Path`.

    Raises ``error`` (an :class:`InputError` subclass) when the path is a protected input,
    is not a regular file or absent, or its folder does not exist or is not a folder.
    """
    p = Path(path)
    for q in protect or ():
        if q is not None and same_file(p, q):
            raise error(f"refusing to overwrite the input file {os.fspath(q)}", p)
    try:
        st = os.lstat(p)
    except FileNotFoundError:
        st = None
    except NotADirectoryError:
        raise error(f"cannot write here: {_file_ancestor(p)} is a file, not a folder", p) from None
    except OSError as exc:
        raise error(f"cannot write file: {exc.strerror or exc}", p) from None
    if st is not None and not stat.S_ISREG(st.st_mode):
        what = ("a folder" if stat.S_ISDIR(st.st_mode) else "a symbolic link" if stat.S_ISLNK(st.st_mode)
                else "a device or special file")
        raise error(f"output path is {what}, not a regular file: refusing to replace it", p)
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.exists():
        anc = _file_ancestor(p)
        if anc is not None:
            raise error(f"cannot write here: {anc} is a file, not a folder", p)
        raise error("output folder does not exist", parent)
    if not parent.is_dir():
        raise error(f"cannot write here: {parent} is a file, not a folder", p)
    return p


def _file_ancestor(p: Path):
    """The nearest ancestor of ``p`` that exists and is not a folder (None if there is none)."""
    for a in Path(os.path.abspath(p)).parents:
        if os.path.lexists(a):
            return None if a.is_dir() else a
    return None


def _mode() -> int:
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask  # mkstemp makes 0600; outputs get ordinary permissions


def _fsync_dir(folder) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_file(path, protect=(), suffix: str = ".tmp", error=InputError):
    """A temporary path beside ``path``, renamed over it when the block ends without error.

    For writers that need a path (OpenCascade's STEP and IGES writers, ezdxf, matplotlib)::

        with atomic_file(out, protect=[src], suffix=".step") as tmp:
            writer.Write(str(tmp))

    On success the temporary is fsynced, given ordinary permissions and renamed; on any
    exception (KeyboardInterrupt included) it is removed and the target is untouched.
    """
    p = check_target(path, protect, error)
    try:
        fd, tmp = tempfile.mkstemp(prefix="." + p.name + ".", suffix=suffix, dir=p.parent if str(p.parent) else ".")
    except OSError as exc:
        raise error(f"cannot write file: {exc.strerror or exc}", p) from None
    os.close(fd)
    tmp = Path(tmp)
    try:
        yield tmp
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.chmod(tmp, _mode())
        check_target(p, protect, error)  # still a regular file or absent (nothing appeared meanwhile)
        os.replace(tmp, p)
        _fsync_dir(p.parent if str(p.parent) else ".")
    except OSError as exc:
        raise error(f"cannot write file: {exc.strerror or exc}", p) from None
    finally:
        if os.path.lexists(tmp):
            os.unlink(tmp)


@contextlib.contextmanager
def open_atomic(path, protect=(), mode: str = "w", error=InputError, **kw):
    """:func:`atomic_file` with the temporary opened: ``with open_atomic(p) as fh: fh.write(...)``."""
    if "b" not in mode:
        kw.setdefault("encoding", "utf-8")
        kw.setdefault("newline", "\n")
    with atomic_file(path, protect, error=error) as tmp:
        with open(tmp, mode, **kw) as fh:
            yield fh


def write_bytes(path, data: bytes, protect=(), error=InputError) -> Path:
    """Write bytes atomically (see :func:`atomic_file`)."""
    with open_atomic(path, protect, "wb", error=error) as fh:
        fh.write(data)
    return Path(path)


def write_text(path, text: str, protect=(), error=InputError) -> Path:
    """Write UTF-8 text atomically (``\\n`` line ends; see :func:`atomic_file`)."""
    with open_atomic(path, protect, "w", error=error) as fh:
        fh.write(text)
    return Path(path)


def write_json(path, obj, protect=()) -> Path:
    """Write JSON atomically (numpy arrays and scalars become lists and numbers)."""
    return write_text(path, json.dumps(obj, indent=1, default=_default) + "\n", protect)


@contextlib.contextmanager
def signals_held():
    """SIGINT and SIGTERM wait until the block ends (a swap or a clean-up is not cut in half)."""
    sigs = {signal.SIGINT, signal.SIGTERM}
    try:
        before = signal.pthread_sigmask(signal.SIG_BLOCK, sigs)
    except (ValueError, OSError):
        yield
        return
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, before)


def _name_finals(exc, temps) -> None:
    """Rewrite the temporaries of ``temps`` (final -> temporary) in ``exc``'s message as their finals."""
    def swap(text):
        for final, tmp in temps.items():
            text = text.replace(str(tmp), str(final))
        return text

    if exc.args:
        exc.args = (swap(str(exc.args[0])),) + tuple(exc.args[1:])
    if getattr(exc, "path", None):
        exc.path = swap(exc.path)


def check_set(paths, protect=(), error=InputError, names=None) -> list:
    """The outputs of one command checked as a set, before any work: every path as
    :func:`check_target` (absent or a regular file in an existing folder, not an input) and
    no two naming one file (resolved path, so ``x.obj``, ``./x.obj`` and ``d/../x.obj`` are
    one; two outputs on one file would overwrite each other). Returns the paths (None
    entries dropped) as :class:`~pathlib.Path`.

    ``names``: a label for each of ``paths`` (its flag, e.g. ``"-o"``, ``"--png"``), named
    in the message; default the paths alone.
    """
    paths = list(paths)
    names = list(names) if names is not None else [None] * len(paths)
    finals, seen = [], {}
    for p, name in zip(paths, names):
        if p is None:
            continue
        p = check_target(p, protect, error)
        label = f"{name} {p}" if name else str(p)
        key = os.path.realpath(os.path.abspath(p))
        if key in seen:
            raise error(f"two outputs name one file ({seen[key]} and {label})", p)
        seen[key] = label
        finals.append(p)
    return finals


@contextlib.contextmanager
def file_set(paths, protect=(), error=InputError, names=None):
    """The outputs of one command as one set: a temporary beside each of ``paths`` to write
    into (``dict`` final path -> temporary); when the block ends without error every
    temporary that was written lands on its path (renamed, with SIGINT and SIGTERM held),
    else every one is removed and no path is touched: a failed verification, a full disk or
    an interruption never leaves a new file beside an old one, nor a bad file over a good one.

    ``paths``: the final paths (None entries are skipped); a temporary left empty (its writer
    did not run, e.g. no rejects) is not renamed. Two paths naming one file are refused
    before any work (one output would overwrite the other; :func:`check_set`, ``names``
    its labels): call :func:`check_set` first when the work comes before the writing.
    """
    finals = check_set(paths, protect, error, names)
    temps = {}
    try:
        for p in finals:
            try:
                fd, tmp = tempfile.mkstemp(prefix="." + p.name + ".", suffix=p.suffix or ".tmp",
                                           dir=p.parent if str(p.parent) else ".")
            except OSError as exc:
                raise error(f"cannot write file: {exc.strerror or exc}", p) from None
            os.close(fd)
            temps[p] = Path(tmp)
        try:
            yield dict(temps)
        except PqcadError as exc:  # a writer's message names its temporary: name the output instead
            _name_finals(exc, temps)
            raise
        with signals_held():
            written = {p: tmp for p, tmp in temps.items() if os.path.exists(tmp) and os.path.getsize(tmp) > 0}
            for p, tmp in written.items():  # every target still fine before the first rename
                os.chmod(tmp, _mode())
                check_target(p, protect, error)
            for p, tmp in written.items():
                os.replace(tmp, p)
            for folder in {p.parent for p in temps}:
                _fsync_dir(folder if str(folder) else ".")
            LANDED.append(True)  # the set is in place: a signal from now on cannot undo the run
    except OSError as exc:
        raise error(f"cannot write file: {exc.strerror or exc}") from None
    finally:
        for tmp in temps.values():
            if os.path.lexists(tmp):
                os.unlink(tmp)
