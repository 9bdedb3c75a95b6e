"""Sweep files: a base scenario, the controllers to compare and the parameters to vary.

A sweep file (``cosim/sweeps/*.toml``, format in ``docs/sweeps.md``) names a base
scenario, overrides some of its fields for every run (``[set]``), and lists studies
(``[[study]]``): grids of axes (``values = [...]`` or ``range = {start, stop, num}``),
random samples (uniform or normal, plain random or Latin hypercube, seeded), or both
crossed. Every run of every study is run with each controller. A field is a dotted path
into the scenario (``initial.psi_deg``, ``sensor.camera_latency_s``, ``setpoint.1.x_ref``,
``parameters.rig.l``, ``parameters.controller.K[1,1]``). :func:`expand` gives the runs as
plain data (a resolved scenario dict each), which is what travels to the workers.
"""
from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

from ip3d.cosim.files import read_toml

__all__ = ["SweepError", "Axis", "RandomAxis", "Study", "Sweep", "Run", "load_sweep", "expand", "set_field", "MAX_RUNS", "study_runs",
           "scenario_toml", "sweep_rig", "SWEEP_DIR"]

SWEEP_DIR = Path(__file__).parent  # the sweep files (*.toml) beside this module
METHODS = ("random", "latin")
MAX_RUNS = 100_000  # runs of one sweep file unless --max-runs says more [assumption]: a few days on 2 cores;
#                     a grid of 10^9 runs grew memory by 150 MB/s before it started any
DISTRIBUTIONS = {"uniform": ("low", "high"), "normal": ("mean", "std")}
# fields a sweep does not vary: the controllers set the system and the label
FIXED_FIELDS = {"system", "label"}
INDEXED_TABLES = {"setpoint", "disturbance"}  # arrays of tables: setpoint.<n>.<field>, n from 1


class SweepError(ValueError):
    """A malformed sweep file: the message names the file and the field."""


@dataclass
class Axis:
    """A grid axis: ``values`` given to every field of ``fields`` (one column, ``name``)."""

    name: str
    fields: list[str]
    values: list


@dataclass
class RandomAxis:
    """A sampled axis: ``distribution`` (``uniform``: low, high; ``normal``: mean, std)."""

    name: str
    fields: list[str]
    distribution: str
    a: float
    b: float

    def value(self, u: float) -> float:
        """The value at the quantile ``u`` in (0, 1) of the distribution."""
        if self.distribution == "uniform":
            return self.a + u * (self.b - self.a)
        from scipy.stats import norm

        return float(self.a + self.b * norm.ppf(u))


@dataclass
class Study:
    """A set of runs: the grid axes crossed with the random samples (if any)."""

    name: str
    grid: list[Axis] = field(default_factory=list)
    random: list[RandomAxis] = field(default_factory=list)
    samples: int = 0
    seed: int = 0
    method: str = "random"
    trajectories: list | bool = False  # point indices whose runs keep every signal, or all (True)

    @property
    def kind(self) -> str:
        """``grid``, ``random`` or ``grid x random`` (which plots fit it)."""
        return " x ".join(k for k, axes in (("grid", self.grid), ("random", self.random)) if axes) or "single"

    def describe(self) -> dict:
        """The study as JSON-able data (stored in the results' metadata for the plots)."""
        return {"name": self.name, "kind": self.kind, "grid": [{"name": a.name, "fields": a.fields, "values": a.values}
                                                               for a in self.grid],
                "random": [{"name": a.name, "fields": a.fields, "distribution": a.distribution, "parameters": [a.a, a.b]}
                           for a in self.random],
                "samples": self.samples, "seed": self.seed, "method": self.method}


@dataclass
class Sweep:
    """A parsed sweep file."""

    path: Path
    name: str
    text: str
    base: Path
    base_data: dict
    controllers: dict[str, str]  # label -> system (a name or an absolute .ssp path)
    fixed: dict = field(default_factory=dict)  # field path -> value, for every run
    studies: list[Study] = field(default_factory=list)
    runs_per_task: int = 0  # 0: chosen from the number of runs and workers


@dataclass
class Run:
    """One run of a sweep: a scenario (``data``, as read from TOML) with one controller."""

    study: str
    controller: str
    index: int  # of the point in its study (the same for every controller)
    values: dict  # axis name -> value
    fields: dict  # field path -> value it sets
    data: dict
    key: str = ""  # set by :func:`run_keys`: what the run simulates, hashed
    trajectory: bool = False  # keep every signal of the run (``trajectories`` of its study)

    def spec(self) -> dict:
        """The run as plain data for a worker."""
        return {"key": self.key, "study": self.study, "controller": self.controller, "index": self.index,
                "values": self.values, "data": self.data, "trajectory": self.trajectory}


TOP_FIELDS = {"name", "base", "controllers", "set", "study", "runs_per_task"}
STUDY_FIELDS = {"name", "grid", "random", "samples", "seed", "method", "trajectories"}


def _only(table: dict, allowed: set, where: str) -> None:
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise SweepError(f"{where}: unknown field(s) {', '.join(unknown)} (known: {', '.join(sorted(allowed))})")


def _finite(value, what: str, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SweepError(f"{where}: field '{what}' must be a number, got {value!r}")
    if not math.isfinite(value):
        raise SweepError(f"{where}: field '{what}' must be a finite number, got {value}")
    return float(value)


def _whole(table: dict, key: str, where: str, default: int, minimum: int) -> int:
    value = table.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise SweepError(f"{where}: field '{key}' must be a whole number >= {minimum}, got {value!r}")
    return value


def _name(table: dict, where: str, default: str) -> str:
    value = table.get("name", default)
    if not isinstance(value, str) or not value.strip() or "/" in value:
        raise SweepError(f"{where}: field 'name' must be a non-empty string without '/', got {value!r}")
    return value


def _fields(table: dict, where: str, base_data: dict) -> list[str]:
    """``field = "..."`` or ``fields = [...]``: dotted paths into the scenario, checked."""
    if ("field" in table) == ("fields" in table):
        raise SweepError(f"{where}: give either 'field' (a scenario field, e.g. \"initial.psi_deg\") or 'fields' "
                         "(a list of them, set to the same value)")
    fields = [table["field"]] if "field" in table else table["fields"]
    if not isinstance(fields, list) or not fields or not all(isinstance(f, str) and f for f in fields):
        raise SweepError(f"{where}: field '{'field' if 'field' in table else 'fields'}' must name scenario fields, "
                         f"got {fields!r}")
    for path in fields:
        set_field(copy.deepcopy(base_data), path, 0.0, f"{where}: field {path!r}")
    return fields


def _axis(table: dict, where: str, base_data: dict, max_runs: int = MAX_RUNS) -> Axis:
    if not isinstance(table, dict):
        raise SweepError(f"{where}: must be a table (field or fields, and values or range), got {table!r}")
    _only(table, {"name", "field", "fields", "values", "range"}, where)
    fields = _fields(table, where, base_data)
    name = _name(table, where, fields[0])
    if ("values" in table) == ("range" in table):
        raise SweepError(f"{where}: give either 'values' (a list) or 'range' ({{start, stop, num}})")
    if "values" in table:
        values = table["values"]
        if not isinstance(values, list) or not values:
            raise SweepError(f"{where}: field 'values' must be a non-empty list, got {values!r}")
        for value in values:
            if isinstance(value, (dict, list)):
                raise SweepError(f"{where}: field 'values': {value!r} is not a number, string or boolean")
            if isinstance(value, float) and not math.isfinite(value):
                raise SweepError(f"{where}: field 'values': {value} is not finite")
        if len({json.dumps(v) for v in values}) != len(values):
            raise SweepError(f"{where}: field 'values' lists a value twice (its runs would be the same)")
        return Axis(name, fields, list(values))
    spec = table["range"]
    at = f"{where} range"
    if not isinstance(spec, dict):
        raise SweepError(f"{where}: field 'range' must be a table {{start, stop, num}}, got {spec!r}")
    _only(spec, {"start", "stop", "num"}, at)
    for key in ("start", "stop", "num"):
        if key not in spec:
            raise SweepError(f"{at}: missing field '{key}'")
    start, stop = _finite(spec["start"], "start", at), _finite(spec["stop"], "stop", at)
    num = _whole(spec, "num", at, 0, 1)
    if num > max_runs:  # before its values are made
        raise SweepError(f"{at}: num = {num} runs exceed the limit of {max_runs} runs (--max-runs raises it)")
    if num > 1 and start == stop:
        raise SweepError(f"{at}: start equals stop with num = {num} (the runs would be the same)")
    values = [start] if num == 1 else [start + (stop - start) * k / (num - 1) for k in range(num)]
    return Axis(name, fields, values)


def _random_axis(table: dict, where: str, base_data: dict) -> RandomAxis:
    if not isinstance(table, dict):
        raise SweepError(f"{where}: must be a table (field or fields, distribution and its parameters), got {table!r}")
    distribution = table.get("distribution", "uniform")
    if distribution not in DISTRIBUTIONS:
        raise SweepError(f"{where}: field 'distribution' must be one of {', '.join(DISTRIBUTIONS)}, got {distribution!r}")
    first, second = DISTRIBUTIONS[distribution]
    _only(table, {"name", "field", "fields", "distribution", first, second}, where)
    fields = _fields(table, where, base_data)
    for key in (first, second):
        if key not in table:
            raise SweepError(f"{where}: missing field '{key}' (a {distribution} distribution needs {first} and {second})")
    a, b = _finite(table[first], first, where), _finite(table[second], second, where)
    if distribution == "uniform" and not b > a:
        raise SweepError(f"{where}: field 'high' must be > low ({a:g}), got {b:g}")
    if distribution == "normal" and not b > 0:
        raise SweepError(f"{where}: field 'std' must be > 0, got {b:g}")
    return RandomAxis(_name(table, where, fields[0]), fields, distribution, a, b)


def _study(table: dict, where: str, base_data: dict, max_runs: int = MAX_RUNS) -> Study:
    if not isinstance(table, dict):
        raise SweepError(f"{where}: must be a table, got {table!r}")
    _only(table, STUDY_FIELDS, where)
    name = _name(table, where, "")
    where = f"{where} {name!r}"
    study = Study(name)
    for key in ("grid", "random"):
        entries = table.get(key, [])
        if not isinstance(entries, list):
            raise SweepError(f"{where}: field '{key}' must be an array of tables ([[study.{key}]]), got {entries!r}")
        axes = [_axis(entry, f"{where} [[study.{key}]] #{k + 1}", base_data, max_runs) if key == "grid" else
                _random_axis(entry, f"{where} [[study.{key}]] #{k + 1}", base_data) for k, entry in enumerate(entries)]
        setattr(study, key, axes)
    study.trajectories = table.get("trajectories", False)
    chosen = study.trajectories
    if not (isinstance(chosen, bool) or isinstance(chosen, list) and all(
            isinstance(k, int) and not isinstance(k, bool) and k >= 0 for k in chosen)):
        raise SweepError(f"{where}: field 'trajectories' must be true (every run) or a list of run indices "
                         f"(whole numbers from 0), got {chosen!r}")
    names = [a.name for a in study.grid + study.random]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise SweepError(f"{where}: two axes named {twice[0]!r} (give them different 'name's)")
    paths = [f for a in study.grid + study.random for f in a.fields]
    twice = sorted({p for p in paths if paths.count(p) > 1})
    if twice:
        raise SweepError(f"{where}: field {twice[0]!r} is set by two axes")
    if study.random:
        study.samples = _whole(table, "samples", where, 0, 1)
        study.seed = _whole(table, "seed", where, 0, 0)
        study.method = table.get("method", "random")
        if study.method not in METHODS:
            raise SweepError(f"{where}: field 'method' must be \"random\" or \"latin\" (Latin hypercube), "
                             f"got {study.method!r}")
    else:
        for key in ("samples", "seed", "method"):
            if key in table:
                raise SweepError(f"{where}: field '{key}' needs [[study.random]] axes to sample")
    return study


def study_runs(study: Study) -> int:
    """The runs of a study for one controller: its grid's points times its samples."""
    return math.prod(len(axis.values) for axis in study.grid) * (study.samples if study.random else 1)


def load_sweep(path: Path, max_runs: int = MAX_RUNS) -> Sweep:
    """Read and check a sweep file and its base scenario's file (not yet against the FMUs).
    More than ``max_runs`` runs are refused before any is made (``--max-runs``)."""
    path = Path(path)
    where = str(path)
    text, data = read_toml(path, SweepError)
    _only(data, TOP_FIELDS, where)
    if not isinstance(data.get("base"), str) or not data["base"]:
        raise SweepError(f"{where}: field 'base' must name the base scenario file (e.g. \"../scenarios/lqr.toml\")")
    base = (path.parent / data["base"]).resolve()
    try:
        _, base_data = read_toml(base, SweepError)
    except SweepError as error:
        raise SweepError(f"{where}: field 'base': {error}") from None
    if not isinstance(base_data.get("system"), str):
        raise SweepError(f"{where}: field 'base': {base} has no 'system'")
    controllers = data.get("controllers", {base_data.get("label", base.stem): base_data["system"]})
    if not isinstance(controllers, dict) or not controllers:
        raise SweepError(f"{where}: field 'controllers' must be a table label = system (e.g. LQR = \"LQRLoop\")")
    for label, system in list(controllers.items()):
        if not isinstance(system, str) or not system or "/" in label:
            raise SweepError(f"{where} [controllers]: field {label!r} must name a system (\"LQRLoop\" or an .ssp file)"
                             f" and the label must not hold '/'")
        if system.endswith(".ssp"):  # relative to the sweep file
            controllers[label] = str((path.parent / system).resolve())
    sweep = Sweep(path=path, name=_name(data, where, path.stem), text=text, base=base, base_data=base_data,
                  controllers=dict(controllers), runs_per_task=_whole(data, "runs_per_task", where, 0, 0))
    fixed = data.get("set", {})
    if not isinstance(fixed, dict):
        raise SweepError(f"{where}: field 'set' must be a table of \"field\" = value, got {fixed!r}")
    sweep.base_data = copy.deepcopy(base_data)
    for key, value in _flatten(fixed):
        set_field(sweep.base_data, key, value, f"{where} [set]: field {key!r}")
        sweep.fixed[key] = value
    studies = data.get("study", [{"name": "base"}])
    if not isinstance(studies, list) or not studies:
        raise SweepError(f"{where}: field 'study' must be an array of tables ([[study]])")
    sweep.studies = [_study(entry, f"{where} [[study]] #{k + 1}", sweep.base_data, max_runs)
                     for k, entry in enumerate(studies)]
    counts = [study_runs(study) for study in sweep.studies]
    total = sum(counts) * len(sweep.controllers)
    if total > max_runs:
        raise SweepError(f"{where}: {total} runs ({' + '.join(map(str, counts))} per controller, "
                         f"{len(sweep.controllers)} controllers) exceed the limit of {max_runs} runs (--max-runs "
                         "raises it)")
    for study in sweep.studies:
        if any("rig" in axis.fields for axis in [*study.grid, *study.random]):
            raise SweepError(f"{where} [[study]] {study.name!r}: field 'rig' is one for the whole sweep: set it in "
                             "[set] or in the base scenario (two rigs: two sweeps)")
    names = [s.name for s in sweep.studies]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise SweepError(f"{where}: two studies named {twice[0]!r}")
    return sweep


def _flatten(table: dict, prefix: str = ""):
    """``[set]`` entries as (dotted path, value): ``"initial.psi_deg" = 1`` or ``[set.initial] psi_deg = 1``."""
    for key, value in table.items():
        path = f"{prefix}{key}"
        in_parameters = path.split(".")[0] == "parameters"
        if isinstance(value, dict) and not (in_parameters and path.count(".") >= 2):
            yield from _flatten(value, f"{path}.")
        else:
            yield path, value


def set_field(data: dict, path: str, value, where: str) -> None:
    """Set the scenario field ``path`` of ``data`` (a scenario as read from TOML) to ``value``.

    ``parameters.<component>.<name>`` (the name may hold dots and brackets), ``setpoint.<n>.<field>``
    and ``disturbance.<n>.<field>`` (n from 1, an existing entry), ``<table>.<field>`` and
    ``<field>``. Whether the field and value are valid is the scenario parser's to say.
    """
    parts = path.split(".")
    if parts[0] in FIXED_FIELDS:
        raise SweepError(f"{where}: '{parts[0]}' is set by [controllers], not by a sweep")
    if parts[0] == "parameters":
        if len(parts) < 3:
            raise SweepError(f"{where}: a parameter is parameters.<component>.<name> (e.g. parameters.rig.l)")
        component = data.setdefault("parameters", {}).setdefault(parts[1], {})
        if not isinstance(component, dict):
            raise SweepError(f"{where}: the base scenario's [parameters.{parts[1]}] is not a table")
        component[".".join(parts[2:])] = value
        return
    if parts[0] in INDEXED_TABLES and len(parts) != 1:
        entries = data.get(parts[0], [])
        if len(parts) != 3 or not parts[1].isdigit() or not 1 <= int(parts[1]) <= len(entries):
            raise SweepError(f"{where}: {parts[0]} fields are {parts[0]}.<n>.<field> with n from 1 to the "
                             f"{len(entries)} [[{parts[0]}]] of the base scenario")
        entries[int(parts[1]) - 1][parts[2]] = value
        return
    if len(parts) == 1:
        data[parts[0]] = value
        return
    if len(parts) != 2:
        raise SweepError(f"{where}: not a scenario field (<field>, <table>.<field>, setpoint.<n>.<field> or "
                         "parameters.<component>.<name>)")
    table = data.setdefault(parts[0], {})
    if not isinstance(table, dict):
        raise SweepError(f"{where}: the base scenario's {parts[0]!r} is not a table")
    table[parts[1]] = value


def _points(study: Study) -> list[dict]:
    """The study's points: axis name -> value, the grid crossed with the samples."""
    grid = [dict(zip([a.name for a in study.grid], combination))
            for combination in itertools.product(*[a.values for a in study.grid])]
    if not study.random:
        return grid
    if study.method == "latin":
        from scipy.stats import qmc

        quantiles = qmc.LatinHypercube(d=len(study.random), seed=study.seed).random(study.samples)
    else:
        import numpy as np

        quantiles = np.random.default_rng(study.seed).random((study.samples, len(study.random)))
    quantiles = quantiles.clip(1e-12, 1 - 1e-12)  # a normal's quantile 0 would be -inf
    samples = [{a.name: a.value(float(u)) for a, u in zip(study.random, row)} for row in quantiles]
    return [{**g, **s} for g in grid for s in samples]


def expand(sweep: Sweep) -> list[Run]:
    """Every run of the sweep: each study's points with each controller."""
    runs = []
    for study in sweep.studies:
        axes = {a.name: a.fields for a in study.grid + study.random}
        points = _points(study)
        chosen = study.trajectories
        if isinstance(chosen, list) and any(k >= len(points) for k in chosen):
            raise SweepError(f"{sweep.path} [[study]] {study.name!r}: field 'trajectories': run "
                             f"{max(chosen)} does not exist (the study has runs 0 to {len(points) - 1})")
        for index, point in enumerate(points):
            fields = {path: value for name, value in point.items() for path in axes[name]}
            for label, system in sweep.controllers.items():
                data = copy.deepcopy(sweep.base_data)
                data["label"], data["system"] = label, system
                for path, value in fields.items():
                    set_field(data, path, value, f"{sweep.path} [[study]] {study.name!r}: field {path!r}")
                runs.append(Run(study.name, label, index, dict(point), fields, data,
                                trajectory=chosen is True or isinstance(chosen, list) and index in chosen))
    return runs


def sweep_rig(sweep: Sweep) -> str | None:
    """The catalog rig every run of the sweep uses in place of its systems' (``rig`` of the
    base scenario or of ``[set]``), or None."""
    return sweep.base_data.get("rig")


def run_keys(runs: list[Run], guids: dict[str, dict]) -> None:
    """Set each run's ``key``: a hash of what it simulates (its scenario and the FMUs' GUIDs) and
    whether its trajectory is kept."""
    for run in runs:
        identity = {"study": run.study, "controller": run.controller, "data": run.data,
                    "guids": guids[run.controller], "trajectory": run.trajectory}
        run.key = hashlib.sha256(json.dumps(identity, sort_keys=True).encode()).hexdigest()[:20]


def _toml_key(key: str) -> str:
    return key if key.replace("_", "").replace("-", "").isalnum() else json.dumps(key)


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"no TOML form for {value!r}")


def scenario_toml(data: dict) -> str:
    """A scenario (as read from TOML) written back as TOML text (floats exact)."""
    lines, tables = [], []
    for key, value in data.items():
        if isinstance(value, dict):
            tables.append((key, value))
        elif isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
            tables.append((key, value))
        else:
            lines.append(f"{_toml_key(key)} = {_toml_value(value)}")
    for key, value in tables:
        if isinstance(value, list):
            for entry in value:
                lines += ["", f"[[{key}]]"] + [f"{_toml_key(k)} = {_toml_value(v)}" for k, v in entry.items()]
        elif key == "parameters":
            for component, values in value.items():
                lines += ["", f"[parameters.{_toml_key(component)}]"]
                lines += [f"{_toml_key(k)} = {_toml_value(v)}" for k, v in values.items()]
        else:
            lines += ["", f"[{key}]"] + [f"{_toml_key(k)} = {_toml_value(v)}" for k, v in value.items()]
    return "\n".join(lines) + "\n"
