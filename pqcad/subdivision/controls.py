"""Control objects: points (fixed), curves (sliding), surfaces (projecting).

The thesis (sections 4.4.2 and 4.5.3, eq. 4.31, appendix box "Control Objects") constrains
subdivision and relaxation with control objects: a vertex within ``range`` of a control
object moves towards its closest point on it,

    p <- p + (p_control - p) * weight          (eq. 4.31)

``snap`` is the case ``weight = 1`` (the vertex lands on the object).

Control protocol
----------------
Anything with these attributes is a control (the numeric classes below, and the
``SurfaceControl`` / ``BoundaryControl`` of :mod:`pqcad.cad`):

``closest(P, state=None) -> (Q, dist, state)`` (required)
    ``P`` (n, 3) query points; returns the closest points ``Q`` (n, 3) on the object,
    their distances ``dist`` (n,) and a new ``state``. :func:`apply_controls` always
    passes *all* vertices of the mesh, in order, so a per-vertex state (e.g. the surface
    parameters of the last projection, used as a warm start) stays aligned with the
    vertex indices. A state that is a float array with one row per vertex is carried
    through subdivision by :func:`pqcad.subdivision.catmull_clark.subdivide` (plain averaging, like
    ``attrs``); any other state is reset to ``None`` when the vertex count changes.
    Numeric controls return ``None``. A NaN distance means "no closest point": the
    vertex is not moved.
``dim`` (int, default 2)
    dimension of the object: 0 points, 1 curves, 2 surfaces. Decides the priority.
``range`` (float >= 0, default ``inf`` = all vertices)
    a vertex moves only if ``dist <= range``.
``weight`` (0 < weight <= 1, default 1)
    eq. 4.31; ignored (taken as 1) when ``snap`` is true.
``snap`` (bool, default False)
``applies_to`` (default ``"all"``)
    ``"all"``, ``"boundary"`` (vertex kind 1 or 2 of :mod:`pqcad.subdivision.catmull_clark`),
    ``"corners"`` (kind 2) or a boolean mask with one entry per vertex.

Priority (:func:`apply_controls`)
    points > curves > surfaces: controls are processed by increasing ``dim``; a vertex
    moved (taken) by a control of a lower ``dim`` is not moved by one of a higher ``dim``.
    Among controls of the same ``dim`` a vertex goes to the closest one (the appendix:
    "'Range' within a vertex snaps or attracts to the closest control object"). All
    closest points are computed from the positions before any control moved them; since
    each vertex is moved by at most one control the order within a call does not matter.
"""
from __future__ import annotations

import math
import numbers

import numpy as np

from pqcad.errors import InputError
from pqcad.geometry.segments import closest_on_segments
from pqcad.units import parse_length

__all__ = [
    "Control",
    "PlaneControl",
    "PointControl",
    "PolylineControl",
    "apply_controls",
    "closest_on_segments",
    "load_controls",
]

_APPLIES = ("all", "boundary", "corners")


def _check_range(r, what="range"):
    if r is None:
        return math.inf
    if isinstance(r, bool) or not isinstance(r, numbers.Real):
        raise InputError(f"{what} must be a number >= 0 (inf = all vertices), got {r!r}")
    r = float(r)
    if math.isnan(r) or r < 0:
        raise InputError(f"{what} must be a number >= 0 (inf = all vertices), got {r}")
    return r


def _check_weight(w, what="weight"):
    if isinstance(w, bool) or not isinstance(w, numbers.Real) or not (0.0 < float(w) <= 1.0):
        raise InputError(f"{what} must be in (0, 1], got {w!r}")
    return float(w)


def _check_applies(a):
    if isinstance(a, str):
        if a not in _APPLIES:
            raise InputError(f"applies_to must be one of {', '.join(_APPLIES)} or a boolean "
                             f"vertex mask, got {a!r}")
        return a
    m = np.asarray(a)
    if m.dtype != bool or m.ndim != 1:
        raise InputError("applies_to must be 'all', 'boundary', 'corners' or a 1-D boolean "
                         "vertex mask")
    return m


def _points(P, what, min_count=1):
    try:
        A = np.asarray(P, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"{what} must be numbers [[x, y, z], ...]") from None
    if A.ndim == 1 and A.shape == (3,):
        A = A[None, :]
    if A.ndim != 2 or A.shape[1] != 3:
        raise InputError(f"{what} must be a list of [x, y, z] points, got shape {A.shape}")
    if len(A) < min_count:
        raise InputError(f"{what} needs at least {min_count} point(s), got {len(A)}")
    if not np.all(np.isfinite(A)):
        raise InputError(f"{what} contains NaN or infinite coordinates")
    return A


class Control:
    """Base class of controls: holds and validates the common options.

    Parameters
    ----------
    range : float, optional
        Distance within which a vertex is moved (default ``inf``: all vertices).
    weight : float, optional
        Eq. 4.31 weight in (0, 1] (default 1).
    snap : bool, optional
        Snap (weight 1) regardless of ``weight``.
    applies_to : {"all", "boundary", "corners"} or (n,) bool, optional
        Which vertices the control may move.

    Subclasses set :attr:`dim` and implement :meth:`closest`.
    """

    dim = 2

    def __init__(self, range=math.inf, weight=1.0, snap=False, applies_to="all"):
        self.range = _check_range(range)
        self.weight = _check_weight(weight)
        self.snap = bool(snap)
        self.applies_to = _check_applies(applies_to)

    def closest(self, P, state=None):  # pragma: no cover - interface
        """Closest points ``(Q (n, 3), dist (n,), state)`` on the object."""
        raise NotImplementedError


class PointControl(Control):
    """Fixed points: a vertex within ``range`` goes to (towards) its nearest point.

    Parameters
    ----------
    points : (k, 3) array_like or (3,)
    unique : bool, optional
        If true, for each point only the vertex nearest to it can be moved (the others
        get distance ``inf``), so several vertices never collapse onto one point when
        the mesh gets finer. Default false (every vertex within range moves).
    range, weight, snap, applies_to
        See :class:`Control`.
    """

    dim = 0

    def __init__(self, points, range=math.inf, weight=1.0, snap=False, applies_to="all",
                 unique=False):
        super().__init__(range, weight, snap, applies_to)
        from scipy.spatial import cKDTree

        self.points = _points(points, "points")
        self.unique = bool(unique)
        self._tree = cKDTree(self.points)

    def closest(self, P, state=None):
        P = np.asarray(P, dtype=np.float64)
        d, j = self._tree.query(P, k=1)
        d = np.asarray(d, dtype=np.float64)
        j = np.asarray(j, dtype=np.int64)
        Q = self.points[j]
        if self.unique and len(P):
            order = np.lexsort((d, j))
            first = np.ones(len(order), dtype=bool)
            first[1:] = j[order][1:] != j[order][:-1]
            keep = np.zeros(len(P), dtype=bool)
            keep[order[first]] = True
            d = np.where(keep, d, np.inf)
        return Q, d, None


class PolylineControl(Control):
    """Curves as 3-D polylines: a vertex slides to (towards) its closest curve point.

    Parameters
    ----------
    polylines : (k, 3) array_like or list of them
        One polyline or several (each at least 2 points).
    closed : bool, optional
        Also join the last point of each polyline to its first.
    range, weight, snap, applies_to
        See :class:`Control`.
    """

    dim = 1

    def __init__(self, polylines, closed=False, range=math.inf, weight=1.0, snap=False,
                 applies_to="all"):
        super().__init__(range, weight, snap, applies_to)
        arr = None
        try:
            arr = np.asarray(polylines, dtype=np.float64)
        except (TypeError, ValueError):
            arr = None
        if arr is not None and arr.ndim == 2:
            lines = [polylines]
        else:
            lines = list(polylines)
        self.polylines = [_points(p, f"polyline {i}", 2) for i, p in enumerate(lines)]
        if not self.polylines:
            raise InputError("PolylineControl needs at least one polyline")
        self.closed = bool(closed)
        A, B = [], []
        for p in self.polylines:
            q = np.vstack([p, p[:1]]) if self.closed else p
            A.append(q[:-1])
            B.append(q[1:])
        self.A, self.B = np.vstack(A), np.vstack(B)

    def closest(self, P, state=None):
        P = np.asarray(P, float).reshape(-1, 3)
        m = self.applies_to
        if isinstance(m, np.ndarray) and m.shape == (len(P),) and not m.all():  # only the vertices it may move
            Q, d = np.full_like(P, np.nan), np.full(len(P), np.nan)
            if m.any():
                Q[m], d[m] = closest_on_segments(P[m], self.A, self.B)[:2]
            return Q, d, None
        Q, d, _, _ = closest_on_segments(P, self.A, self.B)
        return Q, d, None


class PlaneControl(Control):
    """Infinite plane through ``point`` with normal ``normal``: orthogonal projection.

    Parameters
    ----------
    point : (3,) array_like
    normal : (3,) array_like
        Non-zero; normalised internally.
    range, weight, snap, applies_to
        See :class:`Control`.
    """

    dim = 2

    def __init__(self, point, normal, range=math.inf, weight=1.0, snap=False,
                 applies_to="all"):
        super().__init__(range, weight, snap, applies_to)
        self.point = _points(point, "plane point")[0]
        nrm = _points(normal, "plane normal")[0]
        ln = np.linalg.norm(nrm)
        if not ln > 0:
            raise InputError("plane normal must not be the zero vector")
        self.normal = nrm / ln

    def closest(self, P, state=None):
        P = np.asarray(P, dtype=np.float64)
        h = (P - self.point) @ self.normal
        return P - h[:, None] * self.normal, np.abs(h), None


def _applies_mask(control, n, kind, i):
    a = getattr(control, "applies_to", "all")
    if isinstance(a, str):
        if a == "all":
            return np.ones(n, dtype=bool)
        if a not in ("boundary", "corners"):
            raise InputError(f"control {i}: applies_to must be one of "
                             f"{', '.join(_APPLIES)} or a mask, got {a!r}")
        if kind is None:
            raise InputError(f"control {i}: applies_to={a!r} needs the vertex kinds "
                             f"(kind=...)")
        return kind >= 1 if a == "boundary" else kind == 2
    m = np.asarray(a, dtype=bool)
    if m.shape != (n,):
        raise InputError(f"control {i}: applies_to mask has {m.size} entries, the mesh has "
                         f"{n} vertices")
    return m


def apply_controls(V, controls, kind=None, states=None):
    """Move vertices to (towards) the control objects, eq. 4.31, with priorities.

    For each control, vertices allowed by ``applies_to`` with ``dist <= range`` move by
    ``p + (q - p) * w`` (``w = 1`` when ``snap``). Priority: points (``dim`` 0) > curves
    (1) > surfaces (2): a vertex moved by a control of lower ``dim`` is left alone by the
    higher ones. Among controls of the same ``dim`` each vertex goes to the closest one.

    Parameters
    ----------
    V : (n, 3) float array
    controls : sequence
        Controls following the protocol in the module docstring.
    kind : (n,) int array, optional
        Vertex classes (0 interior, 1 boundary, 2 corner), needed for
        ``applies_to="boundary"`` / ``"corners"``.
    states : list, optional
        One state per control (from the last call), default all ``None``.

    Returns
    -------
    V2 : (n, 3) float64
    states : list
        The new state of each control, in the order of ``controls``.
    moved : (n,) bool
        Vertices taken by some control (within range and allowed), even if they were
        already on it.
    """
    V = np.asarray(V, dtype=np.float64)
    if V.ndim != 2 or V.shape[1] != 3:
        raise InputError(f"vertex array must have shape (n, 3), got {V.shape}")
    controls = list(controls)
    n = len(V)
    if states is None:
        states = [None] * len(controls)
    states = list(states)
    if len(states) != len(controls):
        raise InputError(f"got {len(states)} states for {len(controls)} controls")
    if kind is not None:
        kind = np.asarray(kind)
        if kind.shape != (n,):
            raise InputError(f"kind must have one entry per vertex ({n}), got {kind.shape}")
    V2 = V.copy()
    taken = np.zeros(n, dtype=bool)
    new_states = list(states)
    by_dim = {}
    for i, c in enumerate(controls):
        if not callable(getattr(c, "closest", None)):
            raise InputError(f"control {i} ({type(c).__name__}) has no closest() method")
        by_dim.setdefault(int(getattr(c, "dim", 2)), []).append(i)
    for dim in sorted(by_dim):
        best_d = np.full(n, np.inf)
        best_q = np.zeros((n, 3))
        best_w = np.zeros(n)
        hit = np.zeros(n, dtype=bool)
        for i in by_dim[dim]:
            c = controls[i]
            r = _check_range(getattr(c, "range", math.inf), f"control {i}: range")
            w = 1.0 if getattr(c, "snap", False) else _check_weight(
                getattr(c, "weight", 1.0), f"control {i}: weight")
            allowed = _applies_mask(c, n, kind, i) & ~taken
            Q, d, new_states[i] = c.closest(V, states[i])
            Q = np.asarray(Q, dtype=np.float64)
            d = np.asarray(d, dtype=np.float64)
            if Q.shape != (n, 3) or d.shape != (n,):
                raise InputError(f"control {i} ({type(c).__name__}).closest returned shapes "
                                 f"{Q.shape}, {d.shape}, expected ({n}, 3), ({n},)")
            sel = allowed & (d <= r) & (~hit | (d < best_d))
            best_d[sel] = d[sel]
            best_q[sel] = Q[sel]
            best_w[sel] = w
            hit |= sel
        V2[hit] = V[hit] + (best_q[hit] - V[hit]) * best_w[hit, None]
        taken |= hit
    return V2, new_states, taken


# ----------------------------------------------------------------------------------------
# spec loading
# ----------------------------------------------------------------------------------------
_COMMON = ("type", "range", "weight", "snap", "applies_to", "name")
_KEYS = {
    "point": _COMMON + ("points", "unique"),
    "polyline": _COMMON + ("points", "closed"),
    "plane": _COMMON + ("point", "normal"),
}
_RESOLVED = ("surface", "curve")


def _spec_range(v, unit, i):
    if v is None or (isinstance(v, str) and v.strip().lower() in ("inf", "global", "all")):
        return math.inf
    if isinstance(v, bool):
        raise InputError(f"control {i}: range must be a length, got {v!r}")
    if isinstance(v, numbers.Real):
        r = float(v)
    else:
        r = parse_length(v, unit, f"control {i}: range")
    if math.isnan(r):
        raise InputError(f"control {i}: range is NaN")
    if r < 0:
        raise InputError(f"control {i}: range must be >= 0, got {v!r}")
    return r


def _common(entry, unit, i):
    out = {"range": _spec_range(entry.get("range"), unit, i)}
    w = entry.get("weight", 1.0)
    if isinstance(w, bool) or not isinstance(w, numbers.Real) or not (0 < float(w) <= 1):
        raise InputError(f"control {i}: weight must be in (0, 1], got {w!r}")
    out["weight"] = float(w)
    snap = entry.get("snap", False)
    if not isinstance(snap, (bool, np.bool_)):
        raise InputError(f"control {i}: snap must be true or false, got {snap!r}")
    out["snap"] = bool(snap)
    a = entry.get("applies_to", "all")
    if not (isinstance(a, str) and a in _APPLIES):
        raise InputError(f"control {i}: applies_to must be one of {', '.join(_APPLIES)}, "
                         f"got {a!r}")
    out["applies_to"] = a
    return out


def _need(entry, key, i):
    if key not in entry or entry[key] is None:
        raise InputError(f"control {i} ({entry['type']}): missing {key!r}")
    return entry[key]


def _flag(entry, key, i):
    v = entry.get(key, False)
    if not isinstance(v, (bool, np.bool_)):
        raise InputError(f"control {i}: {key} must be true or false, got {v!r}")
    return bool(v)


def load_controls(spec, unit, resolver=None):
    """Build controls from a JSON-like list of dicts.

    Entry types (keys besides the common ``range``, ``weight``, ``snap``,
    ``applies_to`` and an optional ``name``):

    ``{"type": "point", "points": [[x, y, z], ...], "unique": false}``
        :class:`PointControl`.
    ``{"type": "polyline", "points": [[x, y, z], ...], "closed": false}``
        :class:`PolylineControl` (one polyline).
    ``{"type": "plane", "point": [x, y, z], "normal": [nx, ny, nz]}``
        :class:`PlaneControl`.
    ``{"type": "surface", "file": "roof.step", "face": 0}``, ``{"type": "curve", ...}``
        Built by ``resolver(entry)`` (the CAD layer). The resolver receives a copy of the
        entry whose common keys are normalised (``range`` a float in the model unit,
        ``inf`` if absent; ``weight`` float; ``snap`` bool; ``applies_to`` str) and must
        return a control following the protocol of this module; it should pass those
        values on. An :class:`InputError` it raises is re-raised naming the entry.

    Coordinates are in the model unit. ``range`` may be a number (model unit), a length
    with a unit (``"500mm"``, :func:`pqcad.units.parse_length`), or ``null`` / ``"inf"``
    / ``"global"`` for all vertices (the default). ``weight`` defaults to 1, ``snap`` to
    false.

    Parameters
    ----------
    spec : list of dict
    unit : str
        Model length unit.
    resolver : callable, optional
        ``resolver(entry) -> control`` for ``"surface"`` and ``"curve"`` entries.

    Returns
    -------
    list of controls

    Raises
    ------
    InputError
        Naming the entry index and the problem: not a list of objects, unknown type,
        unknown key, weight outside (0, 1], negative or NaN range, missing or malformed
        points, NaN coordinates, zero normal, a file-based type without a resolver.
    """
    if isinstance(spec, (dict, str, bytes)) or not hasattr(spec, "__iter__"):
        raise InputError("controls must be a list of objects")
    out = []
    for i, entry in enumerate(spec):
        if not isinstance(entry, dict):
            raise InputError(f"control {i}: must be an object with a 'type', got "
                             f"{type(entry).__name__}")
        typ = entry.get("type")
        if not isinstance(typ, str):
            raise InputError(f"control {i}: missing 'type' (one of "
                             f"{', '.join(list(_KEYS) + list(_RESOLVED))})")
        typ = typ.strip().lower()
        if typ not in _KEYS and typ not in _RESOLVED:
            raise InputError(f"control {i}: unknown type {entry['type']!r} (known: "
                             f"{', '.join(list(_KEYS) + list(_RESOLVED))})")
        entry = dict(entry, type=typ)
        common = _common(entry, unit, i)
        if typ in _RESOLVED:
            if resolver is None:
                raise InputError(f"control {i}: type {typ!r} needs a CAD resolver "
                                 f"(load controls through pqcad.cad to read files)")
            try:
                c = resolver(dict(entry, **common))
            except InputError as exc:
                raise InputError(f"control {i} ({typ}): {exc}") from None
            if not callable(getattr(c, "closest", None)):
                raise InputError(f"control {i} ({typ}): resolver returned "
                                 f"{type(c).__name__}, not a control")
            out.append(c)
            continue
        unknown = sorted(set(entry) - set(_KEYS[typ]))
        if unknown:
            raise InputError(f"control {i} ({typ}): unknown key {unknown[0]!r} (known: "
                             f"{', '.join(_KEYS[typ][1:])})")
        try:
            if typ == "point":
                c = PointControl(_need(entry, "points", i), unique=_flag(entry, "unique", i),
                                 **common)
            elif typ == "polyline":
                pts = _points(_need(entry, "points", i), "points", 2)
                c = PolylineControl(pts, closed=_flag(entry, "closed", i), **common)
            else:
                c = PlaneControl(_need(entry, "point", i), _need(entry, "normal", i),
                                 **common)
        except InputError as exc:
            msg = str(exc)
            if msg.startswith(f"control {i}"):
                raise
            raise InputError(f"control {i} ({typ}): {msg}") from None
        if "name" in entry:
            c.name = str(entry["name"])
        out.append(c)
    return out
