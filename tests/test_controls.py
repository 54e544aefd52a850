"""Tests of pqcad.subdivision.controls: eq. 4.31 snap/attract, projections, priority, spec loading."""
import math

import numpy as np
import pytest

from pqcad.subdivision import controls as ct
from pqcad.errors import InputError


def grid(nx, ny):
    X, Y = np.meshgrid(np.arange(nx + 1.0), np.arange(ny + 1.0), indexing="xy")
    return np.c_[X.ravel(), Y.ravel(), np.zeros(X.size)]


def brute_polyline(P, pts, closed):
    q = np.vstack([pts, pts[:1]]) if closed else pts
    A, B = q[:-1], q[1:]
    D = B - A
    best_d = np.full(len(P), np.inf)
    best_q = np.zeros_like(P)
    for a, d in zip(A, D):                       # loop over segments: independent method
        t = np.clip(((P - a) @ d) / (d @ d), 0, 1)
        Q = a + t[:, None] * d
        dist = np.linalg.norm(P - Q, axis=1)
        better = dist < best_d
        best_d[better], best_q[better] = dist[better], Q[better]
    return best_q, best_d


# ----------------------------------------------------------------------------- points
def test_point_control_snap_and_attract_within_range():
    V = grid(3, 3)                               # vertex 5 at (1, 1, 0)
    p = np.array([1.05, 1.02, 0.1])
    V2, states, moved = ct.apply_controls(V, [ct.PointControl([p], range=0.2, snap=True)])
    assert np.array_equal(V2[5], p)                            # exactly
    assert moved.sum() == 1 and moved[5] and states == [None]
    assert np.array_equal(np.delete(V2, 5, 0), np.delete(V, 5, 0))
    # attract with weight 0.5: half way (eq. 4.31), only within range
    V2, _, moved = ct.apply_controls(V, [ct.PointControl(p, range=0.2, weight=0.5)])
    assert np.allclose(V2[5], V[5] + 0.5 * (p - V[5]), atol=1e-15)
    assert np.array_equal(np.delete(V2, 5, 0), np.delete(V, 5, 0))
    # snap overrides the weight
    V2, _, _ = ct.apply_controls(V, [ct.PointControl(p, range=0.2, weight=0.5, snap=True)])
    assert np.array_equal(V2[5], p)
    # out of range: nothing moves
    V2, _, moved = ct.apply_controls(V, [ct.PointControl(p, range=0.1, snap=True)])
    assert np.array_equal(V2, V) and not moved.any()
    # range 1.5 takes vertex 5 and its 8 neighbours within 1.5 (all go to the point)
    V2, _, moved = ct.apply_controls(V, [ct.PointControl(p, range=1.5, snap=True)])
    d = np.linalg.norm(V - p, axis=1)
    assert np.array_equal(moved, d <= 1.5) and moved.sum() > 1
    # unique: only the nearest vertex per point
    V2, _, moved = ct.apply_controls(V, [ct.PointControl(p, range=1.5, snap=True,
                                                          unique=True)])
    assert moved.sum() == 1 and np.array_equal(V2[5], p)


def test_point_control_nearest_of_several_points():
    V = grid(3, 0)                                  # 4 vertices on the x axis
    pts = np.array([[0.1, 0.0, 0.0], [2.8, 0.0, 0.0]])
    V2, _, moved = ct.apply_controls(V, [ct.PointControl(pts, range=0.3, snap=True)])
    assert np.array_equal(V2[0], pts[0]) and np.array_equal(V2[3], pts[1])
    assert moved.tolist() == [True, False, False, True]


# ----------------------------------------------------------------------------- curves
@pytest.mark.parametrize("closed", [False, True])
def test_polyline_projection_matches_brute_force(closed):
    rng = np.random.default_rng(11 + closed)
    # uneven segment lengths: many short ones and a few very long ones
    steps = rng.normal(size=(60, 3)) * np.where(rng.random(60) < 0.1, 20.0, 0.3)[:, None]
    pts = np.cumsum(steps, axis=0)
    P = rng.uniform(pts.min(0) - 3, pts.max(0) + 3, size=(3000, 3))
    c = ct.PolylineControl(pts, closed=closed)
    Q, d, state = c.closest(P)
    Qb, db = brute_polyline(P, pts, closed)
    assert state is None
    assert np.allclose(d, db, atol=1e-10)
    assert np.allclose(Q, Qb, atol=1e-8)
    assert np.allclose(np.linalg.norm(P - Q, axis=1), d, atol=1e-12)


def test_polyline_control_several_lines_and_attract():
    line1 = np.array([[0.0, 0, 0], [10.0, 0, 0]])
    line2 = [[0.0, 5, 0], [10.0, 5, 0], [10.0, 5, 3]]
    c = ct.PolylineControl([line1, line2], range=1.0, weight=0.25)
    V = np.array([[3.0, 0.8, 0.0], [4.0, 4.4, 0.0], [5.0, 2.5, 0.0], [11.0, 5.0, 2.0]])
    V2, _, moved = ct.apply_controls(V, [c])
    assert moved.tolist() == [True, True, False, True]
    assert np.allclose(V2[0], [3.0, 0.6, 0.0])
    assert np.allclose(V2[1], [4.0, 4.55, 0.0])
    assert np.array_equal(V2[2], V[2])
    assert np.allclose(V2[3], [10.75, 5.0, 2.0])


# ----------------------------------------------------------------------------- planes
def test_plane_control():
    rng = np.random.default_rng(2)
    n = np.array([1.0, 2.0, 2.0])                         # |n| = 3
    p0 = np.array([1.0, 0.0, -1.0])
    c = ct.PlaneControl(p0, n, snap=True)
    P = rng.normal(size=(100, 3)) * 4
    Q, d, _ = c.closest(P)
    assert np.allclose((Q - p0) @ n, 0, atol=1e-12)
    assert np.allclose(d, np.abs((P - p0) @ n) / 3, atol=1e-12)
    assert np.allclose(np.cross(P - Q, n), 0, atol=1e-12)  # orthogonal projection
    V2, _, moved = ct.apply_controls(P, [ct.PlaneControl(p0, n, range=1.0, weight=0.5)])
    assert np.array_equal(moved, d <= 1.0)
    assert np.allclose(V2[moved], P[moved] + 0.5 * (Q[moved] - P[moved]))
    with pytest.raises(InputError, match="zero"):
        ct.PlaneControl(p0, [0, 0, 0])


# ----------------------------------------------------------------------------- priority
def test_priority_points_over_curves_over_surfaces():
    V = np.array([[0.0, 0.0, 0.3],      # near point, curve and plane
                  [5.0, 0.0, 0.3],      # near curve and plane
                  [5.0, 4.0, 0.3],      # near plane only
                  [5.0, 4.0, 9.0]])     # near nothing
    point = ct.PointControl([[0.0, 0.0, 1.0]], range=1.0, snap=True)
    curve = ct.PolylineControl([[-10.0, 0, 0.5], [10.0, 0, 0.5]], range=1.0, snap=True)
    plane = ct.PlaneControl([0, 0, 0], [0, 0, 1], range=1.0, snap=True)
    expect = np.array([[0.0, 0, 1.0], [5.0, 0, 0.5], [5.0, 4.0, 0.0], [5.0, 4.0, 9.0]])
    for order in ([plane, curve, point], [point, curve, plane], [curve, plane, point]):
        V2, states, moved = ct.apply_controls(V, order)
        assert np.array_equal(V2, expect)
        assert moved.tolist() == [True, True, True, False]
        assert len(states) == 3
    # same priority: the closest control wins
    pl2 = ct.PlaneControl([0, 0, 0.5], [0, 0, 1], range=1.0, snap=True)
    V2, _, _ = ct.apply_controls(V, [plane, pl2])
    assert np.allclose(V2[:3, 2], 0.5)


def test_applies_to_boundary_and_mask():
    V = grid(2, 2) + [0, 0, 1.0]
    kind = np.array([2, 1, 2, 1, 0, 1, 2, 1, 2], dtype=np.int8)
    plane = ct.PlaneControl([0, 0, 0], [0, 0, 1], snap=True, applies_to="boundary")
    V2, _, moved = ct.apply_controls(V, [plane], kind=kind)
    assert np.array_equal(moved, kind >= 1) and V2[4, 2] == 1.0 and V2[0, 2] == 0.0
    cor = ct.PlaneControl([0, 0, 0], [0, 0, 1], snap=True, applies_to="corners")
    _, _, moved = ct.apply_controls(V, [cor], kind=kind)
    assert np.array_equal(moved, kind == 2)
    mask = np.zeros(9, bool)
    mask[4] = True
    _, _, moved = ct.apply_controls(V, [ct.PlaneControl([0, 0, 0], [0, 0, 1],
                                                        applies_to=mask)])
    assert np.array_equal(moved, mask)
    with pytest.raises(InputError, match="kind"):
        ct.apply_controls(V, [plane])
    with pytest.raises(InputError, match="mask"):
        ct.apply_controls(V[:4], [ct.PlaneControl([0, 0, 0], [0, 0, 1], applies_to=mask)])


class _Stateful:
    """A duck-typed control (no base class) keeping a per-vertex state."""

    dim = 2
    range = math.inf
    weight = 1.0
    snap = True
    applies_to = "all"

    def __init__(self):
        self.seen = []

    def closest(self, P, state=None):
        self.seen.append(None if state is None else state.copy())
        Q = P * [1, 1, 0]
        return Q, np.abs(P[:, 2]), np.asarray(P[:, :2], dtype=float)


def test_duck_typed_control_and_state_round_trip():
    V = grid(1, 1) + [0, 0, 2.0]
    c = _Stateful()
    V2, states, _ = ct.apply_controls(V, [c])
    assert np.allclose(V2[:, 2], 0) and states[0].shape == (4, 2)
    ct.apply_controls(V2, [c], states=states)
    assert np.array_equal(c.seen[1], V[:, :2])
    with pytest.raises(InputError, match="states"):
        ct.apply_controls(V, [c], states=[None, None])
    with pytest.raises(InputError, match="closest"):
        ct.apply_controls(V, [object()])

    # through subdivide: the state is carried to the new vertices by averaging
    from pqcad.mesh import pad_faces
    from pqcad.subdivision.catmull_clark import subdivide

    c2 = _Stateful()
    subdivide(V, pad_faces([[0, 1, 3, 2]]), 2, controls=[c2])
    assert c2.seen[0] is None and c2.seen[1].shape == (25, 2)


def test_bad_control_options():
    with pytest.raises(InputError, match="weight"):
        ct.PlaneControl([0, 0, 0], [0, 0, 1], weight=0)
    with pytest.raises(InputError, match="weight"):
        ct.PointControl([0, 0, 0], weight=1.5)
    with pytest.raises(InputError, match="range"):
        ct.PointControl([0, 0, 0], range=-1)
    with pytest.raises(InputError, match="range"):
        ct.PointControl([0, 0, 0], range=float("nan"))
    with pytest.raises(InputError, match="applies_to"):
        ct.PointControl([0, 0, 0], applies_to="edges")
    with pytest.raises(InputError, match="NaN"):
        ct.PolylineControl([[0, 0, 0], [1, np.nan, 0]])
    with pytest.raises(InputError, match="at least 2"):
        ct.PolylineControl([[0, 0, 0]])


# ----------------------------------------------------------------------------- spec
def test_load_controls_units_and_types():
    spec = [
        {"type": "point", "points": [[1, 2, 3]], "range": "500mm", "weight": 1, "snap": True},
        {"type": "polyline", "points": [[0, 0, 0], [1, 0, 0], [1, 1, 0]], "closed": True,
         "range": 0.25, "weight": 0.5},
        {"type": "plane", "point": [0, 0, 0], "normal": [0, 0, 2], "range": "2 ft"},
        {"type": "Plane", "point": [0, 0, 0], "normal": [0, 1, 0]},
    ]
    cs = ct.load_controls(spec, "m")
    assert [type(c).__name__ for c in cs] == ["PointControl", "PolylineControl",
                                               "PlaneControl", "PlaneControl"]
    assert cs[0].range == pytest.approx(0.5) and cs[0].snap and cs[0].dim == 0
    assert cs[1].range == 0.25 and cs[1].weight == 0.5 and cs[1].closed and cs[1].dim == 1
    assert cs[2].range == pytest.approx(0.6096) and np.allclose(cs[2].normal, [0, 0, 1])
    assert cs[3].range == math.inf and cs[3].weight == 1.0 and not cs[3].snap
    assert ct.load_controls([{"type": "point", "points": [0, 0, 0], "range": "5cm"}],
                            "mm")[0].range == pytest.approx(50.0)


def test_load_controls_resolver():
    got = []

    def resolver(entry):
        got.append(entry)
        return ct.PlaneControl([0, 0, 0], [0, 0, 1], range=entry["range"],
                               weight=entry["weight"], snap=entry["snap"])

    spec = [{"type": "surface", "file": "roof.step", "face": 0, "range": "10cm"},
            {"type": "curve", "file": "edge.step", "weight": 0.3}]
    cs = ct.load_controls(spec, "m", resolver=resolver)
    assert len(cs) == 2 and got[0]["file"] == "roof.step" and got[0]["face"] == 0
    assert got[0]["range"] == pytest.approx(0.1) and got[1]["range"] == math.inf
    assert got[1]["weight"] == 0.3 and cs[1].weight == 0.3
    with pytest.raises(InputError, match=r"control 0.*resolver"):
        ct.load_controls(spec, "m")

    def failing(entry):
        raise InputError("roof.step: no face 3")

    with pytest.raises(InputError, match=r"control 0 \(surface\): roof.step: no face 3"):
        ct.load_controls(spec, "m", resolver=failing)
    with pytest.raises(InputError, match="not a control"):
        ct.load_controls(spec, "m", resolver=lambda e: 42)


@pytest.mark.parametrize("entry, msg", [
    ({"type": "sphere", "center": [0, 0, 0]}, "unknown type"),
    ({"points": [[0, 0, 0]]}, "missing 'type'"),
    ({"type": "point", "points": [[0, 0, 0]], "weight": 0}, r"weight must be in \(0, 1\]"),
    ({"type": "point", "points": [[0, 0, 0]], "weight": 1.2}, "weight"),
    ({"type": "point", "points": [[0, 0, 0]], "range": "-5mm"}, "range must be >= 0"),
    ({"type": "point", "points": [[0, 0, 0]], "range": -1}, "range must be >= 0"),
    ({"type": "point", "points": [[0, 0, 0]], "range": float("nan")}, "NaN"),
    ({"type": "point", "points": [[0, 0, 0]], "range": "5 parsecs"}, "unit"),
    ({"type": "point"}, "missing 'points'"),
    ({"type": "polyline", "points": [[0, 0, 0]]}, "at least 2"),
    ({"type": "polyline", "points": [[0, 0, 0], [1, float("nan"), 0]]}, "NaN"),
    ({"type": "plane", "point": [0, 0, 0]}, "missing 'normal'"),
    ({"type": "plane", "point": [0, 0, 0], "normal": [0, 0, 0]}, "zero"),
    ({"type": "point", "points": [[0, 0]]}, "x, y, z"),
    ({"type": "point", "points": [[0, 0, 0]], "wieght": 0.5}, "unknown key 'wieght'"),
    ({"type": "point", "points": [[0, 0, 0]], "snap": "yes"}, "snap"),
    ("point", "must be an object"),
])
def test_load_controls_rejects_bad_entries(entry, msg):
    good = {"type": "plane", "point": [0, 0, 0], "normal": [0, 0, 1]}
    with pytest.raises(InputError, match=msg) as exc:
        ct.load_controls([good, entry], "m")
    assert str(exc.value).startswith("control 1")
    assert "\n" not in str(exc.value)


def test_load_controls_not_a_list():
    with pytest.raises(InputError, match="list"):
        ct.load_controls({"type": "point"}, "m")
