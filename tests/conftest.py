"""Shared test paths, surfaces and meshes.

- ``ROOT``, ``FIX`` (the project's generated fixtures), ``REAL`` (``fixtures/real``, real
  STEP/IGES files from public projects shipped with the project, origin and licence in its
  README);
- fixtures ``wave_roof`` (the bundled default surface, loaded once) and ``real_dir``;
- small meshes ``cube()`` and ``mixed()`` (importable: ``from conftest import cube``).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pqcad import mesh

ROOT = Path(__file__).resolve().parents[1]
FIX = ROOT / "fixtures"
REAL = FIX / "real"


@pytest.fixture(scope="session")
def wave_roof():
    """The bundled default surface (fixtures/wave_roof.step), metres."""
    from pqcad.cad import load_surface

    return load_surface(FIX / "wave_roof.step")


@pytest.fixture
def real_dir():
    """``fixtures/real`` (the shipped real files)."""
    return REAL


def cube():
    """The unit cube, six quads oriented outwards."""
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0],
                  [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], dtype=float)
    F = np.array([[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4],
                  [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]], dtype=np.int64)
    return V, F


def mixed():
    """Pentagon 'house', a quad below it and a triangle on its right."""
    V = np.array([[0, 0, 0], [2, 0, 0], [2, 1, 0], [1, 2, 0], [0, 1, 0],
                  [0, -1, 0], [2, -1, 0], [3, 0.5, 0]], dtype=float)
    F = mesh.pad_faces([[0, 1, 2, 3, 4], [5, 6, 1, 0], [1, 7, 2]])
    return V, F
