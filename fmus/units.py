"""Modelica unit strings (``"m/(s2.V)"``) as exponents of the SI base units.

Used to write the FMI ``UnitDefinitions``: each unit becomes a ``BaseUnit`` with the
exponents of kg, m, s, A, K, mol, cd and rad and a factor.
"""
from __future__ import annotations

import math
import re

__all__ = ["UnitError", "base_units", "BASE"]

BASE = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


class UnitError(ValueError):
    """A unit string that is not valid Modelica unit syntax or names an unknown unit."""


def _u(factor=1.0, **exponents):
    return factor, {k: v for k, v in exponents.items() if v}


_SYMBOLS = {
    "1": _u(), "m": _u(m=1), "s": _u(s=1), "g": _u(1e-3, kg=1), "A": _u(A=1), "K": _u(K=1),
    "mol": _u(mol=1), "cd": _u(cd=1), "rad": _u(rad=1), "sr": _u(),
    "V": _u(kg=1, m=2, s=-3, A=-1), "N": _u(kg=1, m=1, s=-2), "W": _u(kg=1, m=2, s=-3),
    "J": _u(kg=1, m=2, s=-2), "Hz": _u(s=-1), "Pa": _u(kg=1, m=-1, s=-2), "Ohm": _u(kg=1, m=2, s=-3, A=-2),
    "C": _u(s=1, A=1), "deg": _u(math.pi / 180, rad=1), "min": _u(60.0, s=1), "h": _u(3600.0, s=1),
    # the other SI derived units the Modelica Standard Library uses
    "F": _u(kg=-1, m=-2, s=4, A=2), "H": _u(kg=1, m=2, s=-2, A=-2), "S": _u(kg=-1, m=-2, s=3, A=2),
    "Wb": _u(kg=1, m=2, s=-2, A=-1), "T": _u(kg=1, s=-2, A=-1), "lm": _u(cd=1), "lx": _u(cd=1, m=-2),
    "Bq": _u(s=-1), "Gy": _u(m=2, s=-2), "Sv": _u(m=2, s=-2), "kat": _u(mol=1, s=-1),
    "bar": _u(1e5, kg=1, m=-1, s=-2), "l": _u(1e-3, m=3), "rev": _u(2 * math.pi, rad=1),
    "d": _u(86400.0, s=1), "var": _u(kg=1, m=2, s=-3), "VA": _u(kg=1, m=2, s=-3),
}
_PREFIXES = {"k": 1e3, "M": 1e6, "c": 1e-2, "m": 1e-3, "u": 1e-6, "n": 1e-9, "d": 1e-1}

_FACTOR = re.compile(r"([A-Za-z]+|1)(-?\d+)?$")


def _factor(text: str):
    match = _FACTOR.match(text)
    if not match:
        raise UnitError(f"cannot read unit factor {text!r}")
    symbol, exponent = match.group(1), int(match.group(2) or 1)
    if symbol in _SYMBOLS:
        scale, dims = _SYMBOLS[symbol]
    elif symbol[0] in _PREFIXES and symbol[1:] in _SYMBOLS:
        scale, dims = _SYMBOLS[symbol[1:]]
        scale *= _PREFIXES[symbol[0]]
    else:
        raise UnitError(f"unknown unit {symbol!r}")
    return scale ** exponent, {k: v * exponent for k, v in dims.items()}


def _split_top(text: str, separator: str):
    parts, depth, current = [], 0, ""
    for char in text:
        depth += char == "("
        depth -= char == ")"
        if char == separator and depth == 0:
            parts.append(current)
            current = ""
        else:
            current += char
    parts.append(current)
    return parts


def _parse(text: str):
    text = text.strip()
    if not text:
        raise UnitError("empty unit")
    numerator, *denominators = _split_top(text, "/")
    if len(denominators) > 1:
        raise UnitError(f"more than one '/' in unit {text!r}")
    scale, dims = _product(numerator)
    for denominator in denominators:
        s2, d2 = _product(denominator)
        scale /= s2
        for k, v in d2.items():
            dims[k] = dims.get(k, 0) - v
    return scale, {k: v for k, v in dims.items() if v}


def _product(text: str):
    text = text.strip()
    if text.startswith("(") and text.endswith(")") and _split_top(text[1:-1], ")") == [text[1:-1]]:
        return _parse(text[1:-1])
    scale, dims = 1.0, {}
    for part in _split_top(text, "."):
        part = part.strip()
        s, d = _parse(part[1:-1]) if part.startswith("(") else _factor(part)
        scale *= s
        for k, v in d.items():
            dims[k] = dims.get(k, 0) + v
    return scale, dims


def base_units(unit: str) -> tuple[float, dict[str, int]]:
    """Factor and SI base exponents of a Modelica unit string.

    Examples
    --------
    >>> base_units("m/(s2.V)")
    (1.0, {'kg': -1, 'm': -1, 's': 1, 'A': 1})
    >>> base_units("rad/s")
    (1.0, {'s': -1, 'rad': 1})
    """
    scale, dims = _parse(unit)
    return scale, {k: dims[k] for k in BASE if dims.get(k)}
