"""Length units: names, conversion factors, and lengths typed by users (``"24mm"``, ``"1.5 m"``).

pqcad keeps the length unit of the input file end to end: a surface read from a file in
metres is handled in metres and every output is written in metres. Lengths given by a user
may carry their own unit and are converted to the model unit with :func:`parse_length`.
"""
from __future__ import annotations

import re

from pqcad.errors import InputError

#: metres per unit, keyed by pqcad's canonical short names
METRES_PER_UNIT = {
    "um": 1e-6,
    "mm": 1e-3,
    "cm": 1e-2,
    "dm": 1e-1,
    "m": 1.0,
    "km": 1e3,
    "in": 0.0254,
    "ft": 0.3048,
    "yd": 0.9144,
    "mi": 1609.344,
    "mil": 2.54e-5,
    "uin": 2.54e-8,
}

_ALIASES = {
    "micron": "um", "micrometre": "um", "micrometer": "um", "µm": "um",
    "millimetre": "mm", "millimeter": "mm", "millimetres": "mm", "millimeters": "mm",
    "centimetre": "cm", "centimeter": "cm", "decimetre": "dm", "decimeter": "dm",
    "metre": "m", "meter": "m", "metres": "m", "meters": "m",
    "kilometre": "km", "kilometer": "km",
    "inch": "in", "inches": "in", '"': "in",
    "foot": "ft", "feet": "ft", "'": "ft",
    "yard": "yd", "mile": "mi", "miles": "mi",
    "microinch": "uin",
}

#: pqcad unit -> value of OpenCascade's ``xstep.cascade.unit`` / ``write.step.unit`` statics
OCCT_UNIT_CODE = {
    "mm": "MM", "cm": "CM", "m": "M", "km": "KM", "in": "INCH", "ft": "FT", "mi": "MI",
    "mil": "MIL", "um": "UM", "uin": "UIN",
}

#: IGES global-section unit flag (IGES 5.3, parameter 14) -> pqcad unit
IGES_UNIT_FLAG = {1: "in", 2: "mm", 4: "ft", 5: "mi", 6: "m", 7: "km", 8: "mil", 9: "um",
                  10: "cm", 11: "uin"}


def canonical_unit(name: str) -> str:
    """Return pqcad's short name for a unit name (``"METRE"`` -> ``"m"``).

    Raises
    ------
    InputError
        If the name is not a known length unit.
    """
    key = str(name).strip().lower().replace(".", "")
    key = _ALIASES.get(key, key)
    if key not in METRES_PER_UNIT:
        raise InputError(f"unknown length unit {name!r} (known: {', '.join(METRES_PER_UNIT)})")
    return key


def scale(from_unit: str, to_unit: str) -> float:
    """Factor that converts a length in ``from_unit`` to ``to_unit``."""
    return METRES_PER_UNIT[canonical_unit(from_unit)] / METRES_PER_UNIT[canonical_unit(to_unit)]


_LENGTH_RE = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*([^\d\s]*)\s*$")


def parse_length(text, unit: str, what: str = "length") -> float:
    """Convert a user-typed length to the model unit.

    Parameters
    ----------
    text : str or float
        ``"24mm"``, ``"1.5 m"``, ``"2ft"`` or a bare number (taken in ``unit``).
    unit : str
        The model unit the result is expressed in.
    what : str
        Name of the parameter, used in error messages.

    Returns
    -------
    float
        The length in ``unit``.

    Examples
    --------
    >>> parse_length("24mm", "m")
    0.024
    """
    if isinstance(text, (int, float)):
        return float(text)
    m = _LENGTH_RE.match(str(text))
    if not m:
        raise InputError(f"{what}: cannot read {text!r} as a length (examples: 24mm, 1.5m, 0.3)")
    value = float(m.group(1))
    if m.group(2):
        try:
            return value * scale(m.group(2), unit)
        except InputError:
            raise InputError(f"{what}: unknown unit {m.group(2)!r} in {text!r}") from None
    return value


def parse_tolerance(text, unit: str, what: str = "tolerance") -> tuple[str, float]:
    """Read a planarity tolerance: ``"1%"`` (relative) or a length (absolute).

    Returns
    -------
    (kind, value) : tuple
        ``("relative", 0.01)`` for ``"1%"``, ``("absolute", 0.002)`` for ``"2mm"`` in metres.
    """
    s = str(text).strip()
    if s.endswith("%"):
        try:
            return "relative", float(s[:-1]) / 100.0
        except ValueError:
            raise InputError(f"{what}: cannot read {text!r} as a percentage") from None
    return "absolute", parse_length(s, unit, what)
