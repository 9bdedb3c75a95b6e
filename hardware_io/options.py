"""Command-line helpers shared by ``ip3d rig`` and ``ip3d bridge``.

Every option value either works or is refused with an :class:`OptionError` naming the
option; both commands turn that into exit status 2 before they open anything.
"""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path

__all__ = ["OptionError", "option_name", "parse_settings", "parse_window", "require_number", "require_port",
           "fmu_interface", "config_default", "add_config_option", "config_from_args"]


class OptionError(ValueError):
    """An option (or a config field) the command cannot use; the message names it."""


def option_name(field: str) -> str:
    """The command-line option of a config field: ``v_max`` -> ``--v-max``."""
    return "--" + field.replace("_", "-")


def config_default(config_class, name: str):
    """The default of field ``name`` of a config dataclass (its ``default_factory`` called).

    The one source of an option's default: :func:`add_config_option` gives it to argparse,
    so the command line and a config made in code start from the same value.
    """
    for item in dataclasses.fields(config_class):
        if item.name == name:
            if item.default is not dataclasses.MISSING:
                return item.default
            if item.default_factory is not dataclasses.MISSING:
                return item.default_factory()
            raise TypeError(f"{config_class.__name__}.{name} has no default (a required option)")
    raise TypeError(f"{config_class.__name__} has no field {name!r}")


def add_config_option(parser, config_class, name: str, *flags: str, **kwargs):
    """The option of the config field ``name``, its default the field's (:func:`config_default`).

    ``flags`` default to ``--name`` (:func:`option_name`); give them for another spelling
    (``"--no-serial", action="store_false"`` for ``serial``). ``kwargs`` as for
    ``add_argument``, without ``default``.
    """
    if "default" in kwargs:
        raise TypeError(f"{option_name(name)}: the default of a config option is its field's "
                        f"({config_class.__name__}.{name})")
    return parser.add_argument(*(flags or (option_name(name),)), dest=name,
                               default=config_default(config_class, name), **kwargs)


def config_from_args(config_class, args, **converted):
    """A ``config_class`` from parsed options: every field that has an option of its name
    (its ``dest``) takes the parsed value; ``converted`` gives the fields whose options the
    command parses itself (``--set``, windows, lists)."""
    values = {item.name: getattr(args, item.name) for item in dataclasses.fields(config_class)
              if hasattr(args, item.name)}
    return config_class(**{**values, **converted})


def require_number(field: str, value, low: float | None = None, high: float | None = None,
                   low_open: bool = False, integer: bool = False):
    """``value`` if it is a finite number within the bounds, else OptionError naming the option.

    Parameters
    ----------
    field : str
        The config field (``--field-name`` in the message).
    low, high : float, optional
        Inclusive bounds; ``low_open`` makes the lower one exclusive (positive: ``low=0,
        low_open=True``).
    integer : bool
        The value must be an integer.
    """
    ok = (not isinstance(value, bool) and isinstance(value, int if integer else (int, float))
          and math.isfinite(value))
    if ok and low is not None:
        ok = value > low if low_open else value >= low
    if ok and high is not None:
        ok = value <= high
    if not ok:
        positive = low == 0 and low_open
        if low is not None and high is not None:
            bounds = f"positive and at most {high:g}" if positive else f"{low:g}..{high:g}"
        elif low is not None:
            bounds = "positive" if positive else (f"above {low:g}" if low_open else f"at least {low:g}")
        else:
            bounds = "finite"
        kind = "an integer" if integer else "a finite number"
        raise OptionError(f"{option_name(field)} must be {bounds} ({kind}), got {value!r}")
    return value


def parse_realtime_priority(text: str):
    """``--realtime-priority``'s argument: ``auto`` or an integer (checked by the config)."""
    import argparse

    if text == "auto":
        return text
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected auto or an integer 0..99, got {text!r}") from None


def require_realtime_priority(field: str, value):
    """``value`` if it is ``"auto"`` or an integer 0..99 (a SCHED_FIFO priority, 0: the
    normal class), else OptionError naming the option."""
    if value == "auto":
        return value
    return require_number(field, value, 0, 99, integer=True)


def require_port(field: str, value) -> int:
    """A UDP port: 1..65535, or 0 for one the system chooses."""
    return require_number(field, value, 0, 65535, integer=True)


def parse_settings(items: list[str]) -> dict[str, float]:
    """``["NAME=VALUE", ...]`` (``--set`` options) as a dict; OptionError names a bad item
    (no name, not a number, or not finite: a NaN parameter would reach the model)."""
    settings = {}
    for item in items:
        name, _, value = item.partition("=")
        try:
            number = float(value)
        except ValueError:
            raise OptionError(f"--set {item!r}: expected NAME=NUMBER") from None
        if not name.strip():
            raise OptionError(f"--set {item!r}: expected NAME=NUMBER")
        if not math.isfinite(number):
            raise OptionError(f"--set {item!r}: the value must be finite")
        settings[name.strip()] = number
    return settings


def parse_window(text: str, option: str) -> tuple[float, float]:
    """``START,DURATION`` [s] (both finite, START >= 0, DURATION > 0); OptionError otherwise."""
    try:
        start, duration = (float(v) for v in text.split(","))
    except ValueError:
        raise OptionError(f"{option} must be START,DURATION in seconds, got {text!r}") from None
    if not (math.isfinite(start) and math.isfinite(duration) and start >= 0 and duration > 0):
        raise OptionError(f"{option} {text!r}: START must be >= 0 and DURATION > 0 (finite, in seconds)")
    return start, duration


def fmu_interface(path, option: str, inputs=(), outputs=(), variables=(), what: str = "FMU"):
    """The model description of the FMU an option names, checked for the interface needed.

    Parameters
    ----------
    path : path
        The ``.fmu`` file.
    option : str
        The option that named it (for the message), e.g. ``--fmu``.
    inputs, outputs, variables : iterable of str
        Names the FMU must have as inputs, outputs and as variables of any causality.
    what : str
        What the FMU is for, e.g. "controller FMU" (for the message).

    Raises
    ------
    OptionError
        Missing, not a file, not an FMU, no Co-Simulation interface, or names missing.
    """
    path = Path(path)
    if not path.exists():
        raise OptionError(f"{option} {path}: no such file")
    if not path.is_file():
        raise OptionError(f"{option} {path}: not a file (a {what} .fmu is expected)")
    try:
        from fmpy import read_model_description

        description = read_model_description(str(path))
    except Exception as error:  # BadZipFile, a missing or broken modelDescription.xml, ...
        raise OptionError(f"{option} {path}: not an FMU ({type(error).__name__}: {error})") from None
    if description.coSimulation is None:
        raise OptionError(f"{option} {path}: the FMU has no Co-Simulation interface")
    by_causality = {"input": set(), "output": set()}
    names = set()
    for variable in description.modelVariables:
        names.add(variable.name)
        by_causality.setdefault(variable.causality, set()).add(variable.name)
    missing = ([f"input {n}" for n in inputs if n not in by_causality["input"]]
               + [f"output {n}" for n in outputs if n not in by_causality["output"]]
               + [f"variable {n}" for n in variables if n not in names])
    if missing:
        raise OptionError(f"{option} {path}: not a {what}: it has no {', '.join(missing)}")
    return description
