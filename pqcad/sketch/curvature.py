"""Curvature statistics of a face (``pqcad info --curvature``)."""
from __future__ import annotations

import numpy as np


def curvature_stats(surface, grid: int = 25) -> dict:
    """Curvature summary of a face on a ``grid x grid`` parameter grid (inside the trims).

    Returns
    -------
    dict: grid, samples, degenerate_samples, max_abs_k, min_radius, synclastic (K > 0),
    anticlastic (K < 0), near_umbilic (|k1 - k2| below 1e-3 of the curvature scale)
    """
    u0, u1, v0, v1 = surface.bounds
    U, V = np.meshgrid(np.linspace(u0, u1, grid), np.linspace(v0, v1, grid), indexing="ij")
    uv = np.column_stack([U.ravel(), V.ravel()])
    uv = uv[surface.contains(uv)]
    c = surface.curvature(uv)
    ok = np.isfinite(c.k1) & np.isfinite(c.k2)  # NaN at degenerate points (a collapsed edge, a pole)
    k1, k2, K = c.k1[ok], c.k2[ok], c.K[ok]
    kmax = np.maximum(np.abs(k1), np.abs(k2))
    top = float(kmax.max()) if kmax.size else float("nan")
    scale = np.maximum(kmax, 1e-300)
    clear = np.abs(k2 * k1) > (1e-3 * scale) ** 2
    rel = np.abs(k1 - k2) / np.maximum(np.abs(k1) + np.abs(k2), 1.0 / surface.size)
    return {"grid": grid, "samples": int(len(uv)), "degenerate_samples": int(np.sum(~ok)), "max_abs_k": top,
            "min_radius": float(1.0 / top) if top > 0 else float("inf"),
            "synclastic": int(np.sum(clear & (K > 0))), "anticlastic": int(np.sum(clear & (K < 0))),
            "near_umbilic": int(np.sum(rel < 1e-3))}
