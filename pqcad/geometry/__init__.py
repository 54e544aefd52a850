"""Numpy geometry with no kernel: B-spline evaluation, differential geometry, closed-form test surfaces."""

import numpy as np


def spread(P, k: int):
    """At most ``k`` rows of ``P (n, ...)`` spread evenly from its first to its last (both kept)."""
    n = len(P)
    return P[np.unique(np.linspace(0, n - 1, min(n, k)).round().astype(int))]
