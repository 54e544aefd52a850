"""One panel mesh across the faces of a shell (issue: whole shells).

Each face whose outer wire has four sides (a collapsed edge, a pole, counts as a side; an
untrimmed face has the four sides of its parameter rectangle) gets a structured grid; a
three-sided face is three four-sided regions meeting at a centre vertex of valence 3, and
an outline with fewer corners is cut into four by arc length (:func:`face_regions`):

1. **Sides.** The outer wire is cut at its corners (the tangent turns by 20 degrees or
   more, or an edge collapses) into four sides, each a dense polyline in ``(u, v)`` and 3D.
2. **Matching.** Two sides of different faces are one *join* when each lies on the other
   within the shell's tolerance (whole sides; a side touched only in part is a T-junction
   of the face layout, and its face is left out and listed). A join whose faces meet at an
   angle above the crease threshold is a *crease*.
3. **Counts.** Opposite sides of a face have one division count; a join ties the counts
   of its two faces. A union-find over ``(face, direction)`` gives chains of sides that
   must agree; each chain gets ``round(mean side length / crude edge)`` crude cells
   (at least one), and ``2^levels`` panels per crude cell.
4. **Grids.** The nodes of each side are placed by arc length; the inside of a face is the
   Coons patch of its four sides in ``(u, v)``, evaluated on the face, so every vertex lies
   on its face and no cell folds where the face's parameters do not. Nodes of a join are
   one vertex for both faces (their mean): panels meet edge to edge, no crack, no overlap.
   The nodes of a collapsed side are one vertex (a pole: its cells become triangles).

The crude mesh is this grid at the crude counts; the subdivided mesh the same grid at
``2^levels`` times the counts (subdivision in each face's parameters: its vertices are on
the surface exactly, and every join vertex is shared).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from pqcad.geometry.segments import closest_on_segments
from pqcad.mesh import face_normals, Mesh, pad_faces
from pqcad.topology import crude_edge_length, cuts
from pqcad.topology.coons import transfinite
from pqcad.topology.quadmesh import LayoutError
from pqcad.topology.sides import Side, _unit  # noqa: F401 (Side: part of this module's API)

CORNER_DEG = 20.0


@dataclass
class ShellLayout:
    """The result of :func:`shell_layout`."""

    crude: Mesh
    mesh: Mesh
    panel_face: np.ndarray  # (m,) compound position of each subdivided face's design face
    joins: list = field(default_factory=list)  # dicts: faces, sides, length, crease
    left_out: list = field(default_factory=list)  # dicts: face (file index), reason
    counts: dict = field(default_factory=dict)  # face file index -> [n_s, n_t] crude cells
    orient: dict = field(default_factory=dict)  # compound position -> +1 / -1: face normal against the mesh's
    crude_face: np.ndarray | None = None  # (mc,) compound position of each crude face's design face


def face_sides(surface, face: int):
    """The four sides of a face, or a reason why it has not four.

    A three-sided face gets a collapsed fourth side at its sharpest corner (its cells there
    become a fan of triangles, like a pole's); :func:`face_regions` splits it into three
    four-sided regions instead.

    Returns
    -------
    list of :class:`Side` (4), or str
    """
    got = _outline_sides(surface, face)
    if got is None:
        return f"its outline has {_corner_count(surface)} corner(s), not 4"
    if isinstance(got, str):
        return got
    sides, turns = got
    if len(sides) == 3:
        sides = _with_collapsed_corner(sides, turns)
    return _checked_four(sides)


def face_regions(surface, face: int, scale: float | None = None):
    """The four-sided regions of a face, or a reason why it has none.

    * four corners: the face itself;
    * three corners: three regions meeting at a centre vertex of valence 3, each made of
      half of two sides and the two lines (straight in ``(u, v)``) from the sides' midpoints
      to the centre (the mean parameter of the three midpoints; a trimmed face whose centre
      falls outside gets the collapsed corner of :func:`face_sides`);
    * fewer corners (a closed smooth outline, a half-disc): the outline cut into four by arc
      length, existing corners kept;
    * more corners (a slit, a notch, a re-entrant corner): the outline measured at the scale
      ``scale`` (half the crude edge; default a twentieth of the face) and cut along
      geodesics from its reflex corners (:mod:`pqcad.topology.cuts`), each loop then a region
      (four corners) or a fan of regions round its centre (three, five or more).

    Returns
    -------
    list of list of :class:`Side` (4 each), or str
    """
    got = _outline_sides(surface, face)
    if got is None:
        return _cut_regions(surface, face, scale)
    if isinstance(got, str):
        return got
    sides, turns = got
    if len(sides) == 3 and not any(sd.degenerate for sd in sides):
        regions = _fan_regions(surface, face, sides)
        if regions is not None:
            return regions
    if len(sides) == 3:
        sides = _with_collapsed_corner(sides, turns)
    elif len(sides) < 3:
        sides = _cut_to_four(face, sides)
    got = _checked_four(sides)
    return got if isinstance(got, str) else [got]


def _cut_regions(surface, face: int, scale: float | None):
    """The regions of a face with more than four corners (:func:`face_regions`), or a reason."""
    w = float(surface.size) / 20.0 if scale is None else float(scale)
    loops = cuts.cut_loops(surface, w)
    if isinstance(loops, str):
        return loops
    out = []
    for L, idx in loops:
        sides = cuts.loop_sides(L, idx, face, float(surface.size))
        if len(sides) == 4:
            regions = [sides]
        elif len(sides) >= 3:
            regions = _fan_regions(surface, face, sides)
            if regions is None:
                return f"a {len(sides)}-sided piece of its outline has its centre outside the face"
        else:
            regions = [_cut_to_four(face, sides)]
        for r in regions:
            got = _checked_four(r)
            if isinstance(got, str):
                return got
            out.append(got)
    return out


def _outer_breaks(surface):
    """The outer wire's edges and the positions of those a corner comes before."""
    edges = [e for e in surface.boundary_edges if e.wire == 0]
    return edges, [k for k in range(len(edges)) if _corner_before(edges[k - 1], edges[k])]


def _corner_count(surface) -> int:
    return len(_outer_breaks(surface)[1])


def _outline_sides(surface, face: int):
    """The outer wire cut at its corners: ``(sides, turns)`` (the turning angle at the start
    of each side) for 0-4 corners (no corner: the whole wire as one side), None for more
    (the cut layout's), or a reason."""
    if len(surface.uv_loops) > 1:
        return f"it has {len(surface.uv_loops) - 1} hole(s)"
    edges, breaks = _outer_breaks(surface)
    if len(breaks) > 4:
        return None
    if not breaks:
        breaks = [0]
    sides = []
    for j in range(len(breaks)):
        a, b = breaks[j], breaks[(j + 1) % len(breaks)]
        group = [edges[i % len(edges)] for i in range(a, b if b > a else b + len(edges))]
        uv = np.concatenate([g.uv[:-1] for g in group] + [group[-1].uv[-1:]])
        P = np.concatenate([g.points[:-1] for g in group] + [group[-1].points[-1:]])
        length = float(np.linalg.norm(np.diff(P, axis=0), axis=1).sum())
        collapsed = all(g.degenerated for g in group) or length <= 1e-7 * surface.size
        sides.append(Side(face, j, uv, P, length, collapsed))
    return sides, [_turn(edges[k - 1], edges[k]) for k in breaks]


def _checked_four(sides):
    if len(sides) != 4:
        return f"its outline has {len(sides)} side(s), not 4"
    if (sides[0].degenerate and sides[2].degenerate) or (sides[1].degenerate and sides[3].degenerate):
        return "it is degenerate: two opposite sides collapse (the face is a curve)"
    return sides


def _piece(sd, f0: float, f1: float, k: int, n: int = 129) -> Side:
    """The part of side ``sd`` between arc-length fractions ``f0`` and ``f1`` as side ``k``
    (its T-points in between kept)."""
    fr = np.linspace(f0, f1, n)
    uv, P = sd.at(fr), sd.at(fr, "3d")
    out = Side(sd.face, k, uv, P, float(np.linalg.norm(np.diff(P, axis=0), axis=1).sum()), False)
    out.tpoints = tuple((f - f0) / (f1 - f0) for f in sd.tpoints if f0 + 1e-6 < f < f1 - 1e-6)
    return out


def _line(surface, face: int, a, b, k: int, n: int = 129) -> Side:
    """The straight ``(u, v)`` line from ``a`` to ``b`` on the face as side ``k``."""
    uv = a[None, :] + np.linspace(0.0, 1.0, n)[:, None] * (b - a)[None, :]
    P = surface.points(uv)
    return Side(face, k, uv, P, float(np.linalg.norm(np.diff(P, axis=0), axis=1).sum()), False)


def _renumbered(sides) -> list:
    for k, sd in enumerate(sides):
        sd.k = k
    return sides


def _fan_regions(surface, face: int, sides):
    """The four-sided regions of an ``n``-sided outline round a centre (see
    :func:`face_regions`: three sides give three regions meeting at a vertex of valence 3),
    or None when the centre or a spoke falls outside the face."""
    n = len(sides)
    mids = [sd.at(np.array([0.5]))[0] for sd in sides]
    centre = np.mean(mids, axis=0)
    spokes = [_line(surface, face, m, centre, 0) for m in mids]
    if surface.trimmed:
        inner = np.concatenate([sp.uv[1:-1] for sp in spokes] + [centre[None]])
        if not bool(np.all(surface.contains(inner))):
            return None
    out = []
    for j in range(n):
        nxt = (j + 1) % n
        back = spokes[j]
        rev = Side(face, 3, back.uv[::-1].copy(), back.P[::-1].copy(), back.length, False)
        out.append(_renumbered([_piece(sides[j], 0.5, 1.0, 0), _piece(sides[nxt], 0.0, 0.5, 1),
                                _line(surface, face, mids[nxt], centre, 2), rev]))
    return out


def _cut_to_four(face: int, sides) -> list:
    """Fewer than four sides cut into four by arc length: the longest side is halved (or,
    a lone side, quartered) until there are four."""
    sides = list(sides)
    if len(sides) == 1:
        sd = sides[0]
        return _renumbered([_piece(sd, 0.25 * i, 0.25 * (i + 1), i, 257) for i in range(4)])
    while len(sides) < 4:
        j = int(np.argmax([sd.length for sd in sides]))
        sd = sides[j]
        sides[j:j + 1] = [_piece(sd, 0.0, 0.5, 0, 257), _piece(sd, 0.5, 1.0, 0, 257)]
    return _renumbered(sides)


def _with_collapsed_corner(sides, turns) -> list:
    """Three sides and the turning angle at the start of each: a collapsed side inserted at the
    sharpest corner (the largest turn), sides renumbered 0..3."""
    j = int(np.argmax(turns))  # the corner where side j starts
    prev = sides[j - 1]
    point = Side(prev.face, 0, np.repeat(prev.uv[-1:], 2, axis=0), np.repeat(prev.P[-1:], 2, axis=0), 0.0, True)
    out = sides[:j] + [point] + sides[j:] if j > 0 else sides + [point]
    for k, sd in enumerate(out):
        sd.k = k
    return out


def _turn(prev, cur) -> float:
    """Turning angle (radians) of the outline where ``prev`` ends and ``cur`` starts."""
    if prev.degenerated or cur.degenerated:
        return 0.0
    t0 = _unit(prev.points[-1] - prev.points[-2])
    t1 = _unit(cur.points[1] - cur.points[0])
    return float(np.arccos(np.clip(np.dot(t0, t1), -1.0, 1.0)))


def _corner_before(prev, cur) -> bool:
    """A corner where ``prev`` ends and ``cur`` starts: a collapsed edge, or a sharp turn."""
    return prev.degenerated or cur.degenerated or _turn(prev, cur) > math.radians(CORNER_DEG)


def match_sides(sides, tol: float, memo: dict | None = None):
    """Joins between sides of different patches, and where partly met sides must be cut.

    Every side is compared with the sides whose boxes meet its box (found by a sweep along
    the longest axis, :func:`meeting_boxes`: near-linear in the number of sides).

    Parameters
    ----------
    sides : list of list of :class:`Side` (one list per patch)
    tol : float: distance under which two sides coincide
    memo : dict, optional: the outcome of each comparison of two keyed sides (``Side.key``),
        kept between calls: a re-matching round compares only the sides its cuts made new

    Returns
    -------
    pairs : list of ``(Side, Side, reversed)``
    partial : dict patch -> reason (a side met by another in part only, or meeting one so)
    cuts : list of ``(Side, coordinate)``: an end of another side lies inside this side, at
        this Coons coordinate of its patch (a T-junction to propagate)
    """
    flat = [s for ss in sides for s in ss if not s.degenerate]
    lo = np.array([s.probe()[1] for s in flat]).reshape(-1, 3) - tol
    hi = np.array([s.probe()[2] for s in flat]).reshape(-1, 3) + tol
    pairs, partial, cuts = [], {}, []
    for i, j in meeting_boxes(lo, hi):  # i < j, by i then j
        a, b = flat[i], flat[j]
        if b.face == a.face:
            continue
        key = (a.key, b.key) if memo is not None and a.key and b.key else None
        got = memo.get(key) if key else None
        if got is None:
            got = _compare_sides(a, b, tol)
            if key:
                memo[key] = got
        if got[0] == "join":
            pairs.append((a, b, got[1]))
        elif got[0] == "part":
            for x in (a, b):
                partial[x.face] = (f"its side {x.k} meets another face along part of its length only "
                                   f"(a T-junction of the face layout)")
            cuts += [(a, c) for c in got[1]] + [(b, c) for c in got[2]]
    return pairs, partial, cuts


def _compare_sides(a, b, tol) -> tuple:
    """How sides ``a`` and ``b`` meet: ``("join", reversed)`` (each lies on the other),
    ``("part", cuts of a, cuts of b)`` (one lies on the other in part, more than at a corner;
    the Coons coordinates of the T-points, :func:`_t_points`) or ``("apart",)``.

    Each side is sampled at 17 points; a sample is near the other side within ``tol``. The
    distances are computed only where they can decide: for samples inside the other side's
    box, and, of ``b``'s samples when ``a`` is not near ``b`` all along, for those far from the
    ends (the only ones :func:`_beyond_ends` counts)."""
    pa, pb = a.probe()[0], b.probe()[0]
    near = _near_side(pa, b, tol)
    if not near.any():
        return ("apart",)
    far_b = _far_from_ends(pb, a, b, tol)
    near_b = _near_side(pb, a, tol, None if near.all() else far_b)
    if near.all() and near_b.all():
        return ("join", bool(np.linalg.norm(a.P[0] - b.P[-1]) < np.linalg.norm(a.P[0] - b.P[0])))
    if _beyond_ends(pa, near, a, b, tol) or int(np.sum(near_b & far_b)) > 2:  # more than a corner
        return ("part", [c for _, c in _t_points(a, b, tol)], [c for _, c in _t_points(b, a, tol)])
    return ("apart",)


def _near_side(p, side, tol, ask=None) -> np.ndarray:
    """Which of the samples ``p (n, 3)`` lie within ``tol`` of the polyline ``side.P``
    (``(n,)`` bools), measured only for the samples ``ask`` (all by default) inside the side's
    box widened by ``2 tol``: a sample outside it is farther than ``tol`` from the side."""
    _, lo, hi = side.probe()
    inside = np.all((p >= lo - 2.0 * tol) & (p <= hi + 2.0 * tol), axis=1)
    if ask is not None:
        inside &= ask
    near = np.zeros(len(p), bool)
    if inside.any():
        near[inside] = polyline_distance(p[inside], side.P) <= tol
    return near


def polyline_distance(P, Q) -> np.ndarray:
    """Distance ``(n,)`` of each point ``P (n, 3)`` to the polyline ``Q (k, 3)``, over all its
    segments at once (the arithmetic of :func:`pqcad.subdivision.controls.closest_on_segments`,
    without its KD-tree: a side's few hundred segments)."""
    A = Q[:-1]
    D = Q[1:] - A
    L2 = np.einsum("ij,ij->i", D, D)
    iL2 = np.divide(1.0, L2, out=np.zeros_like(L2), where=L2 > 0)
    W = P[:, None, :] - A[None]
    t = np.clip(np.einsum("tki,tki->tk", W, np.broadcast_to(D, W.shape)) * iL2, 0.0, 1.0)
    R = W - t[..., None] * D
    return np.sqrt(np.einsum("tki,tki->tk", R, R).min(axis=1))


def meeting_boxes(lo, hi) -> np.ndarray:
    """The pairs of boxes that meet (closed boxes), ``(p, 2)`` ints ``i < j`` sorted by ``i``
    then ``j``: a sweep along the axis of the largest spread, each box tested against the
    boxes that start within its extent there.

    Parameters
    ----------
    lo, hi : (n, 3) corners of the boxes
    """
    lo, hi = np.asarray(lo, float).reshape(-1, 3), np.asarray(hi, float).reshape(-1, 3)
    if len(lo) < 2:
        return np.zeros((0, 2), np.int64)
    ax = int(np.argmax(hi.max(axis=0) - lo.min(axis=0)))
    order = np.argsort(lo[:, ax], kind="stable")
    end = np.searchsorted(lo[order, ax], hi[order, ax], side="right")
    out = []
    for r in range(len(order) - 1):
        cand = order[r + 1:end[r]]
        i = order[r]
        c = cand[np.all((lo[cand] <= hi[i]) & (hi[cand] >= lo[i]), axis=1)]
        if len(c):
            out.append(np.column_stack([np.minimum(i, c), np.maximum(i, c)]))
    if not out:
        return np.zeros((0, 2), np.int64)
    P = np.concatenate(out)
    return P[np.lexsort((P[:, 1], P[:, 0]))]


def _beyond_ends(p, near, a, b, tol) -> bool:
    """Whether more than two of the samples ``p`` near the other side lie farther than
    ``4 tol`` from every end of sides ``a`` and ``b`` (two sides meeting at a corner at a
    glancing angle, or one far shorter than the other, share only samples near it)."""
    return int(np.sum(near & _far_from_ends(p, a, b, tol))) > 2


def _far_from_ends(p, a, b, tol) -> np.ndarray:
    """Which of the samples ``p (n, 3)`` lie farther than ``4 tol`` from every end of sides ``a`` and ``b``."""
    ends = np.array([a.P[0], a.P[-1], b.P[0], b.P[-1]])
    return np.linalg.norm(p[:, None, :] - ends[None], axis=2).min(axis=1) > 4.0 * tol


def _t_points(a, b, tol) -> list:
    """The ends of side ``b`` that lie inside side ``a`` (not at its ends): ``(a, coordinate)``."""
    if a.param is None:
        return []
    out = []
    for q in (b.P[0], b.P[-1]):
        if min(np.linalg.norm(q - a.P[0]), np.linalg.norm(q - a.P[-1])) <= tol:
            continue
        _, d, seg, t = closest_on_segments(q[None], a.P[:-1], a.P[1:])
        if d[0] <= tol:
            out.append((a, float(a.param[seg[0]] + t[0] * (a.param[seg[0] + 1] - a.param[seg[0]]))))
    return out


class _UnionFind:
    def __init__(self):
        self.parent = {}

    def find(self, x):
        self.parent.setdefault(x, x)
        while self.parent[x] != x:
            self.parent[x] = self.parent[self.parent[x]]
            x = self.parent[x]
        return x

    def union(self, a, b):
        ra, rb = self.find(a), self.find(b)
        if ra != rb:
            self.parent[max(ra, rb)] = min(ra, rb)


def _chain_lengths(sides, pairs) -> dict:
    """Mean side length of the chain of opposite and joined sides of each ``(face, direction)``
    (None where every side of the chain is collapsed)."""
    uf = _UnionFind()
    for ss in sides:
        for d in (0, 1):
            uf.find((ss[0].face, d))
    for a, b, _ in pairs:
        uf.union((a.face, a.k % 2), (b.face, b.k % 2))
    lengths = {}
    for ss in sides:
        for s in ss:
            if not s.degenerate:
                lengths.setdefault(uf.find((s.face, s.k % 2)), []).append(s.length)
    out = {}
    for ss in sides:
        for d in (0, 1):
            L = lengths.get(uf.find((ss[0].face, d)))
            out[(ss[0].face, d)] = None if L is None else float(np.mean(L))
    return out


def _crude_counts(means, crude_edge: float) -> dict:
    """Crude cells per ``(face, direction)``: each chain's mean length over the crude edge
    (at least one; ``direction`` 0 counts along sides 0 and 2, 1 along sides 1 and 3)."""
    return {k: max(1, int(round((crude_edge if m is None else m) / crude_edge))) for k, m in means.items()}


def panel_counts(means, counts, panel: float, mult: int) -> dict:
    """Panels per ``(face, direction)`` from the chains' mean lengths ``means`` and their crude
    ``counts``: ``mult`` per crude cell, but on a chain shorter than half of that many panels
    (a strip one crude cell across, such as a keel's side) its length over the panel size
    (at least one)."""
    out = {}
    for k, c in counts.items():
        m = panel * mult if means[k] is None else means[k]  # a collapsed chain: as one crude edge
        out[k] = c * mult if c * mult * panel <= 2.0 * m else max(1, int(round(m / panel)))
    return out


def coons_grid(sides, s, t, space: str = "uv") -> np.ndarray:
    """The Coons patch of four sides at the coordinates ``s (a,)`` x ``t (b,)``: ``(a, b, 2 or 3)``.

    Sides in wire order: 0 from corner 0 to 1 (``t = 0``), 1 from 1 to 2 (``s = 1``),
    2 from 2 to 3 (``t = 1``, reversed), 3 from 3 to 0 (``s = 0``, reversed); ``s`` and ``t``
    are arc-length fractions along them.
    """
    s, t = np.asarray(s, float), np.asarray(t, float)
    B, R = sides[0].at(s, space), sides[1].at(t, space)
    T, L = sides[2].at(1.0 - s, space), sides[3].at(1.0 - t, space)
    c0, c1 = sides[0].at(np.array([0.0, 1.0]), space)
    c3, c2 = sides[2].at(np.array([1.0, 0.0]), space)
    return transfinite(B, T, L, R, s, t, (c0, c1, c2, c3))


def _side_nodes(ns: int, nt: int, k: int) -> tuple:
    """Grid indices ``(i, j)`` of the nodes of side ``k`` in wire order."""
    q = np.arange((ns if k % 2 == 0 else nt) + 1)
    if k == 0:
        return q, np.zeros_like(q)
    if k == 1:
        return np.full_like(q, ns), q
    if k == 2:
        return ns - q, np.full_like(q, nt)
    return np.zeros_like(q), nt - q


def _projected_coons(surface, sides, s, t) -> np.ndarray:
    """The Coons patch of the sides in 3D at ``s x t``, its inner nodes projected onto the
    face: ``(u, v)`` of the ``(len(s), len(t))`` nodes (the outer ones as in ``(u, v)``)."""
    uv = coons_grid(sides, s, t)
    X = coons_grid(sides, s, t, space="3d")
    if len(s) > 2 and len(t) > 2:
        inner = X[1:-1, 1:-1].reshape(-1, 3)
        uv[1:-1, 1:-1] = surface.closest_point(inner).uv.reshape(len(s) - 2, len(t) - 2, 2)
    return uv


def _grid_ok(surface, uv) -> bool:
    """No cell of the ``(ns + 1, nt + 1, 2)`` grid folds in ``(u, v)``; every node inside the face."""
    a, b = uv[1:, 1:] - uv[:-1, :-1], uv[:-1, 1:] - uv[1:, :-1]
    area = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    if not (np.all(area > 0) or np.all(area < 0)):
        return False
    inner = uv[1:-1, 1:-1].reshape(-1, 2)  # the side nodes lie on the trim itself
    return not (surface.trimmed and len(inner)) or bool(np.all(surface.contains(inner)))


def _weld(grids, pairs, sides):
    """Global vertex numbers of the face grids' nodes.

    ``grids``: face -> (ns, nt, P (ns+1, nt+1, 3)). Joined side nodes and the nodes of a
    collapsed side are one vertex. Returns ``ids`` face -> (ns+1, nt+1) ints and the
    vertex positions ``V`` (the mean of each vertex's nodes)."""
    uf = _UnionFind()
    for a, b, rev in pairs:
        if a.face not in grids or b.face not in grids:
            continue
        ia, ja = _side_nodes(*grids[a.face][:2], a.k)
        ib, jb = _side_nodes(*grids[b.face][:2], b.k)
        if rev:
            ib, jb = ib[::-1], jb[::-1]
        for p, q, r, s in zip(ia, ja, ib, jb):
            uf.union((a.face, int(p), int(q)), (b.face, int(r), int(s)))
    for f, (ns, nt, _) in grids.items():
        for s in sides[f]:
            if s.degenerate:
                i, j = _side_nodes(ns, nt, s.k)
                for p, q in zip(i[1:], j[1:]):
                    uf.union((f, int(i[0]), int(j[0])), (f, int(p), int(q)))
    roots, ids = {}, {}
    for f, (ns, nt, _) in grids.items():
        ids[f] = np.empty((ns + 1, nt + 1), np.int64)
        for i in range(ns + 1):
            for j in range(nt + 1):
                ids[f][i, j] = roots.setdefault(uf.find((f, i, j)), len(roots))
    V = np.zeros((len(roots), 3))
    cnt = np.zeros(len(roots))
    for f, (_, _, P) in grids.items():
        np.add.at(V, ids[f].ravel(), P.reshape(-1, 3))
        np.add.at(cnt, ids[f].ravel(), 1.0)
    return ids, V / cnt[:, None]


def _grid_faces(idv) -> np.ndarray:
    """The cells of one grid of vertex numbers ``(ns+1, nt+1)``: ``(ns * nt, 4)``."""
    return np.stack([idv[:-1, :-1], idv[1:, :-1], idv[1:, 1:], idv[:-1, 1:]], axis=-1).reshape(-1, 4)


def _collapse(F) -> np.ndarray:
    """Faces without repeated vertices (a pole's cells become triangles), padded with -1;
    cells with fewer than three distinct vertices are dropped."""
    out = []
    for f in F:
        keep = [int(v) for k, v in enumerate(f) if v != f[k - 1]]
        if len(keep) >= 3:
            out.append(keep)
    return pad_faces(out)


def orient_faces(F) -> tuple:
    """Flip faces so that every shared edge is used in opposite directions.

    Breadth-first over the face adjacency from face 0 of each connected part.

    Returns
    -------
    F : (m, k) oriented faces, flipped : (m,) bool
    """
    F = np.array(F)
    m = len(F)
    halves = {}
    for f in range(m):
        loop = [int(v) for v in F[f] if v >= 0]
        for a, b in zip(loop, loop[1:] + loop[:1]):
            halves.setdefault((min(a, b), max(a, b)), []).append((f, a < b))
    flipped = np.zeros(m, bool)
    seen = np.zeros(m, bool)
    nbrs = [[] for _ in range(m)]
    for uses in halves.values():
        if len(uses) == 2:
            (f, da), (g, db) = uses
            nbrs[f].append((g, da == db))
            nbrs[g].append((f, da == db))
    for start in range(m):
        if seen[start]:
            continue
        seen[start] = True
        stack = [start]
        while stack:
            f = stack.pop()
            for g, same in nbrs[f]:
                if not seen[g]:
                    seen[g] = True
                    flipped[g] = flipped[f] ^ same
                    stack.append(g)
    return _reversed(F, np.flatnonzero(flipped)), flipped


def _reversed(F, rows) -> np.ndarray:
    """``F`` with the faces ``rows`` traversed backwards (the -1 padding stays at the end)."""
    out = F.copy()
    for r in rows:
        loop = [int(v) for v in F[r] if v >= 0][::-1]
        out[r, :len(loop)] = loop
    return out


# ----------------------------------------------------------------------------------------
# patches: a face cut along Coons lines where a neighbour's corner meets its side
# ----------------------------------------------------------------------------------------
@dataclass
class Patch:
    """A rectangle ``s x t`` of a face's Coons coordinates (the whole face: ``(0, 1) x (0, 1)``)."""

    face: int  # compound position
    s: tuple
    t: tuple
    outline: list  # the four :class:`Side` of its region (the face, or a region of it)
    region: int = -1  # key of the region in the outlines


def _patches(outlines, cuts) -> dict:
    """Patch id -> :class:`Patch`: each region cut at its sorted ``s`` and ``t`` coordinates."""
    out = {}
    for r, sides in outlines.items():
        cs_, ct = sorted(cuts[r][0]), sorted(cuts[r][1])
        for i in range(len(cs_) - 1):
            for j in range(len(ct) - 1):
                out[len(out)] = Patch(sides[0].face, (cs_[i], cs_[i + 1]), (ct[j], ct[j + 1]), sides, r)
    return out


def _patch_sides(cs, pid, p, n: int = 257, cache: dict | None = None) -> list:
    """The four sides of patch ``pid`` in wire order, sampled at ``n`` uniform coordinates
    (kept in ``cache`` by ``(region, s, t)``: a patch of an earlier round is not sampled again)."""
    key = (p.region, p.s, p.t)
    got = None if cache is None else cache.get(key)
    if got is None:
        got = _patch_samples(cs, p, n, key)
        if cache is not None:
            cache[key] = got
    return [replace(sd, face=pid) for sd in got]


def _patch_samples(cs, p, n: int, key: tuple) -> list:
    """The four sides of patch ``p`` in wire order (:class:`Side`, face -1, keyed ``key + (k,)``,
    their matching probes made)."""
    s0, s1 = p.s
    t0, t1 = p.t
    lin = np.linspace(0.0, 1.0, n)
    runs = [(s0 + (s1 - s0) * lin, np.full(n, t0), 0), (np.full(n, s1), t0 + (t1 - t0) * lin, 1),
            (s1 + (s0 - s1) * lin, np.full(n, t1), 0), (np.full(n, s0), t1 + (t0 - t1) * lin, 1)]
    face = cs.faces[p.face]
    out = []
    for k, (ss, tt, axis) in enumerate(runs):
        uv = _coons_points(p.outline, ss, tt)
        P = face.points(uv)
        length = float(np.linalg.norm(np.diff(P, axis=0), axis=1).sum())
        sd = Side(-1, k, uv, P, length, length <= 1e-7 * face.size, param=ss if axis == 0 else tt, axis=axis,
                  key=key + (k,))
        sd.probe()
        out.append(sd)
    return out


def _coons_points(outline, s, t) -> np.ndarray:
    """Coons ``(u, v)`` at the coordinate pairs ``(s[i], t[i])`` (a run along one coordinate)."""
    if np.ptp(t) == 0:
        return coons_grid(outline, s, t[:1])[:, 0]
    return coons_grid(outline, s[:1], t)[0]


def _add_cuts(cuts, tcuts, patches, eps: float = 1e-6) -> bool:
    """Add the T-junction coordinates to the regions' cuts; whether one is new."""
    new = False
    for side, value in tcuts:
        f = patches[side.face].region
        have = cuts[f][side.axis]
        if eps < value < 1.0 - eps and min(abs(value - c) for c in have) > eps:
            have.add(value)
            new = True
    return new


# ----------------------------------------------------------------------------------------
# the layout
# ----------------------------------------------------------------------------------------
def _grids(cs, patches, counts):
    """Coons grids of the patches at ``counts`` cells; the faces whose grid folds."""
    grids, uvs, bad = {}, {}, []
    for pid, p in patches.items():
        ns, nt = counts[(pid, 0)], counts[(pid, 1)]
        face = cs.faces[p.face]
        s, t = np.linspace(*p.s, ns + 1), np.linspace(*p.t, nt + 1)
        uv = coons_grid(p.outline, s, t)
        if not _grid_ok(face, uv):  # sides curved in (u, v): the 3D patch, projected
            uv = _projected_coons(face, p.outline, s, t)
            if not _grid_ok(face, uv):
                bad.append(p.face)
                continue
        uv = _inside_trim(face, uv)
        grids[pid], uvs[pid] = (ns, nt, face.points(uv.reshape(-1, 2)).reshape(ns + 1, nt + 1, 3)), uv
    return grids, uvs, sorted(set(bad))


def _inside_trim(face, uv) -> np.ndarray:
    """The grid ``uv (a, b, 2)`` with every node that falls outside a trimmed face (a patch's
    side, a Coons line of its region, crossing a curved trim) moved to the face's nearest
    point (on the trim)."""
    if not face.trimmed:
        return uv
    flat = uv.reshape(-1, 2)
    out = np.flatnonzero(~np.asarray(face.contains(flat), bool))
    if len(out):
        flat = flat.copy()
        flat[out] = face.closest_point(face.points(flat[out])).uv
    return flat.reshape(uv.shape)


def _assemble(cs, patches, sides, pairs, grids, uvs):
    """The welded, consistently oriented mesh of the patch grids.

    Returns ``V (n, 3)``, ``F (m, k)``, ``fuv (n, 3)`` face parameters, ``owner (m,)`` the
    face of each mesh face and ``orient`` face -> +1 / -1 (its normal against the mesh's)."""
    ids, V = _weld(grids, pairs, sides)
    fuv = np.zeros((len(V), 3))
    cells, owner = [], []
    for pid in grids:
        fuv[ids[pid].ravel(), 0] = patches[pid].face
        fuv[ids[pid].ravel(), 1:] = uvs[pid].reshape(-1, 2)
        c = _grid_faces(ids[pid])
        cells.append(c)
        owner.append(np.full(len(c), patches[pid].face))
    F = np.concatenate(cells)
    owner = np.concatenate(owner)
    keep = np.array([len(set(c.tolist())) >= 3 for c in F])
    F, owner = _collapse(F[keep]), owner[keep]
    F, _ = orient_faces(F)
    N = face_normals(V, F)
    faces = sorted({p.face for p in patches.values()})
    orient = {}
    for f in faces:
        sel = np.flatnonzero(owner == f)
        pid = next(q for q in grids if patches[q].face == f)
        mid = uvs[pid][uvs[pid].shape[0] // 2, uvs[pid].shape[1] // 2]
        ref = cs.faces[f].normals(mid[None])[0]  # the file's orientation of the face
        orient[f] = 1.0 if np.nansum(N[sel] @ ref) >= 0 else -1.0
    if sum(cs.faces[f].area * orient[f] for f in faces) < 0:  # most of the area as the file orients it
        F, orient = _reversed(F, range(len(F))), {f: -o for f, o in orient.items()}
    return V, F, fuv, owner, orient


def _join_info(cs, patches, a, b, rev, orient, crease_deg) -> dict:
    """A join's faces, sides, length and the largest angle between the (mesh-oriented)
    normals of its two faces along it."""
    fa, fb = patches[a.face].face, patches[b.face].face
    fr = np.linspace(0.0, 1.0, 17)
    na = cs.faces[fa].normals(a.at(fr)) * orient[fa]
    nb = cs.faces[fb].normals(b.at(1.0 - fr if rev else fr)) * orient[fb]
    ang = float(np.degrees(np.nanmax(np.arccos(np.clip(np.sum(na * nb, axis=1), -1.0, 1.0)))))
    return {"faces": [cs.indices[fa], cs.indices[fb]], "sides": [a.k, b.k], "length": a.length,
            "angle_deg": ang, "crease": ang > crease_deg, "polyline": a.at(np.linspace(0.0, 1.0, 1025), "3d")}


#: a face smaller than this many panels (a shaft's stub, a keel's end cap: one sliver panel)
#: is left out where its short sides cut the big faces beside it into strips that fold
MIN_FACE_PANELS = 0.25


def _outlines(cs, panel_size, left, scale: float | None = None, small: bool = False, progress=None) -> dict:
    """Region key -> its four outline sides (:func:`face_regions`; a face of one region is
    keyed by its compound position), for the faces that have them (the others noted in ``left``:
    degenerate, smaller than ``MIN_FACE_PANELS`` panels unless ``small``, or without
    four-sided regions). ``progress(message)`` hears of each face."""
    out = {}
    extra = len(cs.faces)
    for f, s in enumerate(cs.faces):
        if progress:
            progress(f"shell layout: outlines of the faces, {f + 1}/{len(cs.faces)}")
        if s.area < 1e-3 * panel_size ** 2:
            left.append({"face": cs.indices[f], "reason": f"it is degenerate: its area {s.area:.3g} {cs.unit}^2 is "
                                                          f"below a thousandth of a panel"})
            continue
        if not small and s.area < MIN_FACE_PANELS * panel_size ** 2:  # a sliver panel cutting its neighbours
            left.append({"face": cs.indices[f], "reason": f"its area {s.area:.3g} {cs.unit}^2 is below a quarter "
                                                          f"of a panel: give a smaller --panel-size to panel it"})
            continue
        got = face_regions(s, f, scale)
        if isinstance(got, str):
            left.append({"face": cs.indices[f], "reason": got})
            continue
        out[f] = got[0]
        for sides in got[1:]:
            out[extra] = sides
            extra += 1
    return out


#: the cut propagation stops when the regions hold this many grid cells of cuts on average
MAX_PATCHES_PER_REGION = 40


def _conforming_patches(cs, outlines, tol, left, rounds: int = 12, memo: dict | None = None, progress=None):
    """Patches whose sides meet whole: faces cut along Coons lines through every T-junction
    (propagated face to face); while some are still met in part after ``rounds``, the
    smallest of those faces is left out and the rest matched again.

    ``memo`` (``{"sides": {}, "pairs": {}}``, kept by the caller) holds each patch's sampled
    sides and each comparison of two sides: a round, or a try without a face, samples and
    compares only the patches that are new. ``progress(message)`` hears of every round."""
    memo = {"sides": {}, "pairs": {}} if memo is None else memo
    progress = progress or (lambda msg: None)
    while True:
        cuts = {r: ({0.0, 1.0}, {0.0, 1.0}) for r in outlines}
        for r, sides in outlines.items():  # the T-points of a face's own cuts (a slit continued)
            for sd in sides:
                for f in sd.tpoints:
                    cuts[r][sd.k % 2].add(f if sd.k < 2 else 1.0 - f)
        for k in range(rounds):
            patches = _patches(outlines, cuts)
            sides = {pid: _patch_sides(cs, pid, p, cache=memo["sides"]) for pid, p in patches.items()}
            pairs, partial, tcuts = match_sides(list(sides.values()), tol, memo["pairs"])
            progress(f"shell layout: {len(outlines)} region(s), round {k + 1}: {len(patches)} patch(es), "
                     f"{len(pairs)} join(s), {len(partial)} met in part, {len(left)} face(s) left out")
            if not partial or not _add_cuts(cuts, tcuts, patches):
                break
            if sum(len(a) * len(b) for a, b in cuts.values()) > MAX_PATCHES_PER_REGION * len(outlines):
                break  # cut lines that do not close round a cycle of regions: a runaway
        if not partial:
            return patches, sides, pairs
        # the smallest face met in part is left out (a keel's end cap, not the hull face it
        # meets), and the others are matched again without it
        f = min({patches[pid].face for pid in partial}, key=lambda g: cs.faces[g].area)
        left.append({"face": cs.indices[f], "reason": "one of its sides meets another face along part of its "
                                                      "length only (a T-junction that does not resolve)"})
        outlines = {r: o for r, o in outlines.items() if o[0].face != f}
        if not outlines:
            return {}, {}, []


def shell_layout(cs, panel_size: float, levels: int, crease_deg: float = 5.0, tol: float | None = None,
                 progress=None) -> ShellLayout:
    """The structured layout of a :class:`~pqcad.cad.compound.CompoundSurface` (module doc).

    Parameters
    ----------
    cs : CompoundSurface
    panel_size : float: target panel edge (model unit)
    levels : int: subdivision levels (crude edge = panel x 2^levels)
    crease_deg : float: a join whose normals differ by more is a crease
    tol : float, optional: sides closer than this coincide (default the compound's ``tol``)
    progress : callable, optional: ``progress(message)`` hears of each face outlined and each
        matching round (a shell of hundreds of faces takes a while)

    Faces under ``MIN_FACE_PANELS`` panels (a keel's end caps) are laid first; where that
    leaves a bigger face out (their short sides cut it into strips that fold), they are
    left out and listed instead.

    Raises
    ------
    LayoutError
        No face can be laid (none has four sides, or every grid folds).
    """
    tol = cs.tol if tol is None else float(tol)
    small = any(1e-3 * panel_size ** 2 <= s.area < MIN_FACE_PANELS * panel_size ** 2 for s in cs.faces)
    try:
        got = _shell_once(cs, panel_size, levels, crease_deg, tol, small, progress)
    except LayoutError:
        if not small:
            raise
        got = None
    if small and (got is None or any(cs.faces[cs.indices.index(x["face"])].area >= MIN_FACE_PANELS * panel_size ** 2
                                     for x in got.left_out if x["face"] in cs.indices)):
        # a face under a quarter of a panel is one sliver panel; where its short sides cut a
        # big face beside it into strips that fold (a shaft's stubs at 4 m on the OptiWISE
        # stern), the small faces are left out instead
        return _shell_once(cs, panel_size, levels, crease_deg, tol, False, progress)
    return got


def _shell_once(cs, panel_size, levels, crease_deg, tol, small, progress=None) -> ShellLayout:
    """One try of :func:`shell_layout`, faces under a quarter of a panel kept if ``small``."""
    left = list(getattr(cs, "skipped", []))
    edge = crude_edge_length(panel_size, levels)
    outlines = _outlines(cs, panel_size, left, 0.5 * edge, small, progress)
    memo = {"sides": {}, "pairs": {}}  # what a try without a face that folds need not do again
    while True:
        if not outlines:
            raise LayoutError("no face of the shell can be laid out: " +
                              "; ".join(f"face {x['face']}: {x['reason']}" for x in left), final=True)
        patches, sides, pairs = _conforming_patches(cs, outlines, tol, left, memo=memo, progress=progress)
        outlines = {r: o for r, o in outlines.items() if any(p.region == r for p in patches.values())}
        if not patches:
            continue
        means = _chain_lengths(list(sides.values()), pairs)
        counts = _crude_counts(means, edge)
        crude_g, crude_uv, bad = _grids(cs, patches, counts)
        fine_g, fine_uv, bad2 = _grids(cs, patches, panel_counts(means, counts, panel_size, 2 ** int(levels)))
        bad = sorted(set(bad) | set(bad2))
        if not bad:
            break
        for f in bad:
            left.append({"face": cs.indices[f], "reason": "its grid of the four sides folds in (u, v)"})
        outlines = {r: o for r, o in outlines.items() if o[0].face not in bad}
    Vc, Fc, fuv_c, crude_face, _ = _assemble(cs, patches, sides, pairs, crude_g, crude_uv)
    V, F, fuv, owner, orient = _assemble(cs, patches, sides, pairs, fine_g, fine_uv)
    joins = [_join_info(cs, patches, a, b, rev, orient, crease_deg) for a, b, rev in pairs
             if patches[a.face].face != patches[b.face].face]
    used = sorted({p.face for p in patches.values()})
    info = {"layout": "shell", "ran": "shell grid", "levels": int(levels), "crude_edge": edge,
            "faces_used": [cs.indices[f] for f in used], "left_out": left, "patches": len(patches),
            "why": f"a structured grid on each of {len(patches)} four-sided patch(es) of {len(used)} face(s), "
                   f"counts agreed across {len(joins)} join(s)"}
    per_face = {}
    for pid, p in patches.items():
        per_face.setdefault(cs.indices[p.face], []).append([counts[(pid, 0)], counts[(pid, 1)]])
    return ShellLayout(Mesh(Vc, Fc, fuv_c, dict(info)), Mesh(V, F, fuv, dict(info)), owner, joins, left,
                       per_face, orient, crude_face)
