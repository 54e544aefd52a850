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

import importlib

#: every name this package exports and the module it comes from: loaded at first use (PEP 562),
#: so that ``pqcad planarize`` does not load the layouts ``pqcad panelize`` needs
_EXPORTS = {
    **dict.fromkeys(("PanelizeResult", "panelize", "panelize_files"), "pqcad.pipeline.panelize"),
    **dict.fromkeys(("CheckParams", "InfoParams", "LpcParams", "PanelizeParams", "PanelsParams", "PlanarizeParams",
                     "SubdivideParams", "TopologyParams", "UmbilicsParams"), "pqcad.pipeline.params"),
    **dict.fromkeys(("check", "info", "lpc", "panels", "planarize", "subdivide", "topology", "umbilics"),
                    "pqcad.pipeline.steps"),
}
__all__ = sorted(_EXPORTS)


def __getattr__(name):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'pqcad.pipeline' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_EXPORTS))
