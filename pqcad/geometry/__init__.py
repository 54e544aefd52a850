"""Numpy geometry with no kernel: B-spline evaluation, differential geometry, closed-form test surfaces.

This file only re-exports.
"""
from pqcad.geometry.thinning import spread

__all__ = ["spread"]
