"""Four-sided regions of a face whose outline has more corners than four: a motorcycle graph.

A hull face that a keel runs into has a slit (two walls and a cap a few centimetres wide),
a bow face has a notch where a shaft leaves it, a designer's patch has a re-entrant corner.
Such an outline is cut into four-sided regions, each laid out as a structured grid by
:mod:`pqcad.topology.shell`:

1. **Corners at the crude edge's scale.** The outer wire is one closed polyline,
   counter-clockwise in ``(u, v)``. At each junction of its edges the signed turn is measured
   in the face's tangent plane between the chords a scale ``w`` (half the crude edge) before
   and after it; junctions closer than ``w`` along the wire are one corner (a slit's cap is
   one *tip* turning by -180 deg, a notch narrower than ``w`` turns by about 0 and is no
   corner at all). A turn of at least 45 deg is a corner of a region, of at most -45 deg a
   *reflex* corner (-135 deg or less: a tip).
2. **Traces.** From the sharpest reflex corner a geodesic is shot into the face,
   continuing the side that arrives there (or the one that leaves it, whichever reaches the
   outline sooner); it stops where it first meets the outline. The wire is split along it
   into two closed loops, and each is cut again until no reflex corner remains (a slit's
   tip: the slit continued across the face).
3. **Regions.** A loop with four corners is a region; three, five or more corners make as
   many four-sided regions around a centre (half of two sides and two spokes each), fewer
   than three are cut by arc length (:func:`pqcad.topology.shell.face_regions`).

Where a trace meets the outline away from a corner, the two loops meet there with a
T-point; the shell layout's matching and cut propagation make their grids agree.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pqcad.topology.auto import _signed_area
from pqcad.topology.sides import Side, _unit

#: a turn of at least this (deg) at the crude edge's scale is a corner of a region
CONVEX_DEG = 45.0
#: a turn of at most this is a reflex corner, where a trace starts
REFLEX_DEG = -45.0
#: traces per face at most
MAX_CUTS = 12


@dataclass
class Loop:
    """A closed polyline on a face: ``uv (n, 2)``, ``P (n, 3)``, ``brk (n,)`` the vertices
    where a corner may be (edge junctions, trace ends), ``tee (n,)`` the trace ends; vertex
    ``n - 1`` joins vertex 0."""

    uv: np.ndarray
    P: np.ndarray
    brk: np.ndarray
    tee: np.ndarray | None = None

    def __post_init__(self):
        if self.tee is None:
            self.tee = np.zeros(len(self.uv), bool)


def outline_loop(surface, short: float = 0.0) -> Loop:
    """The face's outer wire as a counter-clockwise (in ``(u, v)``) :class:`Loop`; an edge
    shorter than ``short`` (3D) is one vertex at its middle (a slit's cap: the walls then meet
    at one tip)."""
    edges = [e for e in surface.boundary_edges if e.wire == 0]
    short_edge = [len(edges) > 4 and float(np.linalg.norm(np.diff(e.points, axis=0), axis=1).sum()) < short
                  for e in edges]
    uv, P, brk = [], [], []
    for i, e in enumerate(edges):
        if short_edge[i]:  # its middle, the one break between its neighbours
            m = len(e.uv) // 2
            uv.append(e.uv[m:m + 1]), P.append(e.points[m:m + 1]), brk.append([True])
            continue
        a = 1 if short_edge[i - 1] else 0  # the end of a collapsed edge is not kept
        uv.append(e.uv[a:-1]), P.append(e.points[a:-1])
        brk.append(np.r_[a == 0, np.zeros(len(e.uv) - 2 - a, bool)])
    uv, P, brk = np.concatenate(uv), np.concatenate(P), np.concatenate(brk).astype(bool)
    if _signed_area(uv) < 0:
        uv, P, brk = uv[::-1].copy(), P[::-1].copy(), brk[::-1].copy()
    return Loop(uv, P, brk)


def _arclength(L: Loop):
    """Arc length at each vertex ``(n,)`` and the perimeter (3D)."""
    d = np.linalg.norm(np.diff(np.vstack([L.P, L.P[:1]]), axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(d[:-1])]), float(d.sum())


def _point_at(L: Loop, sv, total: float, s, space: str = "3d") -> np.ndarray:
    """3D points (or ``(u, v)``) of the closed loop at arc lengths ``s (q,)`` (modulo the
    perimeter ``total``; ``sv (n,)`` the vertices' arc lengths, :func:`_arclength`)."""
    x = np.concatenate([sv, [total]])
    X = L.P if space == "3d" else L.uv
    Pc = np.vstack([X, X[:1]])
    s = np.mod(s, total)
    return np.column_stack([np.interp(s, x, Pc[:, i]) for i in range(Pc.shape[1])])


def uv_turns(L: Loop, idx, w) -> np.ndarray:
    """Signed turns (deg) in ``(u, v)`` at loop vertices ``idx``, between chords reaching
    ``w`` (3D arc length) before and after each."""
    idx = np.asarray(idx, int)
    s, total = _arclength(L)
    a = _point_at(L, s, total, s[idx] - w, "uv")
    b = _point_at(L, s, total, s[idx] + w, "uv")
    t_in, t_out = L.uv[idx] - a, b - L.uv[idx]
    return np.degrees(np.arctan2(t_in[:, 0] * t_out[:, 1] - t_in[:, 1] * t_out[:, 0], np.sum(t_in * t_out, axis=1)))


def _normals_uv(surface, uv) -> np.ndarray:
    """Unit ``S_u x S_v`` at ``uv (q, 2)`` (the left of a counter-clockwise ``(u, v)`` loop)."""
    d = surface.evaluate(uv, 1)
    n = np.cross(d["Su"], d["Sv"])
    with np.errstate(invalid="ignore", divide="ignore"):
        return n / np.linalg.norm(n, axis=1, keepdims=True)


def signed_turns(surface, L: Loop, idx, w, w_after=None) -> np.ndarray:
    """Signed turns (deg, positive to the left: convex) at loop vertices ``idx (k,)``, between
    the chords from ``w (k,)`` before each to it and from it to ``w_after`` (default ``w``)
    after, in the mean tangent plane of the three points."""
    idx = np.asarray(idx, int)
    s, total = _arclength(L)
    w = np.broadcast_to(np.asarray(w, float), idx.shape)
    w2 = w if w_after is None else np.broadcast_to(np.asarray(w_after, float), idx.shape)
    a, b = _point_at(L, s, total, s[idx] - w), _point_at(L, s, total, s[idx] + w2)
    X = L.P[idx]
    # the tangent plane of the three points (a notch's tip may lean far from its sides)
    n = sum(_normals_uv(surface, _point_at(L, s, total, s[idx] + o, "uv")) for o in (-w, 0.0, w2))
    with np.errstate(invalid="ignore", divide="ignore"):
        n = n / np.linalg.norm(n, axis=1, keepdims=True)
    t_in, t_out = X - a, b - X
    t_in = t_in - n * np.sum(t_in * n, axis=1, keepdims=True)
    t_out = t_out - n * np.sum(t_out * n, axis=1, keepdims=True)
    ang = np.degrees(np.arctan2(np.sum(n * np.cross(t_in, t_out), axis=1), np.sum(t_in * t_out, axis=1)))
    return np.where(np.isfinite(ang), ang, 0.0)


def corners(surface, L: Loop, w: float):
    """The loop's corners at scale ``w``: ``(index (k,), turn (k,) deg, span (k, 2))`` in
    loop order, ``span`` each cluster's first and last vertex.

    Break vertices closer than ``w`` along the loop are one cluster (two ends of cuts never
    are: a short cut keeps its corners), represented by the vertex nearest its middle and
    measured with chords reaching ``w`` beyond its ends, but not past the next cluster."""
    s, total = _arclength(L)
    w = min(float(w), total / 12.0)
    b = np.flatnonzero(L.brk)
    if len(b) == 0:
        return np.zeros(0, int), np.zeros(0), np.zeros((0, 2), int)
    gap = np.diff(np.concatenate([s[b], [s[b[0]] + total]]))
    join = (gap < w) & ~(L.tee[b] & L.tee[np.roll(b, -1)])  # break k joins break k + 1
    groups, cur = [], [0]
    for k in range(1, len(b)):
        if join[k - 1]:
            cur.append(k)
        else:
            groups.append(cur)
            cur = [k]
    if groups and join[-1]:  # the last cluster wraps onto the first
        groups[0] = cur + groups[0]
    else:
        groups.append(cur)
    reps, first, last, ends = [], [], [], []
    for g in groups:
        s0 = s[b[g[0]]]
        span = float(np.mod(s[b[g[-1]]] - s0, total))
        mid = np.mod(s0 + 0.5 * span, total)
        reps.append(int(np.argmin(np.abs(np.mod(s - mid + 0.5 * total, total) - 0.5 * total))))
        first.append(s0)
        last.append(s0 + span)
        ends.append((int(b[g[0]]), int(b[g[-1]])))
    reps, first, last = np.array(reps), np.array(first), np.array(last)
    sr = s[reps]
    before = np.mod(sr - first, total) + w
    after = np.mod(last - sr, total) + w
    if len(reps) > 1:  # not past the neighbouring clusters
        before = np.minimum(before, np.mod(sr - np.roll(last, 1), total))
        after = np.minimum(after, np.mod(np.roll(first, -1) - sr, total))
    turns = signed_turns(surface, L, reps, before, after)
    order = np.argsort(sr)
    return reps[order], turns[order], np.array(ends, int).reshape(-1, 2)[order]


def _first_crossing(p, q, A, B, skip):
    """The first crossing of segment ``p -> q`` with the segments ``A[i] -> B[i]``: ``(i, point)`` or None."""
    r, sv = q - p, B - A
    den = r[0] * sv[:, 1] - r[1] * sv[:, 0]
    ap = A - p
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (ap[:, 0] * sv[:, 1] - ap[:, 1] * sv[:, 0]) / den
        u = (ap[:, 0] * r[1] - ap[:, 1] * r[0]) / den
    ok = (np.abs(den) > 0) & (t >= 0) & (t <= 1) & (u >= 0) & (u <= 1)
    ok[list(skip)] = False
    if not ok.any():
        return None
    i = int(np.flatnonzero(ok)[np.argmin(t[ok])])
    return i, p + t[i] * r


def trace(surface, L: Loop, k: int, d, h: float, max_len: float, skip=()):
    """A geodesic from loop vertex ``k`` in 3D direction ``d`` until it meets the loop.

    Steps of ``h`` in 3D, each converted to ``(u, v)`` through the face's Jacobian, the
    direction carried into the next tangent plane. Returns ``(uv (m, 2), segment)``: the
    trace from vertex ``k`` to the crossing point and the loop segment it crosses, or None when it leaves the parameter domain or runs longer than ``max_len``. ``skip``:
    more loop segments it may not land on (those of the corner it starts from)."""
    n = len(L.uv)
    A, B = L.uv, np.roll(L.uv, -1, axis=0)
    skip = {(k - 1) % n, k} | set(skip)
    u0, u1, v0, v1 = surface.bounds
    uv, P = L.uv[k].astype(float).copy(), L.P[k].astype(float).copy()
    d = np.asarray(d, float)
    out = [uv.copy()]
    for _ in range(int(max_len / h) + 1):
        D = surface.evaluate(uv[None], 1)
        J = np.column_stack([D["Su"][0], D["Sv"][0]])
        nrm = np.cross(J[:, 0], J[:, 1])
        nrm /= np.linalg.norm(nrm)
        d = d - nrm * (nrm @ d)
        if np.linalg.norm(d) == 0:
            return None
        d /= np.linalg.norm(d)
        new = uv + np.linalg.lstsq(J, d * h, rcond=None)[0]
        hit = _first_crossing(uv, new, A, B, skip)
        if hit is not None:
            out.append(hit[1])
            return np.array(out), hit[0]
        if not (u0 <= new[0] <= u1 and v0 <= new[1] <= v1):
            return None
        Pn = surface.points(new[None])[0]
        d, P, uv = Pn - P, Pn, new
        out.append(uv.copy())
    return None


def _split(surface, L: Loop, k: int, T, seg: int, snap: float):
    """The two loops of ``L`` cut along the trace ``T (m, 2)`` from vertex ``k`` to its last
    point, on segment ``seg``; a crossing within ``snap`` (3D) of a segment end lands on it."""
    n = len(L.uv)
    q_uv = T[-1]
    q_P = surface.points(q_uv[None])[0]
    ends = [seg, (seg + 1) % n]
    dist = [np.linalg.norm(L.P[e] - q_P) for e in ends]
    inner_uv = T[1:-1]
    inner_P = surface.points(inner_uv) if len(inner_uv) else np.zeros((0, 3))
    if min(dist) <= snap:
        m = ends[int(np.argmin(dist))]
        uv, P, brk, tee = L.uv, L.P, L.brk.copy(), L.tee.copy()
    else:  # insert the crossing point after vertex seg
        m = seg + 1
        uv = np.insert(L.uv, m, q_uv, axis=0)
        P = np.insert(L.P, m, q_P, axis=0)
        brk, tee = np.insert(L.brk, m, True), np.insert(L.tee, m, True)
        if k >= m:
            k += 1
    brk[[k, m]] = True
    tee[[k, m]] = True
    N = len(uv)
    a = (np.arange(k, k + ((m - k) % N) + 1)) % N  # k .. m along the loop
    b = (np.arange(m, m + ((k - m) % N) + 1)) % N  # m .. k
    if len(a) < 2 or len(b) < 2:
        return None
    no = np.zeros(len(inner_uv), bool)
    A = Loop(np.vstack([uv[a], inner_uv[::-1]]), np.vstack([P[a], inner_P[::-1]]), np.concatenate([brk[a], no]),
             np.concatenate([tee[a], no]))
    B = Loop(np.vstack([uv[b], inner_uv]), np.vstack([P[b], inner_P]), np.concatenate([brk[b], no]),
             np.concatenate([tee[b], no]))
    return A, B


def _hit_angle(surface, L: Loop, T, seg: int) -> float:
    """The angle (deg, 0-90) between the trace's last step and the loop where it lands."""
    n = len(L.uv)
    a = surface.points(T[-2:])
    d = a[1] - a[0]
    e = L.P[(seg + 1) % n] - L.P[seg]
    c = abs(float(d @ e)) / max(float(np.linalg.norm(d) * np.linalg.norm(e)), 1e-300)
    return float(np.degrees(np.arccos(min(c, 1.0))))


#: traces whose landing angles differ by less than this (deg) are ranked by length
_ANGLE_TIE_DEG = 15.0


def _best_trace(surface, L: Loop, k: int, span, turn: float, w: float, size: float):
    """The trace from the reflex corner at vertex ``k`` (its cluster: vertices ``span[0]`` to
    ``span[1]``) that lands most squarely on the outline, as ``(start, T, seg)``, or None.

    Candidates: continuing the side that arrives, or the one that leaves; at a tip (a turn
    of -135 deg or less: a slit's end) the slit's axis, or square to it, to either side (the next
    cut then continues it through the tip, so a slit that would be continued along the
    outline at a glancing angle is crossed instead). Each starts at the cluster's vertex
    farthest along its direction (a slit's cap is not crossed). Landing angles within
    ``_ANGLE_TIE_DEG`` are ranked by length."""
    n = len(L.uv)
    s, total = _arclength(L)
    a, b = _point_at(L, s, total, np.array([s[span[0]] - w, s[span[1]] + w]))
    X = L.P[k]
    dirs = [X - a, X - b]
    if turn <= -135.0:  # a tip: the slit's axis (between its walls), or square to it
        t = _unit(X - a) + _unit(X - b)
        nrm = _normals_uv(surface, L.uv[k][None])[0]
        dirs = [t, np.cross(nrm, t), -np.cross(nrm, t)]
    members = np.arange(span[0], span[0] + ((span[1] - span[0]) % n) + 1) % n
    got = []
    for d in dirs:
        if not np.all(np.isfinite(d)) or np.linalg.norm(d) == 0:
            continue
        d = d / np.linalg.norm(d)
        k0 = int(members[np.argmax((L.P[members] - X) @ d)])
        t = trace(surface, L, k0, d, h=max(w / 8.0, 1e-4 * size), max_len=4.0 * size, skip=members[:-1])
        if t is not None and len(t[0]) >= 2:
            T3 = surface.points(t[0])
            got.append((_hit_angle(surface, L, t[0], t[1]), float(np.linalg.norm(np.diff(T3, axis=0), axis=1).sum()),
                        (k0,) + t))
    if not got:
        return None
    best = max(g[0] for g in got)
    return min((g for g in got if g[0] >= best - _ANGLE_TIE_DEG), key=lambda g: g[1])[2]


def cut_loops(surface, w: float, max_cuts: int = MAX_CUTS):
    """The face's outline cut along traces from its reflex corners (module doc, steps 1-2).

    Returns
    -------
    list of ``(Loop, corner_index (c,))`` with no reflex corner left, or str (why not)
    """
    size = float(surface.size)
    todo, done, cuts = [outline_loop(surface, 0.1 * w)], [], 0
    while todo:
        L = todo.pop()
        idx, turn, span = corners(surface, L, w)
        reflex = np.flatnonzero(turn <= REFLEX_DEG)
        if len(reflex) == 0:
            done.append((L, _region_corners(L, idx, turn, w)))
            continue
        if cuts >= max_cuts:
            return f"its outline still has a reflex corner after {max_cuts} cuts"
        r = reflex[np.argmin(turn[reflex])]
        t = _best_trace(surface, L, int(idx[r]), span[r], float(turn[r]), w, size)
        if t is None:
            return "a trace from a reflex corner of its outline does not reach the outline"
        got = _split(surface, L, *t, snap=0.25 * w)
        if got is None:
            return "a trace from a reflex corner of its outline ends where it began"
        todo.extend(got)
        cuts += 1
    return done


def _region_corners(L: Loop, idx, turn, w: float) -> np.ndarray:
    """The corners of a loop without reflex corners: its convex ones; where there are only
    three, the other break turning most in ``(u, v)`` (by 45 deg or more: a corner of the
    face's parameter rectangle, smooth in 3D) is a fourth, so the piece is one grid."""
    c = idx[turn >= CONVEX_DEG]
    if len(c) == 3:
        rest = idx[turn < CONVEX_DEG]
        if len(rest):
            tu = uv_turns(L, rest, w)
            j = int(np.argmax(tu))
            if tu[j] >= CONVEX_DEG:
                c = np.sort(np.append(c, rest[j]))
    return c


def loop_sides(L: Loop, corner_idx, face: int, size: float) -> list:
    """The sides of a loop between its corners (in loop order) as :class:`~pqcad.topology.shell.Side`;
    a trace end inside a side is one of its ``tpoints`` (arc-length fraction: a T-point there)."""
    n = len(L.uv)
    c = sorted(int(i) for i in corner_idx)
    if not c:
        c = [0]
    out = []
    for j in range(len(c)):
        a, b = c[j], c[(j + 1) % len(c)]
        ids = np.arange(a, a + ((b - a) % n or n) + 1) % n
        P = L.P[ids]
        length = float(np.linalg.norm(np.diff(P, axis=0), axis=1).sum())
        sd = Side(face, j, L.uv[ids].copy(), P.copy(), length, length <= 1e-7 * size)
        if length > 0:
            arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))]) / length
            sd.tpoints = tuple(float(arc[i]) for i in range(1, len(ids) - 1) if L.tee[ids[i]])
        out.append(sd)
    return out
