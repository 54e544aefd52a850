"""The crude mesh around a star umbilic: six sector patches along its separatrices.

At a star (index -1/2) three lines of curvature of each family end at the umbilic; they
alternate around it about 60 deg apart (thesis 4.3.4, "crude star"). Traced outward to the
face boundary, these six *separatrices* cut an untrimmed face into six sectors, each
bounded by a line of one family, a line of the other and an arc of the boundary: a
four-sided patch with corners at the umbilic, at the two separatrix ends and at one more
boundary point (the face's corner when the arc holds one, else the point that splits the
arc in the ratio of the counts). Each patch gets a structured grid whose lines run from
separatrix to opposite side, so that the division count of a separatrix is shared by the
two sectors on either side of it (no T-junction), the nodes on it are one vertex set, and
the umbilic is one vertex of valence 6 (cross-field index ``(4 - 6) / 4 = -1/2``).

Inside a patch the nodes start as the transfinite (Coons) interpolation of its four sides
in (u, v) and are then relaxed (:func:`relax_along_field`, a re-linearised least squares):
each edge is asked to follow the principal direction of its family, each cell to have
conjugate mean edges (``II(a, b) = 0``: the condition for a planar quad, which lets the
cells shear where the boundary cuts the curvature lines), the node rows to stay even; the
boundary nodes slide along their side. Where that makes a sliver, the result is blended
back towards the field-aligned one and the transfinite one (:func:`_relaxed`). Where a
sector's fourth corner lies on a straight side (both separatrices end on that side) its
cell is a triangle, not a quad with a 180 deg corner (which Catmull-Clark keeps degenerate).

Entry: :func:`star_layout`.
"""
from __future__ import annotations

from dataclasses import dataclass
import itertools

import numpy as np

from pqcad.sketch.lpc import trace
from pqcad.sketch.umbilics import find
from pqcad.topology import crude_edge_length, has_collapsed_edge
from pqcad.topology.coons import transfinite
from pqcad.topology.quadmesh import _simple, LayoutError


@dataclass
class Separatrix:
    """A curvature line from the umbilic to the boundary: ``uv (k, 2)``, ``P (k, 3)``,
    ``family`` (0 max, 1 min), ``angle`` (its start direction in uv, radians), ``sigma``
    (the position of its end on the boundary loop, :func:`_boundary_sigma`)."""

    uv: np.ndarray
    P: np.ndarray
    family: int
    angle: float
    sigma: float = 0.0

    @property
    def length(self) -> float:
        return float(np.linalg.norm(np.diff(self.P, axis=0), axis=1).sum())


def interior_star(surface, umbilics, clearance: float):
    """The face's single isolated star umbilic at least ``clearance`` (3D) from the boundary.

    Returns
    -------
    Umbilic

    Raises
    ------
    LayoutError (final) when the face has no umbilic, more than one, or its star is near the
    boundary: the star sectors are the layout of one interior star.
    """
    stars = [u for u in umbilics if u.kind == "star"]
    if len(umbilics) != 1 or len(stars) != 1:
        raise LayoutError(f"the star sectors need one isolated star umbilic (the face has {len(umbilics)} "
                          f"umbilic(s), {len(stars)} star(s))", final=True)
    u = stars[0]
    loop = _boundary_loop(surface)
    d = float(np.linalg.norm(loop[1] - np.asarray(u.point)[None, :], axis=1).min())
    if d < clearance:
        raise LayoutError(f"the star umbilic is {d:.3g} from the boundary (less than {clearance:.3g})", final=True)
    return u


# ----------------------------------------------------------------------------- boundary
def _boundary_loop(surface, per_side: int = 400):
    """The parameter rectangle's boundary, counter-clockwise in (u, v), densely sampled.

    Returns
    -------
    sigma : (4 per_side + 1,) loop parameter, side ``k`` on ``[k, k + 1]`` (corners at integers)
    P : (4 per_side + 1, 3) points, uv : (4 per_side + 1, 2), cum : (..,) 3D arclength
    """
    t = np.linspace(0.0, 4.0, 4 * per_side + 1)
    uv = _sigma_uv(surface, t)
    P = surface.points(uv)
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))])
    return t, P, uv, cum


def _sigma_uv(surface, sigma):
    """Parameters of loop positions ``sigma (n,)`` (mod 4) on the rectangle's boundary."""
    u0, u1, v0, v1 = surface.bounds
    sigma = np.mod(np.asarray(sigma, float), 4.0)
    sigma = np.where(np.isclose(sigma, 4.0), 0.0, sigma)
    k = np.minimum(np.floor(sigma).astype(int), 3)
    f = sigma - k
    u = np.choose(k, [u0 + f * (u1 - u0), np.full_like(f, u1), u1 - f * (u1 - u0), np.full_like(f, u0)])
    v = np.choose(k, [np.full_like(f, v0), v0 + f * (v1 - v0), np.full_like(f, v1), v1 - f * (v1 - v0)])
    return np.column_stack([u, v])


def _boundary_sigma(surface, uv):
    """Loop position of a boundary point ``uv (2,)`` (the nearest side)."""
    u0, u1, v0, v1 = surface.bounds
    fu, fv = (uv[0] - u0) / (u1 - u0), (uv[1] - v0) / (v1 - v0)
    d = [abs(fv), abs(1 - fu), abs(1 - fv), abs(fu)]
    k = int(np.argmin(d))
    f = [fu, fv, 1 - fu, 1 - fv][k]
    return k + float(np.clip(f, 0.0, 1.0))


class _Arc:
    """The boundary from loop position ``a`` counter-clockwise to ``b``, by 3D arclength."""

    def __init__(self, surface, loop, a, b):
        t, _, _, cum = loop
        self.surface = surface
        if b <= a:
            b += 4.0
        self.a, self.b = a, b
        per = cum[-1]
        s_of = lambda x: np.interp(np.mod(x, 4.0), t, cum) + per * np.floor(x / 4.0)  # noqa: E731
        self._s_of = s_of
        self.s0, self.s1 = float(s_of(a)), float(s_of(b))
        self.t, self.cum, self.per = t, cum, per
        self.corners = [float(c) for c in range(int(np.floor(a)) + 1, int(np.ceil(b))) if a + 1e-9 < c < b - 1e-9]

    def length(self, a=None, b=None) -> float:
        a = self.a if a is None else a
        b = self.b if b is None else b
        return float(self._s_of(b) - self._s_of(a))

    def sigma_at(self, s):
        """Loop positions at 3D arclengths ``s`` from the loop origin (unwrapped)."""
        s = np.asarray(s, float)
        k = np.floor(s / self.per)
        return np.interp(s - k * self.per, self.cum, self.t) + 4.0 * k

    def nodes(self, a, b, n):
        """``n + 1`` loop positions from ``a`` to ``b`` evenly spaced in 3D arclength."""
        return self.sigma_at(np.linspace(self._s_of(a), self._s_of(b), n + 1))


# ----------------------------------------------------------------------------- separatrices
def separatrix_directions(surface, uv0, radius: float, n: int = 1440):
    """Where a principal direction is radial on a small loop around the umbilic ``uv0``.

    Returns
    -------
    list of (uv (2,) the loop point, family 0 (``d1`` radial) or 1 (``d2`` radial), angle
    in uv), counter-clockwise in (u, v)
    """
    d = surface.evaluate(np.asarray(uv0, float)[None, :], 1)
    Su, Sv = d["Su"][0], d["Sv"][0]
    J = np.column_stack([Su, Sv])
    f1 = Su / np.linalg.norm(Su)
    nrm = np.cross(Su, Sv)
    nrm /= np.linalg.norm(nrm)
    f2 = np.cross(nrm, f1)
    phi = 0.1234567 + np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    W = radius * (np.cos(phi)[:, None] * f1 + np.sin(phi)[:, None] * f2)
    duv = np.linalg.lstsq(J, W.T, rcond=None)[0].T
    luv = uv0[None, :] + duv
    c = surface.curvature(luv)
    D = surface.points(luv) - surface.points(uv0[None, :])[0]
    psi = np.arctan2(D @ f2, D @ f1)
    theta = np.arctan2(c.d1 @ f2, c.d1 @ f1)
    g = np.sin(2 * (theta - psi))
    h = np.cos(2 * (theta - psi))
    out = []
    for i in range(n):
        j = (i + 1) % n
        if g[i] == 0 or g[i] * g[j] < 0:
            w = g[i] / (g[i] - g[j]) if g[i] != g[j] else 0.0
            if abs(h[i]) < 0.5:  # a jump of the angle, not a crossing
                continue
            p = luv[i] + w * (luv[j] - luv[i])
            fam = 0 if h[i] + w * (h[j] - h[i]) > 0 else 1
            out.append((p, fam, float(np.arctan2(*(p - uv0)[::-1]))))
    out.sort(key=lambda r: r[2])
    return out


def trace_separatrices(surface, uv0, step: float):
    """The six separatrices of the star at ``uv0``, traced to the boundary, counter-clockwise.

    Returns
    -------
    list of :class:`Separatrix`

    Raises
    ------
    LayoutError if there are not six, alternating in family, or one does not reach the boundary.
    """
    uv0 = np.asarray(uv0, float)
    starts = separatrix_directions(surface, uv0, 0.5 * step)
    if len(starts) != 6 or any(starts[k][1] == starts[(k + 1) % 6][1] for k in range(6)):
        raise LayoutError(f"the star's separatrices were not found ({len(starts)} radial directions)", final=True)
    seeds = np.array([p for p, _, _ in starts])
    fams = np.array([f for _, f, _ in starts])
    c, _, _ = surface.principal_uv(seeds)
    D = surface.points(seeds) - surface.points(uv0[None, :])[0]
    dirs = np.where((fams == 0)[:, None], c.d1, c.d2)
    signs = np.sign(np.einsum("ij,ij->i", dirs, D))
    steps = int(np.ceil(6 * surface.size / step))
    br = trace(surface, seeds, fams, signs, step, steps)
    out = []
    for (p, f, a), b in zip(starts, br):
        if b["stop"] != "boundary":
            raise LayoutError(f"a separatrix of the star stops at {b['stop']!r}, not on the boundary", final=True)
        uv = np.vstack([uv0[None, :], b["uv"]])
        sigma = _boundary_sigma(surface, uv[-1])
        uv[-1] = _sigma_uv(surface, [sigma])[0]  # exactly on the boundary
        sep = Separatrix(uv, surface.points(uv), int(f), a, sigma)
        out.append(sep)
    return out


def _polyline_nodes(P, uv, n):
    """``n + 1`` parameters evenly spaced in 3D arclength along the polyline ``P``/``uv``."""
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))])
    s = np.linspace(0.0, cum[-1], n + 1)
    return np.column_stack([np.interp(s, cum, uv[:, 0]), np.interp(s, cum, uv[:, 1])])


# ----------------------------------------------------------------------------- counts
def _sector_split(arc: _Arc, n_first: int, n_second: int):
    """The fourth corner ``X`` of a sector on its arc: the face corner it holds, else the point
    splitting the arc ``n_first : n_second``. Raises LayoutError on two corners."""
    if len(arc.corners) > 1:
        raise LayoutError("a star sector holds two corners of the face", final=True)
    if arc.corners:
        return arc.corners[0]
    s = arc.s0 + (arc.s1 - arc.s0) * n_first / (n_first + n_second)
    return float(arc.sigma_at(s))


def choose_counts(seps, arcs, edge: float):
    """Division counts of the six separatrices (shared by the sectors on either side).

    Sector ``k`` (between separatrices ``k`` and ``k + 1``) has the sides ``sep k``
    (``n_k`` cells), ``sep k+1`` (``n_{k+1}``) and on its arc ``E_k -> X_k`` (``n_{k+1}``)
    and ``X_k -> E_{k+1}`` (``n_k``). The counts keep the separatrices' cells within a factor 1.5
    (+50 %, -33 %) of ``edge`` where they can, then minimise the largest ``|log(cell / edge)|`` over all
    those sides, then the sum of squares, over ``floor(L / edge) - 1 .. + 2``.

    Returns
    -------
    counts : list of 6 ints, spread : (min, max) side cell over ``edge``
    """
    L = [s.length for s in seps]
    opts = [sorted({max(1, int(np.floor(x / edge)) + d) for d in (-1, 0, 1, 2)}) for x in L]
    best = None
    for n in itertools.product(*opts):
        r = [L[k] / (n[k] * edge) for k in range(6)]
        for k in range(6):
            arc, a, b = arcs[k], n[(k + 1) % 6], n[k]
            if arc.corners:
                c = arc.corners[0]
                r += [arc.length(arc.a, c) / (a * edge), arc.length(c, arc.b) / (b * edge)]
            else:
                r += [arc.length() / ((a + b) * edge)] * 2
        lg = np.abs(np.log(r))
        # the separatrices first (their cells run across the face): within +50 % / -33 % if they can be
        over = max(0.0, float(lg[:6].max()) - np.log(1.5))
        key = (round(over, 9), round(float(lg.max()), 9), round(float(np.sum(lg ** 2)), 9))
        if best is None or key < best[0]:
            best = (key, list(n), (float(min(r)), float(max(r))))
    return best[1], best[2]


# ----------------------------------------------------------------------------- patches
def coons(B, T, L, R):
    """Discrete transfinite (Coons) interpolation of four node rows in (u, v).

    Parameters
    ----------
    B, T : (n + 1, 2) the sides ``j = 0`` and ``j = m``; L, R : (m + 1, 2) the sides ``i = 0``
    and ``i = n`` (corners shared)

    Returns
    -------
    (n + 1, m + 1, 2)
    """
    a, b = np.linspace(0.0, 1.0, len(B)), np.linspace(0.0, 1.0, len(L))
    X = transfinite(B, T, L, R, a, b, (B[0], B[-1], T[-1], T[0]))
    X[:, 0], X[:, -1], X[0, :], X[-1, :] = B, T, L, R
    return X


@dataclass
class Sector:
    """One patch: ``ids (n + 1, m + 1)`` global node numbers, ``uv (n + 1, m + 1, 2)``;
    ``i`` runs along separatrix ``k`` (``j = 0``), ``j`` along separatrix ``k + 1`` (``i = 0``)."""

    ids: np.ndarray
    uv: np.ndarray
    flat: bool = False  # the fourth corner is not a corner of the face: its cell is a triangle


def _sectors(surface, seps, counts, loop):
    """Node numbers and sides of the six sector patches (interiors by :func:`coons`).

    Returns
    -------
    sectors : list of :class:`Sector`, n_nodes : int
    """
    arcs = [_Arc(surface, loop, seps[k].sigma, seps[(k + 1) % 6].sigma) for k in range(6)]
    nxt = 1
    sep_ids, sep_uv = [], []
    for s, n in zip(seps, counts):
        sep_uv.append(_polyline_nodes(s.P, s.uv, n))
        sep_ids.append(np.concatenate([[0], np.arange(nxt, nxt + n)]))
        nxt += n
    out = []
    for k in range(6):
        k1 = (k + 1) % 6
        n, m = counts[k], counts[k1]
        arc = arcs[k]
        X = _sector_split(arc, m, n)
        sig = np.concatenate([arc.nodes(arc.a, X, m), arc.nodes(X, arc.b, n)[1:]])
        auv = _sigma_uv(surface, sig)
        aid = np.concatenate([[sep_ids[k][-1]], np.arange(nxt, nxt + n + m - 1), [sep_ids[k1][-1]]])
        nxt += n + m - 1
        ids = -np.ones((n + 1, m + 1), int)
        ids[:, 0], ids[0, :] = sep_ids[k], sep_ids[k1]
        ids[n, :], ids[:, m] = aid[:m + 1], aid[m:][::-1]
        inner = (n - 1) * (m - 1)
        ids[1:n, 1:m] = np.arange(nxt, nxt + inner).reshape(n - 1, m - 1) if inner > 0 else ids[1:n, 1:m]
        nxt += max(inner, 0)
        uv = coons(sep_uv[k], auv[m:][::-1], sep_uv[k1], auv[:m + 1])
        out.append(Sector(ids, uv, not arc.corners))
    return out, nxt


def _assemble(sectors, n_nodes, sign):
    """One mesh of the sector grids: ``uv (n_nodes, 2)`` and cells ``F (m, 4)``
    counter-clockwise in (u, v) (reversed for ``sign < 0``). A flat sector's fourth corner
    ``X`` (a 180 deg corner on a side of the face, where Catmull-Clark would keep a
    degenerate quad) is left out: its cell is the triangle of the other three nodes
    (padded with -1), ``X`` an unused node (:func:`_compact` drops it)."""
    uv = np.full((n_nodes, 2), np.nan)
    F = []
    for sc in sectors:
        uv[sc.ids.ravel()] = sc.uv.reshape(-1, 2)
        I = sc.ids
        Q = np.stack([I[:-1, :-1], I[1:, :-1], I[1:, 1:], I[:-1, 1:]], axis=-1).reshape(-1, 4)
        if sc.flat:
            Q[-1] = (I[-2, -2], I[-1, -2], I[-2, -1], -1)
        F.append(Q)
    F = np.concatenate(F)
    if sign < 0:
        tri = F[:, 3] < 0
        F[~tri] = F[~tri, ::-1]
        F[tri, :3] = F[tri, 2::-1]
    return uv, F


def _compact(uv, F):
    """Drop the unused nodes: ``uv (n', 2)``, ``F`` renumbered (-1 kept)."""
    used = np.zeros(len(uv), bool)
    used[F[F >= 0]] = True
    new = -np.ones(len(uv) + 1, int)
    new[:-1][used] = np.arange(int(used.sum()))
    return uv[used], np.where(F >= 0, new[F], -1)


def _cells_report(V, uv, F, L):
    """Smallest 3D corner angle (deg), shortest edge over ``L`` and whether every cell of
    ``F`` (quads and triangles padded with -1) is a simple polygon in (u, v)."""
    angle, short, simple = 180.0, np.inf, True
    for f in F:
        f = f[f >= 0]
        P = V[f]
        e = np.roll(P, -1, axis=0) - P
        ln = np.linalg.norm(e, axis=1)
        c = np.einsum("ij,ij->i", -np.roll(e, 1, axis=0), e) / np.maximum(np.roll(ln, 1) * ln, 1e-300)
        angle = min(angle, float(np.degrees(np.arccos(np.clip(c, -1, 1))).min()))
        short = min(short, float(ln.min() / L))
        simple = simple and _simple(uv[f])
    return angle, short, simple


def star_layout(surface, panel_size: float, levels: int, umbilics=None, relax=None):
    """The crude star: six sector patches around the face's interior star umbilic.

    Parameters
    ----------
    surface : Surface (untrimmed, no collapsed edge)
    panel_size, levels : the crude edge is ``panel_size * 2**levels``
    umbilics : the face's isolated umbilics (:func:`pqcad.sketch.umbilics.find`), found if None

    Returns
    -------
    V : (n, 3), F : (m, 4) quads counter-clockwise in (u, v) for ``sign > 0`` (a triangle,
    padded with -1, at each flat sector corner), uv : (n, 2), info dict (``umbilic_uv``,
    ``umbilic_vertex`` (0), ``separatrix_counts``, ``side_cells`` (min, max) of a patch
    side's cell over the crude edge, ``smallest_angle_deg``, ``shortest_edge``)

    Raises
    ------
    LayoutError where the face has no single interior star or the cells are not valid.
    """
    if surface.trimmed or has_collapsed_edge(surface):
        raise LayoutError("the star sectors need an untrimmed four-sided face", final=True)
    edge = crude_edge_length(panel_size, levels)
    if umbilics is None:
        umbilics = find(surface)
    u = interior_star(surface, umbilics, 1.5 * edge)
    seps = trace_separatrices(surface, np.asarray(u.uv, float), edge / 16.0)
    loop = _boundary_loop(surface)
    arcs = [_Arc(surface, loop, seps[k].sigma, seps[(k + 1) % 6].sigma) for k in range(6)]
    for a in arcs:
        if len(a.corners) > 1:
            raise LayoutError("a star sector holds two corners of the face", final=True)
    counts, spread = choose_counts(seps, arcs, edge)
    sectors, n_nodes = _sectors(surface, seps, counts, loop)
    uv0, F = _assemble(sectors, n_nodes, surface.sign)
    uv = uv0 if relax is False else _relaxed(surface, sectors, seps, n_nodes, uv0, F, edge, relax or {})
    if not np.isfinite(uv).all():
        raise LayoutError("a node of the star sectors was not placed")
    uv, F = _compact(uv, F)
    V = surface.points(uv)
    angle, short, simple = _cells_report(V, uv, F, edge)
    if not simple:
        raise LayoutError("a cell of the star sectors is not simple in (u, v)")
    if angle < 20.0 or short < 0.3:
        raise LayoutError(f"the star sectors have slivers (smallest angle {angle:.3g} deg, shortest edge "
                          f"{short:.2g} of the crude edge)")
    info = {"umbilic_uv": [float(x) for x in u.uv], "umbilic_vertex": 0, "separatrix_counts": counts,
            "side_cells": [round(spread[0], 3), round(spread[1], 3)],
            "smallest_angle_deg": round(angle, 2), "shortest_edge": round(short, 3)}
    return V, F, uv, info


# ----------------------------------------------------------------------------- relaxation
def _unknowns(surface, sectors, n_nodes):
    """Which nodes move: the patches' inner nodes freely in (u, v), the arc nodes along their
    side of the parameter rectangle; the separatrix nodes, their ends, the split points and
    the face's corners stay. Returns ``col (n_nodes,)``, ``kind (n_nodes,)`` (0 fixed, 1
    slides, 2 free: the number of unknowns of the node), ``basis (n_nodes, 2, 2)``, the
    number of unknowns and the start ``uv (n_nodes, 2)``:
    ``uv_p = uv0_p + basis_p[:, :k] x[col_p : col_p + k]``."""
    kind = np.zeros(n_nodes, int)  # 0 fixed, 1 slides, 2 free
    basis = np.zeros((n_nodes, 2, 2))
    for sc in sectors:
        kind[sc.ids[1:-1, 1:-1].ravel()] = 2
        for side in (sc.ids[-1, 1:-1], sc.ids[1:-1, -1]):
            kind[side] = 1
    for sc in sectors:  # the split point X (the last node of both arc sides) stays
        kind[sc.ids[-1, -1]] = 0
    uv0, _ = _assemble(sectors, n_nodes, 1.0)
    u0, u1, v0, v1 = surface.bounds
    tol = 1e-9 * max(u1 - u0, v1 - v0)
    for p in np.flatnonzero(kind == 1):
        on_u = abs(uv0[p, 1] - v0) < tol or abs(uv0[p, 1] - v1) < tol  # a side v = const: slides in u
        basis[p, :, 0] = (1.0, 0.0) if on_u else (0.0, 1.0)
    basis[kind == 2] = np.eye(2)
    col = np.cumsum(np.concatenate([[0], kind[:-1]]))
    return col, kind, basis, int(kind.sum()), uv0


def relax_along_field(surface, sectors, seps, n_nodes, rounds: int = 8, smooth: float = 0.3, align: float = 1.0,
                      conjugate: float = 0.0, damping: float = 0.0):
    """Moves the patches' inner and arc nodes so that the edges follow the curvature lines.

    Least squares, re-linearised ``rounds`` times: each edge of a patch running along the
    family of separatrix ``k`` (``i`` edges) is asked to have no component along the other
    principal direction (weighted by the anisotropy) with weight ``align``; ``conjugate``
    times each cell's ``II(a, b)`` (:func:`_conjugacy_rows`) asks for conjugate mean edges;
    ``smooth`` times the second differences of the node rows (3D, through the local
    Jacobian) keep the rows even; ``damping`` (Levenberg, in uv) shortens the steps.

    Returns
    -------
    uv : (n_nodes, 2)
    """
    col, kind, basis, nx, uv = _unknowns(surface, sectors, n_nodes)
    if nx == 0:
        return uv
    edges, efam, triples, cells = _stencils(sectors, seps)
    for _ in range(rounds):
        mid = 0.5 * (uv[edges[:, 0]] + uv[edges[:, 1]])
        c = surface.curvature(mid)
        d = surface.evaluate(mid, 1)
        other = np.where((efam == 0)[:, None], c.d2, c.d1)
        g = np.column_stack([np.einsum("ij,ij->i", d["Su"], other), np.einsum("ij,ij->i", d["Sv"], other)])
        anis = np.nan_to_num(c.k1 - c.k2)
        w = np.clip(anis / max(float(np.median(anis)), 1e-300), 0.05, 1.0)
        dn = surface.evaluate(uv[triples[:, 1]], 1)
        Jt = np.stack([dn["Su"], dn["Sv"]], axis=2)  # (t, 3, 2)
        rows = len(edges) + 3 * len(triples) + len(cells)
        A = np.zeros((rows, nx))
        r = np.zeros(rows)

        def put(row, p, coef):  # coef (rows_block, 2) times uv_p
            k = kind[p]
            if k:
                A[row, col[p]:col[p] + k] += coef @ basis[p, :, :k]
            return coef @ uv[p]

        for e, (a, b) in enumerate(edges):
            cf = align * np.sqrt(w[e]) * g[e][None, :]
            r[e] = -(put([e], b, cf) + put([e], a, -cf))[0]
        base = len(edges)
        for t, (a, m_, b) in enumerate(triples):
            rr = slice(base + 3 * t, base + 3 * t + 3)
            cf = smooth * Jt[t]
            r[rr] = -(put(rr, a, cf) + put(rr, b, cf) + put(rr, m_, -2 * cf))
        if conjugate > 0:
            _conjugacy_rows(surface, uv, cells, A, r, base + 3 * len(triples), conjugate, put)
        if damping > 0:  # Levenberg: a step no longer than the linearisation holds
            A = np.vstack([A, damping * np.eye(nx)])
            r = np.concatenate([r, np.zeros(nx)])
        x = np.linalg.lstsq(A, r, rcond=None)[0]
        step = np.zeros_like(uv)
        for p in np.flatnonzero(kind):
            step[p] = basis[p, :, :kind[p]] @ x[col[p]:col[p] + kind[p]]
        uv = uv + step
        u0, u1, v0, v1 = surface.bounds
        uv[:, 0] = np.clip(uv[:, 0], u0, u1)
        uv[:, 1] = np.clip(uv[:, 1], v0, v1)
        for sc in sectors:
            for side in (sc.ids[-1, :], sc.ids[:, -1]):
                _keep_order(uv, side, basis)
        if np.abs(step).max() < 1e-9:
            break
    return uv


def _stencils(sectors, seps):
    """The terms of :func:`relax_along_field`: ``edges (e, 2)`` with the family they follow
    ``efam (e,)``, node ``triples (t, 3)`` along the rows (second differences) and the
    quad ``cells (c, 4)``; none through a flat sector's unused fourth corner."""
    fam_of = [s.family for s in seps]
    edges, efam, triples, cells = [], [], [], []
    for k, sc in enumerate(sectors):
        I = sc.ids
        cells.append(np.stack([I[:-1, :-1], I[1:, :-1], I[1:, 1:], I[:-1, 1:]], axis=-1).reshape(-1, 4))
        fi, fj = fam_of[k], fam_of[(k + 1) % 6]
        ei = list(zip(I[:-1, 1:].ravel(), I[1:, 1:].ravel()))  # i edges off separatrix k
        ej = list(zip(I[1:, :-1].ravel(), I[1:, 1:].ravel()))  # j edges off separatrix k + 1
        edges += ei + ej
        efam += [fi] * len(ei) + [fj] * len(ej)
        triples += list(zip(I[:-2, 1:-1].ravel(), I[1:-1, 1:-1].ravel(), I[2:, 1:-1].ravel()))
        triples += list(zip(I[1:-1, :-2].ravel(), I[1:-1, 1:-1].ravel(), I[1:-1, 2:].ravel()))
        triples += list(zip(I[-1, :-2], I[-1, 1:-1], I[-1, 2:])) + list(zip(I[:-2, -1], I[1:-1, -1], I[2:, -1]))
    edges, efam, triples, cells = np.array(edges), np.array(efam), np.array(triples), np.concatenate(cells)
    flat = np.array([sc.ids[-1, -1] for sc in sectors if sc.flat], int)  # no cell there: a triangle
    keep = ~np.isin(edges, flat).any(axis=1)
    edges, efam = edges[keep], efam[keep]
    cells = cells[~np.isin(cells, flat).any(axis=1)]
    return edges, efam, triples, cells


def _conjugacy_rows(surface, uv, cells, A, r, base, weight, put):
    """Linearised ``II(a, b) = 0`` per cell (``a``, ``b`` its mean edges in the two
    directions): a planar quad's edges are conjugate. Scaled to a length by the cell's
    ``(k1 - k2) / 2`` and its size; rows ``base ..`` of ``A``, ``r`` filled in place."""
    c = uv[cells].mean(axis=1)
    d = surface.evaluate(c, 2)
    n = np.cross(d["Su"], d["Sv"])
    n /= np.linalg.norm(n, axis=1)[:, None]
    L, M, N = (np.einsum("ij,ij->i", d[k], n) for k in ("Suu", "Suv", "Svv"))
    cv = surface.curvature(c)
    half = 0.5 * np.maximum(np.nan_to_num(cv.k1 - cv.k2), 1e-300)
    for q, (p0, p1, p2, p3) in enumerate(cells):
        Hq = np.array([[L[q], M[q]], [M[q], N[q]]])
        a = 0.5 * (uv[p1] - uv[p0] + uv[p2] - uv[p3])
        b = 0.5 * (uv[p3] - uv[p0] + uv[p2] - uv[p1])
        J = np.column_stack([d["Su"][q], d["Sv"][q]])
        size = 0.5 * (np.linalg.norm(J @ a) + np.linalg.norm(J @ b))
        sc = weight / (half[q] * size)
        ga, gb = sc * (Hq @ b), sc * (Hq @ a)  # d II / d a, d II / d b
        row = [base + q]
        r[base + q] = -sc * float(a @ Hq @ b)
        for p, s_a, s_b in ((p0, -0.5, -0.5), (p1, 0.5, -0.5), (p2, 0.5, 0.5), (p3, -0.5, 0.5)):
            put(row, p, (s_a * ga + s_b * gb)[None, :])


def _keep_order(uv, side, basis, gap: float = 0.6):
    """Arc nodes ``side`` (fixed ends) kept in order along their side of the rectangle, each
    at least ``gap`` of the mean spacing from the next (in place)."""
    ax = 0 if basis[side[1], 0, 0] != 0 else 1
    x = uv[side, ax].copy()
    sgn = 1.0 if x[-1] >= x[0] else -1.0
    x = sgn * x
    g = gap * (x[-1] - x[0]) / (len(x) - 1)
    m = len(x) - 1
    for i in range(1, m):
        x[i] = min(max(x[i], x[i - 1] + g), x[-1] - (m - i) * g)
    uv[side[1:-1], ax] = sgn * x[1:-1]


def _corner_room(surface, sectors, uv, min_angle_deg: float = 25.0):
    """Where a sector's fourth corner ``X`` is not a face corner (a 180 deg corner on a side),
    its cell is the triangle of ``X``'s neighbours and the inner node facing it: that node is
    moved away from the boundary so that the triangle's base angles are at least
    ``min_angle_deg`` (in place)."""
    for sc in sectors:
        x, a, b, p = sc.ids[-1, -1], sc.ids[-1, -2], sc.ids[-2, -1], sc.ids[-2, -2]
        if not sc.flat:
            continue
        J = surface.evaluate(uv[x][None, :], 1)
        G = np.array([[J["Su"][0] @ J["Su"][0], J["Su"][0] @ J["Sv"][0]], [J["Su"][0] @ J["Sv"][0], J["Sv"][0] @ J["Sv"][0]]])
        t = uv[b] - uv[a]
        nrm = np.array([-t[1], t[0]])
        mid = 0.5 * (uv[a] + uv[b])
        if nrm @ (uv[p] - mid) < 0:
            nrm = -nrm
        # heights in 3D through the metric
        half = 0.5 * np.sqrt(t @ G @ t)
        nl = np.sqrt(nrm @ G @ nrm)
        h = float(nrm @ G @ (uv[p] - mid)) / nl  # 3D height of p over the base (first order)
        need = half * np.tan(np.radians(min_angle_deg))
        if h < need:
            uv[p] = uv[p] + (need - h) * nrm / nl


_RELAX = {"conjugate": 3.0, "align": 0.3, "rounds": 12, "smooth": 1.0}


def _relaxed(surface, sectors, seps, n_nodes, uv0, F, edge, options):
    """The relaxed nodes (:func:`relax_along_field` with ``options`` over :data:`_RELAX`),
    blended back towards the field-aligned ones (no conjugacy) and then towards the
    transfinite ones until every cell is simple and no sliver."""
    opt = {**_RELAX, **options}
    tries = [relax_along_field(surface, sectors, seps, n_nodes, **opt)]
    if opt.get("conjugate", 0) > 0:
        tries.append(relax_along_field(surface, sectors, seps, n_nodes, **{**opt, "conjugate": 0.0, "align": 1.0}))
    tries.append(uv0)
    for k in range(len(tries) - 1):
        for lam in (1.0, 0.9, 0.8, 0.7, 0.6, 0.5, 0.25):
            uv = tries[k + 1] + lam * (tries[k] - tries[k + 1])
            _corner_room(surface, sectors, uv)
            angle, short, simple = _cells_report(surface.points(uv), uv, F, edge)
            if angle >= 20.0 and short >= 0.3 and simple:
                return uv
    uv = uv0.copy()
    _corner_room(surface, sectors, uv)
    return uv
