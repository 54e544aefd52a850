"""Length units: names, conversion factors, and lengths typed by users (``"24mm"``, ``"1.5 m"``).

pqcad keeps the length unit of the input file end to end: a surface read from a file in
metres is handled in metres and every output is written in metres. Lengths given by a user
may carry their own unit and are converted to the model unit with :func:`parse_length`.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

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
    value, u = _read_length(text, what)
    return value if u is None else value * scale(u, unit)


def _read_length(text, what: str) -> tuple:
    """``(value, canonical unit or None)`` of a typed length (a number has no unit)."""
    if isinstance(text, (int, float)) and not isinstance(text, bool):
        return float(text), None
    m = _LENGTH_RE.match(str(text))
    if not m:
        raise InputError(f"{what}: cannot read {text!r} as a length (examples: 24mm, 1.5m, 0.3)")
    if not m.group(2):
        return float(m.group(1)), None
    try:
        return float(m.group(1)), canonical_unit(m.group(2))
    except InputError:
        raise InputError(f"{what}: unknown unit {m.group(2)!r} in {text!r}") from None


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


@dataclass(frozen=True)
class Length:
    """A length as a user typed it, read once: ``value`` in ``unit`` (None: the model unit).

    ``Length.parse("24mm")`` is ``Length(24.0, "mm", "24mm")``; :meth:`to` gives it in the
    model unit once the surface (and so its unit) is known, and refuses a length that is not
    finite there, a positive length that is zero there, or one beyond ``max_m`` metres.
    ``what`` (the flag) and ``max_m`` do not take part in comparisons.
    """

    value: float
    unit: str | None
    text: str
    what: str = field(default="length", compare=False)
    max_m: float | None = field(default=None, compare=False)

    @classmethod
    def parse(cls, text, what: str = "length", positive: bool = False, max_m: float | None = None) -> "Length":
        """Read ``text`` (``"24mm"``, ``1.5``); refuse a value that is not finite, an unknown
        unit, a negative value and, when ``positive``, zero. With ``max_m``: refuse a length
        beyond ``max_m`` metres (a bare number: one beyond it in every unit, here; the rest
        when :meth:`to` knows the model unit)."""
        value, unit = _read_length(text, what)
        if not math.isfinite(value):
            raise InputError(f"{what} must be a finite length, got {text!r}")
        if value < 0 or (positive and value == 0):
            need = "positive" if positive else "zero or more"
            raise InputError(f"{what} must be {need}, got {text!r}")
        least = value * (METRES_PER_UNIT[unit] if unit else min(METRES_PER_UNIT.values()))
        if max_m is not None and not least <= max_m:
            raise InputError(f"{what} {str(text).strip()} is larger than {max_m:g} m"
                             + ("" if unit else " in any unit") + ": check the value and its unit")
        return cls(value, unit, str(text), what, max_m)

    def to(self, unit: str) -> float:
        """The length in ``unit`` (a bare number is taken in ``unit`` already)."""
        v = self.value if self.unit is None else self.value * scale(self.unit, unit)
        if not math.isfinite(v) or (v == 0 and self.value > 0):
            raise InputError(f"{self.what} {self.text.strip()} is {v:g} {unit} in the model unit: "
                             f"not a usable length")
        if self.max_m is not None and not v * METRES_PER_UNIT[canonical_unit(unit)] <= self.max_m:
            raise InputError(f"{self.what} {self.text.strip()} is {v:g} {unit}, larger than {self.max_m:g} m: "
                             f"check the value and its unit")
        return v


@dataclass(frozen=True)
class Share:
    """A length or a percentage of a reference length (``"2.5%"`` of the panel size, ``"2cm"``)."""

    length: Length | None
    percent: float | None
    text: str

    @classmethod
    def parse(cls, text, what: str) -> "Share":
        """Read ``text``: a positive percentage or a positive length."""
        t = str(text).strip()
        if t.endswith("%"):
            try:
                pct = float(t[:-1])
            except ValueError:
                raise InputError(f"{what}: cannot read {text!r} as a percentage") from None
            if not (math.isfinite(pct) and pct > 0):
                raise InputError(f"{what} must be positive, got {text!r}")
            return cls(None, pct, t)
        return cls(Length.parse(text, what, positive=True), None, t)

    def to(self, unit: str, reference: float) -> float:
        """The value in ``unit``; a percentage is taken of ``reference`` (in ``unit``)."""
        return self.percent / 100.0 * float(reference) if self.length is None else self.length.to(unit)


#: ``--measure`` -> the kind of a :class:`Tolerance`
MEASURE_KIND = {"rp": "relative", "ap": "absolute", "diagonal": "diagonal"}


@dataclass(frozen=True)
class Tolerance:
    """A planarity target: relative (thesis rp, ``"1%"``), absolute (thesis ap, a length) or
    diagonal (relative distance of the diagonals, a share)."""

    kind: str  # "relative", "absolute" or "diagonal"
    share: Share

    @classmethod
    def parse(cls, text, what: str = "--tolerance", measure: str | None = None) -> "Tolerance":
        """Read ``"1%"`` or ``"2mm"``; ``measure`` ("rp", "ap", "diagonal") sets the kind.

        The tolerance and the measure must agree: a length with a unit is an absolute
        planarity (``ap``), a percentage a share (``rp``, ``diagonal``); anything else is
        refused. Only a bare number is read in the measure's own terms (a fraction for
        ``rp``/``diagonal``: ``0.01`` is 1 %; a length in the model unit for ``ap``).
        """
        share = Share.parse(text, what)
        kind = "relative" if share.length is None else "absolute"
        if measure:
            if measure not in MEASURE_KIND:
                raise InputError(f"--measure must be one of {', '.join(MEASURE_KIND)}, got {measure!r}")
            kind = MEASURE_KIND[measure]
            if kind == "absolute" and share.length is None:
                raise InputError(f"{what} {share.text} is a percentage but --measure ap is an absolute planarity "
                                 f"(a length): the tolerance and the measure disagree; give a length (2mm) "
                                 f"or --measure rp")
            if kind != "absolute" and share.length is not None and share.length.unit is not None:
                raise InputError(f"{what} {share.text} is a length but --measure {measure} is a relative planarity "
                                 f"(a share): the tolerance and the measure disagree; give a percentage (1%) "
                                 f"or --measure ap")
        return cls(kind, share)

    def value(self, unit: str) -> float:
        """The target in the measure :attr:`kind` (a fraction, or a length in ``unit``)."""
        if self.share.length is None:
            if self.kind == "absolute":
                raise InputError(f"--tolerance {self.share.text} is a percentage, not an absolute planarity")
            return self.share.percent / 100.0
        v = self.share.length
        if self.kind == "absolute":
            return v.to(unit)
        if v.unit is not None:
            raise InputError(f"--tolerance {self.share.text} is a length, not a {self.kind} planarity")
        return v.value
