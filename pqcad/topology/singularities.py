"""Singular points of a cross field on a face's parameter grid: index, valence, the umbilic behind each.

A single chart ``(s, t)`` has no singular point, so it must cross the curvature lines wherever
they meet at an umbilic or turn round a hole. A quad *patch layout* keeps the cross field's
singularities instead and puts an irregular vertex on each (valence 3 at index +1/4, 5 at
-1/4). The smooth cross field of :func:`pqcad.topology.field.cross_field` (``W = exp(4 i psi)``,
Knoeppel et al. 2013) already has them: where the principal directions turn round an umbilic
the smoothest ``W`` passes through zero. This module finds them.

**Index.** Round an interior node of the grid the four cells ``c0 -> c1 -> c2 -> c3 -> c0``
(counter-clockwise in ``(u, v)``) carry cross angles ``psi`` in their own tangent frames. A
step ``a -> b`` turns the cross by ``delta = wrap(psi_b + rho_ab - psi_a)`` into ``(-pi/4, pi/4]``
(``rho_ab``: the discrete Levi-Civita connection, frame ``b`` to frame ``a``); round the loop
``sum(delta) - sum(rho) = k pi / 2`` with an integer ``k`` (``sum(rho)``, the angle defect,
taken into ``(-pi, pi]``): the index is ``k / 4`` and the
valence of the layout vertex there ``4 - k``. The grid's normal may be opposite to
``Su x Sv`` (``surface.sign``): the loop is then clockwise about the normal and ``k`` flips.

**Umbilics.** A lemon or a monstar (line-field index +1/2) becomes cross-field index +1/2:
one node of ``k = 2`` or two of ``k = 1`` nearby; a star (-1/2) one of ``k = -2`` or two of
``k = -1``. :func:`find_singularities` lists each node with its nearest umbilic within a
radius, so the report can say which umbilic each singular point stands for; singularities
with no umbilic are where the field must turn (round a hole, at a reflex corner, or
smoothing's choice in a flat region).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from pqcad.topology import field as fd

#: the boundary's pull on the cross field, against the principal directions' (at most 1)
BOUNDARY_WEIGHT = 10.0


@dataclass(frozen=True)
class Singularity:
    """One singular node of a cross field.

    Attributes
    ----------
    uv : (2,) the node's parameters; point : (3,) its position on the surface
    k : int, the index in quarter turns (index ``k / 4``); valence : int, ``4 - k``
    umbilic : int or None, the index of the umbilic it stands for (in the list given)
    """

    uv: np.ndarray
    point: np.ndarray
    k: int
    valence: int
    umbilic: int | None = None

    @property
    def index(self) -> float:
        return self.k / 4.0

    def as_dict(self) -> dict:
        return {"uv": [float(x) for x in self.uv], "position": [float(x) for x in self.point],
                "index": self.index, "valence": self.valence, "umbilic": self.umbilic}


def _wrap_quarter(a):
    """Angles ``a`` wrapped into ``(-pi/4, pi/4]`` (a cross is the same after a quarter turn)."""
    q = np.pi / 2
    return a - q * np.round(a / q)


def node_indices(grid: fd.DomainGrid, psi, sign: float = 1.0) -> np.ndarray:
    """The cross field's index round every interior node, in quarter turns.

    Parameters
    ----------
    grid : DomainGrid with ``nu x nv`` cells
    psi : (nu * nv,) one direction of the cross per cell, in the cell's frame
    sign : +1 where the grid's normal is ``Su x Sv``, -1 where it is opposite

    Returns
    -------
    k : (nu - 1, nv - 1) int, the index of node ``(i + 1, j + 1)`` times four; 0 where a cell
        round the node is inactive
    """
    nu, nv = grid.shape
    idx = np.arange(nu * nv).reshape(nu, nv)
    loop = [idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]]  # counter-clockwise in (u, v)
    ok = np.ones((nu - 1, nv - 1), bool)
    for c in loop:
        ok &= grid.active.ravel()[c]
    turn = np.zeros((nu - 1, nv - 1))
    hol = np.zeros((nu - 1, nv - 1))
    for a, b in zip(loop, loop[1:] + loop[:1]):
        rho = fd._connection(grid, np.column_stack([a.ravel(), b.ravel()])).reshape(a.shape)
        turn += _wrap_quarter(psi[b] + rho - psi[a])
        hol += rho
    hol = np.angle(np.exp(1j * hol))  # the angle defect (small): each rho is known only mod 2 pi
    k = np.rint((turn - hol) / (np.pi / 2)).astype(int) * int(np.sign(sign) or 1)
    k[~ok] = 0
    return k


def find_singularities(surface, grid: fd.DomainGrid, psi, umbilics=(), radius: float | None = None) -> list:
    """The singular nodes of ``psi`` inside the face, each with the umbilic it stands for.

    Parameters
    ----------
    surface : the face (``evaluate``, ``contains``, ``sign``, ``size``)
    grid, psi : as :func:`node_indices`
    umbilics : objects with ``point (3,)`` (step 1's umbilics); a singularity within ``radius``
        (3D; default six grid cells: smoothing may move a singular point a few cells off) of
        one stands for the nearest
    radius : see above

    Returns
    -------
    list of :class:`Singularity`, ordered by ``(u, v)``
    """
    k = node_indices(grid, psi, getattr(surface, "sign", 1.0))
    ii, jj = np.nonzero(k)
    if not len(ii):
        return []
    uv = np.column_stack([grid.us[ii + 1], grid.vs[jj + 1]])
    keep = surface.contains(uv)
    ii, jj, uv = ii[keep], jj[keep], uv[keep]
    P = surface.evaluate(uv, 0)["S"] if len(uv) else np.zeros((0, 3))
    U = np.array([np.asarray(u.point, float) for u in umbilics]).reshape(-1, 3)
    if radius is None:
        radius = 6.0 * float(np.sqrt(np.median(grid.area[grid.active.ravel()]))) if grid.active.any() else 0.0
    out = []
    for n in range(len(ii)):
        near = None
        if len(U):
            d = np.linalg.norm(U - P[n], axis=1)
            near = int(np.argmin(d)) if d.min() <= radius else None
        kk = int(k[ii[n], jj[n]])
        out.append(Singularity(uv[n], P[n], kk, 4 - kk, near))
    return out


def boundary_directions(surface, grid: fd.DomainGrid, reach: float):
    """The boundary's tangent direction at the cells within ``reach`` (3D) of it.

    Returns
    -------
    theta_b : (nc,) the nearest boundary segment's angle in each cell's frame
    near : (nc,) bool, the active cells within ``reach`` of a boundary loop
    """
    segs = [(L, np.roll(L, -1, axis=0)) for L in surface.boundary_loops]
    A = np.vstack([a for a, _ in segs])
    B = np.vstack([b for _, b in segs])
    mid = 0.5 * (A + B)
    act = np.flatnonzero(grid.active.ravel())
    P = surface.evaluate(grid.uvc[act], 0)["S"]
    d, k = cKDTree(mid).query(P)
    theta = np.zeros(len(grid.uvc))
    near = np.zeros(len(grid.uvc), bool)
    t = B[k] - A[k]
    theta[act] = np.arctan2(np.einsum("ij,ij->i", t, grid.f2[act]), np.einsum("ij,ij->i", t, grid.f1[act]))
    near[act] = d <= reach
    return theta, near


def face_cross_field(surface, length: float, h: float | None = None, align: bool = False):
    """The smooth cross field near the principal directions on a grid of cells of ``h``.

    ``length``: the smoothing length (the field follows the directions over it);
    ``h``: the grid's cell (3D; default ``length / 3``); ``align``: also pull the field onto
    the boundary's tangents within two cells of it (:data:`BOUNDARY_WEIGHT`), so that the
    patches' sides meet the boundary square (Poincare-Hopf then asks for the singular points
    a hole or a reflex corner needs).

    Returns
    -------
    grid : DomainGrid, psi : (nc,) cross angle per cell, weight : (nc,) anisotropy weight
    """
    g = fd.sample_grid(surface, length / 3.0 if h is None else h)
    theta, weight, _ = fd.principal_directions(surface, g)
    extra = None
    if align:
        cell = float(np.sqrt(np.median(g.area[g.active.ravel()])))
        tb, near = boundary_directions(surface, g, 2.0 * cell)
        extra = (tb, BOUNDARY_WEIGHT * near)
    psi = fd.cross_field(g, theta, weight, length, extra=extra)
    return g, psi, weight
