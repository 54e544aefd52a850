"""Step 4: planarity optimisation, one entry point for every method.

- ``method="fast"`` (default): Gauss-Newton guided projection that keeps the mesh on the
  exact design surface (:mod:`pqcad.planarize.fast`);
- ``method="dr"``: the thesis's dynamic relaxation (:mod:`pqcad.planarize.dr`);
- ``method="shapeup"``: the common local-global baseline (:mod:`pqcad.planarize.shapeup`).

Tolerances: ``kind="relative"`` (thesis rp, ``0.01`` = 1 %), ``"absolute"`` (thesis ap in
model units) or ``"diagonal"`` (distance between the diagonals over their mean length),
for every method.

The methods are strategies behind one interface (:data:`STRATEGIES`): :func:`planarize`
checks the method-independent arguments once into a :class:`Request` and hands it, with
the caller's method settings, to the :class:`Strategy` of ``method``. Each method keeps
its settings in an options dataclass (:class:`~pqcad.planarize.fast.FastOptions`,
:class:`~pqcad.planarize.dr.DROptions`, :class:`~pqcad.planarize.shapeup.ShapeUpOptions`),
given as ``options=`` or field by field as keywords.

The front door and its registry are :mod:`~pqcad.planarize.methods`; this file only re-exports.
"""
from pqcad.planarize.deviation import DEFAULT_DEVIATION
from pqcad.planarize.methods import (DRStrategy, FastStrategy, METHODS, PlanarizeResult, Request, SolveSettings,
                                     STRATEGIES, ShapeUpStrategy, Strategy, mean_edge, method_names, planarize,
                                     register_method, write_log)

__all__ = ["DEFAULT_DEVIATION", "DRStrategy", "FastStrategy", "METHODS", "PlanarizeResult",
           "Request", "STRATEGIES", "ShapeUpStrategy", "SolveSettings", "Strategy", "mean_edge", "method_names", "planarize",
           "register_method", "write_log"]
