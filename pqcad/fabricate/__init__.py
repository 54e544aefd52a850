"""Fabrication output: panel solids with thickness (STEP), schedules, flat cutting patterns.

- :mod:`pqcad.fabricate.panels`: panels from a planar mesh (offset, edges, gaps), schedule;
  :class:`~pqcad.fabricate.panels.PanelOptions` holds the settings of a job;
- :mod:`pqcad.fabricate.flat`: flat cutting patterns nested on sheets (DXF);
- :mod:`pqcad.fabricate.types`: congruent panel types, node types, edge-length spread;
- :mod:`pqcad.fabricate.ifc`: the panels for BIM (IFC4 through IfcOpenShell);
- :func:`run_panels`: build, write and verify the panels of a planar mesh, with rejects,
  into the files of a :class:`PanelOutputs`;
- :func:`write_panels`: the same from Python, thickness and tolerance as a user types them.

The job is :mod:`~pqcad.fabricate.job`; this file only re-exports.
"""
from pqcad.fabricate.job import (IFC_SAMPLE, PanelOptions, PanelOutputs, run_panels, write_panels,
                                 write_rejects_obj)

__all__ = ["IFC_SAMPLE", "PanelOptions", "PanelOutputs", "run_panels", "write_panels", "write_rejects_obj"]
