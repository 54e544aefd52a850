"""A crude mesh valid by construction from two coordinates ``(s, t)`` on a face.

The face is mapped to the ``(s, t)`` plane (:mod:`pqcad.topology.field` for curvature-
aligned coordinates, or the arclength coordinates of the iso-parametric grid). There:

1. a square lattice of side ``L`` (the crude edge), centred on the face's centroid so that
   a symmetric face gets a symmetric lattice;
2. the *core*: lattice cells inside the face at least ``margin * L`` from its boundary,
   whose 3D quads are not slivers, cleaned so that no two cells meet at a vertex only;
3. a *ring* of cells between each core loop and the face boundary loop it faces: every core
   boundary vertex gets a partner on the boundary (a vertex at a convex core corner gets
   one per side, with a corner cell between), partners are kept in order along the
   boundary, face corners become vertices, partners closer than ``0.3 L`` merge (a
   triangle), and boundary stretches longer than ``1.6 L`` get extra vertices (a pentagon);
4. every cell is checked (simple polygon in (u, v), smallest 3D angle, shortest edge);
   a bad ring cell is merged with its neighbour.

Cells are quads, with triangles and pentagons in the ring where the boundary asks for
them; Catmull-Clark turns them into quads at the first level.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pqcad.errors import InputError
from pqcad.geometry.segments import polygons_cross_themselves
from pqcad.mesh import pad_faces


@dataclass
class StMap:
    """``(s, t)`` at the nodes of a tensor grid in (u, v), with both directions of the map."""

    us: np.ndarray
    vs: np.ndarray
    S: np.ndarray  # (nu + 1, nv + 1)
    T: np.ndarray
    active: np.ndarray  # (nu, nv) cells where the map is defined

    def to_st(self, uv):
        """Bilinear ``(s, t)`` of parameters ``uv (N, 2)``."""
        uv = np.asarray(uv, float).reshape(-1, 2)
        i = np.clip(np.searchsorted(self.us, uv[:, 0]) - 1, 0, len(self.us) - 2)
        j = np.clip(np.searchsorted(self.vs, uv[:, 1]) - 1, 0, len(self.vs) - 2)
        a = (uv[:, 0] - self.us[i]) / (self.us[i + 1] - self.us[i])
        b = (uv[:, 1] - self.vs[j]) / (self.vs[j + 1] - self.vs[j])
        out = []
        for X in (self.S, self.T):
            out.append((1 - a) * (1 - b) * X[i, j] + a * (1 - b) * X[i + 1, j] + (1 - a) * b * X[i, j + 1]
                       + a * b * X[i + 1, j + 1])
        return np.column_stack(out)

    def _cells(self):
        if getattr(self, "_cache", None) is None:
            from scipy.spatial import cKDTree

            i, j = np.nonzero(self.active)
            Q = np.stack([np.stack([X[i, j], X[i + 1, j], X[i + 1, j + 1], X[i, j + 1]], axis=1)
                          for X in (self.S, self.T)], axis=-1)  # (c, 4, 2) corners in (s, t)
            self._cache = (i, j, Q, cKDTree(Q.mean(axis=1)), float(np.linalg.norm(Q[:, 2] - Q[:, 0], axis=1).max()))
        return self._cache

    def to_uv(self, st, k: int = 12):
        """Parameters of ``(s, t)`` points ``(N, 2)`` (NaN where no cell of the map holds them).

        Each point is looked for in the ``k`` cells with the nearest centres (Newton on the
        bilinear map of each); the nearest cell that holds it wins.
        """
        st = np.asarray(st, float).reshape(-1, 2)
        i, j, Q, tree, diam = self._cells()
        out = np.full((len(st), 2), np.nan)
        if len(st) == 0:
            return out
        kk = min(k, len(i))
        _, cand = tree.query(st, k=kk)
        cand = cand.reshape(len(st), kk)
        for r in range(kk):
            todo = np.flatnonzero(np.isnan(out[:, 0]))
            if len(todo) == 0:
                break
            c = cand[todo, r]
            a, b, ok = _invert_bilinear(Q[c], st[todo])
            hit = todo[ok]
            ci, cj = i[c[ok]], j[c[ok]]
            out[hit, 0] = self.us[ci] + a[ok] * (self.us[ci + 1] - self.us[ci])
            out[hit, 1] = self.vs[cj] + b[ok] * (self.vs[cj + 1] - self.vs[cj])
        return out


def _invert_bilinear(Q, X, iters: int = 12, eps: float = 1e-9):
    """Local coordinates ``(a, b)`` of points ``X (N, 2)`` in bilinear quads ``Q (N, 4, 2)``.

    Returns
    -------
    a, b : (N,), ok : (N,) bool (Newton converged inside the quad)
    """
    a = np.full(len(X), 0.5)
    b = np.full(len(X), 0.5)
    p00, p10, p11, p01 = Q[:, 0], Q[:, 1], Q[:, 2], Q[:, 3]
    for _ in range(iters):
        P = ((1 - a) * (1 - b))[:, None] * p00 + (a * (1 - b))[:, None] * p10 + (a * b)[:, None] * p11 \
            + ((1 - a) * b)[:, None] * p01
        Ja = (1 - b)[:, None] * (p10 - p00) + b[:, None] * (p11 - p01)
        Jb = (1 - a)[:, None] * (p01 - p00) + a[:, None] * (p11 - p10)
        det = Ja[:, 0] * Jb[:, 1] - Ja[:, 1] * Jb[:, 0]
        det = np.where(np.abs(det) > 1e-300, det, 1e-300)
        R = X - P
        da = (R[:, 0] * Jb[:, 1] - R[:, 1] * Jb[:, 0]) / det
        db = (Ja[:, 0] * R[:, 1] - Ja[:, 1] * R[:, 0]) / det
        a, b = np.clip(a + da, -0.5, 1.5), np.clip(b + db, -0.5, 1.5)
    P = ((1 - a) * (1 - b))[:, None] * p00 + (a * (1 - b))[:, None] * p10 + (a * b)[:, None] * p11 \
        + ((1 - a) * b)[:, None] * p01
    scale = np.linalg.norm(p11 - p00, axis=1) + np.linalg.norm(p10 - p01, axis=1)
    ok = (a >= -eps) & (a <= 1 + eps) & (b >= -eps) & (b <= 1 + eps) & \
         (np.linalg.norm(X - P, axis=1) <= 1e-7 * scale)
    return np.clip(a, 0, 1), np.clip(b, 0, 1), ok


@dataclass
class RingOptions:
    """Settings of the lattice and the boundary ring (lengths in crude edges)."""

    margin: float = 0.4  # core cells at least this far from the boundary
    merge: float = 0.3  # partners closer than this along the boundary merge
    split: float = 1.6  # boundary stretches longer than this get extra vertices
    min_angle_deg: float = 20.0
    min_edge: float = 0.3
    max_sides: int = 6  # no ring cell with more sides (a cell must not wrap round a hole)
    box_fit: bool = False  # lattice lines on the (s, t) bounding box (iso-parametric grid)


# ----------------------------------------------------------------------------- boundary
@dataclass
class _Loop:
    uv: np.ndarray  # (k, 2) dense polyline, closed (last != first)
    st: np.ndarray
    P: np.ndarray
    sigma: np.ndarray  # (k + 1,) 3D arclength at each point, sigma[k] = perimeter
    corners: np.ndarray  # sigma of the face corners on this loop

    @property
    def perimeter(self):
        return float(self.sigma[-1])

    def _interp(self, sig, *arrays):
        """Each of ``arrays`` (per dense point) interpolated at arclengths ``sig`` (wrapped)."""
        sig = np.mod(np.asarray(sig, float), self.perimeter)
        k = len(self.uv)
        idx = np.clip(np.searchsorted(self.sigma, sig, side="right") - 1, 0, k - 1)
        f = ((sig - self.sigma[idx]) / np.maximum(self.sigma[idx + 1] - self.sigma[idx], 1e-300))[:, None]
        nxt = (idx + 1) % k
        return [X[idx] + f * (X[nxt] - X[idx]) for X in arrays]

    def xyz(self, sig):
        """3D points at arclengths ``sig`` (wrapped), on the dense boundary polyline."""
        return self._interp(sig, self.P)[0]

    def at(self, sig):
        """uv, st of points at arclengths ``sig`` (wrapped)."""
        uv, st = self._interp(sig, self.uv, self.st)
        return uv, st


def boundary_loops(surface, stmap: StMap):
    """The face's trim loops with their (s, t) images and 3D arclength."""
    cr = surface.corners()
    loops = []
    for wi, uv in enumerate(surface.uv_loops):
        P = surface.points(uv)
        seg = np.linalg.norm(np.diff(np.vstack([P, P[:1]]), axis=0), axis=1)
        sigma = np.concatenate([[0.0], np.cumsum(seg)])
        cu = cr["uv"][cr["wire"] == wi] if len(cr["uv"]) else np.zeros((0, 2))
        csig = np.array([sigma[int(np.argmin(np.linalg.norm(uv - c, axis=1)))] for c in cu])
        loops.append(_Loop(uv, stmap.to_st(uv), P, sigma, np.sort(csig)))
    return loops


def _point_in_loops(loops, X):
    from matplotlib.path import Path as MplPath

    parity = np.zeros(len(X), bool)
    for lp in loops:
        parity ^= MplPath(lp.st).contains_points(X)
    return parity


# ----------------------------------------------------------------------------- core
def _lattice(loops, L, inside_st, box_fit=False):
    """Lattice node coordinates ``(ns, nt, 2)`` covering the face, centred on its centroid.

    With ``box_fit`` the spacings are adjusted (separately in s and t) so that lattice lines
    fall on the sides of the face's (s, t) bounding box (the iso-parametric grid of an
    untrimmed face is then exactly the grid of equal arclength cells).
    """
    allst = np.concatenate([lp.st for lp in loops])
    lo, hi = allst.min(axis=0), allst.max(axis=0)
    if box_fit:
        n = np.maximum(1, np.round((hi - lo) / L))
        h = (hi - lo) / n
        ks, kt = np.arange(n[0] + 1), np.arange(n[1] + 1)
        Sg, Tg = np.meshgrid(lo[0] + ks * h[0], lo[1] + kt * h[1], indexing="ij")
        return np.stack([Sg, Tg], axis=-1)
    c = inside_st.mean(axis=0) if len(inside_st) else 0.5 * (lo + hi)
    ks = np.arange(np.floor((lo[0] - c[0]) / L) - 1, np.ceil((hi[0] - c[0]) / L) + 2)
    kt = np.arange(np.floor((lo[1] - c[1]) / L) - 1, np.ceil((hi[1] - c[1]) / L) + 2)
    Sg, Tg = np.meshgrid(c[0] + ks * L, c[1] + kt * L, indexing="ij")
    return np.stack([Sg, Tg], axis=-1)


def _quad_ok(P, min_angle_deg, min_edge):
    """Per quad ``(m, 4, 3)``: smallest angle and shortest edge within bounds."""
    e = np.roll(P, -1, axis=1) - P
    ln = np.linalg.norm(e, axis=2)
    a, b = -np.roll(e, 1, axis=1), e
    cosang = np.einsum("mki,mki->mk", a, b) / np.maximum(np.roll(ln, 1, axis=1) * ln, 1e-300)
    ang = np.degrees(np.arccos(np.clip(cosang, -1, 1)))
    return (ang.min(axis=1) >= min_angle_deg) & (ln.min(axis=1) >= min_edge)


def core_cells(surface, stmap, loops, L, opt: RingOptions):
    """Lattice cells of the core (bool ``(ns - 1, nt - 1)``), node uv and node st."""
    from scipy.spatial import cKDTree

    X = _lattice(loops, L, _interior_sample(stmap, loops), opt.box_fit)
    ns, nt = X.shape[:2]
    flat = X.reshape(-1, 2)
    dense = np.concatenate([_densify(lp.st, 0.05 * L) for lp in loops])
    tree = cKDTree(dense)
    dist = tree.query(flat)[0]
    ok_node = _point_in_loops(loops, flat) & (dist >= opt.margin * L)
    uvn = np.full((len(flat), 2), np.nan)
    uvn[ok_node] = stmap.to_uv(flat[ok_node])
    ok_node &= np.isfinite(uvn).all(axis=1)
    okn = ok_node.reshape(ns, nt)
    core = okn[:-1, :-1] & okn[1:, :-1] & okn[1:, 1:] & okn[:-1, 1:]
    # edge midpoints too: a boundary bulging between two nodes
    mids = 0.5 * (X[:-1, :] + X[1:, :]).reshape(-1, 2), 0.5 * (X[:, :-1] + X[:, 1:]).reshape(-1, 2)
    mu = (tree.query(mids[0])[0] >= opt.margin * L).reshape(ns - 1, nt)
    mv = (tree.query(mids[1])[0] >= opt.margin * L).reshape(ns, nt - 1)
    core &= mu[:, :-1] & mu[:, 1:] & mv[:-1, :] & mv[1:, :]
    i, j = np.nonzero(core)
    if len(i):
        node = np.arange(ns * nt).reshape(ns, nt)
        q = np.stack([node[i, j], node[i + 1, j], node[i + 1, j + 1], node[i, j + 1]], axis=1)
        P = np.full((len(flat), 3), np.nan)
        P[ok_node] = surface.points(uvn[ok_node])
        good = _quad_ok(P[q], 25.0, 0.5 * L)
        core[i[~good], j[~good]] = False
    return _clean_core(core), uvn.reshape(ns, nt, 2), X


def _interior_sample(stmap, loops):
    nu, nv = stmap.active.shape
    UC, VC = np.meshgrid(0.5 * (stmap.us[1:] + stmap.us[:-1]), 0.5 * (stmap.vs[1:] + stmap.vs[:-1]), indexing="ij")
    st = stmap.to_st(np.column_stack([UC.ravel(), VC.ravel()]))
    return st[_point_in_loops(loops, st)]


def _densify(poly, h):
    """A closed polyline ``(k, 2)`` with no segment longer than ``h``: segment ``k`` cut into
    ``n_k = ceil(length / h)`` equal pieces (its start and the ``n_k - 1`` points inside)."""
    Q = np.vstack([poly, poly[:1]])
    D = np.diff(Q, axis=0)
    n = np.maximum(1, np.ceil(np.linalg.norm(D, axis=1) / h).astype(int))
    seg = np.repeat(np.arange(len(n)), n)
    frac = (np.arange(len(seg)) - np.repeat(np.cumsum(n) - n, n)) / np.repeat(n, n)
    return Q[seg] + D[seg] * frac[:, None]


def _clean_core(core):
    """Drop cells until no two cells meet at a vertex only and none hangs by one edge."""
    core = core.copy()
    for _ in range(200):
        changed = False
        P = np.pad(core, 1)
        # pinches: at every lattice vertex, two diagonal cells present and the other two absent
        a, b, c, d = P[:-1, :-1], P[1:, :-1], P[1:, 1:], P[:-1, 1:]  # cells around vertex (i, j)
        pinch1 = a & c & ~b & ~d
        pinch2 = b & d & ~a & ~c
        for pin, (di, dj) in ((pinch1, (0, 0)), (pinch2, (1, 0))):
            ii, jj = np.nonzero(pin)
            for i, j in zip(ii, jj):
                ci, cj = i - 1 + di, j - 1 + dj  # drop one cell of the pair
                if 0 <= ci < core.shape[0] and 0 <= cj < core.shape[1] and core[ci, cj]:
                    core[ci, cj] = False
                    changed = True
        P = np.pad(core, 1)
        nb = P[:-2, 1:-1].astype(int) + P[2:, 1:-1] + P[1:-1, :-2] + P[1:-1, 2:]
        lone = core & (nb <= 1)
        if lone.any():
            core[lone] = False
            changed = True
        if not changed:
            break
    return _largest_component(core)


def _largest_component(core):
    from scipy.ndimage import label

    lab, n = label(core)
    if n <= 1:
        return core
    sizes = np.bincount(lab.ravel())[1:]
    return lab == (1 + int(np.argmax(sizes)))


def core_loops(core):
    """Boundary loops of the core as lattice node pairs ``(i, j)``, core on the left (ccw)."""
    ns, nt = core.shape[0] + 1, core.shape[1] + 1
    nxt = {}
    ci, cj = np.nonzero(core)
    P = np.pad(core, 1)
    for i, j in zip(ci, cj):
        # the four edges of cell (i, j), ccw: (i,j)->(i+1,j)->(i+1,j+1)->(i,j+1)->(i,j)
        if not P[i + 1, j]:  # below (j - 1) missing
            nxt[(i, j)] = (i + 1, j)
        if not P[i + 2, j + 1]:
            nxt[(i + 1, j)] = (i + 1, j + 1)
        if not P[i + 1, j + 2]:
            nxt[(i + 1, j + 1)] = (i, j + 1)
        if not P[i, j + 1]:
            nxt[(i, j + 1)] = (i, j)
    loops, seen = [], set()
    for start in list(nxt):
        if start in seen:
            continue
        lp, cur = [], start
        while cur not in seen:
            seen.add(cur)
            lp.append(cur)
            cur = nxt[cur]
        loops.append(lp)
    del ns, nt
    return loops


# ----------------------------------------------------------------------------- ring
def _ray_hit(loop: _Loop, c, d, reach):
    """Arclength of the first crossing of the ray ``c + x d`` (``0 < x < reach``) with ``loop``."""
    A = loop.st
    B = np.roll(A, -1, axis=0)
    r = d * reach
    e = B - A
    q = A - c
    den = r[0] * e[:, 1] - r[1] * e[:, 0]
    ok = np.abs(den) > 1e-300
    den = np.where(ok, den, 1.0)
    x = (q[:, 0] * e[:, 1] - q[:, 1] * e[:, 0]) / den
    y = (q[:, 0] * r[1] - q[:, 1] * r[0]) / den
    hit = ok & (x > 0) & (x <= 1) & (y >= 0) & (y < 1)
    if not hit.any():
        return None
    k = np.flatnonzero(hit)[np.argmin(x[hit])]
    return float(loop.sigma[k] + y[k] * (loop.sigma[k + 1] - loop.sigma[k]))


def _closest_sigma(loop: _Loop, c):
    k = int(np.argmin(np.linalg.norm(loop.st - c, axis=1)))
    return float(loop.sigma[k])


def _spokes(Xc, loop: _Loop, L):
    """Spokes of one core loop: list of (core vertex position in the loop, arclength)."""
    m = len(Xc)
    e_out = np.roll(Xc, -1, axis=0) - Xc
    e_in = Xc - np.roll(Xc, 1, axis=0)
    nrm = lambda e: np.column_stack([e[:, 1], -e[:, 0]]) / np.linalg.norm(e, axis=1, keepdims=True)
    n_in, n_out = nrm(e_in), nrm(e_out)
    turn = e_in[:, 0] * e_out[:, 1] - e_in[:, 1] * e_out[:, 0]
    out = []
    for k in range(m):
        if turn[k] > 1e-12 * L * L:  # convex corner of the core: one spoke per side
            dirs = [n_in[k], n_out[k]]
        else:
            b = n_in[k] + n_out[k]
            dirs = [b / np.linalg.norm(b)]
        for d in dirs:
            sig = _ray_hit(loop, Xc[k], d, 4.0 * L)
            out.append((k, _closest_sigma(loop, Xc[k]) if sig is None else sig))
    return out


def _isotonic(y):
    """Pool-adjacent-violators: the non-decreasing sequence nearest to ``y`` (least squares).

    Symmetric under reversal (``-y[::-1]``), so mirrored inputs give mirrored outputs.
    """
    vals, counts = [], []
    for x in y:
        vals.append(float(x))
        counts.append(1)
        while len(vals) > 1 and vals[-2] > vals[-1]:
            c = counts[-2] + counts[-1]
            v = (vals[-2] * counts[-2] + vals[-1] * counts[-1]) / c
            vals[-2:], counts[-2:] = [v], [c]
    return np.repeat(vals, counts)


def _order_spokes(spokes, P):
    """Make the spoke arclengths non-decreasing along the loop (backward steps pool to their
    mean), once round the loop at most."""
    sig = np.array([s for _, s in spokes])
    steps = np.mod(np.diff(np.concatenate([sig, sig[:1]])) + 0.5 * P, P) - 0.5 * P  # signed, cyclic
    r = (int(np.argmax(steps)) + 1) % len(sig)  # cut the loop at its largest forward step
    sr = np.roll(sig, -r)
    u = _isotonic(sr[0] + np.concatenate([[0.0], np.cumsum(np.roll(steps, -r)[:-1])]))
    u = np.minimum(u, u[0] + P)  # spokes that would pass the first one meet it
    return [(k, float(p)) for (k, _), p in zip(spokes, np.roll(np.mod(u, P), r))]


def _clusters(x, P, gap, X=None):
    """Groups of sorted cyclic positions ``x`` whose neighbours are closer than ``gap``
    (along the loop, or in 3D between the points ``X`` where the loop doubles back)."""
    n = len(x)
    if n == 1:
        return [[0]]
    steps = np.diff(np.concatenate([x, [x[0] + P]]))
    if X is not None:
        steps = np.minimum(steps, np.linalg.norm(np.roll(X, -1, axis=0) - X, axis=1))
    cuts = np.flatnonzero(steps >= gap)
    if len(cuts) == 0:
        return [list(range(n))]
    groups, start = [], (cuts[-1] + 1) % n
    cur = []
    for k in range(n):
        i = (start + k) % n
        cur.append(i)
        if i in set(cuts):
            groups.append(cur)
            cur = []
    if cur:
        groups.append(cur)
    return groups


def _boundary_vertices(spokes, loop: _Loop, L, opt: RingOptions):
    """Sorted boundary vertex arclengths and each spoke's vertex index.

    Spoke ends and face corners closer than ``opt.merge`` crude edges along the boundary
    become one vertex (at the corner if the group holds one, else at the group's mean);
    stretches longer than ``opt.split`` get evenly spaced extra vertices. Every rule is
    symmetric, so a mirrored boundary gets mirrored vertices.
    """
    P = loop.perimeter
    pos = np.mod(np.array([s for _, s in spokes]), P)
    corners = np.mod(np.asarray(loop.corners, float), P)
    cand = np.concatenate([pos, corners])
    is_corner = np.concatenate([np.zeros(len(pos), bool), np.ones(len(corners), bool)])
    order = np.argsort(cand, kind="stable")
    cand, is_corner = cand[order], is_corner[order]
    keep = []
    for g in _clusters(cand, P, opt.merge * L, loop.xyz(cand)):
        cs = [i for i in g if is_corner[i]]
        if cs:  # the corners of the group, but none closer than the merge distance to another
            kept = [cand[cs[0]]]
            for i in cs[1:]:
                if np.mod(cand[i] - kept[-1], P) >= opt.merge * L:
                    kept.append(cand[i])
            keep.extend(kept)
            continue
        # cyclic mean of the group, measured from its first member
        x0 = cand[g[0]]
        keep.append(np.mod(x0 + np.mean(np.mod(cand[g] - x0, P)), P))
    keep = np.sort(np.mod(np.array(keep), P))
    gaps = np.diff(np.concatenate([keep, [keep[0] + P]]))
    pts = []
    for x, g in zip(keep, gaps):
        pts.append(x)
        n = int(round(g / L)) if g > opt.split * L else 1
        pts.extend(x + g * np.arange(1, n) / n)
    bverts = np.sort(np.mod(np.array(pts), P))
    dd = np.abs((pos[:, None] - bverts[None, :] + 0.5 * P) % P - 0.5 * P)
    return bverts, np.argmin(dd, axis=1)


def ring_cells(core_ids, spoke_k, spoke_b, nb):
    """Cells between consecutive spokes of one loop.

    Parameters
    ----------
    core_ids : (m,) vertex ids of the core loop
    spoke_k : core loop position of each spoke, spoke_b : boundary vertex number of each spoke
    nb : number of boundary vertices of the loop

    Returns
    -------
    list of (spoke a, cell): the cell between spokes ``a`` and ``a + 1``, a list of
    ("c", id) / ("b", number) in ccw order
    """
    cells = []
    ns = len(spoke_k)
    for a in range(ns):
        b = (a + 1) % ns
        ka, kb, qa, qb = spoke_k[a], spoke_k[b], spoke_b[a], spoke_b[b]
        between = []
        q = qa
        while q != qb:
            q = (q + 1) % nb
            if q != qb:
                between.append(q)
        cell = [("c", core_ids[kb])] if ka != kb else []
        cell += [("c", core_ids[ka]), ("b", qa)] + [("b", x) for x in between]
        if qb != qa:
            cell.append(("b", qb))
        if ka != kb:
            # several core edges between two spokes (spokes merged away): all their vertices
            k = (kb - 1) % len(core_ids)
            inner = []
            while k != ka:
                inner.append(("c", core_ids[k]))
                k = (k - 1) % len(core_ids)
            cell = [cell[0]] + inner + cell[1:]
        if len(set(cell)) >= 3:
            cells.append((a, cell))
    return cells


class LayoutError(InputError):
    """A lattice layout could not be made valid on this face (the caller may fall back).

    ``narrow`` is True when the face has no room for the lattice at this crude edge (no other
    field will help; a finer crude edge may); ``final`` when no crude edge will help either."""

    def __init__(self, message, narrow: bool = False, final: bool = False):
        super().__init__(message)
        self.narrow = narrow or final
        self.final = final


def cell_quality(P, normal):
    """Smallest interior angle (deg, signed in the tangent plane), shortest edge, simplicity.

    Parameters
    ----------
    P : (k, 3) polygon vertices, ccw about ``normal``
    normal : (3,) unit normal of the surface at the cell
    """
    c = P.mean(axis=0)
    a = P[0] - c if np.linalg.norm(P[0] - c) > 0 else np.array([1.0, 0, 0])
    e1 = a - normal * np.dot(a, normal)
    e1 /= max(np.linalg.norm(e1), 1e-300)
    e2 = np.cross(normal, e1)
    Q = np.column_stack([(P - c) @ e1, (P - c) @ e2])
    e = np.roll(Q, -1, axis=0) - Q
    ln3 = np.linalg.norm(np.roll(P, -1, axis=0) - P, axis=1)
    ein = np.roll(e, 1, axis=0)
    turn = np.arctan2(ein[:, 0] * e[:, 1] - ein[:, 1] * e[:, 0], np.einsum("ij,ij->i", ein, e))
    interior = np.degrees(np.pi - turn)
    area = 0.5 * np.sum(Q[:, 0] * np.roll(Q[:, 1], -1) - np.roll(Q[:, 0], -1) * Q[:, 1])
    simple = area > 0 and _simple(Q)
    return float(interior.min()), float(ln3.min()), bool(simple)


def _simple(Q):
    """Whether the closed polygon ``Q (k, 2)`` is simple (no two edges that are not neighbours
    cross: :func:`pqcad.geometry.segments.polygons_cross_themselves`)."""
    return not polygons_cross_themselves(np.asarray(Q, float)[None])[0]


def _assign_loops(cloops_st, loops, L):
    """Which face loop each core loop faces (nearest boundary points, majority vote)."""
    from scipy.spatial import cKDTree

    dense = [_densify(lp.st, 0.1 * L) for lp in loops]
    tree = cKDTree(np.concatenate(dense))
    owner = np.concatenate([np.full(len(d), i) for i, d in enumerate(dense)])
    out = []
    for X in cloops_st:
        votes = np.bincount(owner[tree.query(X)[1]], minlength=len(loops))
        out.append(int(np.argmax(votes)))
    if sorted(out) != list(range(len(loops))):
        raise LayoutError(f"the core of the layout has {len(cloops_st)} boundary loop(s) for the face's "
                          f"{len(loops)} (a part of the face narrower than about two crude edges)", narrow=True)
    return out


def _unit(x):
    return x / max(float(np.linalg.norm(x)), 1e-300)


def _ring_ids(cell, base):
    return [i if kind == "c" else base + i for kind, i in cell]


def _fix_ring(r, ok_cell):
    """Remove spokes until every ring cell of one loop passes ``ok_cell`` (or none can)."""
    core_ids, sk, sb, base, nb = r
    for _ in range(len(sk)):
        cells = ring_cells(core_ids, sk, sb, nb)
        bad = [(a, c) for a, c in cells if not ok_cell(_ring_ids(c, base))[0]]
        if not bad or len(sk) <= 3:
            return
        a = bad[0][0]
        best = None
        for drop in (a, (a + 1) % len(sk)):
            k2 = sk[:drop] + sk[drop + 1:]
            b2 = sb[:drop] + sb[drop + 1:]
            c2 = ring_cells(core_ids, k2, b2, nb)
            score = min((ok_cell(_ring_ids(c, base))[1] for _, c in c2), default=-1e9)
            if best is None or score > best[0]:
                best = (score, k2, b2)
        sk[:], sb[:] = best[1], best[2]


def lattice_mesh(surface, stmap: StMap, L: float, opt: RingOptions | None = None):
    """The crude mesh of a face from its ``(s, t)`` map (see the module docstring).

    Returns
    -------
    V : (n, 3), F : (m, k) padded with -1, uv : (n, 2)

    Raises
    ------
    LayoutError when no valid mesh of this lattice exists on the face.
    """
    opt = opt or RingOptions()
    loops = boundary_loops(surface, stmap)
    core, uvn, X = core_cells(surface, stmap, loops, L, opt)
    if not core.any():
        raise LayoutError(f"no crude cell of {L:.4g} fits inside the face: lower the panel size or the levels",
                          narrow=True)
    ns, nt = X.shape[:2]
    node = np.arange(ns * nt).reshape(ns, nt)
    i, j = np.nonzero(core)
    quads = np.stack([node[i, j], node[i + 1, j], node[i + 1, j + 1], node[i, j + 1]], axis=1)
    used = np.unique(quads)
    vid = -np.ones(ns * nt, int)
    vid[used] = np.arange(len(used))
    uv_parts, n_v = [uvn.reshape(-1, 2)[used]], len(used)
    cl = core_loops(core)
    cl_st = [np.array([X[a, b] for a, b in lp]) for lp in cl]
    rings = []
    for lp, Xc, li in zip(cl, cl_st, _assign_loops(cl_st, loops, L)):
        loop = loops[li]
        sp = _order_spokes(_spokes(Xc, loop, L), loop.perimeter)
        bverts, sb = _boundary_vertices(sp, loop, L, opt)
        uv_parts.append(loop.at(bverts)[0])
        rings.append([vid[[node[a, b] for a, b in lp]], [k for k, _ in sp], [int(x) for x in sb], n_v, len(bverts)])
        n_v += len(bverts)
    uv = np.concatenate(uv_parts)
    V, N = surface.points(uv), surface.normals(uv)
    q0 = vid[quads[0]]
    flip = np.dot(np.cross(V[q0[2]] - V[q0[0]], V[q0[3]] - V[q0[1]]), np.nansum(N[q0], axis=0)) < 0

    memo = {}

    def ok_cell(ids):
        key = tuple(ids)
        if key not in memo:
            memo[key] = _ok_cell(ids)
        return memo[key]

    def _ok_cell(ids):
        if len(ids) > opt.max_sides:
            return False, -1e9
        ids = ids[::-1] if flip else ids
        nrm = np.nansum(N[ids], axis=0)
        ang, edge, simple = cell_quality(V[ids], nrm / np.linalg.norm(nrm))
        small = len(ids) <= opt.max_sides
        good = simple and small and ang >= opt.min_angle_deg and edge >= opt.min_edge * L
        return good, (ang if simple and small else -1e9) + (0 if edge >= opt.min_edge * L else -90)

    cells = [list(q) for q in vid[quads]]
    for r in rings:
        _fix_ring(r, ok_cell)
        cells += [_ring_ids(c, r[3]) for _, c in ring_cells(r[0], r[1], r[2], r[4])]
    bad = [c for c in cells if not ok_cell(c)[0]]
    if bad:
        where = "; ".join(f"({', '.join(f'{x:.4g}' for x in V[c].mean(axis=0))}): "
                          f"angle {cell_quality(V[c[::-1] if flip else c], _unit(np.nansum(N[c], axis=0)))[0]:.3g} deg, "
                          f"edge {cell_quality(V[c], _unit(np.nansum(N[c], axis=0)))[1] / L:.2g} L, {len(c)} sides"
                          f"{'' if cell_quality(V[c[::-1] if flip else c], _unit(np.nansum(N[c], axis=0)))[2] else ', not simple'}"
                          for c in bad[:3])
        raise LayoutError(f"{len(bad)} crude cell(s) near the boundary stay slivers or fold at this crude edge "
                          f"(at {where})")
    if flip:
        cells = [c[::-1] for c in cells]
    return V, pad_faces(cells), uv
