"""A structured crude grid in fitted curvature coordinates, conforming to a four-sided face.

For an untrimmed face (its boundary the four sides of the parameter rectangle) the
coordinates ``s``, ``t`` of :mod:`pqcad.topology.field` are fitted with the sides held:
``s = 0`` on ``u = u0`` and ``s = 1`` on ``u = u1``, ``t = 0`` / ``1`` on ``v = v0`` / ``v1``.
Inside, ``s`` is constant along the field's second direction and ``t`` along its first
wherever the principal directions are worth following, so the iso-lines of ``s`` and
``t`` run along the lines of curvature from side to side. The crude mesh is the grid of
those iso-lines, ``n_s x n_t`` cells with ``n = round(length / crude edge)`` for each
direction separately: a narrow face gets fewer cells across, never a ring of non-quads, so
it can be laid at any number of subdivision levels, down to 0 (the panels themselves).
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import spsolve

from pqcad.topology import field as fd
from pqcad.topology.field import _frame_to_uv, _gradient_operators
from pqcad.topology.grids import _guard_size, crude_edge_length
from pqcad.topology.quadmesh import _simple, LayoutError, StMap


def fit_conforming(grid, phi, trust, fixed_lo, fixed_hi, length: float, scale_weight: float = 1.0):
    """A coordinate 0 on the nodes ``fixed_lo``, 1 on ``fixed_hi``, rising along the field.

    Least squares over the active cells (area-weighted) of
    ``trust (D_b s)^2 + scale_weight (D_a s - 1 / length)^2``, ``a`` the field direction
    ``phi`` and ``b`` its perpendicular, with the two sides held (Dirichlet).

    Parameters
    ----------
    grid : :class:`pqcad.topology.field.DomainGrid`
    phi, trust : (nc,) field angle and the weight of following it, per cell
    fixed_lo, fixed_hi : node numbers held at 0 and 1
    length : 3D distance between the two sides (the unit rate is ``1 / length``)

    Returns
    -------
    s : (nu + 1, nv + 1) node values
    """
    Du, Dv = _gradient_operators(grid)
    act = np.flatnonzero(grid.active.ravel())
    ea = _frame_to_uv(grid, phi)[act]
    eb = _frame_to_uv(grid, phi + np.pi / 2)[act]
    Du, Dv = Du[act], Dv[act]
    A = grid.area[act] / max(float(grid.area[act].mean()), 1e-300)
    Da = sp.diags(ea[:, 0]) @ Du + sp.diags(ea[:, 1]) @ Dv
    Db = sp.diags(eb[:, 0]) @ Du + sp.diags(eb[:, 1]) @ Dv
    W1 = sp.diags(A * scale_weight)
    W2 = sp.diags(A * np.clip(trust[act], 1e-3, None))
    H = (Da.T @ W1 @ Da + Db.T @ W2 @ Db).tocsr()
    rhs = Da.T @ (A * scale_weight / length)
    N = H.shape[0]
    val = np.full(N, np.nan)
    val[np.asarray(fixed_lo)] = 0.0
    val[np.asarray(fixed_hi)] = 1.0
    fixed = np.isfinite(val)
    used = np.zeros(N, bool)
    used[np.unique(np.concatenate([Du.indices, Dv.indices]))] = True
    free = used & ~fixed
    s = np.where(fixed, val, 0.0)
    Hff = H[free][:, free] + 1e-12 * float(H.diagonal().mean()) * sp.identity(int(free.sum()))
    s[free] = spsolve(Hff.tocsc(), rhs[free] - H[free][:, fixed] @ val[fixed])
    return s.reshape(len(grid.us), len(grid.vs))


def _side_uv(grid, X, side_values, along_u: bool, index: int):
    """Parameters on one side of the domain where the coordinate ``X`` takes ``side_values``.

    ``along_u``: the side is the node row ``j = index`` (v fixed), else the column ``i = index``.
    """
    if along_u:
        x, par, fixed = X[:, index], grid.us, grid.vs[index]
    else:
        x, par, fixed = X[index, :], grid.vs, grid.us[index]
    if not np.all(np.diff(x) > 0):
        raise LayoutError("the curvature coordinates are not monotone along a side of the face")
    p = np.interp(side_values, x, par)
    return np.column_stack([p, np.full(len(p), fixed)]) if along_u else np.column_stack([np.full(len(p), fixed), p])


def structured_layout(surface, panel_size: float, levels: int, smoothing=(0.15, 0.25, 0.5, 1.0),
                      min_cells: int = 1):
    """A crude grid of fitted curvature lines on an untrimmed four-sided face.

    Parameters
    ----------
    surface : Surface (untrimmed, no collapsed edge)
    panel_size, levels : the crude edge is ``panel_size * 2**levels``
    smoothing : field smoothing lengths (in crude edges) tried in turn, the first whose
        map is injective and whose cells pass (angle >= 20 deg, edge >= 0.3 crude edges) wins
    min_cells : fewest cells in each direction

    Returns
    -------
    V : (n, 3), F : (m, 4), uv : (n, 2), info dict (``cells``: (n_s, n_t), ``smoothing``,
    ``alignment_deg``, ``grid_alignment_deg``)

    Raises
    ------
    LayoutError where no smoothing gives valid cells.
    """
    if surface.trimmed:
        raise LayoutError("the structured layout needs an untrimmed four-sided face", final=True)
    edge = crude_edge_length(panel_size, levels)
    _guard_size(surface, edge)
    g = fd.sample_grid(surface, min(edge, panel_size * 2) / 3.0)
    theta, weight, _ = fd.principal_directions(surface, g)
    if not weight.any():
        raise LayoutError("the face has no curvature direction worth following (flat or spherical)", final=True)
    Lu, Lv = fd._arclength_knots(surface, 0, 1)[1], fd._arclength_knots(surface, 1, 1)[1]
    ns, nt = max(min_cells, int(round(Lu / edge))), max(min_cells, int(round(Lv / edge)))
    node = g.node_index()
    why = "no smoothing gives an injective map"
    for lf in smoothing:
        phi, mag = fd.aligned_vector_field(g, theta, weight, lf * edge)
        trust = weight * np.clip(mag, 0.0, 1.0)
        try:
            V, F, uv = _grid_of(surface, g, node, phi, trust, (Lu, Lv), (ns, nt))
        except LayoutError as e:
            why = str(e)
            continue
        if not _cells_valid(V, F, uv, edge):
            why = f"cells of the {ns} x {nt} curvature grid are slivers at smoothing {lf}"
            continue
        S = fit_conforming(g, phi, trust, node[0], node[-1], Lu)
        info = {"smoothing": lf, "cells": [ns, nt], **fd.alignment_report(g, S, theta, weight)}
        return V, F, uv, info
    raise LayoutError(why)


def _grid_of(surface, g, node, phi, trust, lengths, counts):
    """The ``counts`` grid of iso-lines of the conforming coordinates; uv found by inversion."""
    S = fit_conforming(g, phi, trust, node[0], node[-1], lengths[0])
    T = fit_conforming(g, phi + np.pi / 2, trust, node[:, 0], node[:, -1], lengths[1])
    ok, _, bad = fd.jacobian_ok(g, S, T)
    if not ok:
        raise LayoutError(f"the conforming curvature map folds in {int(bad.sum())} cell(s)")
    ns, nt = counts
    a, b = np.linspace(0, 1, ns + 1), np.linspace(0, 1, nt + 1)
    A, B = np.meshgrid(a, b, indexing="ij")
    st = np.column_stack([A.ravel(), B.ravel()])
    uv = StMap(g.us, g.vs, S, T, g.active).to_uv(st).reshape(ns + 1, nt + 1, 2)
    # the sides and corners exactly on the boundary (1D inversion along each side)
    uv[:, 0] = _side_uv(g, S, a, True, 0)
    uv[:, -1] = _side_uv(g, S, a, True, -1)
    uv[0, :] = _side_uv(g, T, b, False, 0)
    uv[-1, :] = _side_uv(g, T, b, False, -1)
    u0, u1, v0, v1 = surface.bounds
    uv[0, 0], uv[-1, 0], uv[0, -1], uv[-1, -1] = (u0, v0), (u1, v0), (u0, v1), (u1, v1)
    uv = uv.reshape(-1, 2)
    if not np.isfinite(uv).all():
        raise LayoutError("a node of the curvature grid is outside the fitted map")
    idx = np.arange((ns + 1) * (nt + 1)).reshape(ns + 1, nt + 1)
    F = np.stack([idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]], axis=-1).reshape(-1, 4)
    Q = uv[F]
    area = 0.5 * np.sum(Q[:, :, 0] * np.roll(Q[:, :, 1], -1, axis=1) - np.roll(Q[:, :, 0], -1, axis=1) * Q[:, :, 1],
                        axis=1)
    if not np.all(area > 0):
        raise LayoutError(f"{int((area <= 0).sum())} cell(s) of the curvature grid fold in (u, v)")
    if surface.sign < 0:
        F = F[:, ::-1]
    return surface.points(uv), F, uv


def _cells_valid(V, F, uv, L, min_angle_deg: float = 20.0, min_edge: float = 0.3) -> bool:
    """Every quad: convex-enough corners (3D angle) and no short edge, simple in (u, v)."""
    P = V[F]
    e = np.roll(P, -1, axis=1) - P
    ln = np.linalg.norm(e, axis=2)
    cosang = np.einsum("mki,mki->mk", -np.roll(e, 1, axis=1), e) / np.maximum(np.roll(ln, 1, axis=1) * ln, 1e-300)
    if np.degrees(np.arccos(np.clip(cosang, -1, 1))).min() < min_angle_deg or ln.min() < min_edge * L:
        return False
    return all(_simple(uv[f]) for f in F)
