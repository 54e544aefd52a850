"""Shared test paths, surfaces and meshes.

- ``ROOT``, ``FIX`` (the project's generated fixtures), ``REAL`` (``fixtures/real``, real
  STEP/IGES files from public projects shipped with the project, origin and licence in its
  README);
- fixtures ``wave_roof`` (the bundled default surface, loaded once) and ``real_dir``;
- small meshes ``cube()`` and ``mixed()`` (importable: ``from conftest import cube``);
- ``pqcad_run(*ARGS, cwd=None)``: the command in this process, reported as ``subprocess.run``
  would (no interpreter start: about 3 s a run saved);
- the surface cache off (``PQCAD_CACHE=off``) for every test but its own.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from pqcad import mesh

ROOT = Path(__file__).resolve().parents[1]
FIX = ROOT / "fixtures"
REAL = FIX / "real"

# the surface cache (pqcad.pipeline.surface_cache) off: no test writes under ~/.cache, and every
# command reads its surface as the kernel does; tests/test_surface_cache.py turns it on in a folder of its own
os.environ["PQCAD_CACHE"] = "off"


@pytest.fixture(scope="session")
def wave_roof():
    """The bundled default surface (fixtures/wave_roof.step), metres."""
    from pqcad.cad import load_surface

    return load_surface(FIX / "wave_roof.step")


@pytest.fixture
def real_dir():
    """``fixtures/real`` (the shipped real files)."""
    return REAL


def cube():
    """The unit cube, six quads oriented outwards."""
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0],
                  [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], dtype=float)
    F = np.array([[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4],
                  [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]], dtype=np.int64)
    return V, F


def mixed():
    """Pentagon 'house', a quad below it and a triangle on its right."""
    V = np.array([[0, 0, 0], [2, 0, 0], [2, 1, 0], [1, 2, 0], [0, 1, 0],
                  [0, -1, 0], [2, -1, 0], [3, 0.5, 0]], dtype=float)
    F = mesh.pad_faces([[0, 1, 2, 3, 4], [5, 6, 1, 0], [1, 7, 2]])
    return V, F


def pqcad_run(*args, cwd=None):
    """``pqcad ARGS`` in this process, reported as ``subprocess.run`` would: a
    ``CompletedProcess`` with ``returncode``, ``stdout`` and ``stderr`` (text).

    No interpreter start and no second OpenCascade import (about 3 s a run). What the run
    changes in this process is put back: the working folder (``cwd``), ``PQCAD_DEBUG``
    (unset for the run, as the subprocess helpers do), the SIGINT and SIGTERM handlers and
    the warnings filters. Tests of signals, file-size limits, hash seeds, thread counts,
    warnings or output written below Python (by OpenCascade) keep a real subprocess.
    """
    import contextlib
    import io
    import signal
    import subprocess
    import warnings

    from pqcad import cli

    out, err = io.StringIO(), io.StringIO()
    handlers = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    here, debug = os.getcwd(), os.environ.pop("PQCAD_DEBUG", None)
    try:
        if cwd is not None:
            os.chdir(cwd)
        with warnings.catch_warnings(), contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = cli.main([str(a) for a in args])
    finally:
        os.chdir(here)
        for sig, h in handlers.items():
            signal.signal(sig, h)
        if debug is not None:
            os.environ["PQCAD_DEBUG"] = debug
    return subprocess.CompletedProcess(["pqcad", *map(str, args)], code, out.getvalue(), err.getvalue())


# ----------------------------------------------------------------------------- jobs shared by tests
# A ``pqcad panelize`` job that several tests run with the very same command line runs once per
# test session: the first test to ask runs it (under a file lock, so across pytest-xdist's
# workers too), the others read its folder and its exit code, stdout and stderr. Each test still
# asserts its own outcomes on that output (none of them writes into it).
def _shared_root(tmp_path_factory) -> Path:
    """A folder this session's workers share: under xdist, the parent of the worker's basetemp
    (the controller's fresh ``pytest-N``); else the basetemp itself."""
    base = tmp_path_factory.getbasetemp()
    root = (base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base) / "shared-jobs"
    root.mkdir(exist_ok=True)
    return root


@pytest.fixture(scope="session")
def shared_panelize(tmp_path_factory):
    """``shared_panelize(*ARGS)``: ``pqcad panelize ARGS -o FOLDER`` (in ``ROOT``, without
    ``PQCAD_DEBUG``, in this process: :func:`pqcad_run`), run once per session for each
    distinct ARGS; returns
    ``SimpleNamespace(returncode, stdout, stderr, out)`` with ``out`` the job's folder."""
    import fcntl
    import hashlib
    import json
    from types import SimpleNamespace

    root = _shared_root(tmp_path_factory)

    def run(*args, timeout=900):
        args = [str(a) for a in args]
        key = hashlib.sha1("\0".join(args).encode()).hexdigest()[:16]
        out = root / key  # beside it pqcad keeps its own KEY.lock and staging folders: ours are apart
        done, mine = root / "meta" / f"{key}.json", root / "meta" / f"{key}.flock"
        mine.parent.mkdir(exist_ok=True)
        with open(mine, "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes (or the process ends)
            if not done.is_file():
                p = pqcad_run("panelize", *args, "-o", str(out), cwd=ROOT)
                done.write_text(json.dumps({"args": args, "returncode": p.returncode, "stdout": p.stdout,
                                            "stderr": p.stderr}))
            r = json.loads(done.read_text())
        return SimpleNamespace(returncode=r["returncode"], stdout=r["stdout"], stderr=r["stderr"], out=out)

    return run


# ----------------------------------------------------------------------------- a parallel run's order
# Under pytest-xdist (``-n``) with no ``--dist`` given, the run is scheduled as ``--dist
# loadgroup``, longest first: the tests that share a module- or class-scoped fixture go to one
# worker together (a fixture set up once), so do the tests marked ``xdist_group`` (the users of
# one shared job), every other test on its own; the units are sent in decreasing expected time
# (the longest-processing-time rule), so that the run does not end with one worker idle while
# the other runs a long end-to-end job. The seconds are measured ones (``--durations``, 2
# workers on this project's 2-core machine); a test not listed counts 15 s if marked ``slow``,
# else 0.5 s. Which worker runs a test never changes what it asserts.
SECONDS = {
    "test_layout.py::test_optiwise_face3_default_layout_end_to_end": 54,
    "test_degrade.py::test_real_file_ends_with_panels_near_the_surface[dealii_DTMB-5415_bulbous_bow.iges-3]": 45,
    "test_degrade.py::test_real_file_ends_with_panels_near_the_surface[dealii_goteborg.step-0]": 32,
    "test_degrade.py::test_real_file_ends_with_panels_near_the_surface[hullmod_rhino_hull.igs-0]": 17,
    "test_shell.py::test_optiwise_hull_all_faces_panelled_end_to_end": 42,
    "test_shell_scale.py::test_two_hundred_patches_one_mesh_without_cracks": 41,
    "test_patches.py::test_l_roof_with_fourteen_umbilics_default_panelize": 41,
    "test_layout.py::test_bladex_default_layout_end_to_end": 37,
    "test_workflow.py::test_panelize_real_wigley_hull": 35,
    "test_layout.py::test_poles_and_trim_slivers_no_bow_tie": 26,
    "test_freecad.py::test_headless_lone_face_and_rejects": 24,
    "test_freecad.py::test_gui_small_cases": 24,
    "test_freecad.py::test_headless_in_process": 18,
    "test_freecad.py::test_headless_standalone_saves": 12,
    "test_threads.py::test_court_roof_same_result_with_one_and_two_blas_threads": 22,
    "test_star.py::test_monkey_saddle_panelize_default_layout": 21,
    "test_study.py::test_a_study_resumes_where_it_stopped": 21,
    "test_study.py::test_a_2x2_study_on_a_local_cluster": 21,  # the module's LocalCluster study
    "test_study.py::test_failed_and_killed_jobs_are_rows": 15,
    "test_study.py::test_the_same_study_on_a_running_cluster": 13,
    "test_layout.py::test_trimmed_freeform_default_layout_end_to_end": 17,
    "test_real_quads.py::test_real_face_no_quad_split_at_one_percent": 19,
    "test_layout.py::test_court_roof_panelize_default_layout": 19,
    "test_layout.py::test_hard_hull_default_layout_end_to_end": 18,
    "test_layout.py::test_wigley_hull_default_layout_end_to_end": 11,
    "test_transaction.py::test_not_reached_replaces_the_whole_run": 18,
    "test_workflow.py::test_panelize_bad_inputs": 18,
    "test_workflow.py::test_panelize_lpc_layout_on_the_wave_roof": 16,
    "test_workflow.py::test_panelize_fixture": 11,
    "test_workflow.py::test_pipeline_result_matches_its_report_and_prints_the_step_table": 11,
    "test_nofold.py::test_panelize_max_deviation_counts_as_not_reached": 15,
    "test_shell.py::test_face_all_on_a_one_face_file_is_the_one_face_job": 14,
    "test_shell.py::test_fuselage_one_closed_panel_mesh": 12,
    "test_degrade.py::test_panelize_real_hull_degrades": 11,
}


def _dist_chosen(config) -> bool:
    """Whether ``--dist``/``-d`` was given on the command line or in PYTEST_ADDOPTS."""
    args = [*config.invocation_params.args, *os.environ.get("PYTEST_ADDOPTS", "").split()]
    return any(a in ("-d", "--dist") or a.startswith("--dist=") for a in args)


def pytest_configure(config):
    if getattr(config.option, "dist", "no") == "load" and not _dist_chosen(config):  # xdist's controller
        config.option.dist = "loadgroup"
        config.option.loadscopereorder = False  # keep the order below (not by tests per unit)
    elif getattr(config, "workerinput", {}).get("pqcad_dist") == "loadgroup":  # a worker of it
        config.option.loadgroup = True  # (a worker reads --dist from the command line alone)


@pytest.hookimpl(optionalhook=True)
def pytest_configure_node(node):
    """xdist's controller: tell each worker the distribution mode chosen above."""
    node.workerinput["pqcad_dist"] = node.config.option.dist


def _seconds(item) -> float:
    name = f"{item.path.name}::{item.nodeid.split('::', 1)[-1]}"
    for key in (name, name.split("[")[0]):
        if key in SECONDS:
            return SECONDS[key]
    return 15.0 if item.get_closest_marker("slow") else 0.5


def _wide_fixture(item) -> bool:
    """The test uses a fixture of module, class or package scope (set up once per worker)."""
    info = getattr(item, "_fixtureinfo", None)
    for name in info.names_closure if info else ():
        defs = info.name2fixturedefs.get(name)
        if defs and defs[-1].scope in ("module", "class", "package"):
            return True
    return False


@pytest.hookimpl(trylast=True)
def pytest_collection_modifyitems(config, items):
    if not getattr(config.option, "loadgroup", False):  # a worker of a --dist loadgroup run
        return
    units: dict[str, list] = {}
    for item in items:
        if item.get_closest_marker("xdist_group") is None and _wide_fixture(item):
            item.add_marker(pytest.mark.xdist_group(item.nodeid.split("::")[0]))
        groups = sorted({str(m.args[0] if m.args else m.kwargs.get("name", "default"))
                         for m in item.iter_markers("xdist_group")})  # xdist's own group name
        units.setdefault("@" + "_".join(groups) if groups else item.nodeid, []).append(item)
    order = sorted(units.values(), key=lambda u: -sum(_seconds(i) for i in u))  # stable: ties keep their order
    items[:] = [i for u in order for i in u]
