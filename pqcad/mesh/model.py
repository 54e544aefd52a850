"""The mesh on a design surface, as the steps hand it on."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Mesh:
    """A mesh on a design surface: ``V (n, 3)``, ``F (m, k)`` padded with -1, ``uv (n, 2)`` or None.

    ``info`` says how it was made (the layout, levels, ...): JSON-ready values.
    """

    V: np.ndarray
    F: np.ndarray
    uv: np.ndarray | None = None
    info: dict | None = None
