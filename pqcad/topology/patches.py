"""The quad patch layout: singular points, separatrices, integer counts, a grid in every patch.

A single chart cannot turn round a hole or sit an umbilic on an irregular vertex; this layout
can. The steps (each a module of :mod:`pqcad.topology`):

1. the smooth cross field near the principal directions, pulled onto the boundary's tangents,
   and its singular points (:mod:`pqcad.topology.singularities`: valence 3 and 5 vertices);
2. their separatrices traced together into a motorcycle graph, which cuts the face into
   patches bounded by field lines and boundary curves (:mod:`pqcad.topology.separatrices`);
   every patch must have four corners, else the layout is refused (``LayoutError``) and
   ``auto`` keeps its other candidates;
3. the number of crude edges along every edge of that graph from one integer program
   (:func:`pqcad.topology.counts.solve_counts`, scipy's HiGHS ``milp``): opposite sides of
   every patch agree (a side made of several graph edges, at a T-junction, sums them), each
   crude edge within +-30 % of its target;
4. every graph edge sampled once by 3D arc length with its count, so two patches meeting
   there share its vertices (no T-junction, no crack); inside each patch a transfinite
   (Coons) grid in ``(u, v)`` between its four sides, evaluated on the surface.

Returns the crude mesh as every layout does: ``V (n, 3)``, quads ``F (m, 4)``, ``uv (n, 2)``,
and an ``info`` dict (singular points, patches, counts).
"""
from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.linalg import spsolve

from pqcad.errors import InputError
from pqcad.mesh import Mesh
from pqcad.sketch.umbilics import find as find_umbilics
from pqcad.topology import crude_edge_length, separatrices as sp, singularities as sg
from pqcad.topology.coons import transfinite
from pqcad.topology.counts import solve_counts
from pqcad.topology.quadmesh import LayoutError
from pqcad.topology.registry import crude_mesh, Layout, register
from pqcad.topology.sizing import edge_profiles, polyline_length

#: the smoothing length of the field, in crude edges (at least ``1 / MIN_FIELD_SHARE`` of the face)
FIELD_LENGTH = 1.0
#: the smoothing lengths ``auto`` tries (a shorter one keeps more of the umbilics' singular points)
FIELD_LENGTHS = (1.0, 0.5)
MIN_FIELD_SHARE = 40.0


def _sample(surface, uv, n: int, density=None) -> np.ndarray:
    """``(n + 1, 2)`` points of the polyline ``uv (m, 2)`` at equal 3D arc length (or, with
    ``density (m,)`` per unit length, at equal integrals of it), ends kept."""
    P = surface.evaluate(uv, 0)["S"]
    ds = np.linalg.norm(np.diff(P, axis=0), axis=1)
    if density is not None:
        ds = ds * np.maximum(0.5 * (density[1:] + density[:-1]), 1e-300)
    s = np.concatenate([[0.0], np.cumsum(ds)])
    q = np.linspace(0.0, s[-1], n + 1)
    out = np.column_stack([np.interp(q, s, uv[:, 0]), np.interp(q, s, uv[:, 1])])
    out[0], out[-1] = uv[0], uv[-1]
    return out


def _edge_lengths(surface, edges) -> np.ndarray:
    """``(E,)`` the 3D length of every graph edge."""
    return np.array([polyline_length(surface, uv) for _, _, uv in edges])


def _node_starts(edges, walk) -> np.ndarray:
    """``(k,)`` the outline index at which each half-edge of ``walk`` starts."""
    return np.cumsum([0] + [len(edges[e][2]) - 1 for e, _ in walk[:-1]])


def patch_sides(surface, edges, patches, w: float) -> list:
    """The four sides of every patch, each a list of ``(edge, side)`` half-edges.

    A patch's corners are the four of its graph nodes where its outline turns most
    (:func:`pqcad.topology.separatrices.outline_turns` at the scale ``w``): the boundary's
    corners, the singular points, the ends of lines stopping on its sides; a node where a
    line meets a side from the other patch (a T) turns by about nothing and stays on the
    side. The half-edges between two corners are one side.

    Raises
    ------
    LayoutError where a patch has fewer than four nodes (:func:`split_short_patches` first)
    """
    out = []
    for poly, walk in patches:
        if len(walk) < 4:
            raise LayoutError(f"a patch of the separatrix graph has {len(walk)} nodes, fewer than 4")
        turn = sp.outline_turns(surface, poly, w)[0][_node_starts(edges, walk)]
        at = sorted(int(k) for k in np.argsort(-turn, kind="stable")[:4])
        out.append([walk[at[k]:at[k + 1]] if k < 3 else walk[at[3]:] + walk[:at[0]] for k in range(4)])
    return out


def split_short_patches(surface, edges, patches) -> list | None:
    """The graph with the longest edge of every patch of fewer than four nodes cut in two at
    its middle (by 3D arc length), or None when every patch has four nodes or more."""
    short = [walk for _, walk in patches if len(walk) < 4]
    if not short:
        return None
    L = _edge_lengths(surface, edges)
    cut = {max(walk, key=lambda h: L[h[0]])[0] for walk in short}
    nodes = max(max(a, b) for a, b, _ in edges) + 1
    out = []
    for e, (a, b, uv) in enumerate(edges):
        if e not in cut or len(uv) < 3:
            out.append((a, b, uv))
            continue
        P = surface.evaluate(uv, 0)["S"]
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))])
        m = int(np.clip(np.searchsorted(s, 0.5 * s[-1]), 1, len(uv) - 2))
        out += [(a, nodes, uv[:m + 1]), (nodes, b, uv[m:])]
        nodes += 1
    return out


def edge_counts(surface, edges, sides, target):
    """Crude edges per graph edge: one integer program over the patches' opposite sides.
    ``target``: the crude edge's length, one for all or one per graph edge.

    Returns
    -------
    n : (E,) int, counts : :class:`pqcad.topology.counts.Counts`
    """
    lengths = list(_edge_lengths(surface, edges))
    target = [float(x) for x in np.broadcast_to(np.asarray(target, float), (len(edges),))]
    E = len(edges)
    ids, sums, rows = {}, [], []
    for four in sides:
        row = []
        for side in four:
            parts = tuple(e for e, _ in side)
            if len(parts) == 1:
                row.append(parts[0])
                continue
            if parts not in ids:
                ids[parts] = E + len(ids)
                sums.append((ids[parts], list(parts)))
                lengths.append(sum(lengths[e] for e in parts))
                target.append(lengths[-1] / sum(lengths[e] / target[e] for e in parts))
            row.append(ids[parts])
        rows.append(row)
    L = np.array(lengths)
    got = solve_counts(np.array(rows, int), L, np.array(target), sums=sums)
    return got.per_side[:E].astype(int), got


def _side_points(samples, side) -> np.ndarray:
    """A side's points, from its half-edges' shared samples (an edge walked back reversed)."""
    pts = [samples[e] if s == 0 else samples[e][::-1] for e, s in side]
    return np.vstack([pts[0]] + [p[1:] for p in pts[1:]])


def patch_grid(sides_uv) -> np.ndarray:
    """``(a + 1, b + 1, 2)`` the transfinite grid between four sides in ``(u, v)`` (side 0 from
    corner 0 to 1, side 1 from 1 to 2, side 2 from 2 to 3, side 3 from 3 to 0); the sides'
    own points kept exactly."""
    B, R, T, L = sides_uv[0], sides_uv[1], sides_uv[2][::-1], sides_uv[3][::-1]
    a, b = len(B) - 1, len(R) - 1
    s, t = np.linspace(0, 1, a + 1), np.linspace(0, 1, b + 1)
    G = transfinite(B, T, L, R, s, t, np.array([B[0], B[-1], T[-1], T[0]]))
    G[:, 0], G[:, -1], G[0, :], G[-1, :] = B, T, L, R
    return G


def _folds(G) -> bool:
    """Some cell of the grid ``G (a + 1, b + 1, 2)`` has lost its orientation."""
    a, b, c, d = G[:-1, :-1], G[1:, :-1], G[1:, 1:], G[:-1, 1:]
    area = 0.0
    for p, q in ((a, b), (b, c), (c, d), (d, a)):
        area = area + p[..., 0] * q[..., 1] - q[..., 0] * p[..., 1]
    return bool((area <= 0).any())


def harmonic_grid(G) -> np.ndarray:
    """The grid with its boundary kept and every inner node the mean of its four neighbours
    (one sparse solve): a patch whose transfinite grid folds (a side bowing inwards) most
    often unfolds so."""
    a, b = G.shape[0] - 1, G.shape[1] - 1
    if a < 2 or b < 2:
        return G
    idx = -np.ones((a + 1, b + 1), int)
    idx[1:-1, 1:-1] = np.arange((a - 1) * (b - 1)).reshape(a - 1, b - 1)
    rows, cols, vals = [], [], []
    rhs = np.zeros(((a - 1) * (b - 1), 2))
    for i in range(1, a):
        for j in range(1, b):
            r = idx[i, j]
            rows.append(r), cols.append(r), vals.append(4.0)
            for p, q in ((i - 1, j), (i + 1, j), (i, j - 1), (i, j + 1)):
                if idx[p, q] >= 0:
                    rows.append(r), cols.append(idx[p, q]), vals.append(-1.0)
                else:
                    rhs[r] += G[p, q]
    n = (a - 1) * (b - 1)
    X = spsolve(csr_matrix((vals, (rows, cols)), shape=(n, n)).tocsc(), rhs)
    out = G.copy()
    out[1:-1, 1:-1] = np.asarray(X).reshape(a - 1, b - 1, 2)
    return out


def _assemble(surface, grids):
    """Weld the patch grids at their shared points: ``V (n, 3)``, ``F (m, 4)``, ``uv (n, 2)``."""
    key, uv, F = {}, [], []
    for G in grids:
        a, b = G.shape[0] - 1, G.shape[1] - 1
        idx = np.empty((a + 1, b + 1), int)
        for i in range(a + 1):
            for j in range(b + 1):
                k = tuple(np.round(G[i, j], 12))
                if k not in key:
                    key[k] = len(uv)
                    uv.append(G[i, j])
                idx[i, j] = key[k]
        F.append(np.column_stack([idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(),
                                  idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()]))
    uv = np.array(uv)
    return surface.evaluate(uv, 0)["S"], np.vstack(F).astype(np.int64), uv


def _area(P) -> float:
    x, y = P[:, 0], P[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def _check_cover(surface, patches, rel: float = 1e-3):
    """The patches tile the face: their areas in ``(u, v)`` add up to the face's (outer loop
    less the holes), else lines crossed without a node or a region was lost."""
    face = sum(abs(_area(lp)) * (1 if k == 0 else -1) for k, lp in enumerate(surface.uv_loops))
    got = sum(_area(poly) for poly, _ in patches)
    if abs(got - face) > rel * abs(face):
        raise LayoutError(f"the separatrix graph's patches cover {100 * got / face:.4g} % of the face")


def _check_cells(uv, F):
    """Every cell keeps its orientation in ``(u, v)`` (a fold in a patch grid is refused)."""
    P = uv[F]
    x, y = P[..., 0], P[..., 1]
    area = 0.5 * np.sum(x * np.roll(y, -1, axis=1) - np.roll(x, -1, axis=1) * y, axis=1)
    if (area <= 0).any():
        raise LayoutError(f"{int((area <= 0).sum())} patch-grid cells fold in the parameter domain")
    if len(np.unique(F, axis=0)) != len(F) or (np.sort(F, axis=1)[:, 1:] == np.sort(F, axis=1)[:, :-1]).any():
        raise LayoutError("a patch-grid cell is degenerate")


def cancel_pairs(sings, reach: float) -> list:
    """The singular points less the pairs of opposite index (+1/4 and -1/4) within ``reach``
    (3D) of each other, nearest first: such a pair turns the field back within a crude cell,
    and its separatrices would only cut slivers (QuadWild and the field-aligned meshers drop
    them alike).

    Returns
    -------
    list of the singular points kept
    """
    pos = [x for x in sings if x.k > 0]
    neg = [x for x in sings if x.k < 0]
    pairs = sorted((float(np.linalg.norm(a.point - b.point)), i, j) for i, a in enumerate(pos)
                   for j, b in enumerate(neg))
    gone_p, gone_n = set(), set()
    for d, i, j in pairs:
        if d > reach:
            break
        if i in gone_p or j in gone_n or pos[i].k != -neg[j].k:
            continue
        gone_p.add(i)
        gone_n.add(j)
    drop = {id(pos[i]) for i in gone_p} | {id(neg[j]) for j in gone_n}
    return [x for x in sings if id(x) not in drop]


def patch_layout(surface, panel_size: float, levels: int, umbilics=(), field_length: float = FIELD_LENGTH,
                 aniso: bool = False):
    """The quad patch layout of a face for ``panel_size`` after ``levels`` subdivisions.

    Parameters
    ----------
    surface : the face; panel_size, levels : as every layout (crude edge = panel x 2^levels)
    umbilics : step 1's umbilics (objects with ``point``), to say which each singular point
        stands for
    field_length : the field's smoothing length in crude edges
    aniso : crude edges shorter where the surface bends tightly along them, spaced by that
        need (:mod:`pqcad.topology.sizing`); the crude edge is the upper bound

    Returns
    -------
    V (n, 3), F (m, 4), uv (n, 2), info : dict (the singular points, counts of lines, patches
        and graph edges, and ``graph_uv``: every graph edge's ``(k, 2)`` polyline)

    Raises
    ------
    LayoutError where a patch is not four-sided or a patch grid folds
    """
    edge = crude_edge_length(panel_size, levels)
    length = max(field_length * edge, surface.size / MIN_FIELD_SHARE) if edge < surface.size else edge
    g, psi, _ = sg.face_cross_field(surface, min(length, surface.size / 8.0), align=True)
    sings = cancel_pairs(sg.find_singularities(surface, g, psi, umbilics), edge)
    h = 0.25 * min(length, surface.size / 8.0)
    lines = sp.motorcycle_graph(surface, sp.FieldSampler(g, psi), sings, h, 2.0 * surface.size,
                                extra=sp.corner_lines(surface, 2.0 * h))
    w = 2.0 * h
    edges = sp.graph_edges(surface, lines, w)
    patches = sp.patch_cycles(edges, surface)
    for _ in range(8):
        more = split_short_patches(surface, edges, patches)
        if more is None:
            break
        edges = more
        patches = sp.patch_cycles(edges, surface)
    _check_cover(surface, patches)
    sides = patch_sides(surface, edges, patches, w)
    dens = [None] * len(edges)
    target = edge
    if aniso:
        raw = [uv for _, _, uv in edges]
        dens = edge_profiles(surface, edges, sides, panel_size, edge, lambda sd: _side_points(raw, sd))
        L = _edge_lengths(surface, edges)
        target = [Le / max(float(np.sum(np.linalg.norm(np.diff(surface.evaluate(uv, 0)["S"], axis=0), axis=1)
                                        * 0.5 * (d[1:] + d[:-1]))), 1e-300) for Le, (_, _, uv), d in zip(L, edges, dens)]
    n, counts = edge_counts(surface, edges, sides, target)
    samples = [_sample(surface, uv, int(k), d) for (_, _, uv), k, d in zip(edges, n, dens)]
    grids = [patch_grid([_side_points(samples, side) for side in four]) for four in sides]
    grids = [harmonic_grid(G) if _folds(G) else G for G in grids]
    V, F, uv = _assemble(surface, grids)
    _check_cells(uv, F)
    info = {"field_length": field_length, "anisotropic": aniso, "singularities": [x.as_dict() for x in sings], "separatrices": sum(x.valence for x in sings),
            "traced_lines": len(lines),
            "patches": len(patches), "graph_edges": len(edges), "counts_relaxed": bool(counts.relaxed),
            "counts_out_of_band": int(len(counts.out_of_band)),
            "graph_uv": [np.asarray(uv) for _, _, uv in edges]}  # the patches' sides, for lpc.png
    return V, F, uv, info


def patch_crude(surface, panel_size: float, levels: int, umbilics="auto", **_) -> Mesh:
    """``--layout patches``: :func:`patch_layout`, or the grid (saying why) where it is refused."""
    if isinstance(umbilics, str):
        umbilics = find_umbilics(surface)
    try:
        V, F, uv, info = patch_layout(surface, panel_size, levels, umbilics or ())
    except (LayoutError, InputError) as e:
        crude = crude_mesh(surface, panel_size, levels, layout="grid")
        crude.info["why"] = f"patch layout: {e}; " + crude.info.get("why", "")
        return crude
    info.update(ran="patches", levels=levels, why=f"patch layout: {len(info['singularities'])} singular point(s), "
                f"{info['patches']} patches")
    return Mesh(V, F, uv, info)


register(Layout("patches", "four-sided patches between the separatrices of the cross field's singular points "
                "(valence 3 and 5 vertices at umbilics and round holes), counts by integer programming",
                patch_crude, shell=False))
