"""The crude edge, the iso-parametric grid layouts (trimmed, plain, welded at poles,
translational) and the check of a user's crude mesh.
"""
from __future__ import annotations

import numpy as np

from pqcad.errors import InputError
from pqcad.mesh import merge_close_vertices, validate
from pqcad.topology.field import _arclength_knots, fit_coordinate, sample_grid
from pqcad.topology.quadmesh import RingOptions, StMap, lattice_mesh


def crude_edge_length(panel_size: float, levels: int) -> float:
    """Crude edge length for a target panel edge after ``levels`` subdivisions (eq. 4.10)."""
    if not panel_size > 0:
        raise InputError(f"panel size must be positive, got {panel_size!r}")
    if int(levels) != levels or levels < 0:
        raise InputError(f"levels must be a non-negative integer, got {levels!r}")
    return float(panel_size) * 2.0 ** int(levels)


def _arclength_params(surface, along: int, fixed: float, n_div: int, samples: int = 600):
    """Parameters dividing an iso-line into ``n_div`` pieces of equal 3D length."""
    u0, u1, v0, v1 = surface.bounds
    t = np.linspace(*(surface.bounds[0:2] if along == 0 else surface.bounds[2:4]), samples)
    uv = np.column_stack([t, np.full(samples, fixed)]) if along == 0 else np.column_stack([np.full(samples, fixed), t])
    P = surface.points(uv)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))])
    target = np.linspace(0, s[-1], n_div + 1)
    return np.interp(target, s, t), float(s[-1])


def iso_length(surface, along: int, n_lines: int = 5) -> float:
    u0, u1, v0, v1 = surface.bounds
    lens = []
    for f in np.linspace(0.1, 0.9, n_lines):
        fixed = (v0 + f * (v1 - v0)) if along == 0 else (u0 + f * (u1 - u0))
        lens.append(_arclength_params(surface, along, fixed, 1)[1])
    return float(np.mean(lens))


_iso_length = iso_length  # the name inside the package


def grid_layout(surface, panel_size: float, levels: int, options=None):
    """An iso-parametric crude mesh sized for ``panel_size`` after ``levels`` subdivisions.

    Cells of equal 3D arclength along u and v (the lattice of
    :func:`pqcad.topology.quadmesh.lattice_mesh` on the arclength coordinates), with a
    boundary ring that follows trims, holes and collapsed edges (no cell thinner than
    ``0.3`` crude edges or with an angle below 20 deg). On an untrimmed face it is the
    regular grid. Falls back to :func:`iso_grid_layout` (and says so in the result's
    ``info``) where no valid ring exists.

    Returns
    -------
    V : (n, 3), F : (m, k) padded with -1, uv : (n, 2)
    """
    edge = crude_edge_length(panel_size, levels)
    _guard_size(surface, edge)
    g = sample_grid(surface, edge / 3.0)
    nu, nv = g.shape
    if has_collapsed_edge(surface):
        # arclength along the iso-lines would crowd the cells at a pole: metric coordinates
        # along the u lines and across them instead (the lattice then closes round the pole)
        zero, one = np.zeros(len(g.uvc)), np.ones(len(g.uvc))
        st = StMap(g.us, g.vs, fit_coordinate(g, zero, one), fit_coordinate(g, zero + np.pi / 2, one), g.active)
        return lattice_mesh(surface, st, edge, options or RingOptions())
    S, T = np.meshgrid(np.linspace(0.0, 1.0, nu + 1), np.linspace(0.0, 1.0, nv + 1), indexing="ij")
    Lu, Lv = _arclength_knots(surface, 0, 1)[1], _arclength_knots(surface, 1, 1)[1]
    st = StMap(g.us, g.vs, S * Lu, T * Lv, np.ones(g.shape, bool))
    return lattice_mesh(surface, st, edge, options or RingOptions(box_fit=True))


def has_collapsed_edge(surface) -> bool:
    """Whether a boundary edge of the face is collapsed to a point (a pole) in 3D."""
    return any(e.degenerated or float(np.linalg.norm(np.diff(e.points, axis=0), axis=1).sum()) < 1e-6 * surface.size
               for e in surface.boundary_edges)


def _guard_size(surface, edge):
    est = surface.area / edge ** 2
    if est > 200_000:
        raise InputError(f"about {est:.3g} crude cells: too fine, raise the panel size or the levels")


def iso_grid_layout(surface, panel_size: float, levels: int):
    """The plain iso-parametric grid (the fallback of :func:`grid_layout`).

    The u and v divisions are placed at equal 3D arclength along the middle iso-lines, and
    their number makes crude edges of about ``panel_size * 2**levels``. On a trimmed face,
    cells whose centre lies outside the face are dropped and the vertices of the kept cells
    that lie outside are moved to the nearest point of the face boundary.

    Returns
    -------
    V : (n, 3), F : (m, 4), uv : (n, 2)
    """
    edge = crude_edge_length(panel_size, levels)
    u0, u1, v0, v1 = surface.bounds
    Lu, Lv = _iso_length(surface, 0), _iso_length(surface, 1)
    nu, nv = max(1, int(round(Lu / edge))), max(1, int(round(Lv / edge)))
    if nu * nv > 200_000:
        raise InputError(f"a {nu} x {nv} crude grid is too fine: raise the panel size or the levels")
    us, _ = _arclength_params(surface, 0, 0.5 * (v0 + v1), nu)
    vs, _ = _arclength_params(surface, 1, 0.5 * (u0 + u1), nv)
    U, Vv = np.meshgrid(us, vs, indexing="ij")
    uv = np.column_stack([U.ravel(), Vv.ravel()])
    idx = np.arange((nu + 1) * (nv + 1)).reshape(nu + 1, nv + 1)
    F = np.stack([idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]], axis=-1).reshape(-1, 4)
    if surface.sign < 0:  # counter-clockwise about the face normal
        F = F[:, ::-1]
    if surface.trimmed:
        centres = uv[F].mean(axis=1)
        F = F[surface.contains(centres)]
        if len(F) == 0:
            raise InputError("no crude cell lies inside the trimmed face: lower the panel size or levels")
        used = np.unique(F)
        remap = -np.ones(len(uv), int)
        remap[used] = np.arange(len(used))
        uv, F = uv[used], remap[F]
        out = ~surface.contains(uv)
        if out.any():
            _, buv, _ = surface.closest_boundary_point(surface.points(uv[out]))
            uv[out] = buv
    V = surface.points(uv)
    if has_collapsed_edge(surface):
        V, F, uv = weld_poles(V, F, uv, 1e-9 * float(surface.size))
    return V, F, uv


def weld_poles(V, F, uv, tol: float):
    """One vertex for the grid nodes that coincide in 3D (a row collapsed to a pole): the
    cells there lose their repeated corner (a quad with a collapsed edge becomes a
    triangle; cells with fewer than three distinct corners are dropped), so no crude cell,
    and no subdivided one, has a zero-length edge.

    Parameters
    ----------
    V : (n, 3), F : (m, k) padded with -1, uv : (n, 2)
    tol : float: distance under which nodes are one

    Returns
    -------
    V : (n', 3), F : (m', k') padded with -1, uv : (n', 2): the first node of each group kept
    """
    W, G, new = merge_close_vertices(V, F, tol)
    first = np.full(len(W), len(V))
    np.minimum.at(first, new, np.arange(len(V)))  # the node each vertex keeps (the group's first)
    return W, G, np.asarray(uv)[first]


def translational_net(surface, panel_size: float):
    """An exactly planar quad mesh near the surface: the translation net of its two middle
    iso-lines, ``P_ij = A_i + B_j - O`` (every quad a parallelogram), at ``panel_size``.

    The start of the thesis's bottom-up method (5.8). On a trimmed face only the cells
    whose centre is inside are kept.

    Returns
    -------
    V : (n, 3), F : (m, 4), uv : (n, 2) (the parameters the net was made from)
    """
    if not panel_size > 0:
        raise InputError(f"panel size must be positive, got {panel_size!r}")
    u0, u1, v0, v1 = surface.bounds
    um, vm = 0.5 * (u0 + u1), 0.5 * (v0 + v1)
    nu = max(1, int(round(_iso_length(surface, 0) / panel_size)))
    nv = max(1, int(round(_iso_length(surface, 1) / panel_size)))
    if nu * nv > 2_000_000:
        raise InputError(f"a {nu} x {nv} net is too fine: raise the panel size")
    us, _ = _arclength_params(surface, 0, vm, nu)
    vs, _ = _arclength_params(surface, 1, um, nv)
    A = surface.points(np.column_stack([us, np.full(len(us), vm)]))
    B = surface.points(np.column_stack([np.full(len(vs), um), vs]))
    O = surface.points(np.array([[um, vm]]))[0]
    V = (A[:, None, :] + B[None, :, :] - O).reshape(-1, 3)
    U, W = np.meshgrid(us, vs, indexing="ij")
    uv = np.column_stack([U.ravel(), W.ravel()])
    idx = np.arange((nu + 1) * (nv + 1)).reshape(nu + 1, nv + 1)
    F = np.stack([idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]], axis=-1).reshape(-1, 4)
    if surface.sign < 0:
        F = F[:, ::-1]
    if surface.trimmed:
        F = F[surface.contains(uv[F].mean(axis=1))]
        used = np.unique(F)
        remap = -np.ones(len(V), int)
        remap[used] = np.arange(len(used))
        V, uv, F = V[used], uv[used], remap[F]
    return V, F, uv


def validate_crude(V, F, surface=None, tol: float | None = None, path=None) -> dict:
    """Check a user's crude mesh; with a surface, report how far its vertices are from it.

    Returns
    -------
    dict with ``max_distance``, ``far`` (indices farther than ``tol``, default 5% of the
    surface size) and ``uv`` of the closest points.
    """
    validate(V, F, path=path)
    if surface is None:
        return {"max_distance": None, "far": np.zeros(0, int), "uv": None}
    cp = surface.closest_point(V)
    tol = 0.05 * surface.size if tol is None else tol
    return {"max_distance": float(cp.distance.max()), "far": np.flatnonzero(cp.distance > tol), "uv": cp.uv}
