"""Step 3: constrained Catmull-Clark subdivision with point, curve and surface controls.

- :mod:`pqcad.subdivision.catmull_clark`: the subdivision with naked-edge modes and controls;
- :mod:`pqcad.subdivision.controls`: point, curve and surface controls (the thesis's attractors);
- :mod:`pqcad.subdivision.surface_controls`: the controls on the exact CAD face and its boundary;
- :func:`onto_surface`: the subdivision of a crude mesh onto the design surface.

The job is :mod:`~pqcad.subdivision.onto`; this file only re-exports.
"""
from pqcad.subdivision.onto import (default_controls, onto_surface)

__all__ = ["default_controls", "onto_surface"]
