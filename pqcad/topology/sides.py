"""The side of a four-sided face or patch, as the shell layout (:mod:`pqcad.topology.shell`)
and the cuts of many-sided faces (:mod:`pqcad.topology.cuts`) both take it."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pqcad.geometry import spread

__all__ = ["Side"]


@dataclass
class Side:
    """One side of a four-sided face: dense samples in wire order."""

    face: int  # position in the compound
    k: int  # 0..3 along the outer wire
    uv: np.ndarray  # (m, 2)
    P: np.ndarray  # (m, 3)
    length: float
    degenerate: bool
    param: np.ndarray | None = None  # (m,) Coons coordinate of each sample (a patch's side: uniform)
    axis: int = 0  # the Coons coordinate that varies along it: 0 s, 1 t
    tpoints: tuple = ()  # arc-length fractions where the layout has a T-point (a cut's end)
    key: tuple = ()  # a patch's side: (region, s, t, k), the same samples wherever the key is the same
    _probe: tuple = field(default=(), repr=False, compare=False)  # (17 samples, box lo, box hi), once known

    def probe(self) -> tuple:
        """17 samples spread along the side (its ends kept) and its box ``lo, hi (3,)``, for matching."""
        if not self._probe:
            self._probe = (spread(self.P, 17), self.P.min(axis=0), self.P.max(axis=0))
        return self._probe

    def at(self, frac, space: str = "uv") -> np.ndarray:
        """``(u, v)`` (or the 3D points, ``space="3d"``) at fractions ``frac (q,)``: of the arc
        length on a face's side (uv length on a collapsed one), of the Coons coordinate on a
        patch's side."""
        if self.param is not None:
            s = np.linspace(0.0, 1.0, len(self.uv))
        else:
            d = np.linalg.norm(np.diff(self.uv if self.degenerate else self.P, axis=0), axis=1)
            s = np.concatenate([[0.0], np.cumsum(d)])
            s = s / s[-1] if s[-1] > 0 else np.linspace(0.0, 1.0, len(s))
        X = self.uv if space == "uv" else self.P
        return np.column_stack([np.interp(frac, s, X[:, i]) for i in range(X.shape[1])])


def _unit(x):
    n = np.linalg.norm(x)
    return x / n if n > 0 else x
