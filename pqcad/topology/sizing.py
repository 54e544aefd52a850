"""Anisotropic panel sizes for the patch layout: short across a tight bend, long along it.

One panel size everywhere cannot follow a hull's bilge or a blade's leading edge: a flat panel
of length ``a`` along a bend of normal curvature ``k`` stands off the surface by its sagitta
``k a^2 / 8``. Keeping that within ``SAGITTA_SHARE`` of the panel size ``p`` asks for
``a <= sqrt(8 SAGITTA_SHARE p / k)`` (and ``a <= p``, the user's size, the upper bound).

For every patch of :mod:`pqcad.topology.patches` this module measures, on a provisional
transfinite grid between its four sides, how many crude edges its ``s`` and its ``t`` lines
need per unit of their parameter (:func:`patch_profiles`: the most any line of the family
needs there, so a bilge crossing the middle of a patch counts); every graph edge then takes the
larger of the profiles of the patches it bounds (:func:`edge_profiles`): its count target (the
integral) and its spacing (the cumulative profile) follow it, so both patches sharing it keep
one set of vertices.
"""
from __future__ import annotations

import numpy as np

from pqcad.topology.coons import transfinite

#: a flat panel may stand off the surface by this share of the panel size: the fast solver's
#: default deviation
SAGITTA_SHARE = 0.025
#: stations along a patch side where the profiles are measured
STATIONS = 24


def _resample(uv, surface, m: int) -> np.ndarray:
    """``(m + 1, 2)`` points of the polyline ``uv`` at equal 3D arc length."""
    P = surface.evaluate(uv, 0)["S"]
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))])
    q = np.linspace(0.0, s[-1], m + 1)
    return np.column_stack([np.interp(q, s, uv[:, 0]), np.interp(q, s, uv[:, 1])])


def need(surface, uv, d, panel: float, per: float) -> np.ndarray:
    """Crude edges needed per unit length along the 3D directions ``d (n, 3)`` at ``uv (n, 2)``:
    ``panel / (per * min(a, panel))`` with ``a`` the longest panel the bend along ``d`` allows."""
    c = surface.curvature(uv)
    t = d / np.maximum(np.linalg.norm(d, axis=1), 1e-300)[:, None]
    kn = np.abs(c.k1 * np.einsum("ij,ij->i", t, c.d1) ** 2 + c.k2 * np.einsum("ij,ij->i", t, c.d2) ** 2)
    a = np.sqrt(8.0 * SAGITTA_SHARE * panel / np.maximum(np.nan_to_num(kn), 1e-300))
    return panel / (per * np.minimum(a, panel))


def patch_profiles(surface, sides_uv, panel: float, per: float, m: int = STATIONS):
    """Crude edges per unit of a patch's ``s`` and ``t`` (each in [0, 1]) at ``m + 1`` stations.

    Parameters
    ----------
    sides_uv : four polylines in ``(u, v)``, corner 0 to 1, 1 to 2, 2 to 3, 3 to 0
    panel, per : the panel size and the crude edge

    Returns
    -------
    ps : (m + 1,) along side 0 (and 2), pt : (m + 1,) along side 1 (and 3)
    """
    B, R = _resample(sides_uv[0], surface, m), _resample(sides_uv[1], surface, m)
    T, L = _resample(sides_uv[2], surface, m)[::-1], _resample(sides_uv[3], surface, m)[::-1]
    s = np.linspace(0.0, 1.0, m + 1)
    G = transfinite(B, T, L, R, s, s, np.array([B[0], B[-1], T[-1], T[0]]))
    P = surface.evaluate(G.reshape(-1, 2), 0)["S"].reshape(m + 1, m + 1, 3)
    dPs, dPt = np.gradient(P, s, axis=0), np.gradient(P, s, axis=1)
    ns = need(surface, G.reshape(-1, 2), dPs.reshape(-1, 3), panel, per).reshape(m + 1, m + 1)
    nt = need(surface, G.reshape(-1, 2), dPt.reshape(-1, 3), panel, per).reshape(m + 1, m + 1)
    ps = (ns * np.linalg.norm(dPs, axis=2)).max(axis=1)
    pt = (nt * np.linalg.norm(dPt, axis=2)).max(axis=0)
    return ps, pt


def edge_profiles(surface, edges, sides, panel: float, per: float, side_points, m: int = STATIONS) -> list:
    """Crude edges per unit length along every graph edge, at its own points: the larger of
    what the patches on either side need.

    Parameters
    ----------
    edges : ``(a, b, uv)`` graph edges; sides : per patch, four lists of ``(edge, side)``
    side_points : ``side_points(side) -> (k, 2)`` the polyline of a side (its half-edges joined)

    Returns
    -------
    list of ``(len(uv),)`` densities, one per edge
    """
    out = [np.zeros(len(uv)) for _, _, uv in edges]
    for four in sides:
        polys = [side_points(sd) for sd in four]
        ps, pt = patch_profiles(surface, polys, panel, per, m)
        for k, sd in enumerate(four):
            prof = (ps if k % 2 == 0 else pt) if k < 2 else (ps if k % 2 == 0 else pt)[::-1]
            total = polyline_length(surface, polys[k])
            at = 0.0
            for e, sgn in sd:
                uv = edges[e][2] if sgn == 0 else edges[e][2][::-1]
                P = surface.evaluate(uv, 0)["S"]
                s = at + np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))])
                dens = np.interp(s / total, np.linspace(0.0, 1.0, m + 1), prof) / total
                out[e] = np.maximum(out[e], dens if sgn == 0 else dens[::-1])
                at = s[-1]
    return out


def polyline_length(surface, uv) -> float:
    """The 3D length of the polyline ``uv (m, 2)`` on ``surface``."""
    return float(np.linalg.norm(np.diff(surface.evaluate(uv, 0)["S"], axis=0), axis=1).sum())
