"""Design studies: a grid of ``pqcad panelize`` jobs from one call, on this machine or a Dask cluster.

>>> from pqcad.study import run_study
>>> rows = run_study("roof.step", panel_sizes="1.2m,1.5m,1.8m", tolerances="1%,2%", layouts="auto,grid",
...                  outdir="study")                        # a local Dask cluster, one worker per core
>>> rows = run_study(..., scheduler="tcp://host:8786")       # or a running Dask cluster (or a Client)

Every job is an ordinary panelize job folder under ``outdir``, named by its parameters
(``roof--panel-size-1.5m--tolerance-1%--layout-auto``), written by its own transaction: each
Dask task runs ``sys.executable -m pqcad.cli panelize ...`` in a subprocess (OpenCascade and
numpy isolated; a crash ends that subprocess, and the job becomes a failed row). After a job
ends its task writes a record, ``outdir/.study/<job>.json``: the job's parameters, the input
file's SHA-256, the exit code, the one-line message and the SHA-256 of the job's report.json.
A job whose record has the same parameters and input hash, whose report.json is the one the
record names and whose files match report.json's manifest is reused, not run: a killed study
resumes where it stopped. The study writes ``study.csv``, ``study.json``, ``study.png`` and
``study.html`` into ``outdir`` (each atomically).

Everything is checked before any job runs and before anything is created (the grid values:
none empty, none twice; the files; every job's parameters and folder; the scheduler reached
within :data:`CONNECT_TIMEOUT` seconds): a bad one is :class:`pqcad.errors.InputError` (exit 2).
Jobs and workers see one file system: the paths given to the jobs are absolute.
"""
from __future__ import annotations
from __future__ import annotations

from pqcad.study.output import OUTPUTS, pareto, plot_study, write_outputs  # noqa: F401
from pqcad.study.plan import (  # noqa: F401
    OPTIONS, RECORDS, StudyJob, StudyPlan, StudyProgress, StudyRow, exit_code, plan_study, reusable, row)
from pqcad.study.run import CONNECT_TIMEOUT, run_job, run_study  # noqa: F401
