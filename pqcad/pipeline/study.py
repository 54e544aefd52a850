"""Design studies as a pipeline function: :func:`run_study`, a grid of panelize jobs on a
local Dask cluster or a running one (the implementation and its description: :mod:`pqcad.study`).

>>> from pqcad.pipeline.study import run_study
>>> rows = run_study("roof.step", panel_sizes="1.2m,1.5m", tolerances="1%,2%", outdir="study")
"""
from __future__ import annotations

from pqcad.study import (  # noqa: F401
    CONNECT_TIMEOUT, OPTIONS, OUTPUTS, RECORDS, StudyJob, StudyPlan, StudyProgress, StudyRow, exit_code, pareto,
    plan_study, reusable, run_job, run_study, write_outputs)
