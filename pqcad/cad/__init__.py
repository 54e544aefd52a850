"""The kernel layer: the only part of pqcad that imports OCP (OpenCascade).

Public API: :func:`read_cad`, :func:`load_surface`, :func:`list_faces`, :class:`Surface`,
:func:`write_step`, :func:`write_iges`.
"""
from __future__ import annotations

from pqcad.cad._ocp import OCP_VERSION  # noqa: F401  (also silences OCCT's console chatter)
from pqcad.cad.io import CadFile, bounding_box, face_area, make_compound, read_cad, surface_type, write_iges, write_step  # noqa: F401
from pqcad.cad.surface import ClosestPoint, Curvature, Surface, curvature_from_derivatives  # noqa: F401
from pqcad.cad.faces import as_surface, face_info, list_faces, load_surface, load_surfaces  # noqa: F401
