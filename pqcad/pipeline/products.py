"""The typed products of a panelize job's steps, each frozen once its step has made it.

``load -> sketch -> layout -> subdivide -> planarize -> fabricate``: every step of
:func:`pqcad.pipeline.panelize.panelize` takes the products before it (through the job
state, :class:`pqcad.pipeline.panelize.JobState`) and returns its own; the report reads
their fields. Lengths are in the surface's unit (:class:`Loaded`, converted once).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Loaded:
    """The surface and the job's values in its unit (``kind``, ``tol``: the tolerance;
    ``max_dev``: the deviation limit, None for the solver's default; ``several``: a shell of
    several faces; ``user_crude``: the ``--topology`` OBJ as read, ``(V, F, unit)``)."""

    surface: object
    unit: str
    panel: float
    thickness: float
    gap: float
    kind: str
    tol: float
    max_dev: float | None
    several: bool = False
    user_crude: tuple | None = None


@dataclass(frozen=True)
class SketchProduct:
    """Step 1: the umbilics (of every face for a shell), the LPC sketch and its spacing."""

    umbilics: tuple
    sketch: object  # pqcad.sketch.lpc.Sketch
    spacing: float
    asymptotic: object = None  # pqcad.sketch.asymptotic.AsymptoticBoundary (one face), else None


@dataclass(frozen=True)
class LayoutProduct:
    """Step 2: the crude mesh, the levels it is laid for, the mesh subdivided from it when
    the layouts were compared (else None) and auto's other candidates ``((crude, subdivided),
    ...)`` for step 4's recovery. (A shell's layout is made in step 1, where it orients the
    faces: :attr:`pqcad.pipeline.panelize.JobState.shell`.)"""

    crude: object  # pqcad.mesh.Mesh
    levels: int
    mesh: object = None
    alternates: tuple = ()


@dataclass(frozen=True)
class Subdivided:
    """Step 3: the subdivided mesh on the surface, its vertices' distances ``(n,)`` to it and
    its metrics (:func:`pqcad.mesh.metrics.mesh_report`)."""

    mesh: object
    distance: np.ndarray
    metrics: dict


@dataclass(frozen=True)
class Planarized:
    """Step 4: the solver's result, whether the target was reached, distances ``(n,)`` and
    planarities ``(m,)`` of the planar mesh, its metrics, the recovery's route, the split
    quads, the crease vertices held, and for the bottom-up method its rounds and the
    top-down comparison."""

    result: object  # pqcad.planarize.PlanarizeResult
    reached: bool
    distance: np.ndarray
    rp: np.ndarray
    metrics: dict
    recovery: dict | None = None
    split: dict | None = None
    crease_vertices: int = 0
    bottom_up: list | None = None
    top_down: dict | None = None


@dataclass(frozen=True)
class PanelSet:
    """The fabrication step: the panels, the STEP writer's info, the re-read check, the
    per-part seconds and the STEP file's name."""

    panels: object  # pqcad.fabricate.panels.Panels
    step_info: dict
    check: dict
    times: dict = field(default_factory=dict)
    name: str = "panels.step"
