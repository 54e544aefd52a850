"""The LPC sketch of a shell: lines of curvature that cross from face to face (issue: whole shells).

Each face gets its spine sketch (:func:`pqcad.sketch.lpc.spine_sketch`). A line that ends on
a join where the two faces meet with tangent continuity (normals within the crease angle)
is continued into the neighbour face: from the end point, along the neighbour's principal
direction nearest to the line's last direction, away from the join, until it stops (the
boundary, an umbilic, the step limit); over ``rounds`` joins (one by default: every face
has lines of its own, and on a closed ring of faces the continuations would go round). At
a crease a line stops. Every line keeps the compound position of its face in ``line.face``.
"""
from __future__ import annotations

import math

import numpy as np

from pqcad.errors import InputError, UmbilicEverywhere
from pqcad.sketch.lpc import FAMILIES, Line, Sketch, network_step, spine_sketch, trace


def shell_sketch(cs, spacing: float, umbilics=None, crease_deg: float = 5.0, rounds: int = 1, progress=None) -> Sketch:
    """Spine sketches of every face of ``cs`` and their continuations across smooth joins.

    Parameters
    ----------
    cs : :class:`~pqcad.cad.compound.CompoundSurface` (its ``orient`` set: normals agree across joins)
    spacing : float: distance between lines of one family (model unit)
    umbilics : dict face position -> list of umbilics, optional (lines stop at them)
    crease_deg : float: joins meeting at a larger angle stop the lines
    rounds : int: how many joins a line is continued over (each face has its own lines too)
    progress : callable, optional: ``progress(message)`` hears of each face sketched and each
        face whose line ends are continued

    Returns
    -------
    Sketch; ``params["continued"]`` counts the lines continued across joins.
    """
    umbilics = umbilics or {}
    progress = progress or (lambda msg: None)
    lines, steps = [], {}
    for f, face in enumerate(cs.faces):
        progress(f"lines of curvature: face {f + 1}/{len(cs.faces)}")
        try:
            steps[f] = network_step(face, spacing)
            sk = spine_sketch(face, spacing, steps[f], umbilics.get(f, []), rounds=0)
        except (UmbilicEverywhere, InputError):  # a plane or sphere patch: no lines of its own
            continue
        for ln in sk.lines:
            ln.face = f
        lines += sk.lines
    todo, continued = list(lines), 0
    for _ in range(rounds):
        new = _continue(cs, todo, steps, spacing, crease_deg, progress)
        continued += len(new)
        lines += new
        todo = new
        if not new:
            break
    params = {"spacing": spacing, "method": "spines per face, continued across smooth joins", "continued": continued}
    return Sketch(lines, [u for us in umbilics.values() for u in us], params, cs.unit, cs.name)


def _ends(lines) -> list:
    """``(face, point, direction, family)`` of each line end stopped by its face's boundary."""
    out = []
    for ln in lines:
        if ln.closed or len(ln.points) < 2:
            continue
        for k, (a, b) in enumerate(((1, 0), (-2, -1))):
            if ln.stops[k] == "boundary":
                d = ln.points[b] - ln.points[a]
                n = np.linalg.norm(d)
                if n > 0:
                    out.append((ln.face, ln.points[b], d / n, FAMILIES.index(ln.family)))
    return out


def _continue(cs, lines, steps, spacing, crease_deg, progress=None) -> list:
    """The continuations of the line ends of ``lines`` that lie on a smooth join."""
    ends = _ends(lines)
    where = [None] * len(ends)
    by_face = {}
    for i, e in enumerate(ends):
        by_face.setdefault(e[0], []).append(i)
    for n, f in enumerate(sorted(by_face)):  # one closest-point call per face pair, not per end
        if progress:
            progress(f"lines across the joins: face {n + 1}/{len(by_face)}")
        mine = by_face[f]
        for i, gu in zip(mine, _across(cs, f, np.array([ends[i][1] for i in mine]), crease_deg)):
            where[i] = gu
    seeds = {}
    for (g, uv), (_, p, t, _fam) in zip(where, ends):
        if g is not None and g in steps:
            seeds.setdefault(g, []).append((uv, t, p))
    out = []
    for g, items in seeds.items():
        face = cs.faces[g]
        uv = np.array([u for u, _, _ in items])
        t = np.array([d for _, d, _ in items])
        c = face.curvature(uv)
        dots = np.stack([np.sum(c.d1 * t, axis=1), np.sum(c.d2 * t, axis=1)], axis=1)
        fam = np.argmax(np.abs(dots), axis=1)
        sign = np.sign(dots[np.arange(len(fam)), fam])
        step = steps[g]
        br = trace(face, uv, fam, np.where(sign == 0, 1.0, sign), step, int(math.ceil(1.5 * face.size / step)))
        for b, fm, (_, _, P) in zip(br, fam, items):
            if len(b["uv"]) > 2:  # from the end point of the line it continues (the tracer stops a hair inside)
                ln = Line(FAMILIES[fm], np.vstack([b["uv"][:1], b["uv"]]), np.vstack([P, face.points(b["uv"])]), 0,
                          ("join", b["stop"]))
                ln.face = g
                out.append(ln)
    return out


def _across(cs, f, P, crease_deg) -> list:
    """For boundary points ``P (m, 3)`` of face ``f``: the neighbour face each lies on and its
    parameters there, ``(g, uv)``, when the two faces meet there within ``crease_deg``
    (mesh-oriented normals), else ``(None, None)``; the first neighbour (in ``cs.neighbours``
    order) within the compound's tolerance decides."""
    P = np.asarray(P, float).reshape(-1, 3)
    m = len(P)
    own = cs.faces[f].closest_point(P).uv
    n_f = cs.normals(np.column_stack([np.full(m, f), own]))
    out = [(None, None)] * m
    left = np.ones(m, bool)  # points whose neighbour is still to be found
    for g in cs.neighbours[f]:
        idx = np.flatnonzero(left)
        if not len(idx):
            break
        idx = idx[cs.box_gap(g, P[idx]) <= cs.tol]  # farther from its box, farther from the face
        if not len(idx):
            continue
        cp = cs.faces[g].closest_point(P[idx])
        on = cp.distance <= cs.tol
        if not on.any():
            continue
        j, uv = idx[on], cp.uv[on]
        n_g = cs.normals(np.column_stack([np.full(len(j), g), uv]))
        ang = np.degrees(np.arccos(np.clip(np.sum(n_f[j] * n_g, axis=1), -1.0, 1.0)))
        for k, a, w in zip(j, ang, uv):
            out[k] = (g, w) if a <= crease_deg else (None, None)
        left[j] = False
    return out
