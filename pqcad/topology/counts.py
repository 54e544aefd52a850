"""Panel counts on the sides of a quad patch layout, by integer optimisation.

A quad layout is a set of four-sided patches; a side shared by two patches is one side id.
Each patch is gridded, so it has as many panel edges on a side as on the opposite one
(sides 0 and 2, 1 and 3): the counts propagate along chains of patches, and every chain
(a union-find over side ids joined by that relation, :func:`side_chains`) has one count
``n >= 1``. At a T-junction a side is split into sub-sides, and its count is the sum of
theirs; those sums couple the chains, so rounding each chain's count on its own no longer
works and a real integer program is needed.

:func:`solve_counts` picks the counts with :func:`scipy.optimize.milp` (HiGHS): a side of
3D length ``L`` with target edge ``h`` (per side, so sizes may differ by direction) has
edges ``L / n``; every edge is held within ``band`` (30 %) of its target, and the counts
minimise ``sum |n - L / h| / max(1, L / h)`` (the relative miss; the absolute value
linearised by one continuous variable per side), plus a tiny weight on the counts so that
among ties the fewest panels win. An optional ``max_edge`` (the user's panel size) is a
hard bound ``L / n <= max_edge``. Where the band admits no solution (a chain whose sides
differ in length by more than ``(1 + band) / (1 - band)``, 1.86 at 30 %), it is dropped:
first on the chains that admit no count on their own, then everywhere (sums may be what
conflicts); the objective stays, and the result names the sides left outside the band.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.optimize import Bounds, LinearConstraint, milp

from pqcad.errors import InputError

TIE_WEIGHT = 1e-6
"""Weight of ``sum n`` (per chain) against the relative miss: ties go to the fewest panels."""

_SCALE = 1e3  # the objective scaled so HiGHS's absolute gap (1e-6) is well under a tie step
_TOL = 1e-9   # relative slack on the band's bounds (a count exactly on the band is in it)


@dataclass(frozen=True)
class Counts:
    """The panel counts of a layout.

    ``per_side (n_sides,)`` int: the count of each side id; ``chains (n_sides,)`` int: the
    chain each side belongs to; ``per_chain (n_chains,)`` int: the count of each chain;
    ``out_of_band (k,)`` int: side ids whose edge ``L / n`` is outside ``band`` of its
    target; ``relaxed``: True when the band had to be dropped on some chain.
    """

    per_side: np.ndarray
    chains: np.ndarray
    per_chain: np.ndarray
    out_of_band: np.ndarray
    relaxed: bool


def side_chains(patch_sides: np.ndarray, n_sides: int) -> np.ndarray:
    """The chain of each side: sides joined through opposite sides of the patches.

    Parameters
    ----------
    patch_sides : (m, 4) int, the side ids of each patch in order round it (0 opposite 2,
        1 opposite 3)
    n_sides : int, the number of side ids (a side in no patch is a chain of its own)

    Returns
    -------
    chains : (n_sides,) int, chain ids numbered 0, 1, ... in order of their first side id
    """
    P = _check_patches(patch_sides, n_sides)
    parent = np.arange(n_sides)

    def root(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]  # path halving
            i = parent[i]
        return i

    for a, b in np.concatenate([P[:, [0, 2]], P[:, [1, 3]]]):
        ra, rb = root(a), root(b)
        if ra != rb:
            parent[max(ra, rb)] = min(ra, rb)
    roots = np.array([root(i) for i in range(n_sides)], dtype=np.int64)
    _, first, inverse = np.unique(roots, return_index=True, return_inverse=True)
    rank = np.empty(len(first), np.int64)
    rank[np.argsort(first, kind="stable")] = np.arange(len(first))
    return rank[inverse.ravel()]


def solve_counts(patch_sides, lengths, targets, max_edge=None, sums=(), band=0.3) -> Counts:
    """Panel counts of every side: opposite sides equal, sums held, edges near their targets.

    Parameters
    ----------
    patch_sides : (m, 4) int, the side ids of each patch in order round it
    lengths : (n_sides,) float > 0, the 3D length ``L`` of each side
    targets : (n_sides,) or scalar float > 0, the target edge ``h`` of each side
    max_edge : optional (n_sides,) or scalar float > 0 (``inf``: none), the longest edge
        allowed on each side (hard: ``n >= L / max_edge``)
    sums : sequence of ``(side, parts)``: at a T-junction, ``count(side) == sum(count(p)
        for p in parts)``
    band : float in (0, 1), every edge within ``(1 -+ band) h`` where the layout allows

    Returns
    -------
    :class:`Counts`

    Raises
    ------
    InputError
        a non-positive length, target or ``max_edge``, a side id out of range, or no
        integer solution at all (a sum whose side shares a chain with its parts)
    """
    lengths = np.asarray(lengths, dtype=float)
    if lengths.ndim != 1 or not len(lengths):
        raise InputError(f"side counts: lengths must be a non-empty 1-d array, got shape {lengths.shape}")
    n_sides = len(lengths)
    chains = side_chains(patch_sides, n_sides)
    h = _per_side(targets, n_sides, "targets")
    _check_positive(lengths, "lengths")
    _check_positive(h, "targets")
    cap = np.full(n_sides, np.inf) if max_edge is None else _per_side(max_edge, n_sides, "max_edge")
    if np.any(np.isnan(cap)) or np.any(cap <= 0):
        raise InputError(f"side counts: max_edge must be > 0 (side {int(np.flatnonzero(~(cap > 0))[0])})")
    if not 0 < band < 1:
        raise InputError(f"side counts: band must be in (0, 1), got {band}")
    rows = _sum_rows(sums, chains, n_sides)
    ratio = lengths / h
    lo, hi = _band_bounds(ratio, band)
    floor = np.maximum(1.0, np.ceil(lengths / cap * (1 - _TOL)))
    n_chains = int(chains.max()) + 1
    lb, ub = _chain_bounds(chains, n_chains, np.maximum(lo, floor), hi)
    hard = _chain_bounds(chains, n_chains, floor, np.full(n_sides, np.inf))[0]
    empty = lb > ub  # chains whose own sides admit no count within the band
    keeps = [~empty, np.zeros(n_chains, bool)]  # the band where a chain admits it, then nowhere
    for keep in keeps[int(empty.all()):]:
        res = _solve(chains, ratio, np.where(keep, lb, hard), np.where(keep, ub, np.inf), rows)
        if res.success:
            break
    relaxed = not keep.all()
    if not res.success:
        raise InputError(f"side counts: no integer solution ({res.message})")
    per_chain = np.rint(res.x[:n_chains]).astype(np.int64)
    per_side = per_chain[chains]
    outside = (per_side < lo * (1 - _TOL)) | (per_side > hi * (1 + _TOL))
    return Counts(per_side, chains, per_chain, np.flatnonzero(outside), relaxed)


def _check_patches(patch_sides, n_sides):
    """``patch_sides`` as an (m, 4) int array of ids in ``[0, n_sides)``, or InputError."""
    P = np.asarray(patch_sides)
    if P.size == 0:
        return np.zeros((0, 4), np.int64)
    if P.ndim != 2 or P.shape[1] != 4:
        raise InputError(f"side counts: patch_sides must be (m, 4), got shape {P.shape}")
    if not np.issubdtype(P.dtype, np.integer):
        if not np.all(np.isfinite(P)) or np.any(P != np.round(P)):
            raise InputError("side counts: patch_sides must hold integer side ids")
    P = P.astype(np.int64)
    bad = (P < 0) | (P >= n_sides)
    if bad.any():
        k = np.argwhere(bad)[0]
        raise InputError(f"side counts: patch {k[0]} side {k[1]} has id {P[tuple(k)]}, "
                         f"out of range [0, {n_sides})")
    return P


def _per_side(values, n_sides, name):
    """A scalar or (n_sides,) array as (n_sides,) floats, or InputError."""
    a = np.asarray(values, dtype=float)
    try:
        return np.broadcast_to(a, (n_sides,)).astype(float)
    except ValueError:
        raise InputError(f"side counts: {name} must be a scalar or ({n_sides},), got shape {a.shape}") from None


def _check_positive(a, name):
    """InputError naming the first side whose value is not finite and > 0."""
    bad = ~(np.isfinite(a) & (a > 0))
    if bad.any():
        s = int(np.flatnonzero(bad)[0])
        raise InputError(f"side counts: {name} must be finite and > 0, side {s} has {a[s]}")


def _sum_rows(sums, chains, n_sides):
    """The sum constraints as ``(chain of side, chains of the parts)`` pairs, ids checked."""
    rows = []
    for k, entry in enumerate(sums):
        try:
            side, parts = entry
            ids = [int(side)] + [int(p) for p in parts]
        except (TypeError, ValueError):
            raise InputError(f"side counts: sum {k} must be (side, [parts...]), got {entry!r}") from None
        if len(ids) < 2:
            raise InputError(f"side counts: sum {k} (side {ids[0]}) has no parts")
        out = [i for i in ids if not 0 <= i < n_sides]
        if out:
            raise InputError(f"side counts: sum {k} names side {out[0]}, out of range [0, {n_sides})")
        rows.append((chains[ids[0]], chains[ids[1:]]))
    return rows


def _band_bounds(ratio, band):
    """The counts ``L / ((1 + band) h)`` and ``L / ((1 - band) h)`` between which an edge is in the band."""
    return ratio / (1 + band), ratio / (1 - band)


def _chain_bounds(chains, n_chains, lo, hi):
    """Integer bounds of each chain's count: the tightest of its sides' ``[lo, hi]``."""
    lb = np.full(n_chains, 1.0)
    ub = np.full(n_chains, np.inf)
    np.maximum.at(lb, chains, np.ceil(lo * (1 - _TOL)))
    np.minimum.at(ub, chains, np.floor(hi * (1 + _TOL)))
    return lb, ub


def _solve(chains, ratio, lb, ub, rows):
    """The MILP over ``x = [n (n_chains) integer, e (n_sides) continuous]``.

    ``e_s >= |n_c(s) - r_s|`` as two rows per side, the objective
    ``sum e_s / max(1, r_s) + TIE_WEIGHT sum n_c``; each sum row ``n_c(side) - sum
    n_c(part) == 0``. Returns scipy's ``OptimizeResult``.
    """
    n_chains, n_sides = len(lb), len(chains)
    c = _SCALE * np.concatenate([np.full(n_chains, TIE_WEIGHT), 1.0 / np.maximum(1.0, ratio)])
    s = np.arange(n_sides)
    one = np.ones(n_sides)
    plus = sp.csr_matrix((np.r_[one, one], (np.r_[s, s], np.r_[chains, n_chains + s])),
                         shape=(n_sides, n_chains + n_sides))
    minus = sp.csr_matrix((np.r_[-one, one], (np.r_[s, s], np.r_[chains, n_chains + s])),
                          shape=(n_sides, n_chains + n_sides))
    constraints = [LinearConstraint(plus, ratio, np.inf), LinearConstraint(minus, -ratio, np.inf)]
    if rows:
        A = np.zeros((len(rows), n_chains + n_sides))
        for k, (whole, parts) in enumerate(rows):
            A[k, whole] += 1.0
            np.add.at(A[k], parts, -1.0)
        constraints.append(LinearConstraint(A, 0.0, 0.0))
    bounds = Bounds(np.r_[lb, np.zeros(n_sides)], np.r_[ub, np.full(n_sides, np.inf)])
    integrality = np.r_[np.ones(n_chains), np.zeros(n_sides)]
    return milp(c, integrality=integrality, bounds=bounds, constraints=constraints,
                options={"mip_rel_gap": 1e-9})
