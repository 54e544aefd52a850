"""Mesh files: Wavefront OBJ and ASCII PLY.

Meshes are ``(V, F)`` pairs in the :mod:`pqcad.mesh` convention (float64 ``(n, 3)``
vertices, int64 ``(m, k)`` faces padded with -1). Coordinates are written with Python's
shortest round-trip ``repr`` so a write/read cycle reproduces every float bit.

Writers are atomic (:func:`pqcad.io_util.atomic_file`: a temporary file in the
destination folder, fsynced and renamed over the target), so a crash never leaves a
half-written mesh. Passing
``protect=[input_path, ...]`` makes them refuse to overwrite those files.

Every problem (missing file, parse error, bad index, NaN, invalid mesh, refused
overwrite) raises :class:`pqcad.errors.MeshError` naming the file (and the line for parse
errors).
"""
from __future__ import annotations

import math
import os
import re

import numpy as np

from pqcad.errors import InputError, MeshError
from pqcad.io_util import open_atomic
from pqcad.mesh.arrays import as_faces as _faces, pad_faces, validate
from pqcad.units import canonical_unit

__all__ = ["read_obj", "write_obj", "read_ply", "write_ply"]

_OBJ_IGNORED = {
    "vt", "vn", "vp", "g", "o", "s", "usemtl", "mtllib", "l", "p",
    "cstype", "deg", "bmat", "step", "curv", "curv2", "surf", "parm", "trim", "hole",
    "scrv", "sp", "end", "con", "mg", "bevel", "c_interp", "d_interp", "lod",
    "shadow_obj", "trace_obj", "ctech", "stech", "maplib", "usemap",
}


def _read_text(path):
    """Read a text file, turning OS errors into MeshError."""
    p = os.fspath(path)
    if not os.path.exists(p):
        raise MeshError("file not found", p)
    if os.path.isdir(p):
        raise MeshError("is a folder, not a mesh file", p)
    try:
        with open(p, "r", encoding="utf-8", errors="replace", newline=None) as fh:
            return fh.read()
    except OSError as exc:
        raise MeshError(f"cannot read file: {exc.strerror or exc}", p) from None


def _obj_index(tok, nv, lineno, path):
    """Resolve one OBJ face token (``a``, ``a/b``, ``a//c``, ``a/b/c``) to 0-based."""
    head = tok.split("/", 1)[0]
    try:
        i = int(head)
    except ValueError:
        raise MeshError(f"line {lineno}: bad face vertex '{tok}' (expected an integer index)",
                        path) from None
    if i > 0:
        return i - 1
    if i < 0:
        j = nv + i
        if j < 0:
            raise MeshError(f"line {lineno}: face index {i} out of range "
                            f"(only {nv} vertices defined so far)", path)
        return j
    raise MeshError(f"line {lineno}: face index 0 is invalid (OBJ indices start at 1)", path)


def read_obj(path, with_unit=False):
    """Read a Wavefront OBJ polygon mesh.

    Parameters
    ----------
    path : str or path-like
    with_unit : bool
        Also return the length unit the file declares in a ``# unit: m`` comment line
        (what :func:`write_obj` writes), ``None`` when it declares none.

    Returns
    -------
    V : (n, 3) float64
    F : (m, k) int64
        Faces padded with -1 (any polygon size).
    unit : str or None
        Only with ``with_unit=True``: the canonical unit name (``"m"``, ``"mm"``, ...).

    Notes
    -----
    Reads ``v x y z [w ...]`` (extra numbers such as ``w`` or vertex colours are
    ignored) and ``f`` with ``a``, ``a/b``, ``a//c`` or ``a/b/c`` tokens; negative
    indices count back from the last vertex defined so far. Texture/normal indices,
    ``vt``/``vn``/``g``/``o``/``s``/``usemtl``/``mtllib``, line and point elements,
    free-form statements, unknown statements and ``#`` comments are ignored;
    ``\\`` line continuations are joined. The mesh is checked with
    :func:`pqcad.mesh.validate` at the end.

    Raises
    ------
    MeshError
        Missing/unreadable file, empty file, malformed ``v`` or ``f`` line, non-finite
        coordinate, index out of range, face with fewer than 3 vertices (with the line
        number) or any :func:`~pqcad.mesh.validate` failure.
    """
    p = os.fspath(path)
    text = _read_text(p)
    fast = _read_obj_plain(text, p)
    if fast is not None:
        V, F, unit = fast
        validate(V, F, p)
        return (V, F, unit) if with_unit else (V, F)
    verts = []
    faces = []
    face_lines = []
    pending = ""
    pending_line = 0
    unit = None
    for lineno, raw in enumerate(text.split("\n"), start=1):
        if unit is None and raw.lstrip().startswith("#"):
            unit = _unit_comment(raw, lineno, p)
        line = raw.split("#", 1)[0].rstrip()
        if pending:
            line = pending + " " + line
            start_line = pending_line
        else:
            start_line = lineno
        if line.endswith("\\"):
            pending = line[:-1]
            pending_line = start_line
            continue
        pending = ""
        parts = line.split()
        if not parts:
            continue
        kw = parts[0]
        if kw == "v":
            if len(parts) < 4:
                raise MeshError(f"line {start_line}: vertex needs 3 coordinates, "
                                f"got {len(parts) - 1}", p)
            try:
                xyz = (float(parts[1]), float(parts[2]), float(parts[3]))
            except ValueError:
                raise MeshError(f"line {start_line}: bad vertex coordinate in "
                                f"'{line.strip()[:60]}'", p) from None
            if not all(math.isfinite(c) for c in xyz):
                raise MeshError(f"line {start_line}: vertex {len(verts) + 1} has a non-finite "
                                f"coordinate (NaN or inf)", p)
            verts.append(xyz)
        elif kw == "f":
            nv = len(verts)
            idx = [_obj_index(t, nv, start_line, p) for t in parts[1:]]
            if len(idx) < 3:
                raise MeshError(f"line {start_line}: face has {len(idx)} vertices "
                                f"(a face needs at least 3)", p)
            faces.append(idx)
            face_lines.append(start_line)
        elif kw in _OBJ_IGNORED:
            continue
        else:
            continue  # unknown statements are ignored, as most OBJ readers do
    if not verts and not faces:
        raise MeshError("file is empty (no vertices, no faces)", p)
    if not verts:
        raise MeshError("file has no vertices", p)
    if not faces:
        raise MeshError("file has no faces", p)
    V = np.asarray(verts, dtype=np.float64)
    F = pad_faces(faces)
    n = len(V)
    bad = (F >= n).any(axis=1)
    if bad.any():
        f = int(np.flatnonzero(bad)[0])
        i = int(F[f][F[f] >= n][0])
        raise MeshError(f"line {face_lines[f]}: face index {i + 1} out of range "
                        f"(file has {n} vertices)", p)
    validate(V, F, p)
    return (V, F, unit) if with_unit else (V, F)


_UNIT_RE = re.compile(r"^\s*#\s*unit\s*[:=]\s*(\S+)\s*$", re.IGNORECASE)


def _read_obj_plain(text, path):
    """:func:`read_obj` for the plain OBJ pqcad and most tools write, in a few array
    operations: every ``v`` line three numbers, every ``f`` line the same number of positive
    indices without ``/``, no continuation, no statement indented or with a comment after it.
    ``(V, F, unit)``, or None for any other file (the line-by-line reader then reads it and
    names the line of any fault)."""
    if "\\" in text or "\t" in text or "\n " in text or text.startswith(" "):  # continued, tabbed, indented
        return None
    lines = text.split("\n")
    vl = [ln[2:] for ln in lines if ln.startswith("v ")]
    fl = [ln[2:] for ln in lines if ln.startswith("f ")]
    if not vl or not fl:
        return None
    sizes = set(map(len, map(str.split, fl)))
    if set(map(len, map(str.split, vl))) != {3} or len(sizes) != 1 or min(sizes) < 3:
        return None
    try:
        V = np.fromstring(" ".join(vl), dtype=np.float64, sep=" ")
        Fi = np.fromstring(" ".join(fl), dtype=np.int64, sep=" ")
    except ValueError:  # a '/', a '#', a word
        return None
    if not np.isfinite(V).all():
        return None
    F = Fi.reshape(len(fl), -1) - 1
    if F.min() < 0 or F.max() >= len(vl):
        return None
    unit = None
    for lineno, raw in enumerate(lines, start=1):
        if raw.lstrip().startswith("#"):
            unit = _unit_comment(raw, lineno, path)
            if unit is not None:
                break
    return V.reshape(-1, 3), F, unit


def _unit_comment(raw, lineno, path):
    """The unit of a ``# unit: m`` comment line, or None for any other comment."""
    mt = _UNIT_RE.match(raw)
    if not mt:
        return None

    try:
        return canonical_unit(mt.group(1))
    except InputError:
        raise MeshError(f"line {lineno}: unknown length unit {mt.group(1)!r} in the unit comment", path) from None


# ----------------------------------------------------------------------------------------
# writing
# ----------------------------------------------------------------------------------------
def _atomic_write(path, chunks, protect=None):
    """Write text chunks to ``path`` with the one writer (:func:`pqcad.io_util.open_atomic`)."""
    with open_atomic(path, protect or (), error=MeshError) as fh:
        for chunk in chunks:
            fh.write(chunk)


def _check_arrays(V, F, path):
    """Light checks before writing: shapes, finite coordinates, indices in range."""
    V = np.asarray(V, dtype=np.float64)
    if V.ndim != 2 or V.shape[1] != 3:
        raise MeshError(f"vertex array must have shape (n, 3), got {V.shape}", path)
    try:
        F = _faces(F)
    except MeshError as exc:
        raise MeshError(str(exc), path) from None
    if not np.all(np.isfinite(V)):
        bad = ~np.all(np.isfinite(V), axis=1)
        raise MeshError(f"cannot write {int(bad.sum())} vertices with non-finite coordinates "
                        f"(first is vertex {int(np.flatnonzero(bad)[0])})", path)
    if F.size and (F.max() >= len(V) or F.min() < -1):
        raise MeshError(f"face indices out of range (mesh has {len(V)} vertices)", path)
    return V, F


def _header_lines(header, prefix):
    if header is None:
        return []
    if isinstance(header, (list, tuple)):
        header = "\n".join(str(h) for h in header)
    return [f"{prefix}{line}".rstrip() + "\n" for line in str(header).splitlines()]


def _face_rows(F):
    """``f`` lines of padded faces, 1-based: by face size, one format per size (no Python loop
    over a face's indices)."""
    F1 = F + 1
    s = (F >= 0).sum(axis=1)
    out = [""] * len(F)
    for k in np.unique(s):
        rows = np.flatnonzero(s == k)
        fmt = "f " + " ".join(["{}"] * int(k)) + "\n"
        block = F1[rows][:, :k] if k else F1[rows][:, :0]
        for i, line in zip(rows.tolist(), map(fmt.format, *block.T.tolist())):
            out[i] = line
    return "".join(out)


def _vertex_rows(V, prefix):
    """The vertex lines of ``V (n, 3)`` (shortest round-trip reprs), one string per vertex:
    one ``str.format`` over the columns (a third faster than a generator of f-strings)."""
    return map((prefix.replace("{", "{{").replace("}", "}}") + "{!r} {!r} {!r}\n").format, *np.asarray(V).T.tolist())


def write_obj(path, V, F, header=None, protect=None, unit=None):
    """Write a polygon mesh as Wavefront OBJ, atomically.

    Parameters
    ----------
    path : str or path-like
    V : (n, 3) float array
    F : (m, k) int array
        Padded faces; padding is not written, indices become 1-based.
    header : str or list of str, optional
        Text written as ``#`` comment lines at the top (may contain newlines).
    protect : sequence of paths, optional
        Files that must not be overwritten (typically the input mesh).
    unit : str, optional
        Length unit of the coordinates, written as the first line ``# unit: m``
        (read back by ``read_obj(path, with_unit=True)``).

    Raises
    ------
    MeshError
        Bad arrays (shape, non-finite coordinates, index out of range), ``path`` is a
        protected file, or the file cannot be written.
    """
    p = os.fspath(path)
    V, F = _check_arrays(V, F, p)
    if unit is not None:
        try:
            unit = canonical_unit(unit)
        except InputError as exc:
            raise MeshError(str(exc), p) from None

    def chunks():
        if unit is not None:
            yield f"# unit: {unit}\n"
        yield "".join(_header_lines(header, "# "))
        yield "".join(_vertex_rows(V, "v "))
        yield _face_rows(F)

    _atomic_write(p, chunks(), protect)


def write_ply(path, V, F, face_colors=None, header=None, protect=None):
    """Write an ASCII PLY mesh with optional per-face colours, atomically.

    Parameters
    ----------
    path : str or path-like
    V : (n, 3) float array
        Written as ``double`` properties x, y, z (full precision).
    F : (m, k) int array
        Padded faces, written as ``list uchar int vertex_indices`` (at most 255 vertices
        per face).
    face_colors : (m, 3) array of int in 0..255, optional
        Written as ``uchar`` red, green, blue face properties
        (see :func:`pqcad.mesh.metrics.planarity_colors`).
    header : str, optional
        ``comment`` lines in the PLY header.
    protect : sequence of paths, optional
        Files that must not be overwritten.

    Raises
    ------
    MeshError
        Bad arrays or colours, protected target, or the file cannot be written.
    """
    p = os.fspath(path)
    V, F = _check_arrays(V, F, p)
    m = F.shape[0]
    C = None
    if face_colors is not None:
        C = np.asarray(face_colors)
        if C.shape != (m, 3):
            raise MeshError(f"face colours must have shape ({m}, 3), got {C.shape}", p)
        if not np.all(np.isfinite(C)) or C.min(initial=0) < 0 or C.max(initial=0) > 255:
            raise MeshError("face colours must be integers in 0..255", p)
        C = C.astype(np.int64)
    s = (F >= 0).sum(axis=1)
    if m and s.max() > 255:
        raise MeshError("PLY faces are limited to 255 vertices", p)

    def chunks():
        head = ["ply\n", "format ascii 1.0\n"]
        head += _header_lines(header, "comment ")
        head += [f"element vertex {len(V)}\n", "property double x\n", "property double y\n",
                 "property double z\n", f"element face {m}\n",
                 "property list uchar int vertex_indices\n"]
        if C is not None:
            head += ["property uchar red\n", "property uchar green\n", "property uchar blue\n"]
        head.append("end_header\n")
        yield "".join(head)
        yield "".join(_vertex_rows(V, ""))
        out = []
        Cl = C.tolist() if C is not None else None
        for f, row in enumerate(F.tolist()):
            idx = [i for i in row if i >= 0]
            line = f"{len(idx)} " + " ".join(map(str, idx))
            if Cl is not None:
                line += " %d %d %d" % tuple(Cl[f])
            out.append(line + "\n")
        yield "".join(out)

    _atomic_write(p, chunks(), protect)


def read_ply(path, return_colors=False):
    """Read an ASCII PLY mesh (the subset :func:`write_ply` writes, plus extra properties).

    Parameters
    ----------
    path : str or path-like
    return_colors : bool
        Also return the per-face ``red green blue`` colours (``None`` if absent).

    Returns
    -------
    V : (n, 3) float64
    F : (m, k) int64
    C : (m, 3) uint8 or None
        Only with ``return_colors``.

    Raises
    ------
    MeshError
        Missing file, binary PLY, malformed header or body (with line number), or a
        :func:`~pqcad.mesh.validate` failure.
    """
    p = os.fspath(path)
    lines = _read_text(p).split("\n")
    if not lines or lines[0].strip() != "ply":
        raise MeshError("not a PLY file (first line is not 'ply')", p)
    elements = []  # (name, count, [(prop_name, is_list)])
    i = 1
    fmt = None
    while True:
        if i >= len(lines):
            raise MeshError("PLY header has no end_header", p)
        parts = lines[i].split()
        i += 1
        if not parts or parts[0] in ("comment", "obj_info"):
            continue
        if parts[0] == "format":
            fmt = parts[1] if len(parts) > 1 else None
            if fmt != "ascii":
                raise MeshError(f"only ASCII PLY is supported, file is '{fmt}'", p)
        elif parts[0] == "element":
            try:
                elements.append((parts[1], int(parts[2]), []))
            except (IndexError, ValueError):
                raise MeshError(f"line {i}: bad element line", p) from None
        elif parts[0] == "property":
            if not elements:
                raise MeshError(f"line {i}: property before any element", p)
            if len(parts) >= 5 and parts[1] == "list":
                elements[-1][2].append((parts[4], True))
            elif len(parts) >= 3:
                elements[-1][2].append((parts[2], False))
            else:
                raise MeshError(f"line {i}: bad property line", p)
        elif parts[0] == "end_header":
            break
        else:
            raise MeshError(f"line {i}: unknown PLY header keyword '{parts[0]}'", p)
    if fmt is None:
        raise MeshError("PLY header has no format line", p)

    V = None
    faces, colors = [], []
    for name, count, props in elements:
        names = [q[0] for q in props]
        for _ in range(count):
            while i < len(lines) and not lines[i].strip():
                i += 1
            if i >= len(lines):
                raise MeshError(f"file ends early: element '{name}' has fewer than {count} rows",
                                p)
            lineno = i + 1
            toks = lines[i].split()
            i += 1
            vals = {}
            k = 0
            try:
                for pname, is_list in props:
                    if is_list:
                        cnt = int(toks[k])
                        vals[pname] = [int(t) for t in toks[k + 1:k + 1 + cnt]]
                        if len(vals[pname]) != cnt:
                            raise IndexError
                        k += 1 + cnt
                    else:
                        vals[pname] = float(toks[k])
                        k += 1
            except (IndexError, ValueError):
                raise MeshError(f"line {lineno}: malformed '{name}' row", p) from None
            if name == "vertex":
                if V is None:
                    V = []
                    if not all(c in names for c in "xyz"):
                        raise MeshError("PLY vertex element has no x, y, z properties", p)
                xyz = (vals["x"], vals["y"], vals["z"])
                if not all(math.isfinite(c) for c in xyz):
                    raise MeshError(f"line {lineno}: vertex {len(V)} has a non-finite "
                                    f"coordinate (NaN or inf)", p)
                V.append(xyz)
            elif name == "face":
                key = "vertex_indices" if "vertex_indices" in vals else "vertex_index"
                if key not in vals:
                    raise MeshError("PLY face element has no vertex_indices list", p)
                faces.append(vals[key])
                if all(c in vals for c in ("red", "green", "blue")):
                    colors.append((vals["red"], vals["green"], vals["blue"]))
    if not V:
        raise MeshError("file has no vertices", p)
    if not faces:
        raise MeshError("file has no faces", p)
    V = np.asarray(V, dtype=np.float64)
    F = pad_faces(faces)
    validate(V, F, p)
    if not return_colors:
        return V, F
    C = np.asarray(colors, dtype=np.uint8) if len(colors) == len(faces) else None
    return V, F, C
