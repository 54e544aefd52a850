"""Step 2 of the thesis: the topology (crude) mesh.

The crude mesh fixes the topology of the final PQ mesh; Catmull-Clark subdivision (step 3)
refines it ``levels`` times, so its edges are ``panel_size * 2**levels`` long (thesis eq.
4.10) and it has ``4**-levels`` of the final faces (eq. 4.9).

Layouts:

- :func:`grid_layout`: an iso-parametric grid, spaced by arclength, following the trimmed
  boundary (cells outside the face are dropped, vertices outside it moved onto the boundary);
- :func:`lpc_layout`: vertices at the crossings of an evenly spaced network of max and min
  lines of curvature, edges along them, holes around umbilics filled with the thesis's
  templates;
- :func:`pqcad.topology.structured.structured_layout`: on an untrimmed four-sided face
  (narrow hulls, blades), the grid of fitted curvature coordinates held on the four sides;
- :func:`validate_crude`: a user-sculpted crude mesh checked against the surface.

Modules: :mod:`~pqcad.topology.grids` (the crude edge, the grid layouts, the check of a
crude mesh), :mod:`~pqcad.topology.lattice` (the curvature-aligned lattice),
:mod:`~pqcad.topology.linenet` (the LPC layout), the registry of layouts
(:mod:`~pqcad.topology.registry`, :mod:`~pqcad.topology.layouts`) and the layouts' pieces;
this file only re-exports.
"""

from pqcad.topology.grids import (crude_edge_length, grid_layout, has_collapsed_edge, iso_grid_layout, iso_length,
                                  translational_net, validate_crude, weld_poles)
from pqcad.topology.lattice import aligned_layout
from pqcad.topology.linenet import lpc_layout

__all__ = ["crude_edge_length", "grid_layout", "has_collapsed_edge", "iso_grid_layout", "iso_length",
           "translational_net", "validate_crude", "weld_poles", "aligned_layout", "lpc_layout"]
