"""The core of the layout registry: :class:`Layout`, :data:`LAYOUTS`, :func:`register`.

Read the registry through :mod:`pqcad.topology.layouts`, which registers the built-in
layouts and says how to add one. A layout's module imports this one and this one imports no
layout code, so that no module imports one that imports it back.
"""
from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Callable

from pqcad.errors import InputError
from pqcad.mesh import Mesh


@dataclass(frozen=True)
class Layout:
    """One crude-mesh layout: ``--layout NAME`` of ``pqcad topology`` and ``pqcad panelize``.

    Attributes
    ----------
    name : the ``--layout`` value
    help : one line for ``--help``
    build : ``build(surface, panel_size, levels, **options) -> Mesh``: the crude mesh, what
        :func:`pqcad.topology.auto.crude_mesh` returns. ``surface`` is a Surface; the options
        are ``umbilics`` (``"auto"``: find them if needed, a list of Umbilic, or None) and
        ``lines`` (step 1's evenly spaced curvature lines, or None); a builder ignores the
        ones it does not use. Its Mesh's ``info`` says what ran (``ran``, ``why``, and
        ``levels`` where it ran at fewer levels than asked); ``crude_mesh`` adds ``layout``,
        ``panel_size``, ``levels`` and ``crude_edge`` where the builder does not set them.
    choose : optional ``choose(surface, panel_size, levels, *, umbilics, alternates,
        tolerance) -> (crude, mesh)``: step 2 of ``pqcad topology`` and ``pqcad panelize``
        in ``build``'s place, choosing among candidates after subdivision (``mesh``: the kept
        crude mesh subdivided, reused by step 3; ``alternates``, if a list, receives the
        others as ``(crude, mesh)`` pairs, best first, for step 4 to try when the kept one
        misses the target ``tolerance``, a relative planarity or None)
    network : made of step 1's evenly spaced network of curvature lines: ``pqcad panelize``
        traces that network in step 1 (instead of the spine sketch) and hands its lines to
        ``build`` (``lines=``); other layouts get ``lines=None``
    shell : on several faces (``--face all``) the shell grid stands for it; ``pqcad
        panelize`` refuses the other layouts there
    bottom_up : a ``pqcad panelize`` method in a layout's place, not a layout: ``build``
        gives the start of the top-down result it is compared with, step 4 runs the
        bottom-up method instead of planarising it; ``pqcad topology`` refuses it
    """

    name: str
    help: str
    build: Callable
    choose: Callable | None = None
    network: bool = False
    shell: bool = False
    bottom_up: bool = False


#: every registered layout by name, in the order registered (the order ``--help`` lists them)
LAYOUTS: dict[str, Layout] = {}


def register(layout: Layout) -> Layout:
    """Add ``layout`` to :data:`LAYOUTS` (a name already there is refused); returns it."""
    if not isinstance(layout, Layout):
        raise TypeError(f"register takes a Layout, got {type(layout).__name__}")
    name = layout.name
    if not isinstance(name, str) or not name or name.startswith("-") or any(c.isspace() or c == "," for c in name):
        raise ValueError(f"a layout name is one word, not starting with '-', got {name!r}")
    if name in LAYOUTS:
        raise ValueError(f"layout {name!r} is registered already")
    if not callable(layout.build) or (layout.choose is not None and not callable(layout.choose)):
        raise TypeError(f"layout {name!r}: build (and choose, if given) must be callable")
    LAYOUTS[name] = layout
    return layout


def unregister(name: str) -> Layout:
    """Remove the layout ``name`` from :data:`LAYOUTS` (a test's toy layout); returns it."""
    return LAYOUTS.pop(name)


#: the module whose import registers the built-in layouts (it imports this one: loaded by
#: name, at the first lookup, so that this module imports no layout code)
BUILTINS = "pqcad.topology.layouts"
_LOADED: list = []


def _load_builtins() -> None:
    if not _LOADED:
        _LOADED.append(True)
        importlib.import_module(BUILTINS)


def layout_names(topology: bool = False) -> tuple[str, ...]:
    """The registered names; ``topology``: only those ``pqcad topology`` offers (no bottom-up method)."""
    _load_builtins()
    return tuple(n for n, lay in LAYOUTS.items() if not (topology and lay.bottom_up))


def _listed(names) -> str:
    """``a, b or c``."""
    names = list(names)
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " or " + names[-1]


def layout_named(name) -> Layout:
    """The registered layout ``name``; :class:`~pqcad.errors.InputError` (exit 2) naming the
    registered ones if there is none of that name."""
    _load_builtins()
    lay = LAYOUTS.get(name) if isinstance(name, str) else None
    if lay is None:
        raise InputError(f"unknown layout {name!r} ({_listed(LAYOUTS) if LAYOUTS else 'none registered'})")
    return lay


def crude_mesh(surface, panel_size: float, levels: int, layout: str = "auto", umbilics="auto",
               lines=None) -> Mesh:
    """Step 2: an automatic crude mesh for ``panel_size`` after ``levels`` subdivisions, built
    by the registered layout ``layout`` (:data:`LAYOUTS`).

    Parameters
    ----------
    layout : "auto" (curvature-aligned lattice, :func:`pqcad.topology.aligned_layout`,
        falling back to the grid where it cannot be made valid, saying why in ``info``),
        "grid" (iso-parametric, :func:`pqcad.topology.grid_layout`), "lpc" (crossings of
        traced curvature lines, :func:`pqcad.topology.lpc_layout`), "bottom-up" (its
        start, the grid) or any other registered name; an unknown one is an InputError
    umbilics : "auto", a list of :class:`pqcad.sketch.umbilics.Umbilic`, or None (lpc layout)
    lines : optional evenly spaced curvature lines (spacing = the crude edge) to reuse
    """
    from pqcad.cad import as_surface  # the kernel's door: loaded when a layout runs, not with the registry
    from pqcad.topology import crude_edge_length

    entry = layout_named(layout)
    s = as_surface(surface)
    info = {"layout": layout, "panel_size": panel_size, "levels": levels,
            "crude_edge": crude_edge_length(panel_size, levels)}
    crude = entry.build(s, panel_size, levels, umbilics=umbilics, lines=lines)
    return Mesh(crude.V, crude.F, crude.uv, {**info, **(crude.info or {})})


def job_crude(name: str, surface, panel_size: float, levels: int, *, umbilics=None, lines=None, alternates=None,
              tolerance=None):
    """Step 2 of ``pqcad topology`` and ``pqcad panelize`` on one face with the layout ``name``.

    The layout's ``choose`` where it has one (``auto``: the candidates compared after
    subdivision, :func:`pqcad.topology.auto.auto_topology`), else its crude mesh
    (:func:`pqcad.topology.auto.crude_mesh`).

    Parameters
    ----------
    umbilics : the face's umbilics when known (step 1), else None (found where needed)
    lines : step 1's evenly spaced curvature lines, handed to a ``network`` layout only
    alternates, tolerance : as :func:`pqcad.topology.auto.auto_topology` (``choose`` only)

    Returns
    -------
    crude : Mesh, mesh : Mesh or None (the crude mesh subdivided, when ``choose`` made it)
    """
    lay = layout_named(name)
    if lay.choose is not None:
        return lay.choose(surface, panel_size, levels, umbilics=umbilics, alternates=alternates, tolerance=tolerance)
    crude = crude_mesh(surface, panel_size, levels, layout=name, umbilics="auto" if umbilics is None else umbilics,
                            lines=lines if lay.network else None)
    return crude, None
