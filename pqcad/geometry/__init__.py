"""Numpy geometry with no kernel: B-spline evaluation, differential geometry, closed-form test surfaces."""
