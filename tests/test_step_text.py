"""The compact faceted STEP text (pqcad.cad.step_text) and its parser, without OCP.

Panels are built from a small mesh (a 3 x 2 grid of planar quads folded along two lines,
and a pentagon), written as text and parsed back: names in order, every panel's corner points those of its
bottom and top caps (each once), every face a closed loop in its plane, the plane normals
the panel's own, the layer and colour present; a reference to a missing entity is refused.
"""
from __future__ import annotations

import numpy as np
import pytest

from pqcad.errors import InputError
from pqcad.fabricate.panels import build_panels
from pqcad.cad.step_text import faceted_step_text, is_faceted_panels, parse_panels


def _folded_mesh():
    """Planar faces: a 3 x 2 grid of unit squares folded up along x = 1 and x = 2 (each
    square stays planar), and a planar pentagon beside it."""
    xs = np.array([0.0, 1.0, 2.0, 3.0])
    zs = np.array([0.0, 0.0, 0.4, 0.4])  # the middle column rises: squares stay planar
    V = [[x, y, z] for x, z in zip(xs, zs) for y in (0.0, 1.0, 2.0)]
    F = [[3 * i + j, 3 * (i + 1) + j, 3 * (i + 1) + j + 1, 3 * i + j + 1, -1] for i in range(3) for j in range(2)]
    t = np.linspace(0, 2 * np.pi, 5, endpoint=False)
    base = len(V)
    V += [[5 + np.cos(a), 1 + np.sin(a), 0.0] for a in t]
    F.append(list(range(base, base + 5)))
    return np.array(V), np.array(F)


@pytest.mark.parametrize("unit", ["m", "mm", "ft"])
def test_faceted_text_parses_back_to_the_panels(unit):
    V, F = _folded_mesh()
    P = build_panels(V, F, 0.05, ids=[f"R-{i:02d}" for i in range(len(F))])
    colours = np.linspace(0, 1, 3 * P.count).reshape(P.count, 3)
    text = faceted_step_text(P, unit, colours)
    assert text.startswith("ISO-10303-21;") and text.rstrip().endswith("END-ISO-10303-21;")
    assert is_faceted_panels(text[:400]) and not is_faceted_panels("ISO-10303-21;\nHEADER;\n")
    panels, others = parse_panels(text)
    assert others == [] and [p.name for p in panels] == P.ids
    for i, p in enumerate(panels):
        k = int(P.sizes[i])
        caps = np.vstack([P.bottom[i, :k], P.top[i, :k]])
        assert len(p.points) == 2 * k  # each corner once per panel
        d = np.linalg.norm(p.points[:, None] - caps[None], axis=2)
        assert d.min(axis=1).max() <= 1e-9 and d.min(axis=0).max() <= 1e-9
        assert len(p.loops) == k + 2 and sorted(len(lp) for lp in p.loops) == [4] * k + [k, k]
        assert p.layer == "panels" and p.styled
        for lp, pl in zip(p.loops, p.planes):
            n = pl[3:]
            assert abs(np.linalg.norm(n) - 1) <= 1e-9
            assert np.abs((p.points[lp] - pl[:3]) @ n).max() <= 1e-9  # the loop lies in its plane
        # the caps' planes are the panel's own plane, both senses
        cos = [abs(float(pl[3:] @ P.normal[i])) for pl in p.planes]
        assert sum(c > 1 - 1e-9 for c in cos) >= 2


def test_names_are_quoted_and_a_broken_reference_refused():
    V, F = _folded_mesh()
    P = build_panels(V, F, 0.05, ids=[f"O'Brien {i}" for i in range(len(F))])
    text = faceted_step_text(P, "m", np.zeros((P.count, 3)))
    assert "O''Brien 0" in text
    assert [p.name for p in parse_panels(text)[0]] == P.ids
    with pytest.raises(InputError, match="only ASCII"):
        faceted_step_text(build_panels(V, F, 0.05, ids=[f"Å{i}" for i in range(len(F))]), "m",
                          np.zeros((len(F), 3)))
    with pytest.raises(InputError, match="takes"):
        faceted_step_text(P, "yd", np.zeros((P.count, 3)))
    # the first panel's shell points at a face that is not there
    line = next(ln for ln in text.splitlines() if "= CLOSED_SHELL(" in ln)
    head, _, refs = line.partition("CLOSED_SHELL('',(")
    first = refs.split(",")[0].rstrip(");")
    broken = text.replace(line, head + "CLOSED_SHELL('',(#999999" + refs[len(first):])
    with pytest.raises(InputError, match="#999999"):
        parse_panels(broken)
