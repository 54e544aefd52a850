"""The front door: one function per ``pqcad`` subcommand, on parameters checked before any work.

>>> from pqcad import pipeline
>>> p = pipeline.PanelizeParams.parse({"surface": "roof.step", "outdir": "out", "panel_size": "1.5m"})
>>> result = pipeline.panelize(p, log=print)
>>> result.status, result.panels, result.max_rp

- :mod:`pqcad.pipeline.params`: the frozen parameter objects, ``*Params.parse(raw)``;
- :mod:`pqcad.pipeline.steps`: ``info``, ``check``, ``lpc``, ``umbilics``, ``topology``,
  ``subdivide``, ``planarize``, ``panels`` (one step each, files in, files out);
- :mod:`pqcad.pipeline.panelize`: the whole job into one output folder, written as one set;
- :mod:`pqcad.pipeline.guards`: jobs and parameters out of proportion, refused before work.

The command line (:mod:`pqcad.cli`) only turns arguments into these parameters and the
results into lines.
"""
from __future__ import annotations

from pqcad.pipeline.panelize import PanelizeResult, panelize, panelize_files  # noqa: F401
from pqcad.pipeline.params import (  # noqa: F401
    CheckParams, InfoParams, LpcParams, PanelizeParams, PanelsParams, PlanarizeParams, SubdivideParams,
    TopologyParams, UmbilicsParams)
from pqcad.pipeline.steps import check, info, lpc, panels, planarize, subdivide, topology, umbilics  # noqa: F401

