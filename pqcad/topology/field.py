"""Direction fields and field-aligned coordinates on a face's parameter domain (numpy/scipy).

The curvature-line layout of pqcad (``--layout auto``) does not intersect traced lines:
it computes two coordinates ``s``, ``t`` on the face whose iso-lines follow the lines of
principal curvature, and lays a regular net of those iso-lines at the crude edge length
(:mod:`pqcad.topology.quadmesh`). The steps, each a function here:

1. :func:`sample_grid`: a tensor grid on the (u, v) domain, spaced by 3D arclength, with
   the cells that touch the trimmed face marked active;
2. :func:`principal_directions`: the max-curvature direction of every cell as an angle in
   the cell's tangent frame, weighted by the anisotropy ``((k1 - k2) / ref)^2``: where the
   surface is flat or spherical (umbilic regions) the weight vanishes and the direction is
   left to the neighbours;
3. :func:`smooth_vector_field`: the smoothest unit vector field best aligned with those
   directions (smallest eigenvector of alignment + Dirichlet energy with the discrete
   Levi-Civita connection, as in Knoeppel et al. 2013 "globally optimal direction fields",
   here for a vector field against a line field, so no orientation has to be chosen);
   near umbilics, where a line field cannot be the gradient direction of any function,
   the misalignment is pushed where the anisotropy (and so the planarity cost) is small;
4. :func:`fit_coordinate`: ``s`` with unit rate along the field and constant across it,
   and ``t`` the other way, by weighted sparse least squares on the grid nodes;
5. :func:`jacobian_ok`: the map ``(u, v) -> (s, t)`` must keep its orientation on every
   active cell (a valid layout needs an injective map).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import eigsh, spsolve


@dataclass
class DomainGrid:
    """A tensor grid on the parameter domain and the geometry at its cell centres.

    Attributes
    ----------
    us : (nu + 1,), vs : (nv + 1,)  node parameters
    active : (nu, nv) bool           cells that touch the face (plus one ring)
    touch : (nu, nv) bool            cells that touch the face
    inside : (nu, nv) bool           cells whose centre is inside the trimmed face
    uvc : (nu * nv, 2)               cell centres (cell ``c = i * nv + j``)
    Su, Sv, n, f1, f2 : (nu * nv, 3) derivatives, unit normal, tangent frame (f1 along Su)
    area : (nu * nv,)                3D area of each cell
    """

    us: np.ndarray
    vs: np.ndarray
    active: np.ndarray
    touch: np.ndarray
    inside: np.ndarray
    uvc: np.ndarray
    Su: np.ndarray
    Sv: np.ndarray
    n: np.ndarray
    f1: np.ndarray
    f2: np.ndarray
    area: np.ndarray

    @property
    def shape(self):
        return len(self.us) - 1, len(self.vs) - 1

    def node_index(self):
        """(nu + 1, nv + 1) node numbers."""
        return np.arange(len(self.us) * len(self.vs)).reshape(len(self.us), len(self.vs))


def _arclength_knots(surface, along: int, n: int, lines: int = 7, samples: int = 400):
    """``n + 1`` parameters along u (``along=0``) or v, equally spaced in mean 3D arclength."""
    u0, u1, v0, v1 = surface.bounds
    a0, a1, b0, b1 = (u0, u1, v0, v1) if along == 0 else (v0, v1, u0, u1)
    t = np.linspace(a0, a1, samples)
    cum = np.zeros(samples)
    for f in np.linspace(0.02, 0.98, lines):
        b = b0 + f * (b1 - b0)
        uv = np.column_stack([t, np.full(samples, b)]) if along == 0 else np.column_stack([np.full(samples, b), t])
        P = surface.points(uv)
        cum[1:] += np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))
    cum = cum + 1e-9 * cum[-1] * np.linspace(0, 1, samples) + 1e-300  # strictly increasing at poles
    return np.interp(np.linspace(0, cum[-1], n + 1), cum, t), cum[-1] / lines


def sample_grid(surface, h: float, max_cells: int = 40_000, min_cells: int = 16) -> DomainGrid:
    """A tensor grid with cells of about ``h`` (3D) on the domain of ``surface``.

    Returns
    -------
    DomainGrid
    """
    _, Lu = _arclength_knots(surface, 0, 1)
    _, Lv = _arclength_knots(surface, 1, 1)
    nu = int(np.clip(np.ceil(Lu / h), min_cells, 400))
    nv = int(np.clip(np.ceil(Lv / h), min_cells, 400))
    if nu * nv > max_cells:
        f = np.sqrt(max_cells / (nu * nv))
        nu, nv = max(min_cells, int(nu * f)), max(min_cells, int(nv * f))
    us, _ = _arclength_knots(surface, 0, nu)
    vs, _ = _arclength_knots(surface, 1, nv)
    UC, VC = np.meshgrid(0.5 * (us[1:] + us[:-1]), 0.5 * (vs[1:] + vs[:-1]), indexing="ij")
    uvc = np.column_stack([UC.ravel(), VC.ravel()])
    inside = surface.contains(uvc).reshape(nu, nv)
    UN, VN = np.meshgrid(us, vs, indexing="ij")
    node_in = surface.contains(np.column_stack([UN.ravel(), VN.ravel()])).reshape(nu + 1, nv + 1)
    touch = inside | node_in[:-1, :-1] | node_in[1:, :-1] | node_in[:-1, 1:] | node_in[1:, 1:]
    active = touch.copy()  # one more ring: the map must be defined a little beyond the trim
    active[1:] |= touch[:-1]
    active[:-1] |= touch[1:]
    active[:, 1:] |= touch[:, :-1]
    active[:, :-1] |= touch[:, 1:]
    d = surface.evaluate(uvc, 1)
    Su, Sv = d["Su"], d["Sv"]
    nrm = np.cross(Su, Sv) * surface.sign
    ln = np.linalg.norm(nrm, axis=1)
    du = np.repeat(np.diff(us), nv)
    dv = np.tile(np.diff(vs), nu)
    area = ln * du * dv
    with np.errstate(invalid="ignore", divide="ignore"):
        n = nrm / ln[:, None]
        lu = np.linalg.norm(Su, axis=1)
        f1 = Su / lu[:, None]
    bad = ~np.isfinite(n).all(axis=1) | ~np.isfinite(f1).all(axis=1) | (ln <= 1e-14 * (lu ** 2 + 1e-300))
    active &= ~bad.reshape(nu, nv)
    n[bad], f1[bad] = (0.0, 0.0, 1.0), (1.0, 0.0, 0.0)
    f2 = np.cross(n, f1)
    return DomainGrid(us, vs, active, touch & active, inside & active, uvc, Su, Sv, n, f1, f2, area)


def _face_cells(grid: DomainGrid):
    """``(nc,)`` bool: the cells whose centre is inside the face (the active ones if none is)."""
    return grid.inside.ravel() if grid.inside.any() else grid.active.ravel()


def _frame_angle(grid: DomainGrid, d):
    """``(nc,)`` the angle of the tangent vectors ``d (nc, 3)`` in each cell's frame ``(f1, f2)``."""
    return np.arctan2(np.einsum("ij,ij->i", d, grid.f2), np.einsum("ij,ij->i", d, grid.f1))


def _isoline_directions(grid: DomainGrid, S):
    """``(nc, 3)`` 3D tangents along the iso-lines of the node values ``S`` at the cell centres."""
    Du, Dv = _gradient_operators(grid)
    su, sv = Du @ S.ravel(), Dv @ S.ravel()
    return -sv[:, None] * grid.Su + su[:, None] * grid.Sv


#: the anisotropy ``(k1 - k2) * panel`` at which a quad turned 45 deg off the principal
#: directions is bent by about 1 % (rp ~ (k1 - k2) p sin(2 a) / (4 sqrt 2)): a direction is
#: fully trusted there, however much more curved the rest of the face
TRUSTED_ANISOTROPY = 0.05
#: the panel's trust applies where the face's median cell would weigh under 5 % (its
#: anisotropy under this share of the face's quantile): a face whose typical part is far
#: less curved than its worst (a blade's tip, a hull's stem), not one evenly curved
MEDIAN_SHARE = 0.05 ** 0.5


def principal_directions(surface, grid: DomainGrid, ref_quantile: float = 0.9, curv=None, panel=None):
    """Max-curvature direction per cell and the confidence in it (``curv``: the surface's
    curvature at ``grid.uvc``, if already evaluated). ``panel``: the panel size, if known;
    then, where the median anisotropy is under ``MEDIAN_SHARE`` of ``ref``, ``ref`` is at
    most ``TRUSTED_ANISOTROPY / panel`` (the trust of the panel, not of the face): on a face
    with a tight bend in a small part (a blade's tip) the quantile is the bend's, and a
    direction that would bend the panels elsewhere by several percent gets a weight of a
    few thousandths (BladeX: 31 deg off in the middle, rp 2.6 % where 0.35 % follows the
    directions).

    Returns
    -------
    theta : (nc,) angle of ``d1`` in the cell frame ``(f1, f2)``
    weight : (nc,) ``min(1, ((k1 - k2) / ref)^2)``, ``ref`` the ``ref_quantile`` of
        ``k1 - k2`` over the face (with ``panel``, see above); 0 on inactive cells
    anis : (nc,) ``k1 - k2`` (1/length)
    """
    c = surface.curvature(grid.uvc) if curv is None else curv
    anis = np.nan_to_num(c.k1 - c.k2)
    theta = _frame_angle(grid, c.d1)
    act = _face_cells(grid)
    ref = float(np.quantile(anis[act], ref_quantile)) if act.any() else 0.0
    if panel is not None and panel > 0 and act.any() and np.quantile(anis[act], 0.5) < MEDIAN_SHARE * ref:
        ref = min(ref, TRUSTED_ANISOTROPY / panel)
    # a direction is worth following only where k1 - k2 is a fair part of the curvature
    kappa = max(float(np.quantile(np.maximum(np.abs(c.k1), np.abs(c.k2))[act], 0.95)) if act.any() else 0.0,
                1.0 / surface.size)
    if ref < 1e-3 * kappa:  # flat or spherical all over: no curvature net worth having
        ref = 0.0
    weight = np.zeros_like(anis) if ref <= 0 else np.minimum(1.0, (anis / ref) ** 2)
    weight[anis < 1e-3 * kappa] = 0.0
    weight[~grid.active.ravel()] = 0.0
    return theta, weight, anis


def _cell_adjacency(grid: DomainGrid):
    """Pairs of active cells sharing an edge, ``(E, 2)``, and the dual-edge weights ``(E,)``."""
    nu, nv = grid.shape
    idx = np.arange(nu * nv).reshape(nu, nv)
    act = grid.active
    pairs, w = [], []
    for a, b, axis in ((idx[:-1, :], idx[1:, :], 0), (idx[:, :-1], idx[:, 1:], 1)):
        ok = (act[:-1, :] & act[1:, :]) if axis == 0 else (act[:, :-1] & act[:, 1:])
        pairs.append(np.column_stack([a[ok], b[ok]]))
    E = np.concatenate(pairs)
    # cotangent-like weight of a grid: dual edge length / primal distance, from 3D sizes
    su = np.linalg.norm(grid.Su, axis=1) * np.repeat(np.diff(grid.us), nv)
    sv = np.linalg.norm(grid.Sv, axis=1) * np.tile(np.diff(grid.vs), nu)
    n0 = len(pairs[0])
    w = np.empty(len(E))
    i, j = E[:n0].T
    w[:n0] = 0.5 * (sv[i] + sv[j]) / (0.5 * (su[i] + su[j]))
    i, j = E[n0:].T
    w[n0:] = 0.5 * (su[i] + su[j]) / (0.5 * (sv[i] + sv[j]))
    return E, np.clip(np.nan_to_num(w, nan=1.0), 1e-3, 1e3)


def _connection(grid: DomainGrid, E):
    """Rotation angle taking frame coordinates of cell ``j`` to those of cell ``i``, per pair."""
    i, j = E.T
    f1i, f2i, f1j, f2j = grid.f1[i], grid.f2[i], grid.f1[j], grid.f2[j]
    c = np.einsum("ij,ij->i", f1j, f1i) + np.einsum("ij,ij->i", f2j, f2i)
    s = np.einsum("ij,ij->i", f1j, f2i) - np.einsum("ij,ij->i", f2j, f1i)
    return np.arctan2(s, c)


def _active_index(grid: DomainGrid):
    nc = len(grid.uvc)
    act = np.flatnonzero(grid.active.ravel())
    loc = -np.ones(nc, int)
    loc[act] = np.arange(len(act))
    return act, loc


def cross_field(grid: DomainGrid, theta, weight, length: float, extra=None):
    """The smoothest cross field (four-fold directions) near the principal directions.

    Edges along either principal direction make planar quads, so the layout needs a cross
    field, not a vector field: with ``W = exp(4 i psi)`` (Knoeppel et al. 2013) it minimises
    ``sum_i A_i w_i |W_i - exp(4 i theta_i)|^2 + length^2 sum_ij w_ij |W_i - exp(4 i rho_ij) W_j|^2``
    (one sparse Hermitian solve); where ``w`` vanishes (flat or spherical regions) the
    directions are continued smoothly from the surroundings. ``extra``: optional
    ``(theta_b (nc,), weight_b (nc,))``, a second data term of the same form (the boundary's
    tangents, :func:`pqcad.topology.singularities.boundary_directions`).

    Returns
    -------
    psi : (nc,) one direction of the cross in each cell frame (0 on inactive cells)
    """
    act, loc = _active_index(grid)
    m = len(act)
    A = grid.area[act]
    E, we = _cell_adjacency(grid)
    rho = _connection(grid, E)
    a, b = loc[E[:, 0]], loc[E[:, 1]]
    we = we * length ** 2
    c = A * weight[act] + 1e-6 * A  # a whisper of data everywhere keeps the system regular
    rhs = c * np.exp(4j * theta[act])
    if extra is not None:
        cb = A * extra[1][act]
        c, rhs = c + cb, rhs + cb * np.exp(4j * extra[0][act])
    diag = c + np.bincount(a, we, m) + np.bincount(b, we, m)
    r4 = np.exp(4j * rho)
    H = sp.csc_matrix((np.concatenate([diag, -we * r4, -we * np.conj(r4)]),
                       (np.concatenate([np.arange(m), a, b]), np.concatenate([np.arange(m), b, a]))),
                      shape=(m, m))
    W = spsolve(H, rhs)
    psi = np.zeros(len(grid.uvc))
    psi[act] = np.angle(W) / 4.0
    return psi


def smooth_vector_field(grid: DomainGrid, theta, weight, length: float):
    """The smoothest unit vector field aligned (up to sign) with the directions ``theta``.

    Minimises ``sum_i A_i w_i (z_i . d_i^perp)^2 + length^2 sum_ij w_ij |z_i - R_ij z_j|^2``
    over ``sum_i A_i |z_i|^2 = 1`` (smallest generalised eigenvector); ``length`` is how far
    the field is smoothed (about the crude edge).

    Returns
    -------
    phi : (nc,) angle of the field in each cell frame (0 on inactive cells)
    mag : (nc,) its magnitude relative to the area-weighted rms (low where the field had to
        bend away from the directions, e.g. around umbilics)
    """
    nc = len(grid.uvc)
    act, loc = _active_index(grid)
    m = len(act)
    A = grid.area[act]
    px, py = -np.sin(theta[act]), np.cos(theta[act])  # d^perp
    wa = A * weight[act]
    i2 = 2 * np.arange(m)
    rows = [i2, i2, i2 + 1, i2 + 1]
    cols = [i2, i2 + 1, i2, i2 + 1]
    vals = [wa * px * px, wa * px * py, wa * py * px, wa * py * py]
    E, we = _cell_adjacency(grid)
    rho = _connection(grid, E)
    a, b = loc[E[:, 0]], loc[E[:, 1]]
    cr, sr = np.cos(rho), np.sin(rho)
    we = we * length ** 2
    # w |z_a - R z_b|^2 = w (z_a.z_a + z_b.z_b - 2 z_a^T R z_b)
    for k in (0, 1):
        rows += [2 * a + k, 2 * b + k]
        cols += [2 * a + k, 2 * b + k]
        vals += [we, we]
    R = ((cr, -sr), (sr, cr))
    for k in (0, 1):
        for l in (0, 1):
            rows += [2 * a + k, 2 * b + l]
            cols += [2 * b + l, 2 * a + k]
            vals += [-we * R[k][l], -we * R[k][l]]
    H = sp.csc_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(2 * m, 2 * m))
    M = sp.diags(np.repeat(A, 2)).tocsc()
    scale = float(H.diagonal().mean() / max(np.repeat(A, 2).mean(), 1e-300))
    # a fixed start vector (ARPACK's default is random) and sign: the same field every run
    _, vec = eigsh(H, k=1, M=M, sigma=-1e-3 * scale, which="LM", v0=np.ones(2 * m))
    z = vec[:, 0] * (1.0 if vec[np.argmax(np.abs(vec[:, 0])), 0] >= 0 else -1.0)
    z = z.reshape(m, 2)
    phi = np.zeros(nc)
    mag = np.zeros(nc)
    phi[act] = np.arctan2(z[:, 1], z[:, 0])
    r = np.hypot(z[:, 0], z[:, 1])
    mag[act] = r / max(np.sqrt(np.sum(A * r * r) / A.sum()), 1e-300)
    return phi, mag


def _nearest_branch(psi, phi):
    """The direction ``psi + k pi/2`` nearest to ``phi`` (as lines, i.e. modulo pi)."""
    k = np.round((phi - psi) / (np.pi / 2))
    return psi + k * np.pi / 2


def comb_branches(grid: DomainGrid, psi, weight):
    """One branch of the cross field ``psi`` per cell, continuous from cell to cell.

    Grown from the most anisotropic cell (its branch the one nearest to the parameter
    direction ``f1``) over the cell adjacency, most anisotropic cells first (Prim's order):
    each cell takes the branch nearest to its neighbour's, carried across by the frame
    connection, so the branch can only jump where the fronts meet in weak cells (around
    umbilics). Choosing each cell's branch nearest to ``f1`` instead breaks a face whose
    principal directions run at 45 deg to its parameter lines (a hyperbolic paraboloid over
    its rulings) into patches of both branches, and the field then winds round the face.

    Parameters
    ----------
    psi : (nc,) one direction of the cross per cell (cell frame), :func:`cross_field`
    weight : (nc,) anisotropy weight

    Returns
    -------
    phi : (nc,) ``psi + k pi / 2`` per cell (inactive cells keep ``psi``)
    """
    import heapq

    E, _ = _cell_adjacency(grid)
    rho = _connection(grid, E)
    nc = len(psi)
    # both directions of each pair: (cell, neighbour, angle offset from cell to neighbour)
    src = np.concatenate([E[:, 0], E[:, 1]])
    dst = np.concatenate([E[:, 1], E[:, 0]])
    off = np.concatenate([-rho, rho])
    order = np.argsort(src, kind="stable")
    src, dst, off = src[order], dst[order], off[order]
    start = np.searchsorted(src, np.arange(nc + 1))
    phi = np.array(psi, float)
    done = ~grid.active.ravel().copy()
    w = np.nan_to_num(np.asarray(weight, float))
    for root in np.argsort(-w, kind="stable"):
        if done[root]:
            continue
        phi[root] = _nearest_branch(psi[root], 0.0)
        heap = [(0.0, int(root), float(phi[root]))]
        while heap:
            _, c, want = heapq.heappop(heap)
            if done[c]:
                continue
            done[c] = True
            phi[c] = _nearest_branch(psi[c], want)
            for k in range(start[c], start[c + 1]):
                if not done[dst[k]]:
                    heapq.heappush(heap, (-w[dst[k]], int(dst[k]), phi[c] + off[k]))
    return phi


def aligned_vector_field(grid: DomainGrid, theta, weight, length: float, rounds: int = 6, start: str = "parameter"):
    """A smooth vector field following, in each cell, the nearest branch of the cross field.

    Starts from the branch nearest to the parameter direction ``f1`` in each cell
    (``start="parameter"``) or from the combed branches (``start="combed"``,
    :func:`comb_branches`: for principal directions near 45 deg to the parameter lines,
    where the nearest branch is a toss-up from cell to cell), and alternates
    :func:`smooth_vector_field` against the chosen branches with re-choosing them, so that
    the field turns from one principal direction to the other where it must (around
    umbilics) in the cells where that costs least.

    Returns
    -------
    phi, mag : as :func:`smooth_vector_field`
    """
    psi = cross_field(grid, theta, weight, length)
    phi = comb_branches(grid, psi, weight) if start == "combed" else np.zeros_like(psi)
    mag = np.ones_like(psi)
    for _ in range(rounds):
        d = _nearest_branch(psi, phi)
        phi_new, mag = smooth_vector_field(grid, d, weight + 1e-3, length)
        changed = np.any(np.abs(np.round((_nearest_branch(psi, phi_new) - d) / (np.pi / 2))) > 0)
        phi = phi_new
        if not changed:
            break
    return phi, mag


def _frame_to_uv(grid: DomainGrid, phi):
    """uv vectors ``(nc, 2)`` whose 3D images are the unit directions at angle ``phi``."""
    a = np.cos(phi)[:, None] * grid.f1 + np.sin(phi)[:, None] * grid.f2
    E = np.einsum("ij,ij->i", grid.Su, grid.Su)
    Fm = np.einsum("ij,ij->i", grid.Su, grid.Sv)
    G = np.einsum("ij,ij->i", grid.Sv, grid.Sv)
    ra, rb = np.einsum("ij,ij->i", grid.Su, a), np.einsum("ij,ij->i", grid.Sv, a)
    det = E * G - Fm * Fm
    det = np.where(np.abs(det) > 0, det, 1.0)
    return np.column_stack([(G * ra - Fm * rb) / det, (E * rb - Fm * ra) / det])


def _gradient_operators(grid: DomainGrid):
    """Sparse ``Du, Dv (nc, n_nodes)``: the bilinear gradient at each cell centre."""
    nu, nv = grid.shape
    node = grid.node_index()
    c = np.arange(nu * nv)
    i, j = np.divmod(c, nv)
    du = np.diff(grid.us)[i]
    dv = np.diff(grid.vs)[j]
    n00, n10, n01, n11 = node[i, j], node[i + 1, j], node[i, j + 1], node[i + 1, j + 1]
    N = node.size
    rows = np.repeat(c, 4)
    Du = sp.csr_matrix((np.column_stack([-1 / (2 * du), 1 / (2 * du), -1 / (2 * du), 1 / (2 * du)]).ravel(),
                        (rows, np.column_stack([n00, n10, n01, n11]).ravel())), shape=(len(c), N))
    Dv = sp.csr_matrix((np.column_stack([-1 / (2 * dv), -1 / (2 * dv), 1 / (2 * dv), 1 / (2 * dv)]).ravel(),
                        (rows, np.column_stack([n00, n10, n01, n11]).ravel())), shape=(len(c), N))
    return Du, Dv


def fit_coordinate(grid: DomainGrid, phi, trust, scale_weight: float = 0.3):
    """A coordinate increasing at unit rate along the field ``phi`` and constant across it.

    Weighted least squares over the active cells, each weighted by its area:
    ``trust (D_b s)^2 + scale_weight (D_a s - 1)^2`` with ``a`` the field direction and
    ``b`` its perpendicular. ``trust`` (per cell, e.g. the anisotropy weight times the
    field's magnitude) says where following the field matters; elsewhere the unit rate wins
    and keeps the cells at the crude edge.

    Returns
    -------
    s : (nu + 1, nv + 1) node values (mean zero over the active nodes)
    """
    Du, Dv = _gradient_operators(grid)
    act = np.flatnonzero(grid.active.ravel())
    ea = _frame_to_uv(grid, phi)[act]
    eb = _frame_to_uv(grid, phi + np.pi / 2)[act]
    Du, Dv = Du[act], Dv[act]
    A = grid.area[act]
    Da = sp.diags(ea[:, 0]) @ Du + sp.diags(ea[:, 1]) @ Dv
    Db = sp.diags(eb[:, 0]) @ Du + sp.diags(eb[:, 1]) @ Dv
    W1, W2 = sp.diags(A * scale_weight), sp.diags(A * np.clip(trust[act], 1e-3, None))
    used = np.unique(np.concatenate([Du.indices, Dv.indices]))
    N = Du.shape[1]
    Hm = (Da.T @ W1 @ Da + Db.T @ W2 @ Db).tocsr()
    rhs = Da.T @ (A * scale_weight)
    keep = np.zeros(N, bool)
    keep[used] = True
    Hk = Hm[keep][:, keep]
    gauge = 1e-9 * float(Hk.diagonal().mean())  # fixes the free constant, whatever the unit
    Hk = Hk + gauge * sp.identity(int(keep.sum()))
    s = np.zeros(N)
    s[keep] = spsolve(Hk.tocsc(), rhs[keep])
    s[keep] -= s[keep].mean()
    return s.reshape(len(grid.us), len(grid.vs))


def jacobian_ok(grid: DomainGrid, S, T, min_ratio: float = 0.02):
    """Whether ``(u, v) -> (s, t)`` keeps its orientation on every cell touching the face.

    Returns
    -------
    ok : bool
    sign : +1 or -1, the orientation of the map
    bad : (nc,) bool cells that fold or collapse (``det`` below ``min_ratio`` of the median)
    """
    Du, Dv = _gradient_operators(grid)
    s, t = S.ravel(), T.ravel()
    det = (Du @ s) * (Dv @ t) - (Dv @ s) * (Du @ t)
    act = grid.touch.ravel().copy()
    if act.any():  # cells of (nearly) no area, along a collapsed edge, carry no layout
        act &= grid.area >= 0.02 * float(np.median(grid.area[act]))
    med = float(np.median(det[act])) if act.any() else 0.0
    sign = 1.0 if med >= 0 else -1.0
    bad = act & (det * sign < min_ratio * abs(med))
    return (not bad.any()) and med != 0.0, sign, bad


def covers_once(grid: DomainGrid, S, T, loops_st, max_ratio: float = 1.5) -> bool:
    """Whether ``(u, v) -> (s, t)`` covers its image once, not twice or more.

    A map can keep its orientation on every cell and still wrap round (a field that turns
    by a right angle across the face gives ``(s, t) ~ (x y, x^2 - y^2)``, a double cover).
    Each trim loop's image must turn once (turning number +-1: a double cover runs round
    twice), and the area swept by the cells inside the face, ``sum |det| du dv``, must not
    exceed the area enclosed by the loops' images.

    Parameters
    ----------
    S, T : (nu + 1, nv + 1) node values
    loops_st : list of (k, 2) the trim loops' images in (s, t)
    max_ratio : swept over enclosed area above which the map covers some region twice
    """
    Du, Dv = _gradient_operators(grid)
    s, t = S.ravel(), T.ravel()
    det = (Du @ s) * (Dv @ t) - (Dv @ s) * (Du @ t)
    cell = np.outer(np.diff(grid.us), np.diff(grid.vs)).ravel()
    inside = grid.inside.ravel()
    for P in loops_st:
        d = np.diff(np.vstack([P, P[:1]]), axis=0)
        d = d[np.hypot(d[:, 0], d[:, 1]) > 0]
        a = np.arctan2(d[:, 1], d[:, 0])
        turn = np.angle(np.exp(1j * np.diff(np.append(a, a[0])))).sum() / (2 * np.pi)
        if abs(round(turn)) != 1:
            return False
    swept = float(np.sum(np.abs(det[inside]) * cell[inside]))
    enclosed = abs(sum(0.5 * float(np.sum(P[:, 0] * np.roll(P[:, 1], -1) - np.roll(P[:, 0], -1) * P[:, 1]))
                       for P in loops_st))
    return swept <= max_ratio * enclosed


def alignment_report(grid: DomainGrid, S, theta, weight) -> dict:
    """Anisotropy-weighted mean angle (deg) of the iso-lines of ``S`` and of the parameter
    lines to the nearest principal direction, over the cells inside the face."""
    ang = _frame_angle(grid, _isoline_directions(grid, S))
    dev = lambda x: np.abs(((x - theta + np.pi / 4) % (np.pi / 2)) - np.pi / 4)
    act = grid.inside.ravel()
    w = weight[act]
    if w.sum() <= 0:
        return {"alignment_deg": 0.0, "grid_alignment_deg": 0.0}
    return {"alignment_deg": float(np.degrees(np.sum(w * dev(ang)[act]) / w.sum())),
            "grid_alignment_deg": float(np.degrees(np.sum(w * dev(np.zeros_like(theta))[act]) / w.sum()))}


def conjugate_directions(surface, grid: DomainGrid, phi, min_angle_deg: float = 60.0, curv=None):
    """The direction conjugate to ``phi`` in each cell: ``II(a, b) = 0`` for ``a`` at ``phi``.

    A net of two conjugate families makes planar quads whatever its first family (the
    lines of curvature are the one orthogonal conjugate net): so the second family need not
    be square to a field smoothed away from the principal directions. In the principal
    frame ``a = (cos al, sin al)`` has the conjugate ``b ~ (-k2 sin al, k1 cos al)``; where
    the surface is flat (``b`` vanishes) or ``b`` nears ``a`` (``a`` near an asymptotic
    direction of a saddle) the angle from ``a`` to ``b`` is held in
    ``[min_angle_deg, 180 - min_angle_deg]``. ``b`` is oriented within 90 deg of ``a``'s
    left perpendicular, as ``phi + pi/2``. ``curv``: the surface's curvature at
    ``grid.uvc``, if already evaluated.

    Returns
    -------
    beta : (nc,) angle of ``b`` in each cell frame
    """
    c = surface.curvature(grid.uvc) if curv is None else curv
    k1, k2 = np.nan_to_num(c.k1), np.nan_to_num(c.k2)
    al = phi - _frame_angle(grid, c.d1)
    km = np.maximum(np.maximum(np.abs(k1), np.abs(k2)), 1e-300)
    bx, by = -k2 * np.sin(al) / km, k1 * np.cos(al) / km
    flat = np.hypot(bx, by) < 1e-3
    bx, by = np.where(flat, -np.sin(al), bx), np.where(flat, np.cos(al), by)
    gam = np.arctan2(by, bx) - al  # angle from a to b, as a line: into (0, pi)
    gam = np.mod(gam, np.pi)
    lo = np.radians(min_angle_deg)
    gam = np.clip(gam, lo, np.pi - lo)
    beta = phi + gam
    beta[~grid.active.ravel()] = phi[~grid.active.ravel()] + np.pi / 2
    return beta


def _rate(grid: DomainGrid, S, ang):
    """``(nc,)`` the derivative of ``S`` per unit 3D length in the direction at ``ang``."""
    Du, Dv = _gradient_operators(grid)
    e = _frame_to_uv(grid, ang)
    return (Du @ S.ravel()) * e[:, 0] + (Dv @ S.ravel()) * e[:, 1]


def unit_rate(grid: DomainGrid, S, ang):
    """``S`` scaled so that its area-weighted median rate along ``ang`` over the cells inside
    the face is one: a lattice of spacing ``L`` in ``S`` then has the crude edge ``L`` where
    the rate is the typical one (a fit that follows its directions first lets the rate
    drift from one).

    Returns
    -------
    S : (nu + 1, nv + 1)
    """
    act = _face_cells(grid)
    r = np.abs(_rate(grid, S, ang))[act]
    if not len(r):
        return S
    o = np.argsort(r)
    w = np.cumsum(grid.area[act][o])
    med = float(r[o][np.searchsorted(w, 0.5 * w[-1])])
    return S / med if med > 0 else S


def _second_form(c, x, y):
    """``II(x, y)`` per row from principal curvatures ``c`` (k1, k2, d1, d2)."""
    dot = lambda a, b: np.einsum("ij,ij->i", a, b)
    return c.k1 * dot(x, c.d1) * dot(y, c.d1) + c.k2 * dot(x, c.d2) * dot(y, c.d2)


def conjugacy_report(surface, grid: DomainGrid, S, T, curv=None) -> dict:
    """How far the iso-lines of ``S`` and ``T`` (and the parameter lines) are from a conjugate net.

    Per cell inside the face ``|II(a, b)| / (max(|k1|, |k2|) |a| |b|)`` for the two iso-line
    directions ``a``, ``b``: 0 on a conjugate net (planar quads in the limit), about
    ``|k1 - k2| / (2 max |k|)`` for lines at 45 deg to the principal directions. The median
    over the cells with a curvature (``max |k|`` above a thousandth of its 95th percentile).
    ``curv``: the surface's curvature at ``grid.uvc``, if already evaluated.
    """
    c = surface.curvature(grid.uvc) if curv is None else curv
    km = np.nan_to_num(np.maximum(np.abs(c.k1), np.abs(c.k2)))
    act = _face_cells(grid)
    act = act & (km > 1e-3 * max(float(np.quantile(km[act], 0.95)) if act.any() else 0.0, 1e-300))
    if not act.any():
        return {"conjugacy": 0.0, "grid_conjugacy": 0.0}

    def measure(a, b):
        r = np.abs(np.nan_to_num(_second_form(c, a, b))) / (km * np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1)
                                                            + 1e-300)
        return float(np.median(r[act]))

    return {"conjugacy": measure(_isoline_directions(grid, S), _isoline_directions(grid, T)),
            "grid_conjugacy": measure(grid.Su, grid.Sv)}
