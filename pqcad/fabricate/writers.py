"""The registry of the panels job's outputs beside panels.step (issue 28: one file per format).

A :class:`Writer` says what its file holds (its ``pqcad panels`` flag, its name in a
``panelize`` folder) and writes it from the built panels. Every registered writer is a flag
of ``pqcad panels`` (``--NAME PATH``) and a file of every ``pqcad panelize`` job; the job writes
them, in registry order, into the same transaction as panels.step: those marked ``first``
before the STEP (a check that can refuse the job, as the DXF's sheet size, before the long
writes), the others after the STEP has verified on re-read. A writer's own library is loaded
when it writes (IfcOpenShell, ezdxf), not when the command line is parsed.

The built-in writers: ``dxf`` (flat cutting patterns nested on sheets), ``schedule`` (CSV),
``json`` (the schedule as JSON), ``ifc`` (IFC4 for BIM). A new format is one module that calls
:func:`register_writer`, imported by :func:`writers` (``pqcad.fabricate.writers.BUILTIN`` lists
the modules) or by the caller before the job.
"""
from __future__ import annotations

import importlib
import time
from dataclasses import dataclass, field
from typing import Callable

from pqcad.errors import InputError


@dataclass
class WriteContext:
    """What a writer gets: the panels, the model unit, the job's options and a dict it may add
    its timings to (seconds, by its own keys). Its path is checked by the caller (a file set
    or a job's staging folder)."""

    panels: object  # pqcad.fabricate.panels.Panels
    unit: str
    options: object  # pqcad.fabricate.panels.PanelOptions
    times: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Writer:
    """An output of the panels job.

    Attributes
    ----------
    name : the key of :class:`~pqcad.fabricate.job.PanelOutputs` ``files`` and the flag ``--NAME``
    job_file : its name in a ``panelize`` folder; ``{stem}`` is panels.step's stem (``panels`` or
        ``panels.NOT-REACHED``)
    metavar, help : the flag's
    write : ``write(ctx: WriteContext, path) -> dict or None``; a dict is the file's check,
        reported under ``name``
    first : written before the STEP (its checks can refuse the job before the long writes)
    """

    name: str
    job_file: str
    metavar: str
    help: str
    write: Callable
    first: bool = False

    def file_in(self, folder, stem: str):
        """Its path in a job folder whose STEP is ``stem``.step."""
        return folder / self.job_file.format(stem=stem)


WRITERS: dict = {}
#: the modules of the built-in writers, imported once by :func:`writers`
BUILTIN = ("pqcad.fabricate.writers_builtin",)
_LOADED: list = []


def register_writer(writer: Writer) -> Writer:
    """Add ``writer`` to the registry (after those already there); its name must be new and a
    valid flag."""
    if not writer.name.isidentifier() or writer.name in ("output", "step") or writer.name in WRITERS:
        raise InputError(f"writer name {writer.name!r} is taken or not a valid flag name")
    WRITERS[writer.name] = writer
    return writer


def unregister_writer(name: str) -> Writer:
    """Remove the writer ``name`` (a test's own), returning it."""
    return WRITERS.pop(name)


def writers() -> dict:
    """The registry, the built-in writers loaded: ``name -> Writer`` in registry order."""
    if not _LOADED:
        _LOADED.append(True)
        for mod in BUILTIN:
            importlib.import_module(mod)
    return WRITERS


def writer_names() -> tuple:
    """The registered writers' names, in registry order."""
    return tuple(writers())


def write_outputs(ctx: WriteContext, files: dict, first: bool) -> dict:
    """Write the registered outputs named in ``files`` (``name -> path``; None or absent: not
    written) whose ``first`` is ``first``, in registry order. Returns ``name -> check``."""
    out = {}
    for name, w in writers().items():
        path = files.get(name)
        if path is None or w.first != first:
            continue
        t = time.perf_counter()
        check = w.write(ctx, path)
        ctx.times.setdefault(name, time.perf_counter() - t)
        if check is not None:
            out[name] = check
    return out
