"""Physical quantities written with units, e.g. ``13.1mm``, ``140kPa``, ``40nm``.

Everything inside clogkit is SI (metres, newtons, pascals, seconds, kg/m³); these helpers
turn what a user types on the command line, or what an instrument writes in a units row,
into SI numbers, and fail with one clear message otherwise.
"""

from __future__ import annotations

import re

from clogkit.errors import ParameterError

#: SI prefixes accepted in front of a base unit. Both ``u`` and ``µ``/``μ`` mean micro.
PREFIXES = {
    "": 1.0,
    "G": 1e9,
    "M": 1e6,
    "k": 1e3,
    "c": 1e-2,
    "m": 1e-3,
    "u": 1e-6,
    "µ": 1e-6,
    "μ": 1e-6,
    "n": 1e-9,
    "p": 1e-12,
}

#: Base units per quantity, as factors to SI.
BASE_UNITS = {
    "length": {"m": 1.0},
    "force": {"N": 1.0, "gf": 9.80665e-3},
    "pressure": {"Pa": 1.0, "bar": 1e5},
    "time": {"s": 1.0, "min": 60.0, "h": 3600.0},
    "torque": {"N.m": 1.0, "Nm": 1.0, "N·m": 1.0, "g.cm": 9.80665e-5, "g·cm": 9.80665e-5},
    "density": {
        "kg/m3": 1.0,
        "kg/m^3": 1.0,
        "kg/m³": 1.0,
        "g/cm3": 1e3,
        "g/cm^3": 1e3,
        "g/cm³": 1e3,
        "g/mL": 1e3,
        "g/ml": 1e3,
    },
    "acceleration": {"m/s2": 1.0, "m/s^2": 1.0, "m/s²": 1.0},
}

_NUMBER = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(.*?)\s*$")


def unit_factor(unit: str, quantity: str) -> float:
    """Factor that converts a value in ``unit`` to SI for the given quantity.

    Parameters
    ----------
    unit : str
        A unit such as ``"mm"``, ``"µN.m"``, ``"kPa"``, ``"min"``. Whitespace is ignored.
    quantity : {"length", "force", "pressure", "time", "torque", "density", "acceleration"}
        What the unit measures; decides which base units are allowed.

    Returns
    -------
    float
        Multiply a value in ``unit`` by this to get SI.

    Raises
    ------
    ParameterError
        If the unit is not a known unit of that quantity.

    Examples
    --------
    >>> unit_factor("mm", "length")
    0.001
    >>> unit_factor("µN.m", "torque")
    1e-06
    """
    if quantity not in BASE_UNITS:
        raise ValueError(f"unknown quantity {quantity!r}")
    cleaned = unit.strip().replace(" ", "")
    bases = BASE_UNITS[quantity]
    if cleaned in bases:
        return bases[cleaned]
    # Longest prefix first is unnecessary (all prefixes are one character), but a base unit
    # may itself start with a prefix letter ("min", "m"), so try the whole string first.
    if cleaned and cleaned[0] in PREFIXES and cleaned[1:] in bases:
        return PREFIXES[cleaned[0]] * bases[cleaned[1:]]
    known = ", ".join(sorted(bases))
    raise ParameterError(f"unknown {quantity} unit {unit!r} (known base units: {known})")


def parse_quantity(text: str | float, quantity: str, *, default_unit: str | None = None) -> float:
    """Parse ``"13.1mm"`` (or a bare number with ``default_unit``) into an SI float.

    Parameters
    ----------
    text : str or float
        The value with its unit, e.g. ``"13.1mm"``, ``"140 kPa"``, ``"1e3kg/m3"``.
    quantity : str
        See :func:`unit_factor`.
    default_unit : str, optional
        Unit assumed when ``text`` is a bare number. Without it a bare number is an error,
        because a silent unit guess is how a factor of 1000 gets into a thesis.

    Returns
    -------
    float
        The value in SI units.

    Examples
    --------
    >>> parse_quantity("13.1mm", "length")
    0.0131
    >>> parse_quantity("140kPa", "pressure")
    140000.0
    """
    if isinstance(text, (int, float)):
        if default_unit is None:
            raise ParameterError(f"{text!r} has no unit; write it with one, e.g. '{text}m'")
        return float(text) * unit_factor(default_unit, quantity)
    match = _NUMBER.match(str(text))
    if not match:
        raise ParameterError(f"cannot read {text!r} as a {quantity} (expected e.g. '13.1mm')")
    value, unit = float(match.group(1)), match.group(2)
    if not unit:
        if default_unit is None:
            raise ParameterError(f"{text!r} has no unit; write it with one, e.g. '{text}m'")
        unit = default_unit
    return value * unit_factor(unit, quantity)
