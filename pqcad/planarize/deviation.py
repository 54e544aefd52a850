"""The deviation limit as a stopping rule of the relaxation methods (DR, ShapeUp).

The fast solver keeps to the design surface by construction; dynamic relaxation and
ShapeUp only push vertices off it. So that ``converged`` (exit 0) means the same for every
method (within the planarity tolerance *and* within the deviation limit), a
:class:`DeviationWatch` follows a relaxation cycle by cycle: it stops the run at the first
iterate with a vertex beyond the limit and keeps the flattest iterate within it, which the
run returns (best effort) when the target is missed.

Watching costs little: the distance of a vertex to the surface is at most its distance at
its last exact check plus how far it moved since (triangle inequality), so an exact
closest-point query runs only for the vertices whose bound exceeds the limit, warm-started
from their last foot point. A vertex that starts farther off than the limit (a grid cell
snapped to a trim) may not go farther off than its start.
"""
from __future__ import annotations

import math

import numpy as np

#: the default deviation limit of every method on a surface, as a fraction of the mean edge
DEFAULT_DEVIATION = 0.025


class DeviationWatch:
    """Follows the iterates of a relaxation against a deviation limit.

    Parameters
    ----------
    surface : a Surface or compound surface (``closest_point(P, uv0=None)``)
    limit : float > 0: the largest distance of a vertex to ``surface`` (model units)
    V0 : (n, 3) float: the start positions
    value0 : float: the start's planarity (in the measure of the run's target)

    Attributes
    ----------
    best_V : (n, 3) float: the flattest iterate seen within the limit (the start at first)
    best_value : float: its planarity
    best_iteration : int: its iteration (0: the start)
    stopped : int or None: the iteration at which a vertex left the limit (None: never)
    """

    def __init__(self, surface, limit: float, V0, value0: float):
        self.surface, self.limit = surface, float(limit)
        self.stopped = None
        self.queries = 0  # vertices projected exactly after the start
        self._start(np.asarray(V0, float), value0, 0)

    def _start(self, V0, value0, iteration):
        cp = self.surface.closest_point(V0)
        self.allowed = np.maximum(self.limit, cp.distance * (1.0 + 1e-9))  # (n,)
        self.d, self.Vc, self.uv = cp.distance.copy(), V0.copy(), np.array(cp.uv, copy=True)
        self.best_V, self.best_value, self.best_iteration = V0.copy(), float(value0), int(iteration)

    def __call__(self, V, value: float, iteration: int) -> bool:
        """Check the iterate ``V`` (n, 3) of planarity ``value``; False: a vertex is beyond the
        limit (the run stops; ``best_V`` stays the last flattest one within it)."""
        V = np.asarray(V, float)
        if V.shape != self.Vc.shape:  # vertices merged: watch the merged mesh from here on
            self._start(V, value, iteration)
            return True
        bound = self.d + np.sqrt(((V - self.Vc) ** 2).sum(axis=1))
        near = np.flatnonzero(bound > self.allowed)
        if near.size:
            uv0 = self.uv[near] if self.uv.ndim == 2 and self.uv.shape[1] == 2 else None
            cp = self.surface.closest_point(V[near], uv0=uv0)
            self.queries += near.size
            self.d[near], self.Vc[near] = cp.distance, V[near]
            if uv0 is not None:
                self.uv[near] = cp.uv
            if np.any(cp.distance > self.allowed[near]):
                self.stopped = int(iteration)
                return False
        if math.isfinite(value) and value < self.best_value:
            self.best_V, self.best_value, self.best_iteration = V.copy(), float(value), int(iteration)
        return True

    def describe(self, measure: str) -> str:
        """What the watch did, for the result's reason."""
        if self.stopped is None:
            return f"returning iteration {self.best_iteration}, the flattest within the deviation " \
                   f"{self.limit:.3g} ({measure} {self.best_value:.3g})"
        return f"stopped at iteration {self.stopped}: a vertex left the deviation {self.limit:.3g}; returning " \
               f"iteration {self.best_iteration}, the flattest within it ({measure} {self.best_value:.3g})"
