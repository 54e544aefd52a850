"""Face and vertex arrays: the padded-face convention (see :mod:`pqcad.mesh`), sizes,
validation.
"""
from __future__ import annotations


import numpy as np

from pqcad.errors import MeshError


# ----------------------------------------------------------------------------------------
# face array helpers
# ----------------------------------------------------------------------------------------
def as_faces(F):
    """Return ``F`` as a 2-D int64 array (no validation beyond shape/dtype)."""
    F = np.asarray(F)
    if F.ndim == 1 and F.size == 0:
        F = F.reshape(0, 3)
    if F.ndim != 2:
        raise MeshError(f"face array must be 2-D (m, k), got shape {F.shape}")
    if F.dtype.kind not in "iu":
        if F.dtype.kind == "f" and F.size and np.all(np.isfinite(F)) and np.all(F == np.round(F)):
            pass
        elif F.size:
            raise MeshError(f"face indices must be integers, got dtype {F.dtype}")
    return F.astype(np.int64, copy=False)


_faces = as_faces  # the name inside the package


def as_vertices(V):
    """Return ``V`` as a float64 array (no validation)."""
    return np.asarray(V, dtype=np.float64)


_vertices = as_vertices  # the name inside the package


def face_sizes(F):
    """Number of vertices of each face.

    Parameters
    ----------
    F : (m, k) int array
        Faces padded with -1 at the end.

    Returns
    -------
    s : (m,) int64
        Number of non-negative entries of each row.
    """
    F = _faces(F)
    return (F >= 0).sum(axis=1).astype(np.int64)


def is_quad_mesh(F):
    """True when every face has exactly four vertices.

    Parameters
    ----------
    F : (m, k) int array

    Returns
    -------
    bool
        ``True`` for a non-empty ``(m, 4)`` array with no ``-1`` padding.
    """
    F = _faces(F)
    return bool(F.shape[0] > 0 and F.shape[1] == 4 and np.all(F >= 0))


def pad_faces(faces):
    """Build a padded face array from a list of vertex-index lists.

    Parameters
    ----------
    faces : sequence of sequences of int
        One list per face, any sizes.

    Returns
    -------
    F : (m, k) int64
        ``k`` the largest face size, shorter rows padded with -1 at the end. An empty
        input gives a ``(0, 3)`` array.
    """
    faces = [list(f) for f in faces]
    m = len(faces)
    if m == 0:
        return np.zeros((0, 3), dtype=np.int64)
    sizes = np.fromiter((len(f) for f in faces), dtype=np.int64, count=m)
    k = int(sizes.max())
    F = np.full((m, k), -1, dtype=np.int64)
    if k == 0:
        return F
    flat = np.fromiter((i for f in faces for i in f), dtype=np.int64, count=int(sizes.sum()))
    mask = np.arange(k)[None, :] < sizes[:, None]
    F[mask] = flat
    return F


def face_lists(F):
    """Convert a padded face array to a list of lists (padding removed).

    Parameters
    ----------
    F : (m, k) int array

    Returns
    -------
    list of list of int
    """
    F = _faces(F)
    return [[int(i) for i in row if i >= 0] for row in F.tolist()]


def corner_table(F):
    """Per-corner index arrays of a padded face array.

    Returns
    -------
    face, pos, cur, nxt, prv : (c,) int64
        For each valid corner (row-major order): its face, its position in the row, its
        vertex, the next vertex and the previous vertex of the face (cyclically).
    """
    F = _faces(F)
    m, k = F.shape
    s = (F >= 0).sum(axis=1)
    mask = F >= 0
    pos = np.broadcast_to(np.arange(k, dtype=np.int64), (m, k))
    ss = np.maximum(s, 1)[:, None]
    rows = np.broadcast_to(np.arange(m, dtype=np.int64)[:, None], (m, k))
    nxt = F[rows, (pos + 1) % ss]
    prv = F[rows, (pos - 1) % ss]
    return rows[mask], pos[mask], F[mask], nxt[mask], prv[mask]


# ----------------------------------------------------------------------------------------
# validation
# ----------------------------------------------------------------------------------------


_corner_table = corner_table  # the name inside the package


def validate(V, F, path=None):
    """Check that ``(V, F)`` is a usable oriented, edge-manifold polygon mesh.

    Parameters
    ----------
    V : (n, 3) array_like of float
    F : (m, k) array_like of int
        Faces padded with -1 at the end.
    path : str or path-like, optional
        File the mesh came from; named in the error message.

    Returns
    -------
    None

    Raises
    ------
    MeshError
        On the first problem found, in this order: ``V`` not ``(n, 3)`` numbers, no
        vertices, no faces, non-integer faces, non-finite coordinates (how many vertices
        and the first one), index out of range (first bad face), ``-1`` padding before a
        vertex index, a face with fewer than 3 vertices, a vertex repeated in a face, an
        edge used by more than two faces (non-manifold), two faces traversing an edge in
        the same direction (inconsistent orientation).
    """
    try:
        V = np.asarray(V, dtype=np.float64)
    except (TypeError, ValueError):
        raise MeshError("vertex coordinates are not numbers", path) from None
    if V.ndim != 2 or V.shape[1] != 3:
        if V.size == 0:
            raise MeshError("mesh has no vertices", path)
        raise MeshError(f"vertex array must have shape (n, 3), got {V.shape}", path)
    n = V.shape[0]
    if n == 0:
        raise MeshError("mesh has no vertices", path)
    F = np.asarray(F)
    if F.size == 0:
        raise MeshError("mesh has no faces", path)
    try:
        F = _faces(F)
    except MeshError as exc:
        raise MeshError(str(exc), path) from None
    m, k = F.shape

    bad_v = ~np.all(np.isfinite(V), axis=1)
    if bad_v.any():
        first = int(np.flatnonzero(bad_v)[0])
        raise MeshError(
            f"{int(bad_v.sum())} vertices have non-finite (NaN or inf) coordinates, "
            f"first is vertex {first}", path)

    bad = (F >= n) | (F < -1)
    if bad.any():
        f, j = (int(a[0]) for a in np.nonzero(bad))
        raise MeshError(
            f"face {f} has vertex index {int(F[f, j])} out of range "
            f"(mesh has {n} vertices, indices 0..{n - 1})", path)
    pad = F < 0
    if k > 1:
        gap = pad[:, :-1] & ~pad[:, 1:]
        if gap.any():
            f = int(np.flatnonzero(gap.any(axis=1))[0])
            raise MeshError(f"face {f} has -1 padding before a vertex index "
                            f"(padding must be at the end of the row)", path)
    s = k - pad.sum(axis=1)
    small = s < 3
    if small.any():
        f = int(np.flatnonzero(small)[0])
        raise MeshError(f"face {f} has {int(s[f])} vertices (a face needs at least 3)", path)
    if k > 1:
        Fs = np.sort(F, axis=1)
        rep = (Fs[:, 1:] == Fs[:, :-1]) & (Fs[:, 1:] >= 0)
        if rep.any():
            f, j = (int(a[0]) for a in np.nonzero(rep))
            raise MeshError(f"face {f} repeats vertex {int(Fs[f, j + 1])}", path)

    face, _pos, a, b, _prv = _corner_table(F)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    ukey, inv, cnt = np.unique(lo * n + hi, return_inverse=True, return_counts=True)
    if np.any(cnt > 2):
        e = int(np.flatnonzero(cnt > 2)[0])
        u, w = divmod(int(ukey[e]), n)
        faces = np.sort(face[inv == e])
        raise MeshError(
            f"non-manifold edge ({u}, {w}): shared by {int(cnt[e])} faces "
            f"({', '.join(map(str, faces.tolist()))}), at most 2 allowed", path)
    dkey = a * n + b
    order = np.argsort(dkey, kind="stable")
    ds = dkey[order]
    dup = np.flatnonzero(ds[1:] == ds[:-1])
    if dup.size:
        i = int(dup[0])
        u, w = divmod(int(ds[i]), n)
        f1, f2 = sorted((int(face[order[i]]), int(face[order[i + 1]])))
        raise MeshError(
            f"faces {f1} and {f2} both traverse edge ({u}, {w}) in the same direction: "
            f"inconsistent face orientation", path)


def require_quads(F, path=None):
    """Raise :class:`MeshError` unless every face is a quad.

    Parameters
    ----------
    F : (m, k) int array
    path : str, optional
        File named in the message.
    """
    F = _faces(F)
    s = face_sizes(F)
    bad = s != 4
    if F.shape[0] == 0:
        raise MeshError("mesh has no faces", path)
    if bad.any():
        f = int(np.flatnonzero(bad)[0])
        raise MeshError(
            f"mesh must contain only quads: {int(bad.sum())} of {len(s)} faces are not quads "
            f"(first: face {f} with {int(s[f])} vertices)", path)


