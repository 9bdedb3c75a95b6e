"""Scenarios: a small TOML file that says what to simulate, and running it.

A scenario names a system (an ``.ssp``), the duration and communication step, the
initial conditions, setpoint steps, disturbances and the sensor blocks placed between
the rig's outputs and the controller's measurement inputs. ``cosim/scenarios/*.toml`` are
the defaults of ``make simulate``; the format is documented in ``docs/cosim.md``.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from .blocks import FmuBlock, PulseDisturbance, SampledSensor, SetpointSchedule
from .master import Connection, Result, System, simulate
from .ssp import SspError, read_ssp

__all__ = ["ScenarioError", "Scenario", "load_scenario", "build_system", "run_scenario", "SCENARIO_DIR"]

SCENARIO_DIR = Path(__file__).with_name("scenarios")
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
    pipeline (:mod:`cosim.vision`), ``"direct"`` inserts no sensor blocks.
    """

    kind: str = "ideal"
    camera_rate_hz: float = 123.0
    camera_latency_s: float = 0.0
    angle_noise_deg: float = 0.0
    angle_quantum_deg: float = 0.0
    encoder_quantum_m: float = 0.0
    position_noise_m: float = 0.0
    seed: int = 0
    # vision camera [assumptions]
    camera_height_m: float = 1.2
    camera_yaw_deg: float = 0.0
    camera_tilt_deg: float = 0.0
    focal_px: float = 700.0
    pixel_noise: float = 2.0
    exposure_s: float = 0.0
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


def _number(table, key, where, default=None, minimum=None, positive=False):
    if key not in table:
        if default is None:
            raise ScenarioError(f"{where}: missing field '{key}'")
        return default
    value = table[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ScenarioError(f"{where}: field '{key}' must be a number, got {value!r}")
    value = float(value)
    if positive and not value > 0:
        raise ScenarioError(f"{where}: field '{key}' must be > 0, got {value}")
    if minimum is not None and value < minimum:
        raise ScenarioError(f"{where}: field '{key}' must be >= {minimum}, got {value}")
    return value


def _only(table, allowed, where):
    unknown = sorted(set(table) - set(allowed))
    if unknown:
        raise ScenarioError(f"{where}: unknown field(s) {', '.join(unknown)} (known: {', '.join(sorted(allowed))})")


def resolve_system(name: str, base: Path, systems_dir: Path) -> Path:
    """A system name (``LQRLoop``) or a path to an ``.ssp`` (relative to the scenario)."""
    candidate = Path(name)
    if candidate.suffix == ".ssp":
        return candidate if candidate.is_absolute() else (base / candidate).resolve()
    return Path(systems_dir) / f"{name}.ssp"


def load_scenario(path: Path, systems_dir: Path | None = None) -> Scenario:
    """Read and check a scenario file."""
    from fmus.build import ROOT

    path = Path(path)
    where = str(path)
    try:
        data = tomllib.loads(path.read_text())
    except OSError as error:
        raise ScenarioError(f"{where}: {error.strerror}") from None
    except tomllib.TOMLDecodeError as error:
        raise ScenarioError(f"{where}: {error}") from None
    _only(data, {"label", "system", "duration", "step", "initial", "setpoint", "disturbance", "sensor", "parameters"}, where)
    if not isinstance(data.get("system"), str):
        raise ScenarioError(f"{where}: field 'system' must name a system (e.g. \"LQRLoop\") or an .ssp file")
    scenario = Scenario(path=path, label=str(data.get("label", path.stem)),
                        system=resolve_system(data["system"], path.parent, systems_dir or ROOT / "build" / "systems"),
                        duration=_number(data, "duration", where, positive=True),
                        step=_number(data, "step", where, default=1e-3, positive=True))
    if scenario.step > scenario.duration:
        raise ScenarioError(f"{where}: step {scenario.step} is longer than the duration {scenario.duration}")
    initial = data.get("initial", {})
    _only(initial, {"psi_deg", "theta_deg", "x", "y"}, f"{where} [initial]")
    scenario.initial = {"psi": _number(initial, "psi_deg", f"{where} [initial]", 0.0) * DEG,
                        "theta": _number(initial, "theta_deg", f"{where} [initial]", 0.0) * DEG,
                        "x": _number(initial, "x", f"{where} [initial]", 0.0),
                        "y": _number(initial, "y", f"{where} [initial]", 0.0)}
    for k, entry in enumerate(data.get("setpoint", [])):
        at = f"{where} [[setpoint]] #{k + 1}"
        _only(entry, {"time", "x_ref", "y_ref"}, at)
        values = {key: _number(entry, key, at) for key in ("x_ref", "y_ref") if key in entry}
        if not values:
            raise ScenarioError(f"{at}: give x_ref and/or y_ref [m]")
        scenario.setpoints.append((_number(entry, "time", at, minimum=0.0), values))
    for k, entry in enumerate(data.get("disturbance", [])):
        at = f"{where} [[disturbance]] #{k + 1}"
        _only(entry, {"input", "amplitude", "start", "duration"}, at)
        if entry.get("input") not in ("Vx", "Vy"):
            raise ScenarioError(f"{at}: field 'input' must be \"Vx\" or \"Vy\" (a voltage pulse into the rig)")
        scenario.disturbances.append((entry["input"], _number(entry, "amplitude", at), _number(entry, "start", at, minimum=0.0),
                                      _number(entry, "duration", at, positive=True)))
    sensor = data.get("sensor", {})
    at = f"{where} [sensor]"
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
    scenario.sensor = Sensor(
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
        seed=int(_number(sensor, "seed", at, 0.0)))
    parameters = data.get("parameters", {})
    for component, values in parameters.items():
        if not isinstance(values, dict):
            raise ScenarioError(f"{where} [parameters.{component}]: must be a table of parameter = value")
        scenario.parameters[component] = {k: _number(values, k, f"{where} [parameters.{component}]") for k in values}
    return scenario


def build_system(scenario: Scenario) -> tuple[System, object]:
    """The master's system for a scenario: the ``.ssp``'s FMUs plus the Python blocks.

    Returns the system and the opened :class:`~cosim.ssp.SspSystem` (call its ``cleanup``).
    """
    try:
        ssp = read_ssp(scenario.system)
    except SspError as error:
        raise ScenarioError(f"{scenario.path}: field 'system': {error}") from None
    if "rig" not in ssp.components or "controller" not in ssp.components:
        ssp.cleanup()
        raise ScenarioError(f"{scenario.path}: system {ssp.name} needs components 'rig' and 'controller'")
    init = scenario.initial
    starts = {"rig": {"psi_0": init["psi"], "theta_0": init["theta"], "x_0": init["x"], "y_0": init["y"]},
              "controller": {"observer.X_hat[1]": init["psi"], "observer.X_hat[3]": init["x"],
                             "observer.X_hat[5]": init["theta"], "observer.X_hat[7]": init["y"]}}
    blocks = {}
    try:
        for name, component in ssp.components.items():
            parameters = {**component.parameters, **starts.get(name, {}), **scenario.parameters.get(name, {})}
            blocks[name] = FmuBlock(name, ssp.fmu_path(name), parameters)
    except ValueError as error:
        ssp.cleanup()
        raise ScenarioError(f"{scenario.path}: {error}") from None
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
            camera = _vision_block(scenario, blocks["rig"])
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
    system = System(blocks, connections)
    try:
        system.check()
    except ValueError as error:
        ssp.cleanup()
        raise ScenarioError(f"{scenario.path}: {error}") from None
    return system, ssp


_CALIBRATIONS: dict = {}


def _vision_block(scenario: Scenario, rig: FmuBlock):
    """The vision sensor of a scenario, calibrated like a rig: from a rendered sheet."""
    from .vision.camera import Camera, rotation
    from .vision.sensor import VisionSensor

    sensor = scenario.sensor
    camera = Camera(focal_px=sensor.focal_px, position=[0.0, 0.0, sensor.camera_height_m],
                    R=rotation(sensor.camera_yaw_deg, sensor.camera_tilt_deg, 0.0), frame_rate=sensor.camera_rate_hz,
                    noise_std=sensor.pixel_noise, exposure_s=sensor.exposure_s)
    key = (sensor.focal_px, sensor.camera_height_m, sensor.camera_yaw_deg, sensor.camera_tilt_deg, sensor.pixel_noise)
    if key not in _CALIBRATIONS:  # the calibration of a camera set-up, once per process
        import numpy as np

        from .vision.calibration import calibrate
        from .vision.render import render_calibration_sheet

        _CALIBRATIONS[key] = calibrate(render_calibration_sheet(camera, rng=np.random.default_rng(7)))
    rod_length = float(rig.variables["l"].start) if "l" in rig.variables else 0.5
    rod_length = float(scenario.parameters.get("rig", {}).get("l", rod_length))
    return VisionSensor("camera", camera, _CALIBRATIONS[key], rod_length=rod_length, latency=sensor.camera_latency_s,
                        parallax_correction=sensor.parallax_correction, seed=sensor.seed)


def run_scenario(scenario: Scenario | Path, progress: bool = False) -> Result:
    """Build and simulate a scenario; raises :class:`~cosim.master.SimulationError` with the
    partial result if a block fails."""
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    system, ssp = build_system(scenario)
    try:
        return simulate(system, scenario.duration, scenario.step, progress=scenario.label if progress else False)
    finally:
        ssp.cleanup()
