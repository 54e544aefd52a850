"""pqcad: planar quad panels from freeform surfaces.

The numeric core (:mod:`pqcad.mesh`, :mod:`pqcad.mesh.metrics`, :mod:`pqcad.geometry.bspline`,
:mod:`pqcad.units`) is plain numpy. Everything that touches OpenCascade lives in
:mod:`pqcad.cad` and is imported lazily (``import OCP`` costs 1-2 s).
"""
from __future__ import annotations

__version__ = "0.1.0"

from pqcad.errors import InputError, MeshError, NotReachedError, PqcadError  # noqa: F401


def load(path, face=None):
    """Read a STEP/IGES file and return the :class:`pqcad.cad.Surface` of one face.

    See :func:`pqcad.cad.load_surface`.
    """
    from pqcad.cad import load_surface

    return load_surface(path, face=face)


# The steps as functions live in pqcad.api (pqcad.api.lpc, .topology, .subdivide, ...):
# names here must not shadow the subpackages pqcad.sketch, pqcad.topology, pqcad.planarize, ...



def __getattr__(name):
    """``pqcad.study``, the design studies (``pqcad.study.run_study(...)``, :mod:`pqcad.study`),
    imported when first used (it is not a step, and Dask loads only then)."""
    if name == "study":
        import importlib

        return importlib.import_module("pqcad.study")
    raise AttributeError(f"module 'pqcad' has no attribute {name!r}")
