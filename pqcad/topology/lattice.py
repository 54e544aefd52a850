"""The curvature-aligned lattice: two fitted coordinates ``(s, t)`` along a smooth field near
the principal directions, a square lattice in them, a ring to the trims.
"""
from __future__ import annotations

import numpy as np

from pqcad.errors import InputError
from pqcad.topology import field as fd
from pqcad.topology.grids import _guard_size, crude_edge_length
from pqcad.topology.quadmesh import LayoutError, StMap, lattice_mesh


def aligned_layout(surface, panel_size: float, levels: int, smoothing=(0.15, 0.25, 0.5, 1.0), scale_weight=0.1,
                   ring=None, net: str = "orthogonal", trust: str = "face"):
    """A crude mesh whose edges follow the lines of principal curvature, valid by construction.

    Two coordinates ``(s, t)`` carry a square lattice of the crude edge; the boundary ring
    of :func:`pqcad.topology.quadmesh.lattice_mesh` closes it on trims, holes and corners.
    The iso-lines of ``t`` follow a smooth field near the principal directions
    (:mod:`pqcad.topology.field`: a smooth cross field continued through flat and spherical
    regions, a vector field taking the nearest branch). Those of ``s`` run square to it
    (``net="orthogonal"``, the thesis's net of curvature lines), or along the directions
    *conjugate* to it (``net="conjugate"``,
    :func:`pqcad.topology.field.conjugate_directions`): where the field is the principal one
    the two are the same, and where smoothing (umbilics, a noisy field) bends it away the
    conjugate net stays conjugate, so its quads stay near planar. Both are integrated by
    least squares (:func:`_fit_net`; the conjugate net follows the directions first,
    ``scale_weight`` of the unit-rate term, each coordinate then scaled to a median rate of
    one). The field is smoothed over ``smoothing`` crude edges, the least that keeps the
    map injective.

    Returns
    -------
    V, F, uv as :func:`grid_layout`, and a dict (``smoothing``; ``alignment_deg``: the
    anisotropy-weighted mean angle between the lattice lines of the field and the principal
    directions, ``grid_alignment_deg``: the same for the parameter lines;
    ``conjugacy`` and ``grid_conjugacy``: :func:`pqcad.topology.field.conjugacy_report`).
    ``ring``: the :class:`pqcad.topology.quadmesh.RingOptions` of the boundary ring (default
    rules). ``trust``: how the principal directions are weighted against smoothness
    (:func:`pqcad.topology.field.principal_directions`): ``"face"``, relative to the face's
    own anisotropy; ``"panel"``, fully where a misaligned panel would bend by about 1 %
    (a final LayoutError where that is the same field, the face's range of curvature being
    narrow).
    """
    if net not in ("conjugate", "orthogonal"):
        raise InputError(f"net must be 'conjugate' or 'orthogonal', got {net!r}")
    if trust not in ("face", "panel"):
        raise InputError(f"trust must be 'face' or 'panel', got {trust!r}")
    edge = crude_edge_length(panel_size, levels)
    _guard_size(surface, edge)
    g = fd.sample_grid(surface, edge / 3.0)
    curv = surface.curvature(g.uvc)  # once: the directions, the conjugate net and the report
    theta, weight, _ = fd.principal_directions(surface, g, curv=curv)
    if not weight.any():
        raise LayoutError("the face has no curvature direction worth following (flat or spherical)", final=True)
    if trust == "panel":
        w_face, weight = weight, fd.principal_directions(surface, g, curv=curv, panel=panel_size)[1]
        if np.array_equal(w_face, weight):
            raise LayoutError("the panel's trust in the directions is the face's", final=True)
    why = "no smoothing gives an injective map"
    loops_uv = surface.uv_loops
    for lf in smoothing:
        got, narrow = _aligned_try(surface, g, (theta, weight, curv), lf * edge, (scale_weight, net), edge, loops_uv,
                                   ring)
        if isinstance(got, str):
            if narrow is not None:
                raise narrow
            why = got
            continue
        V, F, uv, S, T = got
        info = {"smoothing": lf, "net": net, "trust": trust, **fd.alignment_report(g, T, theta, weight),
                **fd.conjugacy_report(surface, g, S, T, curv=curv)}
        return V, F, uv, info
    raise LayoutError(why)


def _aligned_try(surface, g, field, length, fit, edge, loops_uv, ring=None):
    """One smoothing of :func:`aligned_layout`: the lattice from the field started at the
    parameter directions, else from the combed branches
    (:func:`pqcad.topology.field.comb_branches`; a face whose principal directions run near
    45 deg to its parameter lines). ``field``: ``(theta, weight, curvature)`` per cell of
    ``g``; ``fit``: ``(scale_weight, net)``. Returns ``((V, F, uv, S, T), None)``, or
    ``(why, narrow)`` with ``narrow`` the lattice's narrow-face error of the parameter start,
    if it had one."""
    why, narrow = "", None
    theta, weight, curv = field
    for start in ("parameter", "combed"):
        phi, mag = fd.aligned_vector_field(g, theta, weight, length, start=start)
        S, T = _fit_net(surface, g, phi, weight * np.clip(mag, 0.0, 1.0), fit, curv)
        ok, _, bad = fd.jacobian_ok(g, S, T)
        if not ok:
            why = f"the curvature-aligned map folds in {int(bad.sum())} cell(s)"
            continue
        stmap = StMap(g.us, g.vs, S, T, g.active)
        if not fd.covers_once(g, S, T, [stmap.to_st(lp) for lp in loops_uv]):
            why = "the curvature-aligned map wraps round (covers part of the face twice)"
            continue
        try:
            V, F, uv = lattice_mesh(surface, stmap, edge, ring)
        except LayoutError as e:
            if e.narrow and start == "parameter":
                narrow = e
            why = str(e)
            continue
        return (V, F, uv, S, T), None
    # narrow (the caller stops) when the parameter start's lattice found the face too narrow:
    # a combed field that cannot fit after a parameter field that folded leaves the next
    # smoothing to try
    return why, narrow


def _fit_net(surface, g, phi, trust, fit, curv=None):
    """The coordinates ``S, T (nu + 1, nv + 1)`` of :func:`aligned_layout` on the grid ``g``.

    ``net="conjugate"``: ``T`` constant along the field ``phi``, ``S`` along its conjugate
    directions; the fit trusts the directions as ``sqrt(trust)`` (linear in the anisotropy)
    against ``scale_weight`` of the unit rate, and each coordinate is scaled to a median rate
    of one. ``"orthogonal"``: ``S`` square to ``T``, the directions trusted as ``trust``
    against a unit-rate weight of 1 (the lattice as the thesis's net: its cells nearer the
    crude edge, its lines farther from the directions where the field bends). ``fit``:
    ``(scale_weight, net)``; ``curv``: the curvature at the cell centres, if evaluated.
    """
    scale_weight, net = fit
    if net == "orthogonal":
        return fd.fit_coordinate(g, phi, trust, 1.0), fd.fit_coordinate(g, phi + np.pi / 2, trust, 1.0)
    trust = np.sqrt(trust)
    # the first family follows the field, the second its conjugate directions: a conjugate
    # net (planar quads in the limit) even where the field bends off the principal ones
    beta = fd.conjugate_directions(surface, g, phi, curv=curv)
    S = fd.unit_rate(g, fd.fit_coordinate(g, beta - np.pi / 2, trust, scale_weight), beta - np.pi / 2)
    T = fd.unit_rate(g, fd.fit_coordinate(g, phi + np.pi / 2, trust, scale_weight), phi + np.pi / 2)
    return S, T
