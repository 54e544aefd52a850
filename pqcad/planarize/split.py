"""Warped quads split into triangle pairs, when no flat quad lies near the surface there.

Where a panel spans a bend far tighter than itself (a blade's tip, a hull's stem at a
coarse panel), no planar quad of that size has its corners near the surface: the solver
stagnates above the target, and those few quads hold every other quad where it started
(BladeX at 1/30 of its size: 88 of 328 quads above 1 % after the solve, 18 of them above
5 %). A triangle is flat whatever its corners, so splitting the worst quads along a
diagonal frees their neighbours: the same solve from the same start then reaches the
target (BladeX: 18 quads split, 1 % within 3.8 % of the panel of the surface).

:func:`split_warped` does that in rounds, worst first, within a budget (a share of the
quads); past the budget it gives up, and the quad mesh stays the answer (the target not
reached). No vertex is added or moved, so the mesh stays conforming.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pqcad.mesh import face_sizes, split_quads


@dataclass(frozen=True)
class SplitOptions:
    """``share``: at most this share of the quads split (0: never); ``worst``: a round splits
    the quads still above ``worst`` times the tolerance after the solve (when they are
    under a tenth of those above it, the worst third of those); ``rounds``: solves after a
    split, at most; ``least``: a quad under ``least`` times the tolerance is never split
    (bent a little, it is the solver's to flatten, not a place no flat quad fits)."""

    share: float = 0.10
    worst: float = 5.0
    rounds: int = 4
    least: float = 2.0


@dataclass
class SplitOutcome:
    """The solve that reached the target after the split, its faces (with triangles),
    ``origin[i]``: the face of the quad mesh face ``i`` came from, and the quads split."""

    result: object
    F: np.ndarray
    origin: np.ndarray
    split: np.ndarray


def _to_split(vals, quads, tol, options):
    """The quads of this round (indices): those above ``worst`` times the tolerance; where
    they are under a tenth of the quads above it (a few bad ones among many warped a
    little: a round each would cost a solve each), the worst third of those instead."""
    over = np.flatnonzero(quads & (vals > tol))
    pick = over[vals[over] > options.worst * tol]
    if len(pick) < 0.1 * len(over):
        pick = over[np.argsort(-vals[over], kind="stable")][:max(1, len(over) // 3)]
    return pick[vals[pick] > options.least * tol]


def split_warped(F, result, solve, values, tolerance, options: SplitOptions | None = None, log=None):
    """Split the quads that stay far from planar and solve again, until the target is met.

    A first round with more quads far out than the budget splits the worst it allows; it
    gives up (None) as soon as a later round would pass the budget, or when a solve freed no
    quad beyond those it split (as many above the tolerance as before, less the split ones:
    a mesh warped all over, not in a few places, where more rounds would only cost solves).

    Parameters
    ----------
    F : (m, k) int, the mesh's faces (padded with -1), those ``result`` was solved on
    result : the solve that missed the target (``.V (n, 3)``, ``.converged``)
    solve : ``solve(F2) -> result``, the same solve (same start, same vertices) on faces F2
    values : ``values(V, F) -> (m,)`` the planarity of each face in the target's measure
    tolerance : float, the target in that measure
    options : :class:`SplitOptions`
    log : optional ``log(line)`` for each round

    Returns
    -------
    :class:`SplitOutcome`, or None when the target is not met within the budget (the quads
    the budget allows split, ``options.rounds`` solves)
    """
    options = options or SplitOptions()
    F = np.asarray(F)
    n_quads = int((face_sizes(F) == 4).sum())
    budget = int(np.floor(options.share * n_quads))
    origin = np.arange(len(F))
    split = np.zeros(0, np.int64)
    log = log or (lambda line: None)

    def over(res, G):
        vals = np.nan_to_num(np.asarray(values(res.V, G), float), nan=0.0)
        return vals, int(((face_sizes(G) == 4) & (vals > tolerance)).sum())

    vals, n_over = over(result, F)
    for k in range(options.rounds):
        pick = _to_split(vals, face_sizes(F) == 4, tolerance, options)
        left = budget - len(split)
        if len(pick) > left and left > 0 and k == 0:
            # more far out than the budget: the worst it allows, once (their neighbours may follow)
            log(f"round 1: {len(pick)} quads far out, the worst {left} split (the budget)")
            pick = pick[np.argsort(-vals[pick], kind="stable")][:left]
        elif not len(pick) or len(pick) > left:
            log(f"round {k + 1}: {len(pick)} more quads to split, {left} left in the budget")
            return None
        split = np.concatenate([split, origin[pick]])
        F, o = split_quads(result.V, F, pick)
        origin = origin[o]
        result = solve(F)
        if result.converged:
            log(f"round {k + 1}: {len(pick)} quads split, the target reached")
            return SplitOutcome(result, F, origin, np.sort(split))
        vals, now = over(result, F)
        log(f"round {k + 1}: {len(pick)} quads split, {now} still above the tolerance (before: {n_over})")
        if now >= n_over - len(pick):
            return None  # the split freed no other quad: warped all over
        n_over = now
    return None
