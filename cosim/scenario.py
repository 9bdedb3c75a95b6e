"""Scenarios: a small TOML file that says what to simulate, and running it.

A scenario names a system (an ``.ssp``), the duration and communication step, the
initial conditions, setpoint steps, disturbances and the sensor blocks placed between
the rig's outputs and the controller's measurement inputs. ``cosim/scenarios/*.toml`` are
the defaults of ``make simulate``; the format is documented in ``docs/cosim.md``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from ip3d.paths import SCENARIO_DIR  # re-exported (in __all__): ip3d.cosim.scenario.SCENARIO_DIR is used widely

from ip3d.cosim.blocks import FallMonitor, FmuBlock, PulseDisturbance, SampledSensor, SetpointSchedule
from ip3d.cosim.interfaces import MEASURED_STATES, RIG_START, observer_start
from ip3d.cosim.master import Connection, RecordTooLarge, Result, System, check_record_size
from ip3d.cosim.ssp import SspError, read_ssp
from ip3d.cosim.vision.calibration import CalibrationError
from ip3d.cosim.vision.camera import HEIGHT_M, Camera

__all__ = ["ScenarioError", "Scenario", "Sensor", "Limits", "load_scenario", "parse_scenario", "build_system", "system_of",
           "system_with_rig",
           "assemble_system", "run_scenario", "SCENARIO_DIR"]

DEG = math.pi / 180
CAMERA_SIGNALS = {"psi": "psi_m", "theta": "theta_m"}
ENCODER_SIGNALS = {"x": "x_m", "y": "y_m"}


class ScenarioError(ValueError):
    """A malformed scenario: the message names the file and the field."""


@dataclass
class Sensor:
    """Measurement blocks: the camera (angles) and the encoders (cart positions).

    ``kind``: ``"ideal"`` samples the plant's angles at the camera rate (with optional
    noise and quantization), ``"vision"`` renders frames and measures them with the vision
    pipeline (:mod:`ip3d.cosim.vision`), ``"direct"`` inserts no sensor blocks.
    """

    kind: str = "ideal"
    # the camera's defaults are the camera model's (cosim/vision/camera.py)
    camera_rate_hz: float = Camera.frame_rate
    camera_latency_s: float = 0.0
    angle_noise_deg: float = 0.0
    angle_quantum_deg: float = 0.0
    encoder_quantum_m: float = 0.0
    position_noise_m: float = 0.0
    seed: int = 0
    # vision camera [assumptions]
    camera_height_m: float = HEIGHT_M
    camera_yaw_deg: float = 0.0
    camera_tilt_deg: float = 0.0
    focal_px: float = Camera.focal_px
    pixel_noise: float = Camera.noise_std
    exposure_s: float = Camera.exposure_s
    parallax_correction: bool = True

    @property
    def enabled(self) -> bool:
        """Whether sensor blocks are inserted (``kind`` is not ``"direct"``)."""
        return self.kind != "direct"

    @enabled.setter
    def enabled(self, value: bool) -> None:
        if not value:
            self.kind = "direct"
        elif self.kind == "direct":
            self.kind = "ideal"


@dataclass
class Scenario:
    """A parsed scenario file (SI units inside)."""

    path: Path
    label: str
    system: Path
    duration: float
    step: float = 1e-3
    initial: dict = field(default_factory=lambda: {"psi": 0.0, "theta": 0.0, "x": 0.0, "y": 0.0})
    setpoints: list = field(default_factory=list)  # (time, {"x_ref": v, "y_ref": v})
    disturbances: list = field(default_factory=list)  # (input, amplitude, start, duration)
    sensor: Sensor = field(default_factory=Sensor)
    parameters: dict = field(default_factory=dict)  # component -> {name: value}
    limits: "Limits" = field(default_factory=lambda: Limits())
    rig: str | None = None  # a catalog FMU in place of the system's rig component (e.g. "RigWithDCDrives")


@dataclass
class Limits:
    """When a run stops or fails (``[limits]`` of a scenario).

    The defaults are the bridge's (``ip3d bridge``): a simulated run that the rig would
    have stopped is not a success.
    """

    fall_deg: float = 20.0  # |psi| or |theta| beyond: the run stops, "fell" [deg]
    lost_tracking_s: float = 0.06  # vision: no good frame for longer: the run stops, "lost tracking" [s]
    lost_fraction: float = 0.05  # vision: more of the run without a good frame: the run fails [1] [assumption]


TOP_FIELDS = {"label", "system", "rig", "duration", "step", "initial", "setpoint", "disturbance", "sensor",
              "parameters", "limits"}


def _number(table, key, where, default=None, minimum=None, positive=False, maximum=None):
    """A finite number ``table[key]`` (``default`` if absent; a missing field without one is an error)."""
    if key not in table:
        if default is None:
            raise ScenarioError(f"{where}: missing field '{key}'")
        return default
    value = table[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ScenarioError(f"{where}: field '{key}' must be a number, got {value!r}")
    try:
        value = float(value)
    except OverflowError:
        raise ScenarioError(f"{where}: field '{key}' = {value} is too large") from None
    if not math.isfinite(value):
        raise ScenarioError(f"{where}: field '{key}' must be a finite number, got {value}")
    if positive and not value > 0:
        raise ScenarioError(f"{where}: field '{key}' must be > 0, got {value:g}")
    if minimum is not None and value < minimum:
        raise ScenarioError(f"{where}: field '{key}' must be >= {minimum:g}, got {value:g}")
    if maximum is not None and value > maximum:
        raise ScenarioError(f"{where}: field '{key}' must be <= {maximum:g}, got {value:g}")
    return value


def _integer(table, key, where, default: int, minimum: int = 0) -> int:
    """A whole number ``table[key]`` >= ``minimum`` (``default`` if absent)."""
    value = table.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int):
        raise ScenarioError(f"{where}: field '{key}' must be a whole number, got {value!r}")
    if value < minimum:
        raise ScenarioError(f"{where}: field '{key}' must be >= {minimum}, got {value}")
    return value


def _table(data, key, where, hint) -> dict:
    """``data[key]`` as a TOML table ({} if absent)."""
    value = data.get(key, {})
    if not isinstance(value, dict):
        raise ScenarioError(f"{where}: field '{key}' must be a table ({hint}), got {value!r}")
    return value


def _tables(data, key, where, hint) -> list[dict]:
    """``data[key]`` as an array of TOML tables ([] if absent)."""
    value = data.get(key, [])
    if not isinstance(value, list) or not all(isinstance(entry, dict) for entry in value):
        raise ScenarioError(f"{where}: field '{key}' must be an array of tables ({hint}), got {value!r}")
    return value


def _only(table, allowed, where):
    unknown = sorted(set(table) - set(allowed))
    if unknown:
        raise ScenarioError(f"{where}: unknown field(s) {', '.join(unknown)} (known: {', '.join(sorted(allowed))})")


def _rig(data, where) -> str | None:
    """The field ``rig``: a plant of the FMU catalog (modelica/fmus.toml) whose class is a
    Plant.Rig*, in place of the system's rig."""
    if "rig" not in data:
        return None
    from ip3d.fmus.build import BuildError, load_catalog

    try:
        catalog = load_catalog()
    except BuildError as error:
        raise ScenarioError(f"{where}: field 'rig': {error}") from None
    rigs = [name for name, spec in catalog.items() if spec.model_class.rsplit(".", 1)[-1].startswith("Rig")
            and ".Plant." in spec.model_class]
    if data["rig"] not in rigs:
        raise ScenarioError(f"{where}: field 'rig' must name a rig of the FMU catalog ({', '.join(rigs)}), "
                            f"got {data['rig']!r}")
    return data["rig"]


def system_of(scenario: Scenario) -> Path:
    """The ``.ssp`` a scenario runs: its system, or with ``rig`` a copy of it whose rig is
    that catalog FMU (:func:`system_with_rig`)."""
    return system_with_rig(scenario.system, scenario.rig, str(scenario.path))


def system_with_rig(system: Path, rig: str | None, where: str) -> Path:
    """``system``, or with a ``rig`` (a catalog name) a copy of it whose rig component is
    build/fmus/<rig>.fmu (build/systems/with_rig/, packed again at each call: cheap)."""
    if rig is None:
        return system
    from ip3d.cosim.ssp import with_rig
    from ip3d.paths import FMU_DIR, SYSTEMS_BUILD_DIR

    fmu = FMU_DIR / f"{rig}.fmu"
    if not fmu.is_file():
        raise ScenarioError(f"{where}: field 'rig': {fmu} is not built (ip3d build {rig})")
    try:
        return with_rig(system, fmu, SYSTEMS_BUILD_DIR / "with_rig" / f"{Path(system).stem}.{rig}.ssp")
    except SspError as error:
        raise ScenarioError(f"{where}: field 'system': {error}") from None


def resolve_system(name: str, base: Path, systems_dir: Path) -> Path:
    """A system name (``LQRLoop``) or a path to an ``.ssp`` (relative to the scenario)."""
    candidate = Path(name)
    if candidate.suffix == ".ssp":
        return candidate if candidate.is_absolute() else (base / candidate).resolve()
    return Path(systems_dir) / f"{name}.ssp"


def load_scenario(path: Path, systems_dir: Path | None = None) -> Scenario:
    """Read and check a scenario file."""
    path = Path(path)
    from ip3d.cosim.files import read_toml

    _, data = read_toml(path, ScenarioError)
    return parse_scenario(data, path, systems_dir)


def parse_scenario(data: dict, path: Path, systems_dir: Path | None = None) -> Scenario:
    """Check the fields of a scenario read from TOML (``data``); ``path`` names it in errors
    and is the folder a relative ``.ssp`` path starts from."""
    from ip3d.paths import SYSTEMS_BUILD_DIR

    path = Path(path)
    where = str(path)
    _only(data, TOP_FIELDS, where)
    if not isinstance(data.get("system"), str) or not data["system"].strip():
        raise ScenarioError(f"{where}: field 'system' must name a system (e.g. \"LQRLoop\") or an .ssp file")
    label = data.get("label", path.stem)
    if not isinstance(label, str) or not label.strip():
        raise ScenarioError(f"{where}: field 'label' must be a non-empty string, got {label!r}")
    scenario = Scenario(path=path, label=label,
                        system=resolve_system(data["system"], path.parent, systems_dir or SYSTEMS_BUILD_DIR),
                        duration=_number(data, "duration", where, positive=True),
                        step=_number(data, "step", where, default=1e-3, positive=True))
    scenario.rig = _rig(data, where)
    if scenario.step > scenario.duration:
        raise ScenarioError(f"{where}: step {scenario.step:g} is longer than the duration {scenario.duration:g}")
    initial = _table(data, "initial", where, "[initial] psi_deg, theta_deg, x, y")
    at = f"{where} [initial]"
    _only(initial, {"psi_deg", "theta_deg", "x", "y"}, at)
    scenario.initial = {"psi": _number(initial, "psi_deg", at, 0.0) * DEG,
                        "theta": _number(initial, "theta_deg", at, 0.0) * DEG,
                        "x": _number(initial, "x", at, 0.0), "y": _number(initial, "y", at, 0.0)}
    for k, entry in enumerate(_tables(data, "setpoint", where, "[[setpoint]] time, x_ref, y_ref")):
        at = f"{where} [[setpoint]] #{k + 1}"
        _only(entry, {"time", "x_ref", "y_ref"}, at)
        values = {key: _number(entry, key, at) for key in ("x_ref", "y_ref") if key in entry}
        if not values:
            raise ScenarioError(f"{at}: give x_ref and/or y_ref [m]")
        scenario.setpoints.append((_number(entry, "time", at, minimum=0.0), values))
    for k, entry in enumerate(_tables(data, "disturbance", where, "[[disturbance]] input, amplitude, start, duration")):
        at = f"{where} [[disturbance]] #{k + 1}"
        _only(entry, {"input", "amplitude", "start", "duration"}, at)
        if entry.get("input") not in ("Vx", "Vy"):
            raise ScenarioError(f"{at}: field 'input' must be \"Vx\" or \"Vy\" (a voltage pulse into the rig)")
        scenario.disturbances.append((entry["input"], _number(entry, "amplitude", at), _number(entry, "start", at, minimum=0.0),
                                      _number(entry, "duration", at, positive=True)))
    scenario.sensor = _sensor(_table(data, "sensor", where, "[sensor] kind = \"ideal\", \"vision\" or \"direct\", ..."),
                              f"{where} [sensor]")
    limits = _table(data, "limits", where, "[limits] fall_deg, lost_tracking_s, lost_fraction")
    at = f"{where} [limits]"
    _only(limits, set(Limits.__dataclass_fields__), at)
    defaults = Limits()
    scenario.limits = Limits(fall_deg=_number(limits, "fall_deg", at, defaults.fall_deg, positive=True, maximum=180.0),
                             lost_tracking_s=_number(limits, "lost_tracking_s", at, defaults.lost_tracking_s, positive=True),
                             lost_fraction=_number(limits, "lost_fraction", at, defaults.lost_fraction, minimum=0.0,
                                                   maximum=1.0))
    parameters = _table(data, "parameters", where, "[parameters.<component>] name = value")
    for component, values in parameters.items():
        at = f"{where} [parameters.{component}]"
        if not isinstance(values, dict):
            raise ScenarioError(f"{at}: must be a table of parameter = value, got {values!r}")
        scenario.parameters[component] = {k: _number(values, k, at) for k in values}
    _check_fixed_steps(scenario, where)
    _check_setpoints(scenario, where)
    return scenario


def _check_fixed_steps(scenario: Scenario, where: str) -> None:
    """Refuse a ``solver.fixed_step`` the FMUs would refuse at their first fmi2DoStep, or
    work on for minutes: more RK4 steps per communication step than the shell's bound."""
    from ip3d.fmus.codegen import shell_constant

    bound = shell_constant("FIXED_STEP_MAX_COUNT")
    for component, values in scenario.parameters.items():
        h = values.get("solver.fixed_step")
        if h is None or h == 0:
            continue
        at = f"{where} [parameters.{component}]: field 'solver.fixed_step'"
        if h < 0:
            raise ScenarioError(f"{at} must be >= 0 (0: the adaptive integrator), got {h:g}")
        if not scenario.step / h <= bound:
            raise ScenarioError(f"{at} = {h:g} s would take {scenario.step / h:.3g} integrator steps per communication "
                                f"step ({scenario.step:g} s); an FMU takes at most {bound:.0f} per step (a larger "
                                "solver.fixed_step, or 0 for the adaptive integrator)")


def rig_travel_limit() -> float:
    """The rig's travel [m], +-this on both axes: the default of ``travel_limit`` in
    ``Plant/RigWithEndStops.mo`` (where the limit switches close), the one source."""
    import re

    from ip3d.paths import PACKAGE_DIR

    text = (PACKAGE_DIR / "Plant" / "RigWithEndStops.mo").read_text()
    match = re.search(r"parameter\s+Units\.Position\s+travel_limit\s*=\s*([0-9.eE+-]+)", text)
    if match is None:
        raise LookupError("Plant/RigWithEndStops.mo declares no travel_limit = <number>")
    return float(match.group(1))


def _check_setpoints(scenario: Scenario, where: str) -> None:
    """Refuse a setpoint (and a start position) beyond the rig's travel: the cart cannot get there."""
    travel = rig_travel_limit()
    for k, (_, values) in enumerate(scenario.setpoints):
        for key, value in values.items():
            if abs(value) >= travel:
                raise ScenarioError(f"{where} [[setpoint]] #{k + 1}: field {key!r} = {value:g} m is beyond the rig's "
                                    f"travel (|{key}| < {travel:g} m, Plant.RigWithEndStops.travel_limit)")
    for key in ("x", "y"):
        if abs(scenario.initial[key]) >= travel:
            raise ScenarioError(f"{where} [initial]: field {key!r} = {scenario.initial[key]:g} m is beyond the rig's "
                                f"travel (|{key}| < {travel:g} m, Plant.RigWithEndStops.travel_limit)")


def _sensor(sensor: dict, at: str) -> Sensor:
    """The ``[sensor]`` table."""
    _only(sensor, set(Sensor.__dataclass_fields__), at)
    kind = sensor.get("kind", "ideal")
    if kind not in ("ideal", "vision", "direct"):
        raise ScenarioError(f"{at}: field 'kind' must be \"ideal\" (sampled camera and encoders), \"vision\" "
                            f"(rendered frames through the vision pipeline) or \"direct\" (the plant's values, "
                            f"no sensor blocks), got {kind!r}")
    if not isinstance(sensor.get("parallax_correction", True), bool):
        raise ScenarioError(f"{at}: field 'parallax_correction' must be true or false")
    defaults = Sensor()
    rate = _number(sensor, "camera_rate_hz", at, defaults.camera_rate_hz, positive=True)
    return Sensor(
        kind=kind, camera_rate_hz=rate,
        camera_latency_s=_number(sensor, "camera_latency_s", at, 1.0 / rate if kind == "vision" else 0.0, minimum=0.0),
        camera_height_m=_number(sensor, "camera_height_m", at, defaults.camera_height_m, positive=True),
        camera_yaw_deg=_number(sensor, "camera_yaw_deg", at, defaults.camera_yaw_deg),
        camera_tilt_deg=_number(sensor, "camera_tilt_deg", at, defaults.camera_tilt_deg),
        focal_px=_number(sensor, "focal_px", at, defaults.focal_px, positive=True),
        pixel_noise=_number(sensor, "pixel_noise", at, defaults.pixel_noise, minimum=0.0),
        exposure_s=_number(sensor, "exposure_s", at, defaults.exposure_s, minimum=0.0),
        parallax_correction=sensor.get("parallax_correction", True),
        angle_noise_deg=_number(sensor, "angle_noise_deg", at, defaults.angle_noise_deg, minimum=0.0),
        angle_quantum_deg=_number(sensor, "angle_quantum_deg", at, defaults.angle_quantum_deg, minimum=0.0),
        encoder_quantum_m=_number(sensor, "encoder_quantum_m", at, defaults.encoder_quantum_m, minimum=0.0),
        position_noise_m=_number(sensor, "position_noise_m", at, defaults.position_noise_m, minimum=0.0),
        seed=_integer(sensor, "seed", at, defaults.seed))


def build_system(scenario: Scenario) -> tuple[System, object]:
    """The master's system for a scenario: the ``.ssp``'s FMUs plus the Python blocks.

    Checks everything a run needs before it starts: the system's components, the
    scenario's parameters against the FMUs' model descriptions (a parameter, within its
    min and max) and the memory of the run's record. Returns the system and the opened
    :class:`~ip3d.cosim.ssp.SspSystem` (call its ``cleanup``); on an error nothing is left behind.
    """
    try:
        ssp = read_ssp(system_of(scenario))
    except SspError as error:
        raise ScenarioError(f"{scenario.path}: field 'system': {error}") from None
    try:
        return assemble_system(scenario, ssp), ssp
    except BaseException:
        ssp.cleanup()
        raise


def assemble_system(scenario: Scenario, ssp, make_fmu_block=FmuBlock) -> System:
    """The master's system of a scenario on an opened ``.ssp`` (see :func:`build_system`).

    ``make_fmu_block(name, path, parameters)`` gives the block of each FMU component
    (default: a new :class:`~ip3d.cosim.blocks.FmuBlock`; ``ip3d sweep`` passes blocks it reuses).
    """
    if "rig" not in ssp.components or "controller" not in ssp.components:
        raise ScenarioError(f"{scenario.path}: system {ssp.name} needs components 'rig' and 'controller'")
    unknown = sorted(set(scenario.parameters) - set(ssp.components))
    if unknown:
        raise ScenarioError(f"{scenario.path} [parameters.{unknown[0]}]: system {ssp.name} has no component "
                            f"{unknown[0]!r} (its components: {', '.join(sorted(ssp.components))})")
    init = scenario.initial
    starts = {"rig": {RIG_START[state]: init[state] for state in MEASURED_STATES},
              "controller": observer_start(init)}
    blocks = {}
    for name, component in ssp.components.items():
        try:
            block = make_fmu_block(name, ssp.fmu_path(name), {**component.parameters, **starts.get(name, {})})
        except ValueError as error:
            raise ScenarioError(f"{scenario.path}: field 'system': {scenario.system}: {error}") from None
        for key, value in component.parameters.items():  # the .ssp's own bindings, checked as ours are
            problem = block.start_value_problem(key, value) if key in block.variables else None
            if problem:
                raise ScenarioError(f"{scenario.path}: field 'system': {scenario.system}: component {name}: {problem}")
        _check_parameters(scenario, block)
        block.parameters.update(scenario.parameters.get(name, {}))
        blocks[name] = block
    connections = [Connection(*c) for c in ssp.connections]
    rig_units = blocks["rig"].units

    def insert(block, source_output, block_input, block_output, target, target_input):
        """Route source -> target through ``block``."""
        nonlocal connections
        connections = [c for c in connections if not (c.target == target and c.input == target_input)]
        connections += [Connection(source_output[0], source_output[1], block.name, block_input),
                        Connection(block.name, block_output, target, target_input)]

    sensor = scenario.sensor
    if sensor.enabled:
        encoders = SampledSensor("encoders", ENCODER_SIGNALS, scenario.step, 0.0,
                                 noise={k: sensor.position_noise_m for k in ENCODER_SIGNALS},
                                 quantum={k: sensor.encoder_quantum_m for k in ENCODER_SIGNALS},
                                 seed=sensor.seed + 1, units=rig_units)
        blocks[encoders.name] = encoders
        for rig_output, measured in ENCODER_SIGNALS.items():
            insert(encoders, ("rig", rig_output), rig_output, measured, "controller", measured)
        if sensor.kind == "vision":
            try:
                camera = _vision_block(scenario, blocks["rig"])
            except CalibrationError as error:
                raise ScenarioError(f"{scenario.path} [sensor]: the camera (focal_px, camera_height_m, camera_yaw_deg, "
                                    f"camera_tilt_deg, pixel_noise) cannot be calibrated from its rendered sheet: "
                                    f"{error}") from None
            blocks[camera.name] = camera
            connections = [c for c in connections if not (c.target == "controller" and c.input in CAMERA_SIGNALS.values())]
            connections += [Connection("rig", port, camera.name, port) for port in camera.inputs]
            connections += [Connection(camera.name, measured, "controller", measured) for measured in CAMERA_SIGNALS.values()]
        else:
            camera = SampledSensor("camera", CAMERA_SIGNALS, 1.0 / sensor.camera_rate_hz, sensor.camera_latency_s,
                                   noise={k: sensor.angle_noise_deg * DEG for k in CAMERA_SIGNALS},
                                   quantum={k: sensor.angle_quantum_deg * DEG for k in CAMERA_SIGNALS},
                                   seed=sensor.seed, units=rig_units)
            blocks[camera.name] = camera
            for rig_output, measured in CAMERA_SIGNALS.items():
                insert(camera, ("rig", rig_output), rig_output, measured, "controller", measured)
    controller_inputs = blocks["controller"].inputs
    references = {k: 0.0 for k in ("x_ref", "y_ref") if k in controller_inputs}
    if scenario.setpoints and not references:
        raise ScenarioError(f"{scenario.path}: setpoints given, but the controller has no x_ref/y_ref inputs")
    if references:
        blocks["setpoints"] = SetpointSchedule("setpoints", references, scenario.setpoints, units={k: "m" for k in references})
        connections = [c for c in connections if not (c.target == "controller" and c.input in references)]
        connections += [Connection("setpoints", k, "controller", k) for k in references]
    for k, (voltage, amplitude, start, duration) in enumerate(scenario.disturbances):
        source = next((c for c in connections if c.target == "rig" and c.input == voltage), None)
        if source is None:
            raise ScenarioError(f"{scenario.path}: [[disturbance]] #{k + 1}: rig.{voltage} is not connected")
        block = PulseDisturbance(f"disturbance_{k + 1}", amplitude, start, duration, unit="V")
        blocks[block.name] = block
        insert(block, (source.source, source.output), "u", "y", "rig", voltage)
    fall = FallMonitor("fall", scenario.limits.fall_deg)
    missing = [p for p in fall.inputs if p not in blocks["rig"].outputs]
    if missing:
        raise ScenarioError(f"{scenario.path}: system {ssp.name}: the rig has no output {missing[0]!r} "
                            "(the fall limit watches psi and theta)")
    blocks[fall.name] = fall
    connections += [Connection("rig", port, fall.name, port) for port in fall.inputs]
    system = System(blocks, connections)
    try:
        system.check()
        check_record_size(system, scenario.duration, scenario.step)
    except RecordTooLarge as error:
        raise ScenarioError(f"{scenario.path}: fields 'duration' and 'step': {error} (shorten the duration or "
                            "lengthen the step)") from None
    except ValueError as error:
        raise ScenarioError(f"{scenario.path}: {error}") from None
    return system


def _check_parameters(scenario: Scenario, block: FmuBlock) -> None:
    """The scenario's ``[parameters.<component>]`` of ``block``: parameters of its FMU, in range."""
    at = f"{scenario.path} [parameters.{block.name}]"
    for name, value in scenario.parameters.get(block.name, {}).items():
        variable = block.variables.get(name)
        if variable is None:
            raise ScenarioError(f"{at}: field {name!r}: {block.name} ({block.path.name}): no variable {name!r}")
        if variable.causality != "parameter" or variable.variability not in ("fixed", "tunable"):
            raise ScenarioError(f"{at}: field {name!r}: {block.path.name} declares it {variable.causality} "
                                f"({variable.variability}), not a parameter a scenario can set")
        problem = block.start_value_problem(name, value)
        if problem:
            raise ScenarioError(f"{at}: field {name!r}: {problem}")


_CALIBRATIONS: dict = {}


def _vision_block(scenario: Scenario, rig: FmuBlock):
    """The vision sensor of a scenario, calibrated like a rig: from a rendered sheet."""
    from ip3d.cosim.vision.camera import rotation
    from ip3d.cosim.vision.sensor import VisionSensor

    if "l" not in rig.variables:
        raise ScenarioError(f"{scenario.path} [sensor]: kind = \"vision\" needs the rod length, the rig's parameter "
                            f"l, but {rig.path.name} has none")
    # the rig's rod as the scenario sets it, else the model's (Plant.rod_length)
    rod_length = float(scenario.parameters.get("rig", {}).get("l", rig.variables["l"].start))
    sensor = scenario.sensor
    camera = Camera(focal_px=sensor.focal_px, position=[0.0, 0.0, sensor.camera_height_m],
                    R=rotation(sensor.camera_yaw_deg, sensor.camera_tilt_deg, 0.0), frame_rate=sensor.camera_rate_hz,
                    noise_std=sensor.pixel_noise, exposure_s=sensor.exposure_s)
    key = (sensor.focal_px, sensor.camera_height_m, sensor.camera_yaw_deg, sensor.camera_tilt_deg, sensor.pixel_noise)
    if key not in _CALIBRATIONS:  # the calibration of a camera set-up, once per process
        import numpy as np

        from ip3d.cosim.vision.calibration import calibrate
        from ip3d.cosim.vision.render import render_calibration_sheet

        _CALIBRATIONS[key] = calibrate(render_calibration_sheet(camera, rng=np.random.default_rng(7)))
    return VisionSensor("camera", camera, _CALIBRATIONS[key], rod_length=rod_length, latency=sensor.camera_latency_s,
                        parallax_correction=sensor.parallax_correction, seed=sensor.seed,
                        lost_timeout=scenario.limits.lost_tracking_s)


def run_scenario(scenario: Scenario | Path, progress: bool = False, sink=None, prepared=None) -> Result:
    """Build and simulate a scenario.

    ``sink`` receives the rows as they are computed (see :func:`ip3d.cosim.master.simulate`);
    ``prepared`` is the ``(system, ssp)`` of :func:`build_system` if already built (it is
    cleaned up here). A run that the fall limit or the lost-tracking timeout ended is
    returned with its ``outcome``; raises :class:`~ip3d.cosim.master.SimulationError` (a block
    failed) or :class:`~ip3d.cosim.master.SimulationInterrupted` (Ctrl-C) with the partial result.
    """
    from ip3d.cosim.stepper import simulate_fastest  # the compiled loop: ip3d.cosim.master.simulate's results, bit for bit

    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    system, ssp = prepared or build_system(scenario)
    try:
        return simulate_fastest(system, scenario.duration, scenario.step,
                                progress=scenario.label if progress else False, sink=sink)
    finally:
        ssp.cleanup()
