"""The method's steps as Python functions, for scripts and notebooks.

>>> import pqcad
>>> from pqcad import api
>>> s = pqcad.load("fixtures/wave_roof.step")
>>> sketch = api.lpc(s, spacing=3.0)
>>> crude = api.topology(s, panel_size=1.5, levels=2)
>>> mesh = api.subdivide(crude, s, levels=2)
>>> result = api.planarize(mesh, "1%", s)
>>> panels, step, check = api.write_panels(result, "panels.step", "24mm", s)

Several faces as one design surface (a shell):

>>> shell = api.load_shell("fixtures/dome_patches.step")          # every face, or faces=[0, 2]
>>> lay = api.shell_layout(shell, panel_size=1.5, levels=2)       # lay.crude, lay.mesh, lay.joins
>>> result = api.planarize(lay.mesh, "1%", shell)

Each one lives with its step: :func:`pqcad.sketch.lpc.sketch`,
:func:`pqcad.topology.auto.crude_mesh`, :func:`pqcad.subdivision.onto_surface`,
:func:`pqcad.planarize.planarize`, :func:`pqcad.fabricate.write_panels`. The subcommands of
``pqcad`` (files in, files out, parameters checked before any work) are in :mod:`pqcad.pipeline`.
"""
from __future__ import annotations

from pqcad.cad import as_surface
from pqcad.cad.faces import load_compound as _load_compound
from pqcad.fabricate import write_panels  # noqa: F401
from pqcad.mesh import Mesh  # noqa: F401
from pqcad.subdivision import default_controls, onto_surface as subdivide  # noqa: F401
from pqcad.topology.auto import auto_topology, crude_mesh as topology  # noqa: F401


def load_shell(path, faces="all"):
    """Several faces of a STEP/IGES file as one :class:`~pqcad.cad.compound.CompoundSurface`."""
    return _load_compound(path, faces)


def shell_layout(shell, panel_size: float, levels: int = 2, crease_deg: float = 5.0):
    """Step 2 (and 3) on a shell: :func:`pqcad.topology.shell.shell_layout`; the shell's
    normals are oriented like the mesh (for the planariser's closeness and the panels)."""
    from pqcad.topology.shell import shell_layout as _layout

    lay = _layout(shell, panel_size, levels, crease_deg=crease_deg)
    for f, o in lay.orient.items():
        shell.orient[f] = o
    return lay


def lpc(surface, **kw):
    """Step 1: the LPC sketch (:func:`pqcad.sketch.lpc.sketch`); ``surface`` may be a path."""
    from pqcad.sketch.lpc import sketch

    return sketch(as_surface(surface), **kw)


def planarize(mesh, tolerance, surface=None, kind="relative", method="fast", **kw):
    """Step 4: planarity optimisation (:func:`pqcad.planarize.planarize`).

    ``tolerance`` may be a number (in the measure ``kind``) or a string: ``"1%"`` (thesis
    rp) or a length such as ``"2mm"`` (thesis ap in the model unit).
    """
    from pqcad.planarize import planarize as _planarize

    V, F = (mesh.V, mesh.F) if hasattr(mesh, "F") else mesh
    s = as_surface(surface) if surface is not None else None
    if isinstance(tolerance, str):
        from pqcad.units import parse_tolerance

        kind, tolerance = parse_tolerance(tolerance, s.unit if s is not None else "m")
    return _planarize(V, F, tolerance, kind=kind, method=method, surface=s, **kw)


