"""Transfinite (Coons) interpolation of four boundary curves: the one formula the shell and
star layouts share."""
from __future__ import annotations

import numpy as np


def transfinite(B, T, L, R, s, t, corners) -> np.ndarray:
    """The bilinearly blended Coons patch at the coordinates ``s (a,)`` x ``t (b,)``.

    Parameters
    ----------
    B, T : (a, d) the curves ``t = 0`` and ``t = 1`` sampled at ``s``
    L, R : (b, d) the curves ``s = 0`` and ``s = 1`` sampled at ``t``
    s, t : (a,), (b,) coordinates in [0, 1] (the blending weights)
    corners : (4, d) the patch corners at ``(0, 0), (1, 0), (1, 1), (0, 1)``

    Returns
    -------
    (a, b, d)
    """
    S = np.asarray(s, float)[:, None, None]
    Tt = np.asarray(t, float)[None, :, None]
    c0, c1, c2, c3 = np.asarray(corners, float)
    return ((1 - Tt) * B[:, None] + Tt * T[:, None] + (1 - S) * L[None] + S * R[None]
            - ((1 - S) * (1 - Tt) * c0 + S * (1 - Tt) * c1 + S * Tt * c2 + (1 - S) * Tt * c3))
