"""Builders for the thesis's basic functionality test meshes (thesis section 5.3).

Every builder returns ``(V, F, fixed)``: ``V`` (n, 3) float64 in millimetres, ``F``
(m, 4) int64 quads oriented counter-clockwise seen from the outside (normal +z for the
grids, outward for the cube) and ``fixed`` an (n,) bool mask of the vertices the thesis
holds (all False for the unconstrained tests). Everything is deterministic (no RNG state
leaks: patterns come from ``np.random.default_rng(<fixed seed>)``).

Which relative planarity do the thesis's start values use?
-----------------------------------------------------------
:func:`pqcad.mesh.metrics.relative_planarity` divides the distance ``ap_i`` of corner ``i``
to the plane of the other three by the diagonal *through* corner ``i``; that ratio
never exceeds 1, yet the thesis prints start values rp = 1.09 (2 x 2, fig. 5.7),
2.19 (5 x 5, fig. 5.12), 0.68 (twisted cube, fig. 5.9) and 0.27 (ellipsoid drape,
fig. 5.24) and says "out of planar values larger than 100 %". Thesis eqs. 5.1-5.4 read
``rp1 = d1/ap1, rp2 = d2/ap2, rp3 = d1/ap3, rp4 = d2/ap4`` with the indices of ``d1, d2``
lost in the text ("distance between p. and p.").

Readings tried on the 2 x 2 test, for which the thesis gives three numbers (700 mm
edges, rp_0 = 1.09, maximum displacement 340 mm *at the central vertex*), with the
central vertex lifted by ``h`` (the deformation that makes the centre the vertex that
moves most) and our DR:

=====================================  ===================  ==========================
reading of ``d`` in ``rp_i = ap_i / d``  ``h`` for rp_0 = 1.09  centre displacement (DR)
=====================================  ===================  ==========================
diagonal through corner i (pqcad)        impossible (rp <= 1)  --
diagonal not through corner i            1079 mm               962 mm
shorter diagonal                         1079 mm               962 mm
mean edge length of the face             ~ 1085 mm             ~ 960 mm
**half the diagonal not through i**      **540 mm**            **370 mm**
=====================================  ===================  ==========================

Only the last reading reproduces the printed 340 mm, so we take

    rp_thesis,i = ap_i / (d_other(i) / 2) = 2 ap_i / d_other(i)

``d_other(i)`` the diagonal *not* through corner ``i`` (it lies in the reference plane of
the other three corners; half of it is the distance of its end points from the diagonal
midpoint). This is :func:`thesis_relative_planarity`. It is used here *only to calibrate
the deformation amplitudes* so that the start values equal the thesis's printed ones.
Near planarity it is about twice pqcad's rp (the diagonals of a near-square quad are
equal); convergence targets (rp 1e-4 / 1e-3 / 1 %) are checked with pqcad's
:func:`pqcad.mesh.metrics.relative_planarity` (so on the thesis's scale they are about 2x
looser, e.g. pqcad 1e-4 is thesis 2e-4). The reading is a reconstruction, not a
statement of the thesis.

Applied consistently, the reading also converts the thesis's *targets*: thesis rp 0.0001
(2 x 2, cube) is pqcad 5e-5 and thesis rp 0.01 (ellipsoid) is pqcad 0.005. With those
targets :func:`pqcad.planarize.dr.relax` (default settings: auto step, damping 1 = none,
node mass 1) needs

============  ==================  =====================  ========================
mesh          thesis iterations   ours, thesis target    ours, pqcad 1e-3 / 1 %
============  ==================  =====================  ========================
2 x 2         16                  17                     15 (at 1e-4)
5 x 5         65                  207 (5e-4)             173
twisted cube  11                  20                     20 (at 1e-4)
paraboloid    647                 556 (5e-4)             245
ellipsoid     13,500              ~11,300                1,124
============  ==================  =====================  ========================

(5 x 5 and paraboloid: the thesis says "planar" only; 1e-3 thesis = 5e-4 pqcad.)

Sizes the thesis does not give (chosen here, documented per builder): the 5 x 5 edge
length and deformation pattern, the cube size, the paraboloid rise and the apex
push-down, the ellipsoid drape's grid spacing, the ellipsoid and its position. The
iteration counts depend on these choices (documented per builder).
"""
from __future__ import annotations

import numpy as np

from pqcad.mesh.metrics import quad_corner_distances

__all__ = [
    "THESIS_ITERATIONS",
    "THESIS_START_RP",
    "ellipsoid_drape",
    "grid_quads",
    "mesh_2x2",
    "mesh_5x5",
    "paraboloid_apex",
    "paraboloid_translation",
    "thesis_relative_planarity",
    "twisted_cube",
]

#: DR iteration counts printed in thesis 5.3.
THESIS_ITERATIONS = {"2x2": 16, "5x5": 65, "cube": 11, "paraboloid": 647, "ellipsoid": 13500}
#: start values of the thesis's (max) relative planarity, thesis reading (see above).
THESIS_START_RP = {"2x2": 1.09, "5x5": 2.19, "cube": 0.68, "ellipsoid": 0.27}


def thesis_relative_planarity(V, F):
    """Relative planarity in the reading that reproduces the thesis's start values.

    ``max_i 2 ap_i / d_other(i)`` per quad, ``ap_i`` the distance of corner ``i`` to the plane
    of the other three, ``d_other(i)`` the diagonal not through corner ``i``
    (``|p1 - p3|`` for corners 0 and 2, ``|p0 - p2|`` for corners 1 and 3). Unbounded
    (can exceed 1). Non-quad faces give 0.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, k) int array (quads are the rows with 4 vertices)

    Returns
    -------
    rp : (m,) float64
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    rp = np.zeros(F.shape[0])
    if F.shape[0] == 0 or F.shape[1] < 4:
        return rp
    q = np.flatnonzero((F >= 0).sum(axis=1) == 4)
    if len(q) == 0:
        return rp
    P = V[F[q, :4]]
    d = quad_corner_distances(P)
    d02 = np.linalg.norm(P[:, 2] - P[:, 0], axis=1)
    d13 = np.linalg.norm(P[:, 3] - P[:, 1], axis=1)
    other = 0.5 * np.stack([d13, d02, d13, d02], axis=1)
    rp[q] = np.divide(d, other, out=np.zeros_like(d), where=other > 0).max(axis=1)
    return rp


def grid_quads(nu, nv):
    """Faces of an ``nu x nv`` quad grid on ``(nu+1) x (nv+1)`` vertices.

    Vertex ``(i, j)`` (``i`` along x, ``j`` along y) has index ``j * (nu + 1) + i``; faces
    run counter-clockwise seen from +z, face ``(i, j)`` has index ``j * nu + i``.
    """
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="xy")
    i, j = i.ravel(), j.ravel()
    w = nu + 1
    a = j * w + i
    return np.stack([a, a + 1, a + 1 + w, a + w], axis=1).astype(np.int64)


def _grid_vertices(nu, nv, hx, hy=None):
    hy = hx if hy is None else hy
    x, y = np.meshgrid(np.arange(nu + 1) * hx, np.arange(nv + 1) * hy, indexing="xy")
    return np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], axis=1).astype(np.float64)


def _calibrate(make, F, target, hi=1.0):
    """Amplitude ``s`` with ``max thesis_rp(make(s), F) == target`` (bracket + bisection)."""
    f = lambda s: float(thesis_relative_planarity(make(s), F).max()) - target
    lo = 0.0
    for _ in range(60):
        if f(hi) > 0:
            break
        lo, hi = hi, hi * 2.0
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        if f(mid) > 0:
            hi = mid
        else:
            lo = mid
    return 0.5 * (lo + hi)


def _lift_to_rp(V0, D, F, rp0, edge):
    """``V0`` lifted by ``s * D`` in z, ``s`` calibrated so the thesis rp is ``rp0``; no vertex fixed."""

    def make(s):
        V = V0.copy()
        V[:, 2] += s * D
        return V

    s = _calibrate(make, F, rp0, hi=edge)
    return make(s), F, np.zeros(len(V0), dtype=bool)


def mesh_2x2(rp0=THESIS_START_RP["2x2"], edge=700.0, saddle=False):
    """Thesis 5.3.1 "2 x 2 mesh": 4 unconstrained quads, average edge length 700 mm.

    Thesis: "We apply the optimization to a unconstraint mesh with 4 faces which comprise
    of the average edge length of 700 mm. The algorithm start with out of planar values
    larger then 100% and finds a rp = 0.0001 planar solution within 16 iterations. The
    maximum displacement occurs in the central vertex and results to 340 mm." Start value
    rp_max,0 = 1.09 (fig. 5.7). **16 DR iterations.**

    Construction (the figure is not readable in the text): a flat 3 x 3 vertex grid of
    spacing ``edge`` with the centre vertex lifted by ``s`` (the thesis: the largest
    displacement is the central vertex's); ``s`` is calibrated so that
    :func:`thesis_relative_planarity` has maximum ``rp0`` (1.09 gives ``s`` = 540 mm, each
    face has one corner 540 mm out of the plane of the other three; pqcad rp 0.48). With
    ``saddle=True`` the four grid corners also move alternately up and down by ``s / 2``
    (a harder, twisted variant; the centre is then not the vertex that moves most). No
    vertex is fixed.
    """
    F = grid_quads(2, 2)
    V0 = _grid_vertices(2, 2, edge)
    D = np.zeros(len(V0))
    D[4] = 1.0
    if saddle:
        D[[0, 8]] = 0.5
        D[[2, 6]] = -0.5

    return _lift_to_rp(V0, D, F, rp0, edge)


def mesh_5x5(rp0=THESIS_START_RP["5x5"], edge=700.0, seed=0):
    """Thesis 5.3.2 "5 x 5 mesh highly deformed": 25 unconstrained quads.

    Thesis: "To evaluate the PR Algorithms capability the perform large movements we
    execute a highly deformed 5 x 5 face. The maxim relative planarity counts to
    rp = 2.19. We leave the edges unconstraint allow free movement of the vertices. The
    algorithm find as planar solution after 65 iterations." **65 DR iterations.**

    The edge length is not given; we use 700 mm as in the 2 x 2 test. Construction: flat
    6 x 6 vertex grid, every vertex moved in-plane by a fixed pseudo-random offset of up to
    15 % of the edge and vertically by a fixed pseudo-random pattern (``default_rng(seed)``,
    normal) scaled so that :func:`thesis_relative_planarity` has maximum ``rp0``. No vertex is
    fixed.

    The DR count depends on the random pattern: for seeds 0..15 it ranges 50..222 cycles
    (median ~160) to pqcad rp 1e-3; seed 0 (the default, not selected for its count) needs
    173, i.e. about 2.7x the thesis's 65.
    """
    F = grid_quads(5, 5)
    V0 = _grid_vertices(5, 5, edge)
    rng = np.random.default_rng(seed)
    V0[:, :2] += rng.uniform(-0.15, 0.15, size=(len(V0), 2)) * edge
    D = rng.standard_normal(len(V0))
    D -= D.mean()

    return _lift_to_rp(V0, D, F, rp0, edge)


def twisted_cube(rp0=THESIS_START_RP["cube"], size=1000.0, stretch=0.0):
    """Thesis 5.3.3 "Deformed Cube": closed mesh of 6 quads, unconstrained.

    Thesis: "We perform the optimization for a twisted cube mesh consisting of 6 faces.
    The optimization is performed without any constraint. The algorithm untwist the cube
    until all faces are planar. Only 11 iterations are required to reach rp = 0.0001. The
    faces edges which had varying length before the optimization have similar length
    thereafter." Start rp_max,0 = 0.68 (fig. 5.9), max displacement 410 mm (fig. 5.11).
    **11 DR iterations.**

    The size is not given; we use a 1000 mm cube (so that 410 mm is a plausible
    displacement). Construction: the top square is rotated about the vertical axis by an
    angle ``t`` (radians, calibrated to thesis rp ``rp0``: about 26 degrees), so the
    vertical edges are longer than the horizontal ones; ``stretch > 0`` also stretches the
    top square to ``1 + stretch * t`` along x (more varying edge lengths). Faces are
    oriented outwards. No vertex is fixed.
    """
    h = 0.5 * size
    base = np.array([[-h, -h], [h, -h], [h, h], [-h, h]], dtype=np.float64)
    F = np.array([[0, 3, 2, 1],      # bottom (normal -z)
                  [4, 5, 6, 7],      # top (+z)
                  [0, 1, 5, 4],      # -y
                  [1, 2, 6, 5],      # +x
                  [2, 3, 7, 6],      # +y
                  [3, 0, 4, 7]],     # -x
                 dtype=np.int64)

    def make(t):
        c, s = np.cos(t), np.sin(t)
        top = base * np.array([1.0 + stretch * t, 1.0])
        top = top @ np.array([[c, s], [-s, c]])
        V = np.zeros((8, 3))
        V[:4, :2], V[:4, 2] = base, -h
        V[4:, :2], V[4:, 2] = top, h
        return V

    t = _calibrate(make, F, rp0, hi=0.1)
    return make(t), F, np.zeros(8, dtype=bool)


def paraboloid_translation(n=23, edge=2500.0, rise=(5000.0, 3500.0), push=1000.0):
    """Thesis 5.3.4 "Approximation of pre-defined solution": elliptic paraboloid PQ mesh.

    Thesis: "As test surface we use the Elliptic Paraboloid. The related PQ mesh (Figure
    5.16) is generated using the translation surface principle as discussed in chapter
    3.7.3. The mesh comprises of 529 faces with the average edge length of 2500mm. We
    then deform 4 mesh vertices in the top of the domed shape (Figure 5.17). The PR
    Algorithm is the executed considering fixed boundary conditions along all four the
    perimeter curves. The planar solution was found after 647 iterations. [...] The apex
    vertices of the planarized remains 590mm lower then the at the original mesh."
    **647 DR iterations.**

    Construction: translation surface ``p(i, j) = (x_i, y_j, f(x_i) + g(y_j))`` of two
    parabolas ``f(x) = rx (1 - (2x/L)^2)``, ``g`` likewise with ``ry`` (different rises ->
    elliptic paraboloid), so every quad is a parallelogram (exactly planar). ``n x n``
    faces (23 x 23 = 529); the common plan spacing is scaled so that the mean edge length
    is ``edge``. Chosen (the thesis is silent): rises 5.0 m and 3.5 m (apex 8.5 m above the
    corners), apex push-down 1000 mm (more than the 590 mm the thesis's apex keeps). The
    "4 vertices in the top" are the four corners of the centre face (``n`` odd) or the
    centre vertex and three neighbours (``n`` even), pushed down by ``push`` in -z. The
    whole boundary is fixed.

    The DR count grows with the push-down (to pqcad rp 1e-3: 153 cycles for 600 mm, 245
    for 1000 mm, 466 for 2000 mm); after relaxation the apex stays only ~150 mm (not the
    thesis's 590 mm) below the original: our relaxation pulls the dent back further.

    Returns
    -------
    V, F, fixed
        ``V`` the deformed mesh. The undeformed (exact PQ) mesh is
        ``paraboloid_translation(..., push=0)``; the apex indices are
        :func:`paraboloid_apex` ``(n)``.
    """
    n = int(n)
    if n < 2:
        raise ValueError("n must be >= 2")
    rx, ry = rise

    def make(h):
        t = (np.arange(n + 1) * h)
        L = n * h
        fx = rx * (1.0 - (2.0 * t / L - 1.0) ** 2)
        fy = ry * (1.0 - (2.0 * t / L - 1.0) ** 2)
        X, Y = np.meshgrid(t, t, indexing="xy")
        Z = fx[None, :] + fy[:, None]
        return np.stack([X.ravel() - L / 2, Y.ravel() - L / 2, Z.ravel()], axis=1)

    F = grid_quads(n, n)
    e = np.array([[0, 1], [1, 2], [2, 3], [3, 0]])

    def mean_edge(h):
        V = make(h)
        E = np.unique(np.sort(F[:, e].reshape(-1, 2), axis=1), axis=0)
        return float(np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1).mean())

    lo, hi = 1e-6, edge
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if mean_edge(mid) < edge else (lo, mid)
    V = make(0.5 * (lo + hi))
    V[paraboloid_apex(n), 2] -= push
    w = n + 1
    i, j = np.arange(len(V)) % w, np.arange(len(V)) // w
    fixed = (i == 0) | (i == n) | (j == 0) | (j == n)
    return V, F, fixed


def paraboloid_apex(n=23):
    """Indices of the 4 apex vertices pushed down by :func:`paraboloid_translation`."""
    w = n + 1
    c = n // 2
    if n % 2:
        return np.array([c * w + c, c * w + c + 1, (c + 1) * w + c + 1, (c + 1) * w + c])
    return np.array([c * w + c, c * w + c + 1, (c + 1) * w + c, (c - 1) * w + c])


def ellipsoid_drape(nu=22, nv=28, edge=1000.0, semi_axes=(9000.0, 12000.0, 4000.0),
                    depth=1000.0, free_edge="y_max", rp0=THESIS_START_RP["ellipsoid"]):
    """Thesis 5.3.5 "Constraint mesh 22 x 28 faces": a flat mesh draped over an ellipsoid.

    Thesis: "We execute a 22 x 28 mesh which is draped over an ellipsoid. Three of the
    four edges are considered to be fixed. These edge constraint lines are lying in a
    common plane. The relative maximum non-planarity of the faces counts to rp = 0.27. The
    non-planar faces occurs along the ridge where the deforming body punches into the
    previously un-deformed mesh. The algorithm produces mesh faces with maximum
    non-planarity values of rp = 0.01 after 13500 iterations. [...] Three of their four
    vertices are lying on the edge constraint lines and are allow to move only along
    these." Max displacement 1108 mm (fig. 5.22). **13,500 DR iterations to rp 1 %.**

    Construction (sizes chosen, the thesis gives none): flat ``nu x nv`` grid in z = 0
    with spacing ``edge`` (22 m x 28 m); an ellipsoid with semi-axes ``semi_axes`` (its
    footprint, 18 m x 24 m, covers most of the mesh and stays 2 faces clear of the edges
    so that the three fixed edges lie in the plane z = 0) whose centre lies ``depth`` below
    the plane under the grid centre punches up through it:
    every vertex inside the ellipsoid's footprint is lifted onto the ellipsoid (cap height
    ``c - depth``), the others stay flat, which creates the ridge the thesis describes.
    When ``rp0`` is not None the heights are then scaled by a factor ``k`` (the drape over
    the ellipsoid with semi-axis ``k c`` and depth ``k depth``) calibrated so that the
    thesis-reading start rp is ``rp0`` (0.27: see the printed value of ``V[:, 2].max()``). The three edges
    other than ``free_edge`` ("y_max": the last row) are fixed; note the thesis lets those
    vertices slide along the edge lines -- with pqcad's DR that is a polyline control
    (see :mod:`pqcad.subdivision.controls`), here they are simply fixed (``fixed`` mask); sliding
    snapped :class:`pqcad.subdivision.controls.PolylineControl` edges gave the same DR count.

    The DR count depends strongly on the body's size relative to the mesh (to pqcad rp
    1 %, all calibrated to thesis rp_0 = 0.27: footprint 8 x 10 m 84 cycles, 12 x 16 m 265,
    18 x 24 m (default) 1,124); to the thesis-scale 1 % (pqcad 0.5 %) the default needs
    about 11,300 cycles (thesis: 13,500).
    """
    F = grid_quads(nu, nv)
    V = _grid_vertices(nu, nv, edge)
    V[:, 0] -= nu * edge / 2
    V[:, 1] -= nv * edge / 2
    a, b, c = semi_axes
    r2 = (V[:, 0] / a) ** 2 + (V[:, 1] / b) ** 2
    inside = r2 < 1.0
    z = -depth + c * np.sqrt(np.clip(1.0 - r2, 0.0, None))
    V[:, 2] = np.where(inside, np.maximum(z, 0.0), 0.0)
    if rp0 is not None:
        Z = V[:, 2].copy()

        def make(k):
            W = V.copy()
            W[:, 2] = k * Z
            return W

        V = make(_calibrate(make, F, rp0, hi=0.25))
    w = nu + 1
    i, j = np.arange(len(V)) % w, np.arange(len(V)) // w
    edges = {"x_min": i == 0, "x_max": i == nu, "y_min": j == 0, "y_max": j == nv}
    if free_edge not in edges:
        raise ValueError(f"free_edge must be one of {sorted(edges)}")
    fixed = np.zeros(len(V), dtype=bool)
    for k, m in edges.items():
        if k != free_edge:
            fixed |= m
    return V, F, fixed
