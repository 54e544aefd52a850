"""The crude-mesh layouts by name: the registry every ``--layout`` reads (issue 28).

:data:`LAYOUTS` maps each name to a :class:`~pqcad.topology.registry.Layout`: its help
line, its builder and the flags the pipeline reads. Everything that lists or tests layout
names reads it: :func:`pqcad.topology.auto.crude_mesh` (``pqcad.api.topology``), the
parameter check (:mod:`pqcad.pipeline.params`), the ``--layout`` choices and help of
``pqcad topology`` and ``pqcad panelize``, and step 2 of both, :func:`job_crude` (so that
``auto`` is in both the comparison of :func:`pqcad.topology.auto.auto_topology`).

Built in, registered below: ``auto``, ``grid``, ``lpc`` and ``bottom-up`` (a panelize method
in a layout's place, flagged ``bottom_up``).

Adding a layout
---------------
1. One file under ``pqcad/topology/``, say ``spiral.py``, that registers it::

       from pqcad.mesh import Mesh
       from pqcad.topology.registry import Layout, register

       def build(surface, panel_size, levels, **options):  # options: umbilics, lines
           V, F, uv = ...  # the crude mesh: edges of about panel_size * 2 ** levels
           return Mesh(V, F, uv, {"ran": "spiral", "why": "spiral layout asked for"})

       register(Layout("spiral", "panels on a spiral", build))

   (import ``Layout`` and ``register`` from :mod:`pqcad.topology.registry`, not from this
   module, which imports the layout files: no import cycle).
2. Its module name in :data:`BUILTIN_MODULES` below.

``pqcad topology --layout spiral``, ``pqcad panelize --layout spiral``, their ``--help``,
the parameter check and ``crude_mesh(..., layout="spiral")`` then know it. The flags of
:class:`~pqcad.topology.registry.Layout` (``choose``, ``network``, ``shell``,
``bottom_up``) say what else the pipeline does for it.

The FreeCAD macro (``scripts/freecad/PQPanelize.FCMacro``) runs in FreeCAD's own Python
and never imports pqcad (it runs ``pqcad panelize`` in a separate process): its ``LAYOUTS``
tuple, the Task panel's choices, is its own; add a name there to offer it in FreeCAD.
"""
from __future__ import annotations

import importlib
from functools import partial

from pqcad.topology import auto
from pqcad.topology.registry import LAYOUTS, Layout, job_crude, layout_named, layout_names, register, unregister

__all__ = ["BUILTIN_MODULES", "LAYOUTS", "Layout", "job_crude", "layout_named", "layout_names", "register",
           "unregister"]


def _bottom_up_start(surface, panel_size, levels, **options):
    """bottom-up's crude mesh: the grid, the start of the top-down result it is compared with."""
    return auto.crude_mesh(surface, panel_size, levels, layout="grid", **options)


register(Layout("auto", "along the lines of curvature (a curvature-aligned lattice, star sectors at a star "
                "umbilic) or the grid, whichever subdivides flatter", partial(auto.lattice_crude, kind="auto"),
                choose=auto.auto_topology, shell=True))
register(Layout("grid", "the iso-parametric grid, spaced by arclength", partial(auto.lattice_crude, kind="grid"),
                shell=True))
register(Layout("lpc", "crossings of an evenly spaced network of traced curvature lines", auto.lpc_crude,
                network=True))
register(Layout("bottom-up", "the thesis's bottom-up method (5.8), compared with the top-down result",
                _bottom_up_start, bottom_up=True))

#: the modules of the other built-in layouts, each registering its layout(s) when imported
#: (last in this module: everything above is defined when they load)
BUILTIN_MODULES: tuple[str, ...] = ("pqcad.topology.patches",)
for _module in BUILTIN_MODULES:
    importlib.import_module(_module)
