"""A study's jobs: the grid read and checked, one :class:`StudyJob` per cell, the
:class:`StudyRow` of a job from its record and report.json, and whether a finished run can
be reused (:func:`reusable`). Nothing here runs a job or creates a file."""
from __future__ import annotations

import json
import math
import os
import re
from dataclasses import asdict, dataclass
from pathlib import Path

from pqcad.errors import InputError
from pqcad.job import file_digest
from pqcad.pipeline.params import DEFAULT_SURFACE, PanelizeParams, faces, input_file
from pqcad.units import Length, Tolerance, scale

RECORDS = ".study"  # the jobs' records inside the study folder
#: the fixed panelize options a study passes to every job: keyword -> flag (None: a switch)
OPTIONS = {"thickness": "--thickness", "levels": "--levels", "method": "--method",
           "max_deviation": "--max-deviation", "split_quads": "--split-quads", "crease": "--crease",
           "type_tolerance": "--type-tolerance", "force": None}
_SAFE = re.compile(r"[^A-Za-z0-9._%+-]")


# ----------------------------------------------------------------------------- jobs and rows
@dataclass(frozen=True)
class StudyJob:
    """One panelize job of a study (absolute paths; picklable, it travels to the Dask workers)."""

    name: str
    file: str
    input_sha256: str
    panel_size: str
    tolerance: str
    layout: str
    face: str | None
    options: tuple  # ((keyword, value), ...) of :data:`OPTIONS`
    folder: str
    record: str

    def argv(self) -> list:
        """The ``pqcad`` arguments of the job (``panelize FILE -o FOLDER ...``)."""
        a = ["panelize", self.file, "-o", self.folder, "--panel-size", self.panel_size, "--tolerance", self.tolerance,
             "--layout", self.layout]
        if self.face is not None:
            a += ["--face", self.face]
        for key, value in self.options:
            a += [f"--{key.replace('_', '-')}"] if OPTIONS[key] is None else [OPTIONS[key], str(value)]
        return a + ["-q"]

    def params(self) -> dict:
        """What makes two runs the same run: the input (path and SHA-256) and every parameter."""
        return {"file": self.file, "input_sha256": self.input_sha256, "panel_size": self.panel_size,
                "tolerance": self.tolerance, "layout": self.layout, "face": self.face,
                "options": {k: v for k, v in self.options}}


@dataclass(frozen=True)
class StudyRow:
    """One job's result. ``exit_code``: panelize's (0 reached, 3 missed or panels rejected, 2
    refused, negative: killed by that signal, None: the Dask task itself failed); ``status``:
    report.json's, or ``"failed"`` when the job left no run; ``ran``: run by this study (False:
    a finished run reused). ``max_rp`` a fraction, ``max_distance`` in ``unit``."""

    job: str
    file: str
    panel_size: str
    tolerance: str
    layout: str
    exit_code: int | None
    status: str
    ran: bool
    panels: int | None
    quads_split: int | None
    max_rp: float | None
    max_distance: float | None
    unit: str | None
    panel_types: int | None
    seconds: float | None
    folder: str
    message: str

    @property
    def reused(self) -> bool:
        return not self.ran

    @property
    def reached(self) -> bool:
        return self.exit_code == 0

    @property
    def failed(self) -> bool:
        """The job left no finished run (refused, crashed or killed)."""
        return self.status == "failed" or self.panels is None

    def to_dict(self) -> dict:
        return {**asdict(self), "reused": self.reused}


@dataclass(frozen=True)
class StudyProgress:
    """Where a study stands, given to ``progress`` as jobs finish."""

    total: int
    done: int
    running: int
    failed: int
    reused: int
    seconds_left: float | None


@dataclass(frozen=True)
class StudyPlan:
    outdir: Path
    jobs: tuple
    files: tuple  # ((path, sha256), ...)


def exit_code(rows) -> int:
    """0 when every job reached its target, else 3 (some missed or failed)."""
    return 0 if rows and all(r.reached for r in rows) else 3


# ----------------------------------------------------------------------------- the grid
def _values(value, flag: str, example: str) -> list:
    """A comma-separated list (or a list) of values, none empty."""
    items = [str(x).strip() for x in value] if isinstance(value, (list, tuple)) else str(value).split(",")
    items = [x.strip() for x in items]
    if not items or any(not x for x in items):
        raise InputError(f"{flag}: an empty value in {','.join(items)!r}: give a comma-separated list, e.g. {example}")
    return items


def _length_key(length, flag: str, kinds: set):
    kinds.add(length.unit is None)
    if len(kinds) > 1:
        raise InputError(f"{flag}: give every length with a unit or none (a bare number is in the model unit)")

    return ("", length.value) if length.unit is None else ("m", length.value * scale(length.unit, "m"))


def _no_twice(items, keys, flag: str) -> None:
    for i, (a, ka) in enumerate(zip(items, keys)):
        for b, kb in zip(items[:i], keys[:i]):
            if ka[0] == kb[0] and math.isclose(ka[1], kb[1], rel_tol=1e-9, abs_tol=0.0):
                raise InputError(f"{flag}: {b} and {a} are the same value: give each value once")


def _grid(panel_sizes, tolerances, layouts) -> tuple:
    from pqcad.topology.layouts import layout_names

    sizes = _values(panel_sizes, "--panel-size", "1.2m,1.5m")
    kinds = set()
    _no_twice(sizes, [_length_key(Length.parse(s, "--panel-size", positive=True), "--panel-size", kinds)
                      for s in sizes], "--panel-size")
    tols, keys, kinds = _values(tolerances, "--tolerance", "1%,2%"), [], set()
    for t in tols:
        share = Tolerance.parse(t).share
        keys.append(("%", share.percent) if share.length is None else _length_key(share.length, "--tolerance", kinds))
    _no_twice(tols, keys, "--tolerance")
    lays, names = _values(layouts, "--layout", "auto,grid"), layout_names()
    for i, lay in enumerate(lays):
        if lay not in names:
            raise InputError(f"--layout must be one of {', '.join(names)}, got {lay!r}")
        if lay in lays[:i]:
            raise InputError(f"--layout: {lay} is given twice: give each value once")
    return sizes, tols, lays


def _options(options) -> tuple:
    out = []
    for key, value in (options or {}).items():
        if key not in OPTIONS:
            raise InputError(f"a study passes {', '.join(OPTIONS)} to its jobs, not {key!r}")
        if value is None or value is False:
            continue
        out.append((key, True if OPTIONS[key] is None else str(value)))
    return tuple(out)


def plan_study(files=None, panel_sizes="1.5m", tolerances="1%", layouts="auto", outdir="study", face=None,
               options=None) -> StudyPlan:
    """Every job of the study, checked (values, files, parameters, job folders); nothing created."""
    sizes, tols, lays = _grid(panel_sizes, tolerances, layouts)
    files = [files] if isinstance(files, (str, os.PathLike)) else list(files or [DEFAULT_SURFACE])
    paths = []
    for f in files:
        p = Path(os.path.abspath(input_file(f)))
        if p in paths:
            raise InputError(f"{f} is given twice: give each file once")
        paths.append(p)
    stems = [p.stem for p in paths]  # a job is named by its file's stem; roof.step and roof.iges by their names
    stems = [p.name if stems.count(p.stem) > 1 else p.stem for p in paths]
    for i, (p, stem) in enumerate(zip(paths, stems)):
        if stem in stems[:i]:
            raise InputError(f"{paths[stems.index(stem)]} and {p} give one job name ({stem}): rename one of them")
    face = None if face is None else str(face)
    if face is not None:
        faces(face)
    opts = _options(options)
    out = Path(os.path.abspath(outdir))
    if os.path.lexists(out) and (out.is_symlink() or not out.is_dir()):
        raise InputError("the study folder is a file or a symbolic link, not a folder", outdir)
    hashed = tuple((str(p), file_digest(p)) for p in paths)
    jobs = []
    for (p, digest), stem in zip(hashed, stems):
        for size in sizes:
            for tol in tols:
                for lay in lays:
                    name = _SAFE.sub("_", f"{stem}--panel-size-{size}--tolerance-{tol}--layout-{lay}")
                    job = StudyJob(name, p, digest, size, tol, lay, face, opts, str(out / name),
                                   str(out / RECORDS / f"{name}.json"))
                    PanelizeParams.parse({"surface": p, "outdir": job.folder, "panel_size": size, "tolerance": tol,
                                          "layout": lay, "face": face, **dict(opts)})
                    if any(j.name == name for j in jobs):
                        raise InputError(f"two jobs are named {name}: give values that differ in more than their "
                                         "spelling")
                    jobs.append(job)
    return StudyPlan(out, tuple(jobs), hashed)


def _read_json(path):
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None


def reusable(job: StudyJob) -> dict | None:
    """The record of a finished run of ``job`` in its folder (same parameters and input hash,
    its report.json and the files of its manifest as they were written), else None."""
    rec, folder = _read_json(job.record), Path(job.folder)
    if not isinstance(rec, dict) or rec.get("params") != job.params() or rec.get("exit_code") not in (0, 3):
        return None
    report = folder / "report.json"
    try:
        if not report.is_file() or file_digest(report) != rec.get("report_sha256"):
            return None
        rep = json.loads(report.read_text())
        if rep["params"]["surface"] != job.file or rep["params"]["layout"] != job.layout:
            return None
        for m in rep["manifest"]:
            f = folder / m["name"]
            if not f.is_file() or f.stat().st_size != m["size"] or file_digest(f) != m["sha256"]:
                return None
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return rec



def row(job: StudyJob, rec: dict | None, ran: bool, message: str = "") -> StudyRow:
    """The row of ``job`` from its record and its folder's report.json."""
    rec = rec or {}
    code = rec.get("exit_code")
    rep = _read_json(Path(job.folder) / "report.json") if code in (0, 3) else None
    n = dict.fromkeys(("panels", "quads_split", "max_rp", "max_distance", "unit", "panel_types"))
    status = "failed"
    if isinstance(rep, dict):
        planar = rep.get("planar") or {}
        status = rep.get("status", status)
        n.update(panels=(rep.get("panels") or {}).get("count"),
                 quads_split=int(((rep.get("planarize") or {}).get("split") or {}).get("quads", 0)),
                 max_rp=(planar.get("relative_planarity") or {}).get("max"),
                 max_distance=(planar.get("surface_distance") or {}).get("max"),
                 unit=(rep.get("params") or {}).get("unit"),
                 panel_types=(rep.get("repetition") or {}).get("panel_types"))
    return StudyRow(job.name, job.file, job.panel_size, job.tolerance, job.layout, code, status, ran, **n,
                    seconds=rec.get("seconds"), folder=job.folder, message=message or rec.get("message") or "")

