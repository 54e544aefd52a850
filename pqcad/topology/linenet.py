"""The thesis's LPC layout: vertices at the crossings of an evenly spaced network of max and
min lines of curvature, umbilic holes filled with its templates.
"""
from __future__ import annotations

import math

import numpy as np

from pqcad.errors import InputError
from pqcad.mesh import pad_faces, validate
from pqcad.sketch import lpc as lpc_mod
from pqcad.topology.grids import crude_edge_length


# ----------------------------------------------------------------------------- LPC layout
def _segment_intersections(A, B):
    """Crossings of polyline A with polyline B in the plane (uv).

    Returns
    -------
    list of (i, t, j, s): segment i of A at fraction t crosses segment j of B at s.
    """
    from scipy.spatial import cKDTree

    a0, a1 = A[:-1], A[1:]
    b0, b1 = B[:-1], B[1:]
    if len(a0) == 0 or len(b0) == 0:
        return []
    if np.any(A.max(0) < B.min(0)) or np.any(B.max(0) < A.min(0)):  # bounding boxes apart
        return []
    mb = 0.5 * (b0 + b1)
    rb = 0.5 * np.linalg.norm(b1 - b0, axis=1).max()
    ra = 0.5 * np.linalg.norm(a1 - a0, axis=1)
    tree = cKDTree(mb)
    ma = 0.5 * (a0 + a1)
    cand = tree.query_ball_point(ma, ra + rb + 1e-15)
    ii = np.repeat(np.arange(len(ma)), [len(c) for c in cand])
    if ii.size == 0:
        return []
    jj = np.concatenate([np.asarray(c, int) for c in cand])
    r = a1[ii] - a0[ii]
    d = b1[jj] - b0[jj]
    q = b0[jj] - a0[ii]
    den = r[:, 0] * d[:, 1] - r[:, 1] * d[:, 0]
    ok = np.abs(den) > 1e-300
    t = np.where(ok, (q[:, 0] * d[:, 1] - q[:, 1] * d[:, 0]) / np.where(ok, den, 1), -1)
    u = np.where(ok, (q[:, 0] * r[:, 1] - q[:, 1] * r[:, 0]) / np.where(ok, den, 1), -1)
    hit = ok & (t >= 0) & (t < 1) & (u >= 0) & (u < 1)
    return list(zip(ii[hit], t[hit], jj[hit], u[hit]))


def _faces_of_planar_graph(nodes_uv, edges, leave_dir):
    """Faces of a planar graph embedded in the plane (half-edge walk).

    Parameters
    ----------
    nodes_uv : (N, 2)
    edges : list of (a, b)
    leave_dir : dict (a, b) -> unit 2D direction of the edge as it leaves a

    Returns
    -------
    list of vertex cycles, each counter-clockwise (left of its half-edges)
    """
    out = {}
    for a, b in edges:
        out.setdefault(a, []).append(b)
        out.setdefault(b, []).append(a)
    order = {}
    for a, nbrs in out.items():
        ang = [math.atan2(leave_dir[(a, b)][1], leave_dir[(a, b)][0]) for b in nbrs]
        order[a] = [nbrs[k] for k in np.argsort(ang)]
    pos = {a: {b: k for k, b in enumerate(nb)} for a, nb in order.items()}
    used = set()
    faces = []
    for a, b in [(a, b) for a, b in edges] + [(b, a) for a, b in edges]:
        if (a, b) in used:
            continue
        cycle = []
        h = (a, b)
        while h not in used and len(cycle) <= len(nodes_uv):
            used.add(h)
            cycle.append(h[0])
            x, y = h
            nb = order[y]
            k = pos[y][x]
            h = (y, nb[(k - 1) % len(nb)])  # the next edge clockwise after the way back
        faces.append(cycle)
    return faces


def _split_pinched(cycle) -> list:
    """A face cycle through the same vertex twice (a pinch) as separate simple cycles."""
    c = [v for i, v in enumerate(cycle) if v != cycle[i - 1]] if len(cycle) > 1 else list(cycle)
    seen = {}
    for i, v in enumerate(c):
        if v in seen:
            j = seen[v]
            return _split_pinched(c[j:i]) + _split_pinched(c[i:] + c[:j])
        seen[v] = i
    return [c] if len(c) >= 3 else []


class _LineGraph:
    """Nodes (uv) and edges of the crossing graph of :func:`lpc_layout`, with each edge's
    leaving direction at both ends (for the planar face walk)."""

    def __init__(self, node_uv):
        self.node_uv = node_uv
        self.edges = []
        self.leave = {}

    def add(self, a, b, da, db):
        if a == b or (a, b) in self.leave:
            return
        na, nb = np.linalg.norm(da), np.linalg.norm(db)
        if na == 0 or nb == 0:
            return
        self.edges.append((a, b))
        self.leave[(a, b)] = da / na
        self.leave[(b, a)] = db / nb


def _crossing_nodes(maxl, minl, surface):
    """Crossings of the max and min lines, line ends on the boundary and face corners.

    Returns
    -------
    node_uv : (N, 2), on_line : dict line id -> list of (position along the line, node),
    lines_by_id : dict line id -> line, boundary_nodes : list of node numbers,
    n_corners : number of corners (the last nodes)
    """
    node_uv, on_line = [], {}
    lines_by_id = {("max", i): ln for i, ln in enumerate(maxl)}
    lines_by_id.update({("min", j): ln for j, ln in enumerate(minl)})
    for i, a in enumerate(maxl):
        for j, b in enumerate(minl):
            for si, t, sj, u in _segment_intersections(a.uv, b.uv):
                k = len(node_uv)
                node_uv.append(a.uv[si] + t * (a.uv[si + 1] - a.uv[si]))
                on_line.setdefault(("max", i), []).append((si + t, k))
                on_line.setdefault(("min", j), []).append((sj + u, k))
    boundary_nodes = []
    for lid, ln in lines_by_id.items():
        for end, reason in ((0, ln.stops[0]), (len(ln.uv) - 1, ln.stops[1])):
            if reason != "boundary":
                continue
            k = len(node_uv)
            node_uv.append(ln.uv[end])
            on_line.setdefault(lid, []).append((float(end), k))
            boundary_nodes.append(k)
    cr = surface.corners()
    for c_uv in cr["uv"]:
        boundary_nodes.append(len(node_uv))
        node_uv.append(np.asarray(c_uv, float))
    return np.array(node_uv).reshape(-1, 2), on_line, lines_by_id, boundary_nodes, len(cr["uv"])


def _away(P, k, step_fwd, node):
    """Direction from ``node`` to point ``k`` of polyline ``P``, or to ``step_fwd`` if they coincide."""
    d = P[k] - node
    return d if np.linalg.norm(d) > 1e-12 else P[step_fwd] - node


def _line_edges(g: _LineGraph, on_line, lines_by_id):
    """Edges along each line between consecutive nodes on it."""
    node_uv = g.node_uv
    for lid, lst in on_line.items():
        ln = lines_by_id[lid]
        lst = sorted(lst)
        n = len(ln.uv)
        pairs = list(zip(lst[:-1], lst[1:]))
        if ln.closed and len(lst) > 2:  # a closed line also joins its last crossing to its first
            pairs.append((lst[-1], (lst[0][0] + n - 1, lst[0][1])))
        for (p0, n0), (p1, n1) in pairs:
            if p1 - p0 < 1e-9:
                continue
            i0 = min(int(math.floor(p0)), n - 2)
            if p1 > n - 1:  # wrapped around a closed line
                j = int(math.floor(p1 - (n - 1)))
                db = ln.uv[j] - node_uv[n1] if np.linalg.norm(ln.uv[j] - node_uv[n1]) > 1e-12 \
                    else ln.uv[-2] - node_uv[n1]
                g.add(n0, n1, ln.uv[i0 + 1] - node_uv[n0], db)
                continue
            i1 = min(int(math.ceil(p1)) - 1, n - 2)
            g.add(n0, n1, _away(ln.uv, i0 + 1, min(i0 + 2, n - 1), node_uv[n0]),
                  _away(ln.uv, i1, max(i1 - 1, 0), node_uv[n1]))


def _loop_members(loop, node_uv, near3d):
    """Nodes on one boundary loop (snapped onto it), sorted by position along it."""
    closed = np.vstack([loop, loop[:1]])
    seg = closed[1:] - closed[:-1]
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(seg, axis=1))])
    members = []
    tol = 1e-6 * (np.ptp(loop[:, 0]) + np.ptp(loop[:, 1]))
    for k in range(len(node_uv)):
        p = node_uv[k]
        w = p - closed[:-1]
        t = np.clip(np.einsum("ij,ij->i", w, seg) / np.maximum(np.einsum("ij,ij->i", seg, seg), 1e-300), 0, 1)
        foot = closed[:-1] + t[:, None] * seg
        d = np.linalg.norm(foot - p, axis=1)
        m = int(np.argmin(d))
        if d[m] < tol or near3d[k]:
            node_uv[k] = foot[m]
            members.append((cum[m] + t[m] * np.linalg.norm(seg[m]), k, m))
    members.sort()
    return closed, members


def _boundary_edges(g: _LineGraph, surface, btree, edge):
    """Edges between consecutive boundary nodes on each trim loop.

    Every node on the loop counts: line ends, corners, and crossings of a line that runs
    along the boundary; a crossing within 5 % of a crude edge of the boundary (a line that
    touches it) is snapped onto it, as it would otherwise leave a sliver.
    """
    node_uv = g.node_uv
    for loop in surface.uv_loops:
        near3d = btree.query(surface.points(node_uv))[0] < 0.05 * edge
        closed, members = _loop_members(loop, node_uv, near3d)
        for q in range(len(members)):
            s0, n0, m0 = members[q]
            s1, n1, m1 = members[(q + 1) % len(members)]
            if len(members) < 2 or n0 == n1:
                continue
            da = closed[m0 + 1] - node_uv[n0]
            if np.linalg.norm(da) < 1e-12:
                da = closed[(m0 + 2) % len(closed)] - node_uv[n0]
            db = closed[m1] - node_uv[n1]
            if np.linalg.norm(db) < 1e-12:
                db = closed[m1 - 1] - node_uv[n1]
            g.add(n0, n1, da, db)


def _merge_short_edges(g: _LineGraph, P3, rank, limit):
    """Merge nodes joined by edges shorter than ``limit`` (3D): they would make slivers.

    Higher ``rank`` wins (corners 2, boundary nodes 1); directions of the edges of merged
    nodes become the straight uv chords.
    """
    parent = np.arange(len(g.node_uv))

    def root(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for a, b in g.edges:
        if np.linalg.norm(P3[a] - P3[b]) < limit:
            ra, rb = root(a), root(b)
            if ra != rb:
                if rank[rb] > rank[ra]:
                    ra, rb = rb, ra
                parent[rb] = ra
    rep = np.array([root(i) for i in range(len(g.node_uv))])
    if np.all(rep == np.arange(len(g.node_uv))):
        return
    merged, edges, leave = set(), [], {}
    for a, b in g.edges:
        ra, rb = int(rep[a]), int(rep[b])
        if ra == rb or (ra, rb) in merged or (rb, ra) in merged:
            continue
        merged.add((ra, rb))
        d = g.node_uv[rb] - g.node_uv[ra]
        if np.linalg.norm(d) == 0:
            continue
        edges.append((ra, rb))
        straight = (rep[a] != a) or (rep[b] != b)
        leave[(ra, rb)] = g.leave[(a, b)] if not straight else d / np.linalg.norm(d)
        leave[(rb, ra)] = g.leave[(b, a)] if not straight else -d / np.linalg.norm(d)
    g.edges, g.leave = edges, leave


def _drop_dangling(edges, n):
    """Edges left once every edge with an end of degree 1 is removed (repeatedly)."""
    while True:
        deg = np.zeros(n, int)
        for a, b in edges:
            deg[a] += 1
            deg[b] += 1
        keep = [(a, b) for a, b in edges if deg[a] > 1 and deg[b] > 1]
        if len(keep) == len(edges):
            return edges
        edges = keep


def _inner_faces(surface, g: _LineGraph):
    """The bounded faces of the graph (ccw, no outer face, none spanning a hole)."""
    faces = [c for f in _faces_of_planar_graph(g.node_uv, g.edges, g.leave) for c in _split_pinched(f)]
    kept = []
    for cyc in faces:
        P = g.node_uv[cyc]
        area = 0.5 * np.sum(P[:, 0] * np.roll(P[:, 1], -1) - np.roll(P[:, 0], -1) * P[:, 1])
        if area <= 0 or len(cyc) < 3:
            continue  # the outer face, or degenerate
        if not surface.contains(P.mean(axis=0, keepdims=True))[0] and len(cyc) > 4:
            continue  # a face spanning a hole of the trimmed face
        kept.append(list(cyc))
    return kept


def _umbilic_fans(faces, node_uv, umb_uv):
    """A cell (>= 5 sides) holding an umbilic gets it as centre vertex joined to every second
    corner (quads around a vertex of the umbilic's valence: the generic form of the thesis's
    umbilic templates; odd rings close with one triangle). Other large cells stay n-gons.

    Returns
    -------
    faces (list of vertex lists), node_uv with the centre vertices appended
    """
    from matplotlib.path import Path as MplPath

    extra, out = [], []
    for cyc in faces:
        inside = []
        if umb_uv is not None and len(cyc) >= 5:
            inside = [uu for uu in umb_uv if MplPath(node_uv[cyc]).contains_point(uu)]
        if not inside:
            out.append(cyc)
            continue
        k = len(cyc)
        c = len(node_uv) + len(extra)
        extra.append(np.asarray(inside[0], float))
        out.extend([c, cyc[2 * q], cyc[2 * q + 1], cyc[(2 * q + 2) % k]] for q in range(k // 2))
        if k % 2:
            out.append([c, cyc[-1], cyc[0]])
    return out, (np.vstack([node_uv, np.array(extra)]) if extra else node_uv)


def _compact_mesh(surface, faces, node_uv):
    """V, F (padded, ccw about the face normal), uv of the used nodes only."""
    used = np.unique(np.concatenate([np.asarray(f) for f in faces]))
    remap = -np.ones(len(node_uv), int)
    remap[used] = np.arange(len(used))
    F = pad_faces([[int(remap[v]) for v in f] for f in faces])
    uv = node_uv[used]
    if surface.sign < 0:
        F = np.array([list(r[r >= 0][::-1]) + [-1] * int((r < 0).sum()) for r in F])
    V = surface.points(uv)
    validate(V, F)
    return V, F, uv


def lpc_layout(surface, panel_size: float, levels: int, umbilics=None, step=None, separation: float = 0.5,
               short_edge: float = 0.3, lines=None):
    """A crude mesh whose edges follow the lines of curvature.

    An evenly spaced network of max and min lines (spacing = the crude edge length,
    :func:`pqcad.sketch.lpc.network`) is intersected; the crossings are the crude vertices, the
    pieces of lines between them the edges, and the line ends on the face boundary plus the
    boundary corners close the mesh along the boundary curve (boundary-conforming). Lines
    that end inside the face (at an umbilic, or by the spacing rule) leave larger cells:
    those become n-gons (valence-n irregular vertices after subdivision), the generic form
    of the thesis's umbilic templates (4.3.3-4.3.5); an umbilic inside such a cell is
    added as its centre vertex, joined to every second vertex of the cell (quads around a
    vertex of the umbilic's valence).

    Crossings joined by an edge shorter than ``short_edge`` crude edges are merged (corners
    and boundary nodes keep their place) so that no sliver faces appear.

    Returns
    -------
    V : (n, 3), F : (m, k) padded with -1, uv : (n, 2)
    """
    from scipy.spatial import cKDTree


    edge = crude_edge_length(panel_size, levels)
    step = step if step is not None else min(lpc_mod.default_step(surface), edge / 8.0)
    umb_uv = None if not umbilics else np.array([u.uv for u in umbilics]).reshape(-1, 2)
    if lines is None:  # or reuse a network traced with spacing = the crude edge (the LPC sketch)
        lines = lpc_mod.network(surface, edge, step, int(math.ceil(2.0 * surface.size / step)),
                                umbilics_uv=umb_uv, separation=separation)
    # a line running along the face boundary (an iso-line boundary can be a curvature line)
    # would only make slivers against it: the boundary itself plays that line's part
    btree = cKDTree(np.concatenate(surface.boundary_loops))
    lines = [ln for ln in lines if np.median(btree.query(ln.points)[0]) > 0.25 * edge]
    maxl = [ln for ln in lines if ln.family == "max"]
    minl = [ln for ln in lines if ln.family == "min"]
    if not maxl or not minl:
        raise InputError("the curvature network is empty: lower the panel size or the levels")
    node_uv, on_line, lines_by_id, boundary_nodes, n_corners = _crossing_nodes(maxl, minl, surface)
    if len(node_uv) < 4:
        raise InputError("too few crossings of curvature lines for a crude mesh: lower the panel size")
    g = _LineGraph(node_uv)
    _line_edges(g, on_line, lines_by_id)
    _boundary_edges(g, surface, btree, edge)
    rank = np.zeros(len(node_uv), int)
    rank[boundary_nodes] = 1
    rank[len(node_uv) - n_corners:] = 2  # the corners were appended last
    _merge_short_edges(g, surface.points(node_uv), rank, short_edge * edge)
    g.edges = _drop_dangling(g.edges, len(node_uv))
    faces, node_uv = _umbilic_fans(_inner_faces(surface, g), g.node_uv, umb_uv)
    return _compact_mesh(surface, faces, node_uv)
