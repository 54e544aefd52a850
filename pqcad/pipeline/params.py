"""The parameters of every subcommand: typed, frozen, read and checked once before any work.

Each ``*Params.parse(raw)`` takes the values as a user gives them (a mapping: the
command-line arguments, or keywords from Python; lengths as ``"24mm"`` or numbers in the
model unit) and either returns a frozen object or raises :class:`pqcad.errors.InputError`
(exit 2) naming the parameter or file. Checked there, before any step runs: syntax, units,
ranges and choices of every value; input files exist and are readable regular files;
every output can be written (its folder exists, it is absent or a regular file, it is not
an input); the work each size-like flag asks for (:mod:`pqcad.pipeline.guards`). Lengths stay
:class:`pqcad.units.Length` until the surface's unit is known; the checks that need the
surface (a panel size against its size, the steps of a sketch) ride on the
:class:`SurfaceRef` and run as soon as :meth:`SurfaceRef.load` has read it, before any work.
"""
from __future__ import annotations

import math

import os
from dataclasses import dataclass, field, replace
from functools import partial
from pathlib import Path

from pqcad.defaults import DEFAULTS
from pqcad.errors import InputError
from pqcad.fabricate.writers import writer_names
from pqcad.io_util import check_target
from pqcad.job import check_outdir
from pqcad.pipeline import guards, surface_cache
from pqcad.pipeline.inputs import read_seed_file
from pqcad.planarize import STRATEGIES
from pqcad.topology.registry import LAYOUTS, layout_names
from pqcad.units import Length, Share, Tolerance, canonical_unit

DEFAULT_SURFACE = Path(__file__).resolve().parents[2] / "fixtures" / "wave_roof.step"

#: the allowed values by parameter; ``layout`` and ``method``: the registries' names (live
#: views: a layout or method registered later is allowed too)
CHOICES = {"layout": LAYOUTS.keys(), "method": STRATEGIES.keys(),
           "side": ("out", "in", "mid"), "edges": ("square", "mitre"), "naked": ("loose", "tight", "fixed", "crease"),
           "grow_dir": ("max", "min"), "measure": ("rp", "ap", "diagonal")}


# ----------------------------------------------------------------------------- readers
def input_file(path, what: str = "file") -> Path | None:
    """An input that must exist and be a readable regular file (None stays None)."""
    if path is None or path == "":
        return None
    p = Path(path)
    if not p.exists():
        raise InputError(f"{what} not found" if what != "file" else "file not found", p)
    if not p.is_file():
        raise InputError(f"not a file ({what})" if what != "file" else "not a file", p)
    if not os.access(p, os.R_OK):
        raise InputError("cannot read the file (permission denied)", p)
    return p


def output_file(path, inputs=()) -> Path | None:
    """An output file that may be written (:func:`pqcad.io_util.check_target`); None stays None."""
    return None if not path else check_target(path, [q for q in inputs if q])


def whole(value, what: str, low: int = 0, none_ok: bool = True) -> int | None:
    """A whole number of at least ``low`` (``--levels``, ``--max-iter``, ``--face``)."""
    if value is None and none_ok:
        return None
    if isinstance(value, str) and value.strip().lstrip("+-").isdigit():
        value = int(value)
    if isinstance(value, bool) or not isinstance(value, int) and not hasattr(value, "__index__") or value < low:
        raise InputError(f"{what} must be a whole number of at least {low}, got {value!r}")
    return int(value)


def number(value, what: str, low: float | None = None) -> float:
    """A finite number, at least ``low`` when given (``--density``, ``--grow-alpha``)."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{what}: cannot read {value!r} as a number") from None
    if v != v or v in (float("inf"), float("-inf")) or (low is not None and v < low):
        raise InputError(f"{what} must be a finite number" + (f" of at least {low:g}" if low is not None else "")
                         + f", got {value!r}")
    return v


def choice(value, what: str) -> str:
    """One of :data:`CHOICES` ``[what]`` (``layout``: the built-in layouts are loaded first)."""
    if what == "layout":
        layout_names()
    if not isinstance(value, str) or value not in CHOICES[what]:
        raise InputError(f"--{what.replace('_', '-')} must be one of {', '.join(CHOICES[what])}, got {value!r}")
    return value


def length(value, what: str, positive: bool = False, max_m: float | None = None) -> Length | None:
    """:meth:`pqcad.units.Length.parse`, None and "" stay None."""
    return None if value is None or value == "" else Length.parse(value, what, positive=positive, max_m=max_m)


def levels(raw) -> int:
    """``--levels``: a whole number from 0 to :data:`pqcad.pipeline.guards.MAX_LEVELS`."""
    n = whole(_get(raw, "levels"), "--levels", 0, False)
    guards.check_levels(n)
    return n


def tolerance(text, measure=None, what: str = "--tolerance") -> Tolerance:
    """A planarity tolerance whose measure agrees with it, relative at most 20 %
    (:func:`pqcad.pipeline.guards.check_tolerance`; an absolute one is checked against the
    panel size or the mesh once known)."""
    tol = Tolerance.parse(text, what, choice(measure, "measure") if measure else None)
    guards.check_tolerance(tol, what)
    return tol


@dataclass(frozen=True)
class SurfaceRef:
    """The design surface of a STEP/IGES file: one face (``face`` an index, None the largest
    freeform face) or several as one shell (``"all"`` or a tuple of indices)."""

    path: Path
    face: int | str | tuple | None = None
    #: checks ``check(surface)`` run by :meth:`load` on the surface just read (the parameters
    #: that need the surface's size or unit, :mod:`pqcad.pipeline.guards`)
    checks: tuple = field(default=(), compare=False, repr=False)

    @classmethod
    def parse(cls, raw, key: str = "surface", default: Path | None = None, several: bool = False) -> "SurfaceRef | None":
        path = raw.get(key) or default
        if path is None:
            return None
        return cls(input_file(path), faces(raw.get("face")) if several else whole(raw.get("face"), "--face"))

    @property
    def several(self) -> bool:
        """Several faces joined into one design surface (``--face all`` or a list)."""
        return isinstance(self.face, (str, tuple))

    def load(self, progress=None, kernel: bool = True):
        """The surface, or the compound of several faces (``progress(message)`` hears of each
        face read, :func:`pqcad.cad.faces.load_compound`), once :attr:`checks` accept it.

        ``kernel=False``: the caller only evaluates the surface (closest points, normals), so
        one face may come from the surface cache without the kernel
        (:mod:`pqcad.pipeline.surface_cache`)."""
        if not self.several and not kernel:
            surf = surface_cache.load_surface(self.path, self.face)
        else:
            from pqcad.cad import load_surface  # the kernel door: only where the kernel is needed
            from pqcad.cad.faces import load_compound

            if self.several:
                surf = load_compound(self.path, self.face, progress=progress)
            else:
                surf = load_surface(self.path, self.face)
                surface_cache.remember(self.path, self.face, surf)  # for the next command on it
        for check in self.checks:
            check(surf)
        return surf

    def checked(self, *checks) -> "SurfaceRef":
        """This reference with ``checks`` (each ``check(surface)``) run on every :meth:`load`."""
        return replace(self, checks=self.checks + tuple(checks))


def faces(value):
    """``--face``: None, one index, ``all`` or a comma-separated list of indices (a tuple)."""
    if value is None or isinstance(value, int) and not isinstance(value, bool):
        return whole(value, "--face")
    text = str(value).strip().lower()
    if text == "all":
        return "all"
    if "," not in text:
        return whole(text, "--face")
    idx = tuple(whole(x.strip(), "--face") for x in text.split(",") if x.strip())
    if len(set(idx)) != len(idx):
        raise InputError(f"--face lists a face twice: {value!r}")
    return idx if len(idx) > 1 else idx[0]


def _get(raw, key, default=None):
    """``raw[key]``, else ``default``, else the option's default (:data:`pqcad.defaults.DEFAULTS`)."""
    if default is None:
        default = DEFAULTS.get(key)
    v = raw.get(key, default)
    return default if v is None else v


def _split_share(raw) -> float:
    """``--split-quads``: the share of the quads that may be split into triangle pairs, as
    a percentage (``"10%"``) or ``0`` (never); the default is 10 %."""
    text = str(_get(raw, "split_quads")).strip()
    try:
        pct = float(text[:-1]) if text.endswith("%") else float(text) * 100.0
    except ValueError:
        raise InputError(f"--split-quads: cannot read {text!r} as a percentage of the quads (10%, or 0)") from None
    if not (math.isfinite(pct) and 0.0 <= pct <= 100.0):
        raise InputError(f"--split-quads must be a percentage from 0 to 100, got {text!r}")
    return pct / 100.0


def _crease(raw) -> float:
    crease = number(_get(raw, "crease"), "--crease", 0)
    if not crease < 180:
        raise InputError(f"--crease must be an angle below 180 degrees, got {raw.get('crease')!r}")
    return crease


# ----------------------------------------------------------------------------- per subcommand
@dataclass(frozen=True)
class InfoParams:
    file: Path
    face: int | None = None
    curvature: bool = False
    shell: bool = False
    crease_deg: float = DEFAULTS["crease"]

    @classmethod
    def parse(cls, raw) -> "InfoParams":
        return cls(input_file(raw.get("file")), whole(raw.get("face"), "--face"), bool(raw.get("curvature")),
                   bool(raw.get("shell")), _crease(raw))


@dataclass(frozen=True)
class CheckParams:
    mesh: Path
    surface: SurfaceRef | None = None
    reference: Path | None = None

    @classmethod
    def parse(cls, raw) -> "CheckParams":
        return cls(input_file(raw.get("mesh")), SurfaceRef.parse(raw, several=True), input_file(raw.get("reference")))


@dataclass(frozen=True)
class LpcParams:
    surface: SurfaceRef
    seeds: Path | None = None
    seed_grid: int = 5
    step: Length | None = None
    steps: int | None = None
    grow: int = 0
    grow_dir: str = "max"
    grow_h: Length | None = None
    grow_alpha: float = 0.0
    spacing: Length | None = None
    umbilics: bool = True
    output: Path | None = None
    png: Path | None = None
    json: Path | None = None
    force: bool = False

    @classmethod
    def parse(cls, raw) -> "LpcParams":
        """Also the work: ``--seed-grid``, ``--steps`` here; ``--step``, ``--spacing`` and the
        tracer's nodes against the surface once it is read
        (:func:`pqcad.pipeline.guards.check_lpc_job`). ``force`` (``--force`` where the
        command line has it) lifts the surface checks."""
        s = SurfaceRef.parse(raw)
        seeds = input_file(raw.get("seeds"), "seed file")
        ins = (s.path, seeds)
        force = bool(raw.get("force"))
        p = cls(s, seeds, whole(_get(raw, "seed_grid"), "--seed-grid", 2, False),
                length(raw.get("step"), "--step", True), whole(raw.get("steps"), "--steps", 1),
                whole(_get(raw, "grow"), "--grow", 0, False), choice(_get(raw, "grow_dir"), "grow_dir"),
                length(raw.get("grow_h"), "--grow-h", True), number(_get(raw, "grow_alpha"), "--grow-alpha", 0),
                length(raw.get("spacing"), "--spacing", True), not raw.get("no_umbilics"),
                output_file(raw.get("output"), ins), output_file(raw.get("png"), ins),
                output_file(raw.get("json"), ins), force)
        if not force:
            guards.check_lpc_counts(None if seeds else p.seed_grid, p.steps, p.grow)
        job = partial(guards.check_lpc_job, seed_grid=p.seed_grid, step=p.step, steps=p.steps, spacing=p.spacing,
                      grow=p.grow, grow_h=p.grow_h, grow_alpha=p.grow_alpha,
                      n_seeds=_count_seeds(seeds) if seeds else None,
                      force=force if "force" in raw else None)  # None: no --force to suggest
        return replace(p, surface=s.checked(job))


def _count_seeds(path) -> int:
    """The points of a seed file (:func:`pqcad.pipeline.inputs.read_seed_file`; its errors too)."""
    return len(read_seed_file(path))


@dataclass(frozen=True)
class UmbilicsParams:
    surface: SurfaceRef

    @classmethod
    def parse(cls, raw) -> "UmbilicsParams":
        return cls(SurfaceRef.parse(raw))


@dataclass(frozen=True)
class TopologyParams:
    surface: SurfaceRef
    panel_size: Length
    output: Path
    levels: int = DEFAULTS["levels"]
    layout: str = DEFAULTS["layout"]
    png: Path | None = None

    @classmethod
    def parse(cls, raw) -> "TopologyParams":
        s = SurfaceRef.parse(raw, several=True)
        name = _get(raw, "layout")
        if isinstance(name, str) and name in layout_names() and LAYOUTS[name].bottom_up:
            raise InputError(f"--layout {name} is a panelize method, not a topology layout")
        panel, n = length(raw.get("panel_size"), "--panel-size", True), levels(raw)
        if panel is None:
            raise InputError("--panel-size is required (a length, e.g. 1.5m)")
        # the panel size against the surface (as panelize), the crude cells: once the surface is read
        return cls(s.checked(partial(guards.check_topology, panel_size=panel, levels=n)), panel,
                   output_file(raw.get("output"), [s.path]), n, choice(_get(raw, "layout"), "layout"),
                   output_file(raw.get("png"), [s.path]))


@dataclass(frozen=True)
class MeshInput:
    """An OBJ mesh, optionally on a design surface, with the unit the user declares for it."""

    mesh: Path
    surface: SurfaceRef | None = None
    unit: str | None = None
    controls: Path | None = None

    @classmethod
    def parse(cls, raw) -> "MeshInput":
        unit = raw.get("unit")
        return cls(input_file(raw.get("mesh")), SurfaceRef.parse(raw, several=True),
                   canonical_unit(unit) if unit else None, input_file(raw.get("controls"), "controls file"))

    @property
    def inputs(self) -> list:
        return [self.mesh, self.surface.path if self.surface else None, self.controls]


@dataclass(frozen=True)
class SubdivideParams:
    source: MeshInput
    output: Path
    levels: int = DEFAULTS["levels"]
    smooth: int | None = None
    naked: str = DEFAULTS["naked"]
    force: bool = False

    @classmethod
    def parse(cls, raw) -> "SubdivideParams":
        src = MeshInput.parse(raw)
        force = bool(raw.get("force"))
        smooth = whole(raw.get("smooth"), "--smooth", 0)
        guards.check_smooth(smooth, force)
        return cls(src, output_file(raw.get("output"), src.inputs), levels(raw), smooth,
                   choice(_get(raw, "naked"), "naked"), force)


@dataclass(frozen=True)
class PlanarizeParams:
    source: MeshInput
    tolerance: Tolerance
    output: Path
    method: str = DEFAULTS["method"]
    max_deviation: Share | None = None
    max_iter: int | None = None
    log: Path | None = None
    png: Path | None = None

    @classmethod
    def parse(cls, raw) -> "PlanarizeParams":
        src = MeshInput.parse(raw)
        tol = tolerance(raw.get("tolerance"), raw.get("measure"))
        dev = Share.parse(raw["max_deviation"], "--max-deviation") if raw.get("max_deviation") is not None else None
        if dev is not None and src.surface is None:
            raise InputError("--max-deviation needs --surface (the distance is to the design surface)")
        out = [output_file(raw.get(k), src.inputs) for k in ("output", "log", "png")]
        return cls(src, tol, out[0], choice(_get(raw, "method"), "method"), dev,
                   whole(raw.get("max_iter"), "--max-iter", 1), out[1], out[2])


@dataclass(frozen=True)
class PanelSpec:
    """What the panels are made of and how they are cut (shared by ``panels`` and ``panelize``)."""

    thickness: Length
    side: str = DEFAULTS["side"]
    edges: str = DEFAULTS["edges"]
    gap: Length = Length(0.0, None, "0")
    density: float = DEFAULTS["density"]
    sheet: tuple | None = None  # (Length, Length) of the flat-pattern sheet
    include_surface: bool = False
    type_tolerance: Length | None = None  # congruence of the panel types (default 2 mm)
    members: tuple | None = None  # (Length, Length): IfcMember section along the edges, width x depth

    @classmethod
    def parse(cls, raw, default_thickness=None) -> "PanelSpec":
        sheet = _pair(raw.get("sheet"), "--sheet", "3.21mx6m")
        members = _pair(raw.get("members"), "--members", "60x120mm")
        tt = raw.get("type_tolerance")
        big = guards.MAX_LENGTH_M  # beyond it: a unit mistake, refused here or once the model unit is known
        return cls(Length.parse(raw.get("thickness") if raw.get("thickness") is not None else default_thickness,
                                "--thickness", max_m=big),
                   choice(_get(raw, "side"), "side"), choice(_get(raw, "edges"), "edges"),
                   Length.parse(_get(raw, "gap") or 0, "--gap", max_m=big),
                   number(_get(raw, "density"), "--density", 0), sheet, bool(raw.get("include_surface")),
                   Length.parse(tt, "--type-tolerance", positive=True, max_m=big) if tt is not None else None, members)


def _pair(text, what: str, example: str):
    """``"W x H"`` as two positive Lengths (a unit on the last applies to both), or None."""
    if not text:
        return None
    parts = str(text).lower().replace(" ", "").split("x")
    if len(parts) != 2 or not all(parts):
        raise InputError(f"{what}: give width x height, e.g. {example}, got {text!r}")
    first, last = (Length.parse(x, what, positive=True, max_m=guards.MAX_LENGTH_M) for x in parts)
    if first.unit is None and last.unit is not None:  # 3210x6000mm: both in mm
        first = Length.parse(parts[0] + last.unit, what, positive=True, max_m=guards.MAX_LENGTH_M)
    return first, last


@dataclass(frozen=True)
class PanelsParams:
    """``pqcad panels``: ``files`` the registered outputs asked for beside the STEP
    (:mod:`pqcad.fabricate.writers`: ``name -> path``, from the flags ``--NAME PATH``)."""

    source: MeshInput
    panel: PanelSpec
    output: Path
    tolerance: Tolerance | None = None
    allow_nonplanar: bool = False
    files: dict = field(default_factory=dict)

    @classmethod
    def parse(cls, raw) -> "PanelsParams":
        src = MeshInput.parse(raw)
        tol = tolerance(raw["tolerance"]) if raw.get("tolerance") else None
        files = {k: output_file(raw[k], src.inputs) for k in writer_names() if raw.get(k)}
        return cls(src, PanelSpec.parse(raw), output_file(raw.get("output"), src.inputs), tol,
                   bool(raw.get("allow_nonplanar")), files)


@dataclass(frozen=True)
class PanelizeParams:
    """``pqcad panelize``: the whole job into one output folder."""

    surface: SurfaceRef
    outdir: Path
    panel_size: Length
    tolerance: Tolerance
    panel: PanelSpec
    layout: str = DEFAULTS["layout"]
    topology: Path | None = None
    levels: int = DEFAULTS["levels"]
    method: str = DEFAULTS["method"]
    max_iter: int | None = None
    max_deviation: Share | None = None
    force: bool = False
    crease_deg: float = DEFAULTS["crease"]
    split_quads: float = 0.10

    @classmethod
    def parse(cls, raw) -> "PanelizeParams":
        s = SurfaceRef.parse(raw, default=DEFAULT_SURFACE, several=True)
        topo = input_file(raw.get("topology"), "topology mesh")
        layout = choice(_get(raw, "layout"), "layout")
        if topo is not None and layout != "auto":  # the user's topology mesh is the layout
            raise InputError(f"--topology {raw.get('topology')} and --layout {layout} both give the topology "
                             f"mesh: give one of them")
        dev = raw.get("max_deviation")
        p = cls(s, Path(_get(raw, "outdir")), Length.parse(_get(raw, "panel_size"), "--panel-size", positive=True),
                tolerance(_get(raw, "tolerance")), PanelSpec.parse(raw, DEFAULTS["thickness"]),
                layout, topo, levels(raw),
                choice(_get(raw, "method"), "method"), whole(raw.get("max_iter"), "--max-iter", 1),
                Share.parse(dev, "--max-deviation") if dev is not None else None, bool(raw.get("force")),
                _crease(raw), _split_share(raw))
        if p.method == "shapeup":
            raise InputError("--method must be one of fast, dr, got 'shapeup'")
        if s.several and (topo is not None or not LAYOUTS[p.layout].shell):
            raise InputError(f"--face {raw.get('face')}: several faces are laid out as one shell grid; "
                             f"--topology and --layout {p.layout} work on one face")
        check_outdir(p.outdir, inputs=[s.path, topo])
        return p
