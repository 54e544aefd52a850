"""The design surfaces read before, kept as arrays: a command that only evaluates its
surface (``pqcad planarize --surface``) reads it again without the kernel.

Importing OpenCascade takes a second or more (its one 165 MB extension module registers
every class at import), longer than planarising a thousand quads. The first command that
reads a face (``topology``, ``subdivide``, ``planarize``, ``panels`` with one ``--surface``
face) stores it (:func:`pqcad.geometry.patch.patch_arrays`: the B-spline, its box, the
sampled boundary and the edges' pcurves) under the SHA-256 of the file's bytes and the face
asked for; a later ``subdivide`` or ``planarize`` on the same file and face rebuilds the
:class:`~pqcad.geometry.patch.BSplinePatch` from those arrays and never imports OCP. The
patch and the kernel's :class:`~pqcad.cad.Surface` share every method the solvers call
(evaluation, trims, closest points; on an untrimmed face the boundary's closest points
too), so the runs agree as two runs on two machines do. On a trimmed face the patch's
boundary feet lie on the pcurves (``S(c(t))``) where the kernel's lie on the 3D edges: they
agree within the edges' tolerance, and the patch is never farther off. A face with a pcurve
that is not a line, a Bezier or a B-spline (a conic) is not stored.

The folder is ``$PQCAD_CACHE``, else ``$XDG_CACHE_HOME/pqcad``, else ``~/.cache/pqcad``;
``PQCAD_CACHE=off`` turns the cache off. Files are written atomically; a folder that
cannot be written, or an entry that cannot be read (another version, damaged), costs only
the kernel's read.
"""
from __future__ import annotations

import hashlib
import os
import tempfile
import zipfile
from pathlib import Path

import numpy as np

from pqcad.geometry.patch import ARRAYS_VERSION, patch_arrays, patch_from_arrays

ENV = "PQCAD_CACHE"
_OFF = {"", "0", "off", "no", "false", "none"}


def cache_dir() -> Path | None:
    """The cache folder (it may not exist yet), or None when ``PQCAD_CACHE`` turns it off."""
    env = os.environ.get(ENV)
    if env is not None:
        return None if env.strip().lower() in _OFF else Path(env).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "pqcad"


def entry_name(path, face) -> str | None:
    """The cache file name of ``face`` (an index, or None: the file's default face) of the
    file at ``path``: the SHA-256 of its bytes; None when the file cannot be read."""
    h = hashlib.sha256()
    try:
        with open(path, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
    except OSError:
        return None
    which = "default" if face is None else f"face{int(face)}"
    return f"surface-{h.hexdigest()}-{which}-v{ARRAYS_VERSION}.npz"


def _entry(path, face) -> Path | None:
    folder, name = cache_dir(), entry_name(path, face)
    return folder / name if folder is not None and name is not None else None


def cached(path, face=None):
    """The :class:`~pqcad.geometry.patch.BSplinePatch` of ``face`` of ``path`` from the cache,
    or None (not there, the cache off, an entry of another version or damaged)."""
    return _read(_entry(path, face))


def _read(entry: Path | None):
    """The patch stored at ``entry``, or None (no entry, another version, damaged)."""
    if entry is None or not entry.is_file():
        return None
    try:
        with np.load(entry, allow_pickle=False) as arrays:
            return patch_from_arrays(arrays)
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):
        return None  # read again by the kernel, and replaced


def remember(path, face, surface) -> bool:
    """Store ``surface`` (read by the kernel from ``face`` of ``path``) when its boundary is
    exact without the kernel (:attr:`~pqcad.geometry.patch.BSplinePatch.exact_edges`: edges
    along parameter lines, or pcurves that are lines or B-splines); True when stored."""
    entry = _entry(path, face)
    if entry is None or not surface.exact_edges:
        return False
    if _read(entry) is not None:
        return True  # there already (a command run again on the same file)
    return store(entry, patch_arrays(surface))


def load_surface(path, face=None):
    """The design surface of ``path`` (``face`` as :func:`pqcad.cad.load_surface`): from the
    cache when it is there (a :class:`~pqcad.geometry.patch.BSplinePatch`, no kernel), else
    read by the kernel (a :class:`~pqcad.cad.Surface`) and stored when untrimmed.

    Raises
    ------
    InputError
        As :func:`pqcad.cad.load_surface` (the cache never hides a bad file: a file that
        cannot be hashed is read by the kernel, which says why).
    """
    hit = cached(path, face)
    if hit is not None:
        return hit
    from pqcad.cad import load_surface as kernel_load  # the kernel, only on a miss

    surface = kernel_load(path, face)
    remember(path, face, surface)
    return surface


def store(entry: Path, arrays: dict) -> bool:
    """Write ``arrays`` to ``entry`` atomically (a temporary beside it, renamed); False,
    with nothing left behind, when the folder cannot be written."""
    tmp = None
    try:
        entry.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix="." + entry.name + ".", suffix=".tmp", dir=entry.parent)
        with os.fdopen(fd, "wb") as f:
            np.savez(f, **arrays)
        os.replace(tmp, entry)
        return True
    except OSError:
        if tmp is not None:
            try:
                os.unlink(tmp)
            except OSError:
                pass
        return False
