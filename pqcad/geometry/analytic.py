"""Analytic example surfaces with closed-form curvature (numpy only).

These define the bundled fixtures (``scripts/make_fixtures.py`` turns them into STEP/IGES
files) and give the tests their reference values. Height-field ("Monge") patches
``z = f(x, y)`` are written as exact B-splines where ``f`` is a polynomial (paraboloids,
monkey saddle) and interpolated at the Greville points otherwise (wave roof, trimmed
freeform); quadrics and tori are exact rational B-splines made by OpenCascade.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Callable

import numpy as np

from pqcad.geometry.bspline import BSplineSurfaceData, clamped_uniform_knots, collocation_matrix, greville


@dataclass(frozen=True)
class MongePatch:
    """A height field ``z = f(x, y)`` over ``[x0, x1] x [y0, y1]`` with its derivatives."""

    name: str
    x_range: tuple
    y_range: tuple
    f: Callable
    fx: Callable
    fy: Callable
    fxx: Callable
    fxy: Callable
    fyy: Callable
    degree: int = 3  # polynomial degree (exact) or fitting degree
    poles: tuple | None = None  # (nu, nv) to fit with; None = exact Bezier patch
    unit: str = "m"
    description: str = ""

    def curvature(self, x, y):
        """Closed-form ``k1 >= k2``, ``K``, ``H`` for the upward normal ``(-fx, -fy, 1)``."""
        return monge_curvature(self.fx(x, y), self.fy(x, y), self.fxx(x, y), self.fxy(x, y), self.fyy(x, y))

    def bspline(self) -> BSplineSurfaceData:
        """The B-spline of the patch: u runs along x, v along y (both linear, exactly)."""
        if self.poles is None:
            return polynomial_patch(self.f, self.x_range, self.y_range, self.degree)
        return interpolated_patch(self.f, self.x_range, self.y_range, self.poles, self.degree)


def monge_curvature(fx, fy, fxx, fxy, fyy):
    """Principal, Gaussian and mean curvature of ``z = f(x, y)`` for the upward normal.

    The sign convention is OpenCascade's (``L = S_uu . n``): a bowl opening upwards
    (``fxx, fyy > 0``) has positive curvatures.

    Returns
    -------
    k1, k2, K, H : arrays
    """
    w = 1.0 + fx ** 2 + fy ** 2
    K = (fxx * fyy - fxy ** 2) / w ** 2
    H = ((1 + fy ** 2) * fxx - 2 * fx * fy * fxy + (1 + fx ** 2) * fyy) / (2 * w ** 1.5)
    d = np.sqrt(np.maximum(H * H - K, 0.0))
    return H + d, H - d, K, H


def polynomial_patch(f, x_range, y_range, degree) -> BSplineSurfaceData:
    """Exact Bezier patch of a polynomial height field of total degree <= ``degree`` per variable.

    The x and y coordinates are linear in u and v (poles at the Greville abscissae); the
    heights solve the collocation system at ``(degree + 1)^2`` points, exact to round-off
    because the polynomial lies in the Bezier space.
    """
    p = degree
    knots = clamped_uniform_knots(p + 1, p)
    g = greville(knots, p)
    tu = np.linspace(0, 1, p + 1)
    B = collocation_matrix(knots, p, tu)
    x0, x1 = x_range
    y0, y1 = y_range
    X, Y = np.meshgrid(x0 + (x1 - x0) * tu, y0 + (y1 - y0) * tu, indexing="ij")
    Z = np.linalg.solve(B, np.linalg.solve(B, f(X, Y)).T).T
    PX, PY = np.meshgrid(x0 + (x1 - x0) * g, y0 + (y1 - y0) * g, indexing="ij")
    poles = np.stack([PX, PY, Z], axis=-1)
    return BSplineSurfaceData(p, p, knots, knots.copy(), poles)


def interpolated_patch(f, x_range, y_range, n_poles, degree=3) -> BSplineSurfaceData:
    """B-spline interpolating a height field at the Greville points (uniform clamped knots)."""
    nu, nv = n_poles
    ku = clamped_uniform_knots(nu, degree)
    kv = clamped_uniform_knots(nv, degree)
    gu, gv = greville(ku, degree), greville(kv, degree)
    Bu = collocation_matrix(ku, degree, gu)
    Bv = collocation_matrix(kv, degree, gv)
    x0, x1 = x_range
    y0, y1 = y_range
    X, Y = np.meshgrid(x0 + (x1 - x0) * gu, y0 + (y1 - y0) * gv, indexing="ij")
    Z = np.linalg.solve(Bu, np.linalg.solve(Bv, f(X, Y).T).T)
    poles = np.stack([X, Y, Z], axis=-1)
    return BSplineSurfaceData(degree, degree, ku, kv, poles)


def _poly(coeffs):
    """Height field helpers from a dict {(i, j): c} meaning sum c x^i y^j."""

    def term(dx, dy):
        def fn(x, y):
            out = np.zeros(np.broadcast(x, y).shape)
            for (i, j), c in coeffs.items():
                if i < dx or j < dy:
                    continue
                ci = np.prod(np.arange(i - dx + 1, i + 1)) if dx else 1
                cj = np.prod(np.arange(j - dy + 1, j + 1)) if dy else 1
                out = out + c * ci * cj * np.power(x, i - dx) * np.power(y, j - dy)
            return out

        return fn

    return dict(f=term(0, 0), fx=term(1, 0), fy=term(0, 1), fxx=term(2, 0), fxy=term(1, 1), fyy=term(0, 2))


# ----------------------------------------------------------------------------- the fixtures
#: z = 6 - (x^2 / 2p + y^2 / 2q), p > q: two lemon umbilics at (0, +-sqrt(q (p - q)), 6 - (p - q) / 2)
PARABOLOID_PQ = (24.0, 20.0)

ELLIPTIC_PARABOLOID = MongePatch(
    "elliptic_paraboloid", (-15.0, 15.0), (-12.0, 12.0), degree=2,
    description="z = 6 - x^2/48 - y^2/40 over 30 m x 24 m: a synclastic dome (p = 24 m, q = 20 m) "
                "with two lemon umbilics at (0, +-8.944, 4) m",
    **_poly({(0, 0): 6.0, (2, 0): -1 / (2 * PARABOLOID_PQ[0]), (0, 2): -1 / (2 * PARABOLOID_PQ[1])}))


def paraboloid_umbilics(pq=PARABOLOID_PQ):
    """The two umbilics ``(2, 3)`` of the elliptic-paraboloid fixture."""
    p, q = pq
    y = np.sqrt(q * (p - q))
    return np.array([[0.0, y, 6.0 - (p - q) / 2], [0.0, -y, 6.0 - (p - q) / 2]])

HYPERBOLIC_PARABOLOID = MongePatch(
    "hyperbolic_paraboloid", (-8.0, 8.0), (-8.0, 8.0), degree=2,
    description="z = x y / 12 over 16 m x 16 m: a hypar (anticlastic, doubly ruled)",
    **_poly({(1, 1): 1 / 12}))

MONKEY_SADDLE = MongePatch(
    "monkey_saddle", (-10.0, 10.0), (-10.0, 10.0), degree=3,
    description="z = (x^3 - 3 x y^2) / 400 over 20 m x 20 m: a flat umbilic at the origin (star)",
    **_poly({(3, 0): 1 / 400, (1, 2): -3 / 400}))

_W = 2 * np.pi / 48.0


def _wave_f(x, y):
    s = y / 12.0
    return 5.0 + 3.0 * (1 - s ** 2) + 1.8 * np.sin(_W * x) * (1 - 0.3 * s ** 2)


WAVE_ROOF = MongePatch(
    "wave_roof", (0.0, 120.0), (-12.0, 12.0), degree=3, poles=(61, 15),
    description="z = 5 + 3 (1 - (y/12)^2) + 1.8 sin(2 pi x / 48) (1 - 0.3 (y/12)^2), 120 m x 24 m: "
                "an undulating barrel roof, synclastic crests and anticlastic troughs; bicubic "
                "interpolation of the formula at 61 x 15 Greville points",
    f=_wave_f,
    fx=lambda x, y: 1.8 * _W * np.cos(_W * x) * (1 - 0.3 * (y / 12) ** 2),
    fy=lambda x, y: -6.0 * y / 144 - 1.8 * np.sin(_W * x) * 0.6 * y / 144,
    fxx=lambda x, y: -1.8 * _W ** 2 * np.sin(_W * x) * (1 - 0.3 * (y / 12) ** 2),
    fxy=lambda x, y: -1.8 * _W * np.cos(_W * x) * 0.6 * y / 144,
    fyy=lambda x, y: -6.0 / 144 - 1.8 * np.sin(_W * x) * 0.6 / 144 + 0 * x,
)


def _free_f(x, y):
    return 4.0 + 2.0 * np.sin(x / 8.0) * np.cos(y / 10.0) + 0.02 * x * y


FREEFORM = MongePatch(
    "trimmed_freeform", (-20.0, 20.0), (-15.0, 15.0), degree=3, poles=(25, 19),
    description="z = 4 + 2 sin(x/8) cos(y/10) + 0.02 x y over 40 m x 30 m, trimmed by an "
                "elliptical outline with a circular opening",
    f=_free_f,
    fx=lambda x, y: 0.25 * np.cos(x / 8.0) * np.cos(y / 10.0) + 0.02 * y,
    fy=lambda x, y: -0.2 * np.sin(x / 8.0) * np.sin(y / 10.0) + 0.02 * x,
    fxx=lambda x, y: -2.0 / 64 * np.sin(x / 8.0) * np.cos(y / 10.0),
    fxy=lambda x, y: -0.025 * np.cos(x / 8.0) * np.sin(y / 10.0) + 0.02,
    fyy=lambda x, y: -0.02 * np.sin(x / 8.0) * np.cos(y / 10.0),
)

_CA, _CB = 48.5, 36.5  # court roof half sizes (m)


def _court_f(x, y):
    X, Y = (x / _CA) ** 2, (y / _CB) ** 2
    return 8.0 - 3.0 * X - 3.0 * Y - 4.0 * X * Y + 4.0 * X * Y ** 2


COURT_ROOF = MongePatch(
    "court_roof", (-_CA, _CA), (-_CB, _CB), degree=3, poles=(25, 19),
    description="z = 8 - 3 X - 3 Y - 4 X Y + 4 X Y^2 (X = (x/48.5)^2, Y = (y/36.5)^2) over 97 m x 73 m, "
                "sagging to its edges, with a round courtyard hole of radius 12 m in the middle; "
                "four star umbilics near (+-14.5, +-25.7) m; symmetric about x = 0 and y = 0",
    f=_court_f,
    fx=lambda x, y: (2 * x / _CA ** 2) * (-3.0 - 4.0 * (y / _CB) ** 2 + 4.0 * (y / _CB) ** 4),
    fy=lambda x, y: (2 * y / _CB ** 2) * (-3.0 - 4.0 * (x / _CA) ** 2 + 8.0 * (x / _CA) ** 2 * (y / _CB) ** 2),
    fxx=lambda x, y: (2 / _CA ** 2) * (-3.0 - 4.0 * (y / _CB) ** 2 + 4.0 * (y / _CB) ** 4) + 0 * x,
    fxy=lambda x, y: (4 * x * y / (_CA ** 2 * _CB ** 2)) * (-4.0 + 8.0 * (y / _CB) ** 2),
    fyy=lambda x, y: (2 / _CB ** 2) * (-3.0 - 4.0 * (x / _CA) ** 2 + 24.0 * (x / _CA) ** 2 * (y / _CB) ** 2),
)
#: the ring court roof: z = 10 - r^2 / 250 + (court roof - 8) / 2; a paraboloid of revolution
#: round the courtyard (its curvature lines circle the hole) sagging to the rectangle's edges
RING_COURT = MongePatch(
    "ring_court_roof", (-_CA, _CA), (-_CB, _CB), degree=3, poles=(25, 19),
    description="z = 10 - (x^2 + y^2) / 250 + (court roof - 8) / 2 over 97 m x 73 m with a round courtyard "
                "hole of radius 22 m (44 m across) in the middle: the curvature lines circle the hole; four "
                "star umbilics near (+-23.7, +-20.6) m and two lemons near (0, +-23.5) m; symmetric about x = 0 "
                "and y = 0",
    **_poly({(0, 0): 10.0, (2, 0): -1 / 250 - 1.5 / _CA ** 2, (0, 2): -1 / 250 - 1.5 / _CB ** 2,
             (2, 2): -2.0 / (_CA ** 2 * _CB ** 2), (2, 4): 2.0 / (_CA ** 2 * _CB ** 4)}),
)
def _l_roof_parts():
    """Waves ``1.5 sin(a x) sin(a y)`` (a = pi / 18: 36 m waves) and a dome ``3 exp(-r^2 / 150)``
    round (12, 12), with their derivatives: ``(f, fx, fy, fxx, fxy, fyy)``."""
    a, c, s2 = np.pi / 18.0, (12.0, 12.0), 150.0

    def g(x, y):
        return 3.0 * np.exp(-((x - c[0]) ** 2 + (y - c[1]) ** 2) / s2)

    def gx(x, y, k=0):
        return -2 * ((x - c[0]) if k == 0 else (y - c[1])) / s2 * g(x, y)

    return dict(
        f=lambda x, y: 6.0 + 1.5 * np.sin(a * x) * np.sin(a * y) + g(x, y),
        fx=lambda x, y: 1.5 * a * np.cos(a * x) * np.sin(a * y) + gx(x, y),
        fy=lambda x, y: 1.5 * a * np.sin(a * x) * np.cos(a * y) + gx(x, y, 1),
        fxx=lambda x, y: -1.5 * a * a * np.sin(a * x) * np.sin(a * y) + (4 * (x - c[0]) ** 2 / s2 ** 2 - 2 / s2) * g(x, y),
        fxy=lambda x, y: 1.5 * a * a * np.cos(a * x) * np.cos(a * y) + 4 * (x - c[0]) * (y - c[1]) / s2 ** 2 * g(x, y),
        fyy=lambda x, y: -1.5 * a * a * np.sin(a * x) * np.sin(a * y) + (4 * (y - c[1]) ** 2 / s2 ** 2 - 2 / s2) * g(x, y),
    )


#: an L-shaped roof: 72 m x 72 m less the square beyond (24, 24): legs 24 m wide, one reflex corner
L_ROOF = MongePatch(
    "l_roof", (0.0, 72.0), (0.0, 72.0), degree=3, poles=(37, 37),
    description="z = 6 + 1.5 sin(pi x / 18) sin(pi y / 18) + 3 exp(-((x - 12)^2 + (y - 12)^2) / 150) over an L-shaped "
                "plan (72 m x 72 m less the square x > 24, y > 24: 24 m legs, a reflex corner at (24, 24)): "
                "waves along the legs, a dome at the corner; bicubic interpolation at 37 x 37 Greville points",
    **_l_roof_parts(),
)
#: the L roof's plan in its (u, v) = (x / 72, y / 72) domain, counter-clockwise
L_ROOF_PLAN = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1 / 3], [1 / 3, 1 / 3], [1 / 3, 1.0], [0.0, 1.0]])


#: semi-axes (m) of the dome fixture: the upper half of an ellipsoid on a periodic surface, a pole at its top
DOME_AXES = (10.0, 7.0, 5.0)
#: radius (m) of the court roof's courtyard hole, centred at the origin
COURT_HOLE = 12.0


#: radius (m) of the big courtyard variant (a hole 44 m across in the 73 m short side)
COURT_BIG_HOLE = 22.0


def court_loops(n: int = 64, radius: float = COURT_HOLE):
    """Outer rectangle (the natural bounds) and the courtyard circle (``radius``, m) of the
    court roof, in uv."""
    s = np.linspace(0.0, 1.0, 9)[:-1]
    outer = np.concatenate([np.column_stack([s, 0 * s]), np.column_stack([1 + 0 * s, s]),
                            np.column_stack([1 - s, 1 + 0 * s]), np.column_stack([0 * s, 1 - s])])
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    hole = np.column_stack([0.5 + radius / (2 * _CA) * np.cos(-t), 0.5 + radius / (2 * _CB) * np.sin(-t)])
    return [outer, hole]


#: trim loops of the freeform face, in its (u, v) in [0, 1]^2 domain: outer ellipse, hole
FREEFORM_OUTER = (0.5, 0.5, 0.45, 0.42)  # centre u, centre v, semi-axis u, semi-axis v
FREEFORM_HOLE = (0.62, 0.45, 0.1)  # centre u, centre v, radius (in u; v scaled the same)


def freeform_loops(n: int = 48):
    """Outer ellipse and hole circle of the trimmed freeform fixture, in uv."""
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    cu, cv, au, av = FREEFORM_OUTER
    outer = np.column_stack([cu + au * np.cos(t), cv + av * np.sin(t)])
    hu, hv, r = FREEFORM_HOLE
    hole = np.column_stack([hu + r * np.cos(-t), hv + r * np.sin(-t)])
    return [outer, hole]


# ellipsoid x^2/a^2 + y^2/b^2 + z^2/c^2 = 1, a > b > c; the fixture is its upper half (z >= 0)
ELLIPSOID_AXES = (30.0, 20.0, 12.0)
#: the half-ellipsoid fixture leaves out small caps around the y axis (the poles of the
#: sphere parametrisation) so that the face has no degenerate edge: latitude |v| <= pi/2 - this
ELLIPSOID_CAP = 0.2


def ellipsoid_curvature(P, axes=ELLIPSOID_AXES):
    """Closed-form ``K`` and ``|H|`` of an ellipsoid at points on it."""
    a, b, c = axes
    x, y, z = P[:, 0], P[:, 1], P[:, 2]
    s = x ** 2 / a ** 4 + y ** 2 / b ** 4 + z ** 2 / c ** 4
    K = 1.0 / (a * b * c) ** 2 / s ** 2
    H = np.abs(x ** 2 + y ** 2 + z ** 2 - a ** 2 - b ** 2 - c ** 2) / (2 * (a * b * c) ** 2 * s ** 1.5)
    return K, H


def ellipsoid_umbilics(axes=ELLIPSOID_AXES):
    """The four umbilics ``(4, 3)`` of the ellipsoid (all in the plane of the largest and
    smallest axes); the half-ellipsoid fixture holds the two with ``z > 0``."""
    a, b, c = axes
    x = a * np.sqrt((a * a - b * b) / (a * a - c * c))
    z = c * np.sqrt((b * b - c * c) / (a * a - c * c))
    return np.array([[x, 0, z], [-x, 0, z], [x, 0, -z], [-x, 0, -z]])


# torus patch (millimetres, to exercise units): R, r, u range (ring angle), v range (tube angle)
TORUS = dict(major=8000.0, minor=3000.0, u=(0.0, np.pi / 2), v=(-0.75 * np.pi, 0.75 * np.pi), unit="mm")


def torus_curvature(v, major=TORUS["major"], minor=TORUS["minor"]):
    """Closed-form principal curvatures (magnitudes with sign for the outward normal is
    ``-``): tube ``1/r`` and ring ``cos v / (R + r cos v)`` at tube angle ``v``."""
    return 1.0 / minor + 0 * v, np.cos(v) / (major + minor * np.cos(v))


MONGE_FIXTURES = {p.name: p for p in (ELLIPTIC_PARABOLOID, HYPERBOLIC_PARABOLOID, MONKEY_SADDLE, WAVE_ROOF, FREEFORM,
                                         COURT_ROOF)}


def grid_patches(patch: MongePatch, n: int, m: int, poles: tuple = (6, 6), stagger: bool = False,
                 jitter: float = 0.0, seed: int = 0) -> list:
    """``patch`` cut into an ``n x m`` grid of height-field patches (issue 26: shells of
    hundreds of faces), each its own bicubic interpolation of ``patch.f`` over its
    sub-rectangle at ``poles (nu, nv)`` Greville points.

    Neighbours share their side exactly: a clamped interpolant's boundary curve is the 1D
    interpolant of the height field along that line, the same for both patches. With
    ``stagger`` every odd column is shifted by half a cell along ``y`` (brickwork, half cells
    at its ends): each side between two columns meets two faces, a T-junction at its middle.
    With ``jitter`` each column's inner cuts along ``y`` move by up to that share of a cell
    (uniform, from ``seed``): T-junctions everywhere, as a designer's patch layout has them.

    Returns
    -------
    list of :class:`MongePatch` (``n * m``, and ``n // 2`` more with ``stagger``), column by
    column along ``x``, each from low to high ``y``
    """
    rng = np.random.default_rng(seed)
    xs = np.linspace(*patch.x_range, int(n) + 1)
    ys = np.linspace(*patch.y_range, int(m) + 1)
    h = ys[1] - ys[0]
    out = []
    for i in range(int(n)):
        cuts = ys.copy()
        if stagger and i % 2:
            cuts = np.concatenate([ys[:1], 0.5 * (ys[:-1] + ys[1:]), ys[-1:]])
        cuts[1:-1] += float(jitter) * h * rng.uniform(-0.5, 0.5, len(cuts) - 2)
        out += [replace(patch, name=f"{patch.name}_{i}_{j}", x_range=(float(xs[i]), float(xs[i + 1])),
                        y_range=(float(cuts[j]), float(cuts[j + 1])), degree=3, poles=tuple(poles))
                for j in range(len(cuts) - 1)]
    return out
