"""The thesis's "bottom-up" method (section 5.8, future work there): ``--layout bottom-up``."""
from __future__ import annotations

from pqcad.mesh import corner_vertices
from pqcad.mesh.metrics import relative_planarity
from pqcad.planarize import planarize
from pqcad.subdivision.catmull_clark import smooth
from pqcad.topology import translational_net


def bottom_up(surface, panel_size, tolerance, kind="relative", rounds=8, attraction=0.5, method="fast",
              log=print):
    """The thesis's "bottom-up" method (section 5.8, future work there).

    Start from an exactly planar quad mesh near the surface (the translation net of its
    middle iso-lines, :func:`pqcad.topology.translational_net`), then repeat attraction to
    the surface (each vertex moved ``attraction`` of the way to its closest point), one
    Catmull-Clark smoothing step and planarisation, so that the planar mesh is moulded
    onto the surface while keeping its faces planar.

    Returns
    -------
    V (n, 3), F (m, 4), list of per-round dicts (max rp, max distance to the surface)
    """
    X, F, uv = translational_net(surface, panel_size)
    corners = corner_vertices(X, F)
    hist = [{"round": 0, "max_rp": float(relative_planarity(X, F).max()),
             "max_distance": float(surface.closest_point(X, uv0=uv).distance.max())}]
    for k in range(rounds):
        cp = surface.closest_point(X, uv0=uv)
        uv = cp.uv
        X = X + attraction * (cp.points - X)
        X = smooth(X, F, naked="fixed", corners=corners)
        X = planarize(X, F, tolerance, kind=kind, method=method, surface=None, max_iter=30).V
        d = surface.closest_point(X, uv0=uv).distance
        hist.append({"round": k + 1, "max_rp": float(relative_planarity(X, F).max()),
                     "max_distance": float(d.max())})
        log(f"      bottom-up round {k + 1}: max rp {100 * hist[-1]['max_rp']:.3g}%, "
            f"max distance {hist[-1]['max_distance']:.3g}")
    return X, F, hist
