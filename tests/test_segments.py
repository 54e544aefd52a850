"""pqcad.geometry.segments: proper crossings of 2-D segments and of polygons' own edges (the
panels' self-intersection check and the lattice ring's cells share them)."""
from __future__ import annotations

import numpy as np
import pytest

from pqcad.geometry.segments import polygons_cross_themselves, segments_cross


def test_segments_cross_strictly():
    a, b = np.array([0.0, 0.0]), np.array([2.0, 2.0])
    assert segments_cross(a, b, np.array([0.0, 2.0]), np.array([2.0, 0.0]))
    assert not segments_cross(a, b, np.array([1.0, 1.0]), np.array([2.0, 0.0]))  # touching is not crossing
    assert not segments_cross(a, b, np.array([3.0, 0.0]), np.array([4.0, 1.0]))


def test_polygons_cross_themselves_batched():
    square = [[0, 0], [1, 0], [1, 1], [0, 1]]
    bowtie = [[0, 0], [1, 1], [1, 0], [0, 1]]
    concave = [[0, 0], [2, 0], [2, 2], [1, 0.5], [0, 2]]
    star = [[0, 0], [2, 1], [0, 2], [2, 2], [1, -1]]
    got = polygons_cross_themselves(np.array([square, bowtie], float))
    assert got.tolist() == [False, True]
    assert polygons_cross_themselves(np.array([concave, star], float)).tolist() == [False, True]
    assert polygons_cross_themselves(np.zeros((3, 3, 2))).tolist() == [False] * 3  # a triangle never


def test_no_segments_is_bad_input():
    from pqcad.errors import InputError
    from pqcad.geometry.segments import closest_on_segments

    with pytest.raises(InputError, match="no segments"):
        closest_on_segments(np.zeros((2, 3)), np.zeros((0, 3)), np.zeros((0, 3)))
