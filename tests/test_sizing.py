"""Anisotropic sizes (pqcad.topology.sizing): crude edges per length from the sagitta rule,
checked on a cylinder against the closed form; the patch layout with them stays valid and
puts more crude edges across a bend than along it."""
from __future__ import annotations

import numpy as np
import pytest

import pqcad
from pqcad.cad import make
from pqcad.cad.io import write_step
from pqcad.mesh import validate
from pqcad.topology import sizing
from pqcad.topology.patches import patch_layout


@pytest.fixture(scope="module")
def cylinder(tmp_path_factory):
    """A quarter of a cylinder of radius 1 m, 6 m long (u: the angle, v: along the axis)."""
    path = tmp_path_factory.mktemp("cyl") / "cyl.step"
    write_step(path, make.patch_face(make.cylinder(1.0), 0.0, np.pi / 2, 0.0, 6.0), "m")
    return pqcad.load(path)


def test_need_follows_the_sagitta_rule_on_a_cylinder(cylinder):
    """Round the cylinder (k = 1/R) a panel may be a = sqrt(8 x 0.025 x p x R) long; along its
    axis (k = 0) the panel size p itself: crude edges per metre p / (per x min(a, p))."""
    s, R, p, per = cylinder, 1.0, 1.0, 2.0
    uv = np.array([[0.3, 1.0], [0.9, 3.0], [1.2, 5.0]])
    d = s.evaluate(uv, 1)
    a = np.sqrt(8 * sizing.SAGITTA_SHARE * p * R)
    np.testing.assert_allclose(sizing.need(s, uv, d["Su"], p, per), p / (per * min(a, p)), rtol=1e-9)
    np.testing.assert_allclose(sizing.need(s, uv, d["Sv"], p, per), 1.0 / per, rtol=1e-9)


def test_anisotropic_patch_layout_is_finer_across_the_bend(cylinder):
    """The same layout with sizes from the bend: valid, and its crude edges round the cylinder
    are shorter than the uniform ones (the sagitta rule's a = 0.45 m against 1 m panels: the
    1.57 m arc takes 2 crude edges of 2 m, not 1), those along the axis as long."""
    s = cylinder
    V0, F0, _, _ = patch_layout(s, 1.0, 1, ())
    V1, F1, _, info = patch_layout(s, 1.0, 1, (), aniso=True)
    validate(V1, F1)
    assert info["anisotropic"] and len(F1) > len(F0)

    def spans(V, F):
        E = np.vstack([F[:, [0, 1]], F[:, [1, 2]]])
        D = V[E[:, 1]] - V[E[:, 0]]
        along = np.abs(D[:, 2]) > np.linalg.norm(D[:, :2], axis=1)  # the axis is z
        L = np.linalg.norm(D, axis=1)
        return np.median(L[~along]), np.median(L[along])

    round0, axis0 = spans(V0, F0)
    round1, axis1 = spans(V1, F1)
    assert round1 < 0.8 * round0 and axis1 == pytest.approx(axis0, rel=0.3)
