"""The default of every option a user may leave out, written once: the command line's
parsers (:mod:`pqcad.cli`, their ``--help``) and the checked parameters
(:mod:`pqcad.pipeline.params`, the Python entry) read them here. No imports: the command
line reads this before anything heavy loads.
"""
from __future__ import annotations

#: option name (as in ``PanelizeParams.parse``'s keywords) -> its default, as a user types it
DEFAULTS = {
    "outdir": "pqcad-out",  # panelize's output folder
    "study_outdir": "study",  # a study's folder
    "panel_size": "1.5m",
    "tolerance": "1%",
    "thickness": "24mm",  # panelize's panel thickness (pqcad panels asks for it)
    "levels": 2,
    "layout": "auto",
    "method": "fast",
    "split_quads": "10%",
    "side": "out",
    "edges": "square",
    "gap": "0",
    "density": 2500.0,  # kg/m^3, glass
    "crease": 5.0,  # degrees
    "naked": "fixed",
    "seed_grid": 5,
    "grow": 0,
    "grow_dir": "max",
    "grow_alpha": 0.0,
}


def default_text(key: str) -> str:
    """The default of ``key`` as ``--help`` shows it (``%`` doubled for argparse)."""
    return f"{DEFAULTS[key]:g}" if isinstance(DEFAULTS[key], float) else str(DEFAULTS[key]).replace("%", "%%")
