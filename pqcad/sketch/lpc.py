"""Step 1 of the thesis: the sketch of lines of principal curvature (LPC).

A line of curvature is traced in the parameter domain of the exact surface by integrating
the unit principal direction field of its family (``max``: direction of ``k1``, ``min``:
of ``k2``) with a classical 4th-order Runge-Kutta scheme whose step is measured in 3D
(thesis 4.2.3 uses a one-step vector chain; this is the higher-order version it asks for).
The field is a line field (no sign): every stage is flipped to agree with the previous
direction (the thesis's defect 1). Families are told apart by ``k1 >= k2`` at every point,
so they cannot swap (defect 2) except at an umbilic, where the field turns fast: a step
whose direction turns by more than ``max_turn_deg`` is halved, and a line whose step falls
below ``step / 64`` stops there ("umbilic").

Every line is traced from a seed in both directions (the thesis's four branches are the two
directions of the two families) and stops when it leaves the trimmed face ("boundary",
last node on the boundary), comes within ``umbilic_radius`` of a known umbilic or the field
becomes singular ("umbilic"), closes on itself ("closed"), reaches the step limit
("steps"), or, in the evenly spaced mode, comes too close to a line of its own family
("spacing").

Works on any surface object with the numpy methods of :class:`pqcad.cad.Surface`
(``principal_uv``, ``points``, ``contains``, ``bounds``, ``size``, ``unit``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from pqcad.errors import InputError, UmbilicEverywhere
from pqcad.geometry.thinning import greedy_apart
from pqcad.geometry.polyline_fit import CurveFit, fit_polyline, polyline_nodes  # noqa: F401 (part of this module's API)
from pqcad.units import METRES_PER_UNIT

FAMILIES = ("max", "min")
STOP_REASONS = ("boundary", "umbilic", "closed", "steps", "spacing", "seed")


@dataclass
class Line:
    """One line of principal curvature: a polyline on the surface."""

    family: str  # "max" or "min"
    uv: np.ndarray  # (k, 2)
    points: np.ndarray  # (k, 3)
    seed_index: int  # node index of the seed
    stops: tuple  # (reason at the first node, reason at the last node)
    closed: bool = False

    @property
    def length(self) -> float:
        return float(np.linalg.norm(np.diff(self.points, axis=0), axis=1).sum())

    def to_dict(self) -> dict:
        return {"family": self.family, "n_nodes": int(len(self.uv)), "length": self.length,
                "seed_index": int(self.seed_index), "stops": list(self.stops), "closed": bool(self.closed),
                "uv": self.uv.tolist(), "points": self.points.tolist()}


@dataclass
class Sketch:
    """Lines of both families, the umbilics and the parameters that made them."""

    lines: list
    umbilics: list = field(default_factory=list)  # pqcad.sketch.umbilics.Umbilic
    params: dict = field(default_factory=dict)
    unit: str = "m"
    surface: str = ""

    def family(self, name: str) -> list:
        return [ln for ln in self.lines if ln.family == name]

    def to_dict(self) -> dict:
        return {"surface": self.surface, "unit": self.unit, "params": self.params,
                "n_lines": {f: len(self.family(f)) for f in FAMILIES},
                "umbilics": [u.to_dict() if hasattr(u, "to_dict") else dict(u) for u in self.umbilics],
                "lines": [ln.to_dict() for ln in self.lines]}


# ----------------------------------------------------------------------------- parameters
def _sample_curvature(surface, samples: int = 25):
    u0, u1, v0, v1 = surface.bounds
    U, V = np.meshgrid(np.linspace(u0, u1, samples), np.linspace(v0, v1, samples), indexing="ij")
    uv = np.column_stack([U.ravel(), V.ravel()])
    inside = surface.contains(uv)
    return surface.curvature(uv[inside] if inside.any() else uv)


def default_step(surface, samples: int = 25) -> float:
    """A step that resolves the surface: a tenth of the radius of curvature (its 95th
    percentile over a sample grid, so that one near-degenerate spot does not set it), kept
    between ``size / 2000`` and ``size / 250``, rounded to 2 significant digits. Where the
    surface bends faster the tracer halves its step by itself."""
    c = _sample_curvature(surface, samples)
    k = np.maximum(np.abs(c.k1), np.abs(c.k2))
    k = k[np.isfinite(k)]
    step = surface.size / 250.0
    k95 = float(np.percentile(k, 95)) if k.size else 0.0
    if k95 > 0:
        step = min(step, max(0.1 / k95, surface.size / 2000.0))
    return float(f"{step:.2g}")


def network_step(surface, spacing: float, samples: int = 25, fraction: float = 0.125) -> float:
    """The step of a network traced ``spacing`` apart: as fine as :func:`default_step` needs
    for the surface's curvature (a tenth of the radius), but no finer than ``fraction`` (an
    eighth) of the spacing when the surface allows it (the network only has to be as dense
    as the layout; a sketch only looked at and exported does with a quarter). The tracer
    still halves its step where a line turns faster."""
    c = _sample_curvature(surface, samples)
    k = np.maximum(np.abs(c.k1), np.abs(c.k2))
    k = k[np.isfinite(k)]
    k95 = float(np.percentile(k, 95)) if k.size else 0.0
    coarse = spacing * fraction if k95 <= 0 else min(spacing * fraction, 0.1 / k95)
    return float(f"{max(default_step(surface, samples), coarse):.2g}")


def sketch_step(surface, spacing: float, samples: int = 25) -> tuple:
    """``(step, min_step)`` of a spine sketch ``spacing`` apart: steps of a quarter of the
    spacing, halved by the tracer where a line turns (4 degrees a step at most) down to a
    64th of :func:`default_step` (a tenth of the radius of curvature). A sharply bent
    surface (a blade's leading edge) then costs steps only where it bends, not everywhere."""
    fine = default_step(surface, samples)
    return max(float(f"{0.25 * spacing:.2g}"), fine), fine / 64.0


def check_curvature_network(surface, samples: int = 25) -> None:
    """Refuse a surface that is umbilic everywhere (planar or spherical): its lines of
    curvature are undefined."""
    c = _sample_curvature(surface, samples)
    if float(np.max(c.k1 - c.k2)) * surface.size < 1e-6:
        kind = "planar" if float(np.max(np.abs(c.k1))) * surface.size < 1e-6 else "spherical"
        raise UmbilicEverywhere(f"{surface.name}: the surface is umbilic everywhere ({kind}): "
                         "lines of curvature are undefined, no curvature network exists")


def _check_positive(value, name, integer=False, allow_zero=False):
    bad = value is None or not np.isfinite(value) or (value < 0 if allow_zero else value <= 0)
    if bad or (integer and int(value) != value):
        kind = "a non-negative" if allow_zero else "a positive"
        raise InputError(f"{name} must be {kind} {'integer' if integer else 'number'}, got {value!r}")


# ----------------------------------------------------------------------------- seeds
def seed_grid(surface, n: int) -> np.ndarray:
    """Seeds on an ``n x n`` grid of cell centres of the uv domain, inside the face (thesis "Seed Grid")."""
    _check_positive(n, "seed grid", integer=True)
    u0, u1, v0, v1 = surface.bounds
    t = (np.arange(n) + 0.5) / n
    U, V = np.meshgrid(u0 + (u1 - u0) * t, v0 + (v1 - v0) * t, indexing="ij")
    uv = np.column_stack([U.ravel(), V.ravel()])
    return uv[surface.contains(uv)]


def seeds_from_points(surface, P, tol: float | None = None) -> np.ndarray:
    """Parameters of 3D seed points, which must lie on the face (within ``tol``, default
    ``1e-3 * size``); a seed off the surface is an error naming it."""
    P = np.asarray(P, float).reshape(-1, 3)
    if len(P) == 0:
        raise InputError("no seed points given")
    if not np.all(np.isfinite(P)):
        raise InputError("seed points contain NaN or inf")
    cp = surface.closest_point(P)
    tol = 1e-3 * surface.size if tol is None else tol
    far = np.flatnonzero(cp.distance > tol)
    if far.size:
        i = far[0]
        raise InputError(f"seed {i} at ({', '.join(f'{x:.6g}' for x in P[i])}) is {cp.distance[i]:.4g} "
                         f"{surface.unit} off the surface (tolerance {tol:.3g}); {far.size} seed(s) off")
    return cp.uv


# ----------------------------------------------------------------------------- tracing
def _field(surface, x, fam, ref):
    """Unit principal direction of family ``fam`` (0 max, 1 min) at ``x``, aligned with ``ref``."""
    c, e1, e2 = surface.principal_uv(x)
    is_max = (fam == 0)[:, None]
    d3 = np.where(is_max, c.d1, c.d2)
    duv = np.where(is_max, e1, e2)
    flip = np.einsum("ij,ij->i", d3, ref) < 0
    d3[flip] *= -1
    duv[flip] *= -1
    return duv, d3


def _rk4(surface, x, fam, ref, h):
    """One classical Runge-Kutta step of length ``h (n, 1)`` along the aligned field."""
    k1u, k1d = _field(surface, x, fam, ref)
    k2u, k2d = _field(surface, x + 0.5 * h * k1u, fam, k1d)
    k3u, k3d = _field(surface, x + 0.5 * h * k2u, fam, k2d)
    k4u, _ = _field(surface, x + h * k3u, fam, k3d)
    return x + h / 6.0 * (k1u + 2 * k2u + 2 * k3u + k4u)


def _leave_face(surface, out, a, b, state, nodes, count) -> None:
    """Branches ``out`` whose step from ``a`` to ``b`` (uv) leaves the face: their last node
    goes onto the curve at the boundary crossing (in place in ``nodes``, ``count``).

    The crossing is found on the uv chord (cheap bisection), then the node is put on the
    curve with a partial Runge-Kutta step of that length, shortened a little at a time
    while it lands outside.
    """
    h, fam, ref, lo, hi = state
    ho, fo, ro = h[out], fam[out], ref[out]
    tc = _crossing(surface, a, b, lo, hi)
    last = a.copy()
    pending = np.ones(out.size, bool)
    tlo = np.zeros(out.size)
    for shrink in (0.0, 1e-4, 1e-3, 1e-2, 0.05, 0.2, 0.5):
        k = np.flatnonzero(pending)
        if k.size == 0:
            break
        t = tc[k] * (1.0 - shrink)
        cand = _rk4(surface, a[k], fo[k], ro[k], (t * ho[k])[:, None])
        ok = np.all((cand >= lo) & (cand <= hi), axis=1)
        ok[ok] = surface.contains(cand[ok])
        last[k[ok]] = cand[ok]
        tlo[k[ok]] = t[ok]
        pending[k[ok]] = False
    moved = tlo * ho > 1e-9 * surface.size
    nodes[out[moved], count[out[moved]]] = last[moved]
    count[out[moved]] += 1


def _crossing(surface, a, b, lo, hi, rounds=(7, 7)) -> np.ndarray:
    """``(n,)``: where the uv chords ``a -> b`` (``a`` inside the face, ``b`` outside) leave the
    face, to ``2^-sum(rounds)`` of the chord (1e-4 of a step): the last inside sample of the
    dyadic grid ``t = m / 2^14`` before the first one outside. Each round samples its bracket at
    ``2^bits`` points in one containment call (what a bisection does in ``bits`` calls, on the
    same points: the same result where the chord crosses the boundary once, the first crossing
    where it crosses more often)."""
    tlo, width = np.zeros(len(a)), 1.0
    for bits in rounds:
        k = 2 ** bits
        width /= k
        T = tlo[:, None] + width * np.arange(1, k)[None, :]  # (n, k - 1): tlo + width * k is outside
        pm = (a[:, None, :] + T[..., None] * (b - a)[:, None, :]).reshape(-1, 2)
        ins = np.all((pm >= lo) & (pm <= hi), axis=1)
        ins[ins] = surface.contains(pm[ins])
        outside = ~ins.reshape(len(a), k - 1)
        first = np.where(outside.any(axis=1), np.argmax(outside, axis=1), k - 1)
        tlo = tlo + width * first
    return tlo


def _near_lines(P, fam, ended, trees, distance) -> np.ndarray:
    """``(n,)`` bool: points ``P (n, 3)`` not yet ``ended`` closer than ``distance`` to a line
    of their own family (``trees[f]``: KD-tree of the family's points, or None)."""
    near = np.zeros(len(P), bool)
    for f in (0, 1):
        sel = (fam == f) & ~ended
        if trees[f] is None or not sel.any():
            continue
        dist, _ = trees[f].query(P[sel])
        near[np.flatnonzero(sel)[dist < distance]] = True
    return near


@dataclass(frozen=True)
class TraceStops:
    """Where a traced branch stops besides the boundary and its step limit.

    umbilics_uv : (u, 2) array, optional, known umbilics: a branch stops within
        ``umbilic_radius`` (3D, default ``step``) of one
    stop_tree : scipy cKDTree or list of them (one per family), optional, of 3D points of
        existing lines; a branch stops when it comes closer than ``stop_distance``
    max_turn_deg : float, largest direction change within one step before it is halved
    min_step : float, optional: the step is halved down to this (default ``step / 64``); a
        branch that still turns too fast there stops (an umbilic)
    """

    umbilics_uv: object = None
    umbilic_radius: float | None = None
    stop_tree: object = None
    stop_distance: float | None = None
    max_turn_deg: float = 4.0
    min_step: float | None = None


def trace(surface, seeds_uv, families, signs, step: float, steps: int, progress=None, **stops):
    """Trace many curvature-line branches at once.

    Parameters
    ----------
    surface : Surface-like
    seeds_uv : (n, 2) start parameters
    families : (n,) int, 0 = max (k1) family, 1 = min (k2) family
    signs : (n,) +1 or -1, which way to go along the line field from the seed
    step : float, 3D step length (model units)
    steps : int, step limit per branch
    progress : optional ``progress(iteration, n_active)``
    stops : the fields of :class:`TraceStops` (umbilics, other lines, turn limit)

    Returns
    -------
    list of dict
        One per branch: ``uv (k, 2)`` nodes from the seed, ``stop`` reason.
    """
    st = TraceStops(**stops)
    umbilics_uv, umbilic_radius, stop_tree = st.umbilics_uv, st.umbilic_radius, st.stop_tree
    stop_distance, max_turn_deg = st.stop_distance, st.max_turn_deg
    seeds_uv = np.asarray(seeds_uv, float).reshape(-1, 2)
    n = len(seeds_uv)
    _check_positive(step, "step")
    _check_positive(steps, "step limit", integer=True)
    steps = int(steps)
    fam = np.asarray(families, int).reshape(n)
    sgn = np.asarray(signs, float).reshape(n)
    nodes = np.full((n, steps + 2, 2), np.nan)  # + 1 for the closing node
    nodes[:, 0] = seeds_uv
    count = np.ones(n, int)
    stop = np.array([""] * n, dtype=object)
    h = np.full(n, float(step))
    hmin = step / 64.0 if st.min_step is None else min(float(st.min_step), float(step))
    cos_turn = math.cos(math.radians(max_turn_deg))
    c0, e1, e2 = surface.principal_uv(seeds_uv)
    ref = np.where((fam == 0)[:, None], c0.d1, c0.d2) * sgn[:, None]
    seed_dir = ref.copy()
    seed_pts = surface.points(seeds_uv)
    x = seeds_uv.copy()
    umb_pts = None
    if umbilics_uv is not None and len(umbilics_uv):
        umb_pts = surface.points(np.asarray(umbilics_uv, float).reshape(-1, 2))
        umbilic_radius = step if umbilic_radius is None else umbilic_radius
    trees = stop_tree if isinstance(stop_tree, (list, tuple)) else [stop_tree, stop_tree]
    lo = np.array([surface.bounds[0], surface.bounds[2]])
    hi = np.array([surface.bounds[1], surface.bounds[3]])
    active = np.ones(n, bool)
    it = 0
    while active.any():
        it += 1
        idx = np.flatnonzero(active)
        xi, hi_, fi, ri = x[idx], h[idx][:, None], fam[idx], ref[idx]
        k1u, k1d = _field(surface, xi, fi, ri)
        k2u, k2d = _field(surface, xi + 0.5 * hi_ * k1u, fi, k1d)
        k3u, k3d = _field(surface, xi + 0.5 * hi_ * k2u, fi, k2d)
        k4u, k4d = _field(surface, xi + hi_ * k3u, fi, k3d)
        xn = xi + hi_ / 6.0 * (k1u + 2 * k2u + 2 * k3u + k4u)
        turn_ok = (np.einsum("ij,ij->i", k1d, k4d) >= cos_turn) & np.all(np.isfinite(xn), axis=1)
        # too sharp a turn: halve the step and retry, or stop at a singularity of the field
        bad = idx[~turn_ok]
        if bad.size:
            small = h[bad] <= hmin * 1.0001
            stop[bad[small]] = "umbilic"
            active[bad[small]] = False
            h[bad[~small]] *= 0.5
        good = idx[turn_ok]
        if good.size == 0:
            continue
        xg = xn[turn_ok]
        xold = x[good]
        inside = np.all((xg >= lo) & (xg <= hi), axis=1)
        inside[inside] = surface.contains(xg[inside])
        # leaving the face: the last node goes to the boundary crossing (bisection on the step)
        out = good[~inside]
        if out.size:
            _leave_face(surface, out, xold[~inside], xg[~inside], (h, fam, ref, lo, hi), nodes, count)
            stop[out] = "boundary"
            active[out] = False
        gin = good[inside]
        if gin.size == 0:
            continue
        xin = xg[inside]
        x[gin] = xin
        ref[gin] = k4d[turn_ok][inside]
        nodes[gin, count[gin]] = xin
        count[gin] += 1
        h[gin] = np.minimum(step, 2.0 * h[gin])
        P = surface.points(xin)
        ended = np.zeros(gin.size, bool)
        reason = np.array([""] * gin.size, dtype=object)
        if umb_pts is not None:
            dmin = np.min(np.linalg.norm(P[:, None, :] - umb_pts[None, :, :], axis=2), axis=1)
            hit = dmin < umbilic_radius
            reason[hit & ~ended] = "umbilic"
            ended |= hit
        # closing on itself: back near the seed, heading the same way, after a few steps
        back = (count[gin] > 4) & (np.linalg.norm(P - seed_pts[gin], axis=1) < 0.6 * hi_[turn_ok][inside, 0]) \
            & (np.einsum("ij,ij->i", ref[gin], seed_dir[gin]) > 0.5)
        if back.any():
            nodes[gin[back], count[gin[back]]] = seeds_uv[gin[back]]
            count[gin[back]] += 1
            reason[back & ~ended] = "closed"
            ended |= back
        if stop_distance is not None:
            near = _near_lines(P, fam[gin], ended, trees, stop_distance)
            reason[near] = "spacing"
            ended |= near
        full = (count[gin] >= steps + 1) & ~ended
        reason[full] = "steps"
        ended |= full
        stop[gin[ended]] = reason[ended]
        active[gin[ended]] = False
        if progress is not None:
            progress(it, int(active.sum()))
    return [{"uv": nodes[i, :count[i]].copy(), "stop": stop[i]} for i in range(n)]


def trace_lines(surface, seeds_uv, families, step, steps, **kw) -> list:
    """Whole lines through seeds: both branches of each (seed, family), joined.

    Parameters
    ----------
    seeds_uv : (n, 2)
    families : (n,) int (0 max, 1 min) or a single int for all

    Returns
    -------
    list of :class:`Line`
    """
    seeds_uv = np.asarray(seeds_uv, float).reshape(-1, 2)
    n = len(seeds_uv)
    fam = np.broadcast_to(np.asarray(families, int), (n,))
    S = np.concatenate([seeds_uv, seeds_uv])
    Fm = np.concatenate([fam, fam])
    sg = np.concatenate([np.ones(n), -np.ones(n)])
    branches = trace(surface, S, Fm, sg, step, steps, **kw)
    lines = []
    for i in range(n):
        plus, minus = branches[i], branches[n + i]
        if plus["stop"] == "closed":
            uv, seed_index, stops, closed = plus["uv"], 0, ("closed", "closed"), True
        elif minus["stop"] == "closed":
            uv, seed_index, stops, closed = minus["uv"][::-1], len(minus["uv"]) - 1, ("closed", "closed"), True
        else:
            uv = np.concatenate([minus["uv"][::-1], plus["uv"][1:]])
            seed_index = len(minus["uv"]) - 1
            stops, closed = (minus["stop"], plus["stop"]), False
        lines.append(Line(FAMILIES[fam[i]], uv, None, seed_index, stops, closed))
    if lines:
        allp = surface.points(np.concatenate([ln.uv for ln in lines]))
        k = 0
        for ln in lines:
            ln.points = allp[k:k + len(ln.uv)]
            k += len(ln.uv)
    return lines


# ----------------------------------------------------------------------------- growing
def grow_seeds(surface, line: Line, count: int, h: float, alpha: float = 0.0) -> np.ndarray:
    """Seeds along a line at the sampling distance of Dong, Kircher and Garland (thesis eq. 4.4).

    From the line's seed, in both directions, up to ``count`` seeds each, spaced
    ``h_i = h / (1 + alpha * log10(1 + kappa_i))`` along the line, with ``kappa_i`` the
    normal curvature along the line at the previous seed, in 1/m (so the spacing does not
    depend on the file's unit).

    Returns
    -------
    (k, 2) uv of the new seeds (the line's own seed excluded)
    """
    _check_positive(count, "grow count", integer=True)
    _check_positive(h, "grow h")
    _check_positive(alpha, "grow alpha", allow_zero=True)
    per_m = 1.0 / METRES_PER_UNIT.get(surface.unit, 1.0)  # 1/unit -> 1/m factor is 1/(m per unit)
    c = surface.curvature(line.uv)
    kappa = np.abs(c.k1 if line.family == "max" else c.k2) * per_m
    seg = np.linalg.norm(np.diff(line.points, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    s0 = s[line.seed_index]
    out = []
    for direction in (+1, -1):
        cur, k_cur = s0, line.seed_index
        for _ in range(count):
            hi = h / (1.0 + alpha * math.log10(1.0 + kappa[k_cur]))
            target = cur + direction * hi
            if target < s[0] - 1e-12 or target > s[-1] + 1e-12:
                break
            j = int(np.clip(np.searchsorted(s, target) - 1, 0, len(s) - 2))
            t = (target - s[j]) / max(seg[j], 1e-300)
            out.append(line.uv[j] + t * (line.uv[j + 1] - line.uv[j]))
            cur, k_cur = target, (j if t < 0.5 else j + 1)
    return np.array(out).reshape(-1, 2)


# ----------------------------------------------------------------------------- network
def _offset_seeds(surface, lines: list, spacing: float, other: int) -> np.ndarray:
    """Candidate seeds ``(k, 2)`` at distance ``spacing`` on both sides of each of ``lines``,
    measured along the other family's lines (short RK traces, all in one batch), at nodes
    spaced ``spacing`` along each line."""
    bases = []
    for line in lines:
        seg = np.linalg.norm(np.diff(line.points, axis=0), axis=1)
        s = np.concatenate([[0.0], np.cumsum(seg)])
        if s[-1] <= 0:
            continue
        marks = np.arange(0.5 * spacing, s[-1], spacing)
        if marks.size == 0:
            marks = np.array([0.5 * s[-1]])
        j = np.clip(np.searchsorted(s, marks) - 1, 0, len(s) - 2)
        t = (marks - s[j]) / np.maximum(seg[j], 1e-300)
        bases.append(line.uv[j] + t[:, None] * (line.uv[j + 1] - line.uv[j]))
    if not bases:
        return np.zeros((0, 2))
    base = np.concatenate(bases)
    m = len(base)
    starts = np.concatenate([base, base])
    signs = np.concatenate([np.ones(m), -np.ones(m)])
    br = trace(surface, starts, np.full(2 * m, other), signs, spacing / 4.0, 4)
    return np.array([b["uv"][-1] for b in br if len(b["uv"]) == 5 and b["stop"] == "steps"]).reshape(-1, 2)


def _truncate(line: Line, tree, sep: float) -> Line | None:
    """Cut a line where it first comes closer than ``sep`` to the points of ``tree``."""
    if tree is None:
        return line
    d, _ = tree.query(line.points)
    close = d < sep
    k = line.seed_index
    if close[k]:
        return None
    after = np.flatnonzero(close[k:])
    before = np.flatnonzero(close[:k + 1][::-1])
    hi = k + after[0] if after.size else len(line.uv)
    lo = k - before[0] + 1 if before.size else 0
    if lo == 0 and hi == len(line.uv):
        return line
    stops = ("spacing" if lo > 0 else line.stops[0], "spacing" if hi < len(line.uv) else line.stops[1])
    return Line(line.family, line.uv[lo:hi], line.points[lo:hi], k - lo, stops, False)


def _middle_seed(surface):
    """The inside point of a 9 x 9 seed grid nearest the middle of the parameter box where
    the principal directions are defined (``k1 - k2`` at least a tenth of its 90th
    percentile over the grid: not in a flat or spherical region, whose directions are noise),
    ``(1, 2)``; None when no grid point lies inside the face."""
    g = seed_grid(surface, 9)
    if len(g) == 0:
        return None
    c = surface.curvature(g)
    gap = np.nan_to_num(np.abs(c.k1 - c.k2))
    ok = gap >= 0.1 * float(np.percentile(gap, 90))
    g = g[ok] if ok.any() else g
    u0, u1, v0, v1 = surface.bounds
    return g[[np.argmin(np.linalg.norm(g - [0.5 * (u0 + u1), 0.5 * (v0 + v1)], axis=1))]]


def network(surface, spacing: float, step: float, steps: int, seeds_uv=None, umbilics_uv=None,
            separation: float = 0.5, seed_fraction: float = 0.55, max_lines: int = 2000,
            progress=None) -> list:
    """An evenly spaced network of curvature lines (beyond the thesis).

    Lines of each family are placed ``spacing`` apart (Jobard-Lefer style, on the surface):
    from every accepted line, candidate seeds are put ``spacing`` away along the other
    family; a new line stops when it comes closer than ``separation * spacing`` to a line
    of its own family, and candidates closer than ``seed_fraction * spacing`` to one are
    dropped (lines of one family are not equidistant, so the seed test is looser than the
    spacing). When the front dies out, one pass of grid seeds fills what it did not reach.

    Returns
    -------
    list of :class:`Line`
    """
    _check_positive(spacing, "spacing")
    if not 0 < separation < 1:
        raise InputError(f"separation must be between 0 and 1, got {separation!r}")
    sep = separation * spacing
    if seeds_uv is None or len(seeds_uv) == 0:
        mid = _middle_seed(surface)
        if mid is None:
            u0, u1, v0, v1 = surface.bounds
            mid = np.array([[0.5 * (u0 + u1), 0.5 * (v0 + v1)]])
        seeds_uv = mid
    out = []
    for f in (0, 1):
        accepted, pts = [], []
        tree = None
        queue = np.asarray(seeds_uv, float).reshape(-1, 2)
        rounds = 0
        filled = False
        while len(accepted) < max_lines:
            if len(queue) == 0:
                if filled:
                    break
                # the front can die out where lines of a family converge (near umbilics);
                # one pass of grid seeds fills the regions it did not reach
                filled = True
                queue = seed_grid(surface, int(np.clip(2 * surface.size / spacing, 8, 60)))
            rounds += 1
            P = surface.points(queue)
            keep = np.ones(len(queue), bool)
            if tree is not None:
                d, _ = tree.query(P)
                keep &= d >= seed_fraction * spacing
            # candidates of one round must not duplicate each other
            chosen = greedy_apart(P, np.flatnonzero(keep), seed_fraction * spacing)
            if not chosen:
                queue = np.zeros((0, 2))
                continue
            batch = trace_lines(surface, queue[chosen], f, step, steps, umbilics_uv=umbilics_uv,
                                stop_tree=[tree, tree], stop_distance=sep if tree is not None else None)
            new_lines = []
            for ln in batch:
                ln = _truncate(ln, tree, sep)
                if ln is None or ln.length < spacing:
                    continue
                accepted.append(ln)
                new_lines.append(ln)
                pts.append(ln.points)
                tree = cKDTree(np.concatenate(pts))
            queue = _offset_seeds(surface, new_lines, spacing, 1 - f)
            if progress is not None:
                progress(FAMILIES[f], rounds, len(accepted))
        out.extend(accepted)
    return out


def spine_sketch(surface, spacing: float, step: float, umbilics=(), rounds: int = 2,
                 min_step: float | None = None) -> Sketch:
    """A sketch of both families about ``spacing`` apart, in a few batches (thesis "Seed Grow").

    The two curvature lines through the inside point nearest the face's middle are the
    spines; seeds ``spacing`` apart along each (:func:`grow_seeds`) start the lines of the
    other family, all traced in one batch. Where a family leaves a gap wider than twice the
    spacing (a spine cut short by a hole, an umbilic or the trim), seeds in the gaps are
    traced in up to ``rounds`` more batches. Lines of one family are not kept apart (they may
    crowd near umbilics): a sketch to look at and to export, for layouts that do not trace
    lines; :func:`network` is the evenly spaced network the ``lpc`` layout needs.

    ``step`` is the longest step; where a line turns faster the tracer halves it, down to
    ``min_step`` (see :class:`TraceStops`). :func:`sketch_step` gives both for a spacing.

    Returns
    -------
    Sketch
    """
    check_curvature_network(surface)
    umbilics = list(umbilics or [])
    umb_uv = np.array([u.uv for u in umbilics]).reshape(-1, 2) if umbilics else None
    mid = _middle_seed(surface)
    if mid is None:
        raise InputError("no seed lies inside the face")
    # node limit: twice across the surface, with room for the halved steps where lines bend
    steps = int(math.ceil((2.0 if min_step is None else 8.0) * surface.size / step))
    # an umbilic stops a line within a fine step of it, not within the longest step
    kw = dict(umbilics_uv=umb_uv, min_step=min_step, umbilic_radius=None if min_step is None else 16.0 * min_step)
    spines = trace_lines(surface, np.repeat(mid, 2, axis=0), np.array([0, 1]), step, steps, **kw)
    count = int(math.ceil(surface.size / spacing)) + 1
    seeds = [(grow_seeds(surface, ln, count, spacing), 1 - FAMILIES.index(ln.family)) for ln in spines]
    lines = list(spines)
    for _ in range(rounds + 1):
        S = np.concatenate([s for s, _f in seeds]) if seeds else np.zeros((0, 2))
        if len(S) == 0:
            break
        fam = np.concatenate([np.full(len(s), f) for s, f in seeds])
        lines.extend(trace_lines(surface, S, fam, step, steps, **kw))
        seeds = _gap_seeds(surface, lines, spacing)
    params = {"step": step, "steps": steps, "spacing": spacing, "method": "spines"}
    return Sketch(lines, umbilics, params, surface.unit, surface.name)


def _gap_seeds(surface, lines, spacing) -> list:
    """Per family, inside points farther than twice ``spacing`` from its lines: ``[(uv, family)]``,
    thinned to one seed per ``2 * spacing``."""
    n = int(np.clip(2 * surface.size / spacing, 8, 80))
    g = seed_grid(surface, n)
    if len(g) == 0:
        return []
    P = surface.points(g)
    out = []
    for f, name in enumerate(FAMILIES):
        pts = [ln.points for ln in lines if ln.family == name and len(ln.points)]
        if not pts:
            continue
        d, _ = cKDTree(np.concatenate(pts)).query(P)
        far = np.flatnonzero(d > 2.0 * spacing)
        chosen = greedy_apart(P, far[np.argsort(-d[far])], 2.0 * spacing)
        if chosen:
            out.append((g[chosen], f))
    return out


# ----------------------------------------------------------------------------- the sketch
@dataclass(frozen=True)
class SketchOptions:
    """The settings of the thesis's LPC sketch (appendix 7.3, "Lines of Principal Curvature").

    seed_grid_n : int, "Seed Grid": seeds on an n x n uv grid (when no seeds are given)
    step : float, "Stepsize" in model units (default: :func:`default_step`)
    steps : int, "Steplimit" (default: enough to cross the surface twice)
    grow : int, "Seed Grow": lines of the other family placed along the ``grow_dir`` line
        through each seed, this many on each side
    grow_dir : "max" or "min", "Grow dir"
    grow_h : float, "Grow (h)" reference sampling distance (default ``10 * step``)
    grow_alpha : float, "Grow (alfa)" curvature sensitivity
    spacing : float, optional: the evenly spaced network instead of seeds (beyond the thesis)
    families : which families to trace from seeds
    """

    seed_grid_n: int = 5
    step: float | None = None
    steps: int | None = None
    grow: int = 0
    grow_dir: str = "max"
    grow_h: float | None = None
    grow_alpha: float = 0.0
    spacing: float | None = None
    families: tuple = FAMILIES


def network_sketch(surface, spacing: float, umbilics="auto") -> "Sketch":
    """The evenly spaced network of curvature lines a network layout (``lpc``) is made of:
    lines ``spacing`` apart (the crude edge), traced at :func:`network_step`; the one trace
    of ``pqcad panelize``'s step 1 and of ``pqcad topology --layout lpc``."""
    return sketch(surface, spacing=spacing, umbilics=umbilics, step=network_step(surface, spacing))


def sketch(surface, seeds=None, umbilics="auto", options: SketchOptions | None = None, progress=None,
           **settings) -> Sketch:
    """The LPC sketch of a surface (thesis step 1, appendix 7.3 "Lines of Principal Curvature").

    Parameters
    ----------
    surface : Surface
    seeds : (n, 3) points on the surface, or None for a seed grid ("Set Seeds")
    umbilics : "auto" (find them with :func:`pqcad.sketch.umbilics.find`), a list, or None
    options : :class:`SketchOptions`; or its fields as keywords (``step=0.2, grow=3``)
    progress : optional ``progress(family, round, accepted)`` of the spaced network

    Returns
    -------
    Sketch
    """
    o = options if options is not None else SketchOptions(**settings)
    seed_grid_n, step, steps, grow, grow_dir = o.seed_grid_n, o.step, o.steps, o.grow, o.grow_dir
    grow_h, grow_alpha, spacing, families = o.grow_h, o.grow_alpha, o.spacing, o.families
    check_curvature_network(surface)
    if step is None:
        step = default_step(surface)
    _check_positive(step, "step")
    if steps is None:
        steps = int(math.ceil(2.0 * surface.size / step))
    _check_positive(steps, "step limit", integer=True)
    if grow_dir not in FAMILIES:
        raise InputError(f"grow direction must be 'max' or 'min', got {grow_dir!r}")
    fams = [FAMILIES.index(f) if isinstance(f, str) else int(f) for f in families]
    if isinstance(umbilics, str) and umbilics == "auto":
        from pqcad.sketch.umbilics import find

        umbilics = find(surface)
    umbilics = list(umbilics or [])
    umb_uv = np.array([u.uv for u in umbilics]).reshape(-1, 2) if umbilics else None
    params = {"step": step, "steps": steps, "seed_grid": seed_grid_n if seeds is None else None,
              "n_seeds": None, "grow": grow, "grow_dir": grow_dir, "grow_h": grow_h,
              "grow_alpha": grow_alpha, "spacing": spacing}
    if spacing is not None:
        suv = seeds_from_points(surface, seeds) if seeds is not None else None
        lines = network(surface, spacing, step, steps, seeds_uv=suv, umbilics_uv=umb_uv, progress=progress)
        return Sketch(lines, umbilics, params, surface.unit, surface.name)
    suv = seeds_from_points(surface, seeds) if seeds is not None else seed_grid(surface, seed_grid_n)
    if len(suv) == 0:
        raise InputError("no seed lies inside the face")
    params["n_seeds"] = int(len(suv))
    S = np.repeat(suv, len(fams), axis=0)
    Fm = np.tile(fams, len(suv))
    lines = trace_lines(surface, S, Fm, step, steps, umbilics_uv=umb_uv)
    if grow:
        grow_h = 10.0 * step if grow_h is None else grow_h
        params["grow_h"] = grow_h
        g = FAMILIES.index(grow_dir)
        base = [ln for ln in lines if ln.family == grow_dir]
        if g not in fams:
            base = trace_lines(surface, suv, g, step, steps, umbilics_uv=umb_uv)
            lines.extend(base)
        new = [grow_seeds(surface, ln, grow, grow_h, grow_alpha) for ln in base]
        new = np.concatenate(new) if new else np.zeros((0, 2))
        if len(new):
            lines.extend(trace_lines(surface, new, 1 - g, step, steps, umbilics_uv=umb_uv))
    return Sketch(lines, umbilics, params, surface.unit, surface.name)
