"""Separatrices of a cross field and the patches they cut a face into (a motorcycle graph).

A quad patch layout has its irregular vertices on the cross field's singular points
(:mod:`pqcad.topology.singularities`). From a singular point of valence ``v`` leave ``v``
field lines, its separatrices; traced on until each meets the boundary or an earlier line
(all of them advanced together, one step each in turn: the *motorcycle graph* of Eppstein
et al. 2008), they cut the face into patches bounded by field lines and boundary curves.
Where the graph is right, every patch has four corners (turns of 45 deg or more along its
outline: boundary corners, the singular points, the ends of lines that stop on another).

The steps, each a function here:

1. :class:`FieldSampler`: the cross at any ``(u, v)``, by bilinear interpolation of
   ``W = exp(4 i psi)`` between the grid's cell centres (frames along ``Su``);
2. :func:`separatrix_directions`: on a small circle round a singular point, the directions
   where an arm of the cross points radially (``4 - k`` of them);
3. :func:`motorcycle_graph`: the lines traced in ``(u, v)`` with steps of a fixed 3D length
   along the arm nearest the line's heading, each stopping at the boundary, at a singular
   point or where it comes within a step of another line;
4. :func:`patch_cycles`: the planar graph of the boundary loops and the lines, walked face by
   face (half-edges by edge id, so two lines between the same two nodes are two edges);
   :func:`patch_corners` counts each patch's corners.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import RegularGridInterpolator
from scipy.spatial import cKDTree

from pqcad.topology.field import DomainGrid

#: a turn of at least this (deg) along a patch's outline is a corner
CORNER_DEG = 45.0
#: a traced line turns by at most this (deg) in one step
MAX_TURN_DEG = 30.0
#: a line stops on another it comes within this many steps of (the motorcycle rule)
MEET = 0.8


class FieldSampler:
    """The cross field of a grid at arbitrary parameters.

    ``psi (nc,)``: one arm per cell, in the cell's frame. :meth:`arms` gives the four arms as
    3D unit vectors and the cell's ``Su``, ``Sv`` at each of ``uv (n, 2)``.
    """

    def __init__(self, grid: DomainGrid, psi):
        nu, nv = grid.shape
        self.grid = grid
        cu = 0.5 * (grid.us[1:] + grid.us[:-1])
        cv = 0.5 * (grid.vs[1:] + grid.vs[:-1])
        W = np.exp(4j * np.asarray(psi, float)).reshape(nu, nv)
        kw = dict(bounds_error=False, fill_value=None)
        self._re = RegularGridInterpolator((cu, cv), W.real, **kw)
        self._im = RegularGridInterpolator((cu, cv), W.imag, **kw)

    def cell(self, uv) -> np.ndarray:
        """``(n,)`` the cell holding each of ``uv (n, 2)`` (clamped to the grid)."""
        g = self.grid
        i = np.clip(np.searchsorted(g.us, uv[:, 0]) - 1, 0, len(g.us) - 2)
        j = np.clip(np.searchsorted(g.vs, uv[:, 1]) - 1, 0, len(g.vs) - 2)
        return i * (len(g.vs) - 1) + j

    def angle(self, uv) -> np.ndarray:
        """``(n,)`` one arm's angle in the frame of the cell holding each point."""
        uv = np.atleast_2d(uv)
        return np.angle(self._re(uv) + 1j * self._im(uv)) / 4.0

    def arms(self, uv):
        """``A (n, 4, 3)`` the four arms in 3D, and ``Su, Sv (n, 3)`` of the cells."""
        uv = np.atleast_2d(uv)
        c = self.cell(uv)
        a = self.angle(uv)[:, None] + 0.5 * np.pi * np.arange(4)[None, :]
        g = self.grid
        A = np.cos(a)[..., None] * g.f1[c][:, None, :] + np.sin(a)[..., None] * g.f2[c][:, None, :]
        return A, g.Su[c], g.Sv[c]


def _uv_step(d, Su, Sv):
    """``(n, 2)`` the parameter step whose image ``Su du + Sv dv`` is nearest ``d (n, 3)``."""
    a, b, c = (np.einsum("ij,ij->i", x, y) for x, y in ((Su, Su), (Su, Sv), (Sv, Sv)))
    p, q = np.einsum("ij,ij->i", Su, d), np.einsum("ij,ij->i", Sv, d)
    det = a * c - b * b
    det = np.where(np.abs(det) > 1e-300, det, 1e-300)
    return np.column_stack([(c * p - b * q) / det, (a * q - b * p) / det])


def separatrix_directions(fs: FieldSampler, uv0, radius: float, n: int = 720) -> np.ndarray:
    """The directions in which separatrices leave a singular point.

    On the circle of 3D radius ``radius`` round ``uv0`` (in the tangent plane, mapped back to
    parameters) an arm of the cross points radially where ``wrap(psi(alpha) - alpha)``, the
    arm's angle from the ray, passes through 0 (not where it jumps across +-pi/4).

    Returns
    -------
    D : (m, 3) unit 3D directions, counter-clockwise about the grid's frame normal
    """
    uv0 = np.asarray(uv0, float)
    c = fs.cell(uv0[None])[0]
    g = fs.grid
    f1, f2 = g.f1[c], g.f2[c]
    al = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    R = radius * (np.cos(al)[:, None] * f1 + np.sin(al)[:, None] * f2)
    uv = uv0 + _uv_step(R, np.tile(g.Su[c], (n, 1)), np.tile(g.Sv[c], (n, 1)))
    q = 0.5 * np.pi
    f = fs.angle(uv) - al
    f = f - q * np.round(f / q)
    nxt = np.roll(f, -1)
    zero = (np.sign(f) != np.sign(nxt)) & (np.abs(f - nxt) < 0.25 * q)
    k = np.flatnonzero(zero)
    t = f[k] / (f[k] - nxt[k])  # linear root between samples k and k + 1
    a = al[k] + t * (2 * np.pi / n)
    return np.cos(a)[:, None] * f1 + np.sin(a)[:, None] * f2


@dataclass
class Line:
    """One traced field line: ``uv (n, 2)``, ``P (n, 3)``; ``start`` / ``end``: what it starts at
    and stopped at (``("singularity", i)``, ``("boundary", None)``, ``("line", j)``,
    ``("length", None)``)."""

    uv: list
    P: list
    heading: np.ndarray
    start: tuple
    end: tuple | None = None
    hit: int | None = field(default=None)  # the point index on the line met (end == "line")


def _starts(surface, fs: FieldSampler, sings, h: float) -> list:
    """One :class:`Line` per separatrix of every singular point (``sings``: objects with ``uv``)."""
    lines = []
    for i, s in enumerate(sings):
        uv0 = np.asarray(s.uv, float)
        c = fs.cell(uv0[None])
        D = separatrix_directions(fs, uv0, h)
        # the first step straight out along the separatrix: the field at the point itself is singular
        uv1 = uv0 + _uv_step(h * D, np.repeat(fs.grid.Su[c], len(D), 0), np.repeat(fs.grid.Sv[c], len(D), 0))
        P = surface.evaluate(np.vstack([uv0[None], uv1]), 0)["S"]
        for m, d in enumerate(D):
            lines.append(Line([uv0, uv1[m]], [P[0], P[m + 1]], d, ("singularity", i)))
    return lines


def _advance(surface, fs: FieldSampler, uv, heading, h: float):
    """One midpoint (RK2) step of length ``h`` along the arm nearest ``heading``, per line.

    Returns ``uv_new (n, 2)`` and the new headings ``(n, 3)``."""
    def arm(x, d):
        A, Su, Sv = fs.arms(x)
        dots = np.einsum("nkj,nj->nk", A, d)
        best = A[np.arange(len(x)), np.argmax(np.abs(dots), axis=1)]
        sgn = np.sign(np.einsum("ij,ij->i", best, d))[:, None]
        best = best * np.where(sgn == 0, 1.0, sgn)
        # where no arm is within MAX_TURN_DEG of the heading the field turns faster than a step
        # resolves (next to a singular point): the line keeps its heading (no zig-zag)
        far = np.einsum("ij,ij->i", best, d) < np.cos(np.radians(MAX_TURN_DEG)) * np.linalg.norm(d, axis=1)
        best[far] = d[far] / np.linalg.norm(d[far], axis=1)[:, None]
        return best, Su, Sv

    a, Su, Sv = arm(uv, heading)
    mid = uv + _uv_step(0.5 * h * a, Su, Sv)
    a2, Su2, Sv2 = arm(mid, a)
    return uv + _uv_step(h * a2, Su2, Sv2), a2


def _to_boundary(surface, inside_uv, outside_uv, iters: int = 30):
    """The point where the segment from ``inside_uv`` to ``outside_uv`` leaves the face (bisection)."""
    lo, hi = np.asarray(inside_uv, float), np.asarray(outside_uv, float)
    for _ in range(iters):
        m = 0.5 * (lo + hi)
        if surface.contains(m[None])[0]:
            lo = m
        else:
            hi = m
    return lo


def _meets(tree, owner, idx, me: int, lines, k_from: int, P, reach: float):
    """The first drawn point of another line (or of this one, far behind) within ``reach`` of ``P``."""
    for q in sorted(tree.query_ball_point(P, reach), key=lambda q: np.linalg.norm(tree.data[q] - P)):
        j, p = int(owner[q]), int(idx[q])
        if j == me and p >= k_from:
            continue
        if j != me and p == 0 and lines[j].start == lines[me].start:
            continue  # the common start of sister separatrices
        return j, p
    return None


def corner_lines(surface, w: float) -> list:
    """Lines into the face from its reflex corners (a turn of ``-CORNER_DEG`` or less on a loop
    with the face on its left): one continuing each side that meets there.

    Returns
    -------
    list of :class:`Line` with one point (the corner) and a heading, ``start = ("corner", k)``
    """
    out, k = [], 0
    for lp in surface.uv_loops:
        turn, a, b = outline_turns(surface, lp, w)
        for c in patch_corners(surface, lp, w):
            if turn[c] > -CORNER_DEG:
                continue
            P = surface.evaluate(lp[c][None], 0)["S"][0]
            for d in (a[c], -b[c]):
                out.append(Line([np.asarray(lp[c], float)], [P], d / np.linalg.norm(d), ("corner", k)))
            k += 1
    return out


def motorcycle_graph(surface, fs: FieldSampler, sings, h: float, max_len: float, extra=()) -> list:
    """Every separatrix of ``sings`` traced together, one step of ``h`` each in turn.

    A line stops where it leaves the face (on the boundary), within ``h`` of a singular point
    other than its own, within ``MEET h`` of a point another line has drawn (the motorcycle
    rule: the one drawn first stays), or after ``max_len``. ``extra``: more lines to trace,
    as :class:`Line` objects with one point and a heading (e.g. from boundary corners).

    Returns
    -------
    list of :class:`Line`, each with ``end`` set
    """
    lines = _starts(surface, fs, sings, h) + list(extra)
    S = np.array([np.asarray(surface.evaluate(np.asarray(s.uv, float)[None], 0)["S"][0]) for s in sings]
                 ).reshape(-1, 3)
    steps = int(np.ceil(max_len / h))
    for _ in range(steps):
        live = [n for n, L in enumerate(lines) if L.end is None]
        if not live:
            break
        pts = [(n, p, P) for n, L in enumerate(lines) for p, P in enumerate(L.P)]
        owner = np.array([x[0] for x in pts])
        idx = np.array([x[1] for x in pts])
        tree = cKDTree(np.array([x[2] for x in pts]))
        uv = np.array([lines[n].uv[-1] for n in live])
        hd = np.array([lines[n].heading for n in live])
        new, heads = _advance(surface, fs, uv, hd, h)
        ins = surface.contains(new)
        for m, n in enumerate(live):
            L = lines[n]
            met = [a for a in live if lines[a].end == ("line", n)]
            if met:  # head on: a line of this round stopped on this one; this one ends at that point
                a = met[0]
                del L.uv[lines[a].hit + 1:], L.P[lines[a].hit + 1:]
                L.end, L.hit = ("line", a), len(lines[a].uv) - 1
                continue
            x = new[m] if ins[m] else _to_boundary(surface, uv[m], new[m])
            P = surface.evaluate(x[None], 0)["S"][0]
            L.heading = heads[m]
            near_s = [i for i in range(len(S)) if ("singularity", i) != L.start
                      and np.linalg.norm(S[i] - P) <= h]
            hit = _meets(tree, owner, idx, n, lines, len(L.uv) - 3, P, MEET * h)
            if hit is not None and hit[1] >= len(lines[hit[0]].uv):  # a point of a line cut back (head on)
                hit = None  # earlier this round: the tree is rebuilt next round
            if near_s:
                i = near_s[0]
                L.uv.append(np.asarray(sings[i].uv, float))
                L.P.append(S[i])
                L.end = ("singularity", i)
            elif hit is not None:
                j, p = hit
                L.uv.append(np.asarray(lines[j].uv[p], float))
                L.P.append(np.asarray(lines[j].P[p], float))
                L.end, L.hit = ("line", j), p
            else:
                L.uv.append(x)
                L.P.append(P)
                if not ins[m]:
                    L.end = ("boundary", None)
        for n in live:
            if lines[n].end is None and (len(lines[n].uv) - 1) * h >= max_len:
                lines[n].end = ("length", None)
    for L in lines:
        L.end = L.end or ("length", None)
    return _merge_head_on(lines)


def _merge_head_on(lines) -> list:
    """Two lines that stopped on each other head on are one line between their starts (its
    count and samples then follow its whole length: a symmetric field gives a symmetric
    graph, not one tilted towards the line drawn first). Lines that stopped on the second are
    moved onto the merged one.

    Returns
    -------
    the lines, the merged ones removed and the ``("line", j)`` ends renumbered
    """
    gone = set()
    for n, A in enumerate(lines):
        if n in gone or A.end[0] != "line":
            continue
        m = A.end[1]
        B = lines[m]
        if m in gone or m == n or B.end != ("line", n) or A.hit != len(B.uv) - 1 or B.hit != len(A.uv) - 1:
            continue
        la, lb = len(A.uv), len(B.uv)
        for L in lines:
            if L is not A and L is not B and L.end == ("line", m):
                L.end, L.hit = ("line", n), la - 1 + (lb - 1 - L.hit)
        A.uv, A.P = A.uv + B.uv[::-1][1:], A.P + B.P[::-1][1:]
        A.end, A.hit = B.start, None
        gone.add(m)
    keep = [n for n in range(len(lines)) if n not in gone]
    new = {n: k for k, n in enumerate(keep)}
    for n in keep:
        L = lines[n]
        if L.end[0] == "line":
            L.end = ("line", new[L.end[1]])
    return [lines[n] for n in keep]


def _loop_params(loop_uv, x):
    """Position of the point ``x (2,)`` along the closed polyline ``loop_uv (n, 2)``: the nearest
    segment ``k`` and fraction ``t`` (as a float ``k + t``)."""
    a, b = loop_uv, np.roll(loop_uv, -1, axis=0)
    d = b - a
    t = np.clip(np.einsum("ij,ij->i", x - a, d) / np.maximum(np.einsum("ij,ij->i", d, d), 1e-300), 0, 1)
    k = int(np.argmin(np.linalg.norm(a + t[:, None] * d - x, axis=1)))
    return k + float(t[k])


def _loop_piece(loop_uv, s0: float, s1: float):
    """The closed polyline from position ``s0`` to ``s1`` (forwards, wrapping) as ``(m, 2)``."""
    n = len(loop_uv)
    at = lambda s: loop_uv[int(s) % n] + (s - int(s)) * (loop_uv[(int(s) + 1) % n] - loop_uv[int(s) % n])
    if s1 <= s0:
        s1 += n
    ks = np.arange(int(np.floor(s0)) + 1, int(np.ceil(s1)))
    return np.vstack([at(s0)[None], loop_uv[ks % n], at(s1 % n if s1 < n else s1 - n)[None]])


def loop_corners(surface, loop_uv, w: float) -> np.ndarray:
    """``(c,)`` the points of a closed boundary loop where it turns by ``CORNER_DEG`` or more
    (between the chords ``w`` before and after): the face's own corners."""
    return patch_corners(surface, loop_uv, w)


def graph_edges(surface, lines, w: float | None = None) -> list:
    """The planar graph of the boundary loops and the traced lines as polylines between nodes.

    Nodes are the points where lines start and end (singular points, points on the boundary,
    points on another line, which is split there; two lines ending at one point share the
    node), the boundary's own corners (where it turns by ``CORNER_DEG`` at the scale ``w``, if
    given) and one point on every loop where there is none of these.

    Returns
    -------
    list of ``(a, b, uv (m, 2))``: an edge from node ``a`` to ``b`` along ``uv``
    """
    nodes, edges, where = {}, [], []

    def node(x):
        k = tuple(np.round(np.asarray(x, float), 10))
        if k not in nodes:
            nodes[k] = len(nodes)
            where.append(np.asarray(x, float))
        return nodes[k]

    splits = {j: set() for j in range(len(lines))}
    for L in lines:
        if L.end[0] == "line":
            splits[L.end[1]].add(L.hit)
    on_loop = {k: [] for k in range(len(surface.uv_loops))}
    for n, L in enumerate(lines):
        uv = np.array(L.uv)
        if L.end[0] == "boundary":
            k = int(np.argmin([np.linalg.norm(lp - uv[-1], axis=1).min() for lp in surface.uv_loops]))
            on_loop[k].append((_loop_params(surface.uv_loops[k], uv[-1]), node(uv[-1])))
        cut = [0] + sorted(p for p in splits[n] if 0 < p < len(uv) - 1) + [len(uv) - 1]
        edges += [(node(uv[a]), node(uv[b]), uv[a:b + 1]) for a, b in zip(cut[:-1], cut[1:])]
    for k, lp in enumerate(surface.uv_loops):
        if w is not None:
            on_loop[k] += [(float(c), node(lp[c])) for c in loop_corners(surface, lp, w)]
        marks = sorted(set(on_loop[k])) or [(0.0, node(lp[0]))]
        for i, (s0, a) in enumerate(marks):
            s1, b = marks[(i + 1) % len(marks)]
            piece = _loop_piece(lp, s0, s1 if len(marks) > 1 else s0 + len(lp))
            piece[0], piece[-1] = where[a], where[b]  # the nodes' own points: one vertex for every edge there
            edges.append((a, b, piece))
    return edges


def patch_cycles(edges, surface=None) -> list:
    """The faces of the planar graph ``edges`` (from :func:`graph_edges`), as outlines.

    Half-edges are kept by edge id (two edges between the same nodes are two edges); round
    every node they are ordered by the angle at which they leave it in ``(u, v)``; walking
    left of each half-edge gives every face once.

    Returns
    -------
    list of ``(outline (m, 2), halfedges)``: the positive (counter-clockwise) closed outlines in
    ``(u, v)`` and the ``(edge, side)`` pairs along them (side 1: the edge walked backwards);
    with ``surface``, only the patches that lie on the face (a point just left of their
    first edge is inside it: not a hole's inside)
    """
    out = {}
    for e, (a, b, uv) in enumerate(edges):
        d0, d1 = uv[min(1, len(uv) - 1)] - uv[0], uv[max(len(uv) - 2, 0)] - uv[-1]
        out.setdefault(a, []).append((np.arctan2(d0[1], d0[0]), e, 0))
        out.setdefault(b, []).append((np.arctan2(d1[1], d1[0]), e, 1))
    order = {v: [(e, s) for _, e, s in sorted(hs)] for v, hs in out.items()}
    used, faces = set(), []
    for start in [(e, 0) for e in range(len(edges))] + [(e, 1) for e in range(len(edges))]:
        if start in used:
            continue
        h, pts, walk = start, [], []
        while h not in used:
            used.add(h)
            walk.append(h)
            e, s = h
            a, b, uv = edges[e]
            pts.append(uv if s == 0 else uv[::-1])
            y = b if s == 0 else a
            ring = order[y]
            k = ring.index((e, 1 - s))
            h = ring[(k - 1) % len(ring)]
        poly = np.vstack([p[:-1] for p in pts])
        x, yv = poly[:, 0], poly[:, 1]
        if 0.5 * np.sum(x * np.roll(yv, -1) - np.roll(x, -1) * yv) > 0 and (surface is None or _on_face(surface, poly)):
            faces.append((poly, walk))
    return faces


def _on_face(surface, poly) -> bool:
    """A point a little left of the outline's longest segment is on the face."""
    d = np.roll(poly, -1, axis=0) - poly
    k = int(np.argmax(np.linalg.norm(d, axis=1)))
    mid = poly[k] + 0.5 * d[k]
    left = np.array([-d[k, 1], d[k, 0]]) * 1e-3
    return bool(surface.contains(mid[None] + left[None])[0])


def outline_turns(surface, poly_uv, w: float):
    """The signed turn (deg, positive to the left) of a closed outline at each of its points,
    between the chords ``w`` (3D) before and after it; and the chords.

    Returns
    -------
    turn : (n,), a : (n, 3) the chord arriving, b : (n, 3) the chord leaving
    """
    P = surface.evaluate(poly_uv, 0)["S"]
    seg = np.linalg.norm(np.roll(P, -1, axis=0) - P, axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    total = s[-1]
    Pc = np.vstack([P, P[:1]])
    at = lambda q: np.column_stack([np.interp(q % total, s, Pc[:, i]) for i in range(3)])
    a, b = P - at(s[:-1] - w), at(s[:-1] + w) - P
    d = surface.evaluate(poly_uv, 1)
    nrm = np.cross(d["Su"], d["Sv"])
    ln = np.linalg.norm(nrm, axis=1)
    nrm = nrm / np.where(ln > 0, ln, 1.0)[:, None]  # a pole (no normal) reads as no turn
    turn = np.degrees(np.arctan2(np.einsum("ij,ij->i", nrm, np.cross(a, b)), np.einsum("ij,ij->i", a, b)))
    return turn * getattr(surface, "sign", 1.0), a, b


def patch_corners(surface, poly_uv, w: float) -> np.ndarray:
    """The corners of a closed outline: where it turns by ``CORNER_DEG`` or more
    (:func:`outline_turns`), one per run of such points.

    Returns
    -------
    (c,) int, the outline points that are corners
    """
    turn = outline_turns(surface, poly_uv, w)[0]
    n = len(turn)
    sharp = np.abs(turn) >= CORNER_DEG
    if sharp.all() or not sharp.any():
        return np.flatnonzero(sharp)[:0] if not sharp.any() else np.arange(0)
    k0 = int(np.argmin(sharp))  # start the runs at a smooth point
    idx = (np.arange(n) + k0) % n
    runs, cur = [], []
    for i in idx:
        if sharp[i]:
            cur.append(i)
        elif cur:
            runs.append(cur)
            cur = []
    if cur:
        runs.append(cur)
    return np.array([r[int(np.argmax(np.abs(turn[r])))] for r in runs], int)
