"""Fabrication output: panel solids with thickness (STEP), schedules, flat cutting patterns.

- :mod:`pqcad.fabricate.panels`: panels from a planar mesh (offset, edges, gaps), schedule;
  :class:`~pqcad.fabricate.panels.PanelOptions` holds the settings of a job;
- :mod:`pqcad.fabricate.flat`: flat cutting patterns nested on sheets (DXF);
- :mod:`pqcad.fabricate.types`: congruent panel types, node types, edge-length spread;
- :mod:`pqcad.fabricate.ifc`: the panels for BIM (IFC4 through IfcOpenShell);
- :func:`run_panels`: build, write and verify the panels of a planar mesh, with rejects,
  into the files of a :class:`PanelOutputs`;
- :mod:`pqcad.fabricate.writers`: the registry of the outputs beside the STEP (DXF, schedule,
  JSON, IFC: :mod:`pqcad.fabricate.writers_builtin`), one module per format;
- :func:`write_panels`: the same from Python, thickness and tolerance as a user types them.

The job is :mod:`~pqcad.fabricate.job`; this file only re-exports.
"""
from pqcad.fabricate.job import PanelOptions, PanelOutputs, run_panels, write_panels, write_rejects_obj
from pqcad.fabricate.writers import (WRITERS, WriteContext, Writer, register_writer, unregister_writer, writer_names,
                                     writers)
from pqcad.fabricate.writers_builtin import IFC_SAMPLE

__all__ = ["IFC_SAMPLE", "PanelOptions", "PanelOutputs", "run_panels", "write_panels", "write_rejects_obj", "WRITERS",
           "WriteContext", "Writer", "register_writer", "unregister_writer", "writer_names", "writers"]
