"""One source for every value (issue 14): the configs and their command lines, the camera's
frame rate and height, the rod's length, the observer's start names, the plot's title."""
from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

from ip3d.cosim.interfaces import MEASURED_STATES, OBSERVER_START, RIG_START, observer_start
from tests.conftest import ROOT, edit

PACKAGE = ROOT / "modelica" / "InvertedPendulum3D"
QUIET = {"echo": lambda *_: None}


def _start(fmu, name: str) -> float:
    from fmpy import read_model_description

    return float(next(v.start for v in read_model_description(str(fmu)).modelVariables if v.name == name))


def _subparser(command: str):
    from ip3d.cli import make_parser

    commands = next(a for a in make_parser()._actions if a.dest == "command")
    return commands.choices[command]


# ---- configs and their command lines ----
@pytest.mark.parametrize("command, config_class", [("rig", "RigConfig"), ("bridge", "BridgeConfig")])
def test_every_config_option_defaults_to_its_field(command, config_class):
    from ip3d.hardware_io import bridge, virtual_rig
    from ip3d.hardware_io.options import config_default

    config_class = getattr(virtual_rig if command == "rig" else bridge, config_class)
    fields = dataclasses.fields(config_class)
    options = {action.dest: action for action in _subparser(command)._actions
               if action.dest in {item.name for item in fields}}
    required = {item.name for item in fields
                if item.default is dataclasses.MISSING and item.default_factory is dataclasses.MISSING}
    parsed_by_the_cli = {"camera_position", "voltage_steps"}  # text the command turns into tuples
    checked = set(options) - required - parsed_by_the_cli
    assert len(checked) >= 12
    for name in checked:
        assert options[name].default == config_default(config_class, name), name


def test_ip3d_rig_without_options_runs_the_default_rig_config(monkeypatch):
    from ip3d.hardware_io import cli
    from ip3d.hardware_io.virtual_rig import RigConfig
    from ip3d.cli import main

    seen = []

    class Rig:
        def __init__(self, config):
            seen.append(config)

        def serve(self):
            return 0

    monkeypatch.setattr(cli, "VirtualRig", Rig)
    assert main(["rig"]) == 0
    assert seen == [RigConfig()]
    assert main(["rig", "--no-serial", "--no-camera", "--udp-port", "0", "--set", "l=0.6"]) == 0
    assert seen[1] == RigConfig(serial=False, camera=False, udp_port=0, parameters={"l": 0.6})


def test_ip3d_bridge_runs_the_config_of_its_defaults(monkeypatch, fmu_paths):
    from ip3d.hardware_io import bridge
    from ip3d.hardware_io.bridge import BridgeConfig
    from ip3d.cli import main
    from ip3d.paths import CALIBRATION_FILE

    seen = []

    class Bridge:
        def __init__(self, config):
            seen.append(config)

        def run(self):
            return 0

    monkeypatch.setattr(bridge, "Bridge", Bridge)
    assert main(["bridge", "--rig", "udp://127.0.0.1:9", "--voltage-steps", "0:1:0"]) == 0
    expected = BridgeConfig(fmu=None, rig="udp://127.0.0.1:9", camera=None, voltage_steps=[(0.0, 1.0, 0.0)])
    expected.check()  # the command checks its config before it runs it
    assert seen == [expected]
    assert seen[0].calibration == CALIBRATION_FILE and seen[0].v_max == _start(fmu_paths["Rig"], "V_max")


def test_a_config_option_takes_no_default_of_its_own():
    import argparse

    from ip3d.hardware_io.options import add_config_option
    from ip3d.hardware_io.virtual_rig import RigConfig

    with pytest.raises(TypeError, match="its field's"):
        add_config_option(argparse.ArgumentParser(), RigConfig, "seed", type=int, default=3)


# ---- the camera ----
def test_the_camera_rate_is_the_camera_models_and_the_packages(fmu_paths):
    from ip3d.cosim.scenario import Sensor
    from ip3d.cosim.vision.camera import Camera
    from ip3d.hardware_io.camera_source import FRAME_RATE

    assert Sensor().camera_rate_hz == FRAME_RATE == Camera().frame_rate
    for name in ("ClosedLoopLQRSampled", "ClosedLoopMRACSampled"):  # the package's Plant.camera_rate
        assert _start(fmu_paths[name], "controller.camera_rate") == Camera().frame_rate, name
    stated = [(path.relative_to(PACKAGE).as_posix(), line.strip()) for path in sorted(PACKAGE.rglob("*.mo"))
              for line in path.read_text().splitlines() if re.search(r"\bcamera_rate\s*(\([^)]*\))?\s*=\s*[0-9]", line)]
    assert len(stated) == 1 and stated[0][0] == "Plant/package.mo", stated


def test_the_camera_height_and_optics_are_the_camera_models():
    import tomllib

    from ip3d.cosim.scenario import Sensor
    from ip3d.cosim.vision.camera import HEIGHT_M, Camera

    camera, sensor = Camera(), Sensor()
    assert sensor.camera_height_m == camera.position[2] == HEIGHT_M
    assert (sensor.focal_px, sensor.pixel_noise, sensor.exposure_s) == (camera.focal_px, camera.noise_std,
                                                                         camera.exposure_s)
    restated = {"camera_rate_hz", "camera_height_m", "focal_px", "pixel_noise", "exposure_s"}
    for path in sorted((ROOT / "cosim" / "scenarios").glob("*.toml")):
        sensor_table = tomllib.loads(path.read_text()).get("sensor", {})
        assert not restated & set(sensor_table), f"{path} restates the camera model's {restated & set(sensor_table)}"


# ---- the rod ----
def test_every_rod_length_of_the_package_is_plant_rod_length():
    declarations = [(path.relative_to(PACKAGE).as_posix(), line.strip()) for path in sorted(PACKAGE.rglob("*.mo"))
                    for line in path.read_text().splitlines() if re.search(r"parameter\s+\S+\s+l\b", line)]
    assert len(declarations) == 4, declarations  # Pendulum3D, Rig, RigWithEndStops, RigWithDCDrives
    assert all("= Plant.rod_length" in line for _, line in declarations), declarations


@pytest.fixture(scope="module")
def edited_rig(tmp_path_factory):
    """The Rig and RigSampling built from a package whose Plant.rod_length is 0.6 m and
    Plant.camera_rate 100 Hz: the FMUs of a changed source."""
    import shutil

    from ip3d.fmus.build import build_class, build_fmus

    root = tmp_path_factory.mktemp("edited")
    package = root / "InvertedPendulum3D"
    shutil.copytree(PACKAGE, package)
    edit(package / "Plant" / "package.mo", "rod_length = 0.5", "rod_length = 0.6")
    edit(package / "Plant" / "package.mo", "camera_rate(unit = \"Hz\") = 123", "camera_rate(unit = \"Hz\") = 100")
    out = root / "fmus"
    (rig,) = build_fmus(["Rig"], package_dir=package, out_dir=out, **QUIET)
    sampling = build_class("InvertedPendulum3D.Controllers.RigSampling", package_dir=package, out_dir=out, **QUIET)
    return rig.path, sampling.path


def test_a_changed_package_constant_reaches_the_fmus(edited_rig):
    rig, sampling = edited_rig
    assert _start(rig, "l") == 0.6
    assert _start(sampling, "camera_rate") == 100.0


def test_the_bridge_takes_the_rod_length_from_the_rig_fmu(edited_rig, fmu_paths, tmp_path, monkeypatch):
    import ip3d.fmus.build
    from ip3d.cosim.vision.calibration import calibrate
    from ip3d.cosim.vision.camera import Camera
    from ip3d.cosim.vision.render import render_calibration_sheet
    from ip3d.hardware_io.bridge import BridgeConfig

    calibration = calibrate(render_calibration_sheet(Camera(), rng=np.random.default_rng(3))).save(
        tmp_path / "calibration.json")

    def closed_loop(**settings):
        config = BridgeConfig(fmu=fmu_paths["LQRController"], rig="udp://127.0.0.1:9", camera="udp://127.0.0.1:9101",
                              calibration=calibration, **settings)
        config.check()
        return config.rod_length

    assert closed_loop() == _start(fmu_paths["Rig"], "l") == 0.5
    assert closed_loop(rod_length=0.45) == 0.45  # the rig's own rod, stated
    monkeypatch.setattr(ip3d.fmus.build, "FMU_DIR", edited_rig[0].parent)  # the models changed: the default follows
    assert closed_loop() == 0.6


def test_the_virtual_rig_renders_the_sphere_where_its_plants_rod_puts_it(fmu_paths):
    """The upright sphere lies in the plane z = 0 of the camera model whatever the rod: with
    l = 0.6 m and the cart 10 cm along x, it is seen where the camera projects (0.1, 0, 0)."""
    from ip3d.hardware_io.virtual_rig import RigConfig, VirtualRig

    for length in (None, 0.6):
        parameters = {"x_0": 0.1, **({"l": length} if length else {})}
        rig = VirtualRig(RigConfig(plant=fmu_paths["Rig"], parameters=parameters, udp_port=0, camera_port=0,
                                   serial=False))
        try:
            rig.open()
            stream = rig.renderer
            assert stream.scene.rod_length == (length or _start(fmu_paths["Rig"], "l"))
            image = stream.render(0.0).astype(float)
            bright = image > 128
            v, u = np.nonzero(bright)
            expected = stream.camera.project(np.array([0.1, 0.0, 0.0]))
            assert abs(u.mean() - expected[0]) < 1.0 and abs(v.mean() - expected[1]) < 1.0, (u.mean(), v.mean(),
                                                                                              expected)
        finally:
            rig.close()


def test_a_vision_scenario_measures_with_the_rigs_rod(systems, tmp_path):
    from ip3d.cosim.scenario import build_system, load_scenario

    lengths = {}
    for name, extra in (("model", ""), ("stated", "\n[parameters.rig]\nl = 0.6\n")):
        path = tmp_path / f"{name}.toml"
        path.write_text(f'system = "{systems["LQRLoop"]}"\nduration = 0.01\n[sensor]\nkind = "vision"\n{extra}')
        system, ssp = build_system(load_scenario(path))
        try:
            lengths[name] = system.blocks["camera"].scene.rod_length
        finally:
            ssp.cleanup()
    assert lengths == {"model": 0.5, "stated": 0.6}


# ---- the observer's start ----
def test_the_start_names_are_the_fmus_parameters(fmu_paths):
    from fmpy import read_model_description

    def parameters(fmu):
        return {v.name for v in read_model_description(str(fmu)).modelVariables if v.causality == "parameter"}

    assert set(RIG_START) == set(OBSERVER_START) == set(MEASURED_STATES)
    assert set(RIG_START.values()) <= parameters(fmu_paths["Rig"])
    for controller in ("LQRController", "MRACController"):
        assert set(OBSERVER_START.values()) <= parameters(fmu_paths[controller]), controller
    assert observer_start({"psi": 1.0, "x": 2.0, "theta": 3.0, "y": 4.0}) == {
        "psi_hat_0": 1.0, "x_hat_0": 2.0, "theta_hat_0": 3.0, "y_hat_0": 4.0}


@pytest.mark.parametrize("system", ["LQRLoop", "MRACLoop"])
def test_the_hand_written_systems_bind_the_defined_starts(system):
    """The .ssd files are data: they start the rig and the observer with the names defined
    in cosim/interfaces.py, the observer at the rig's start."""
    from ip3d.cosim.ssp import SYSTEMS_DIR, parse_ssd

    path = SYSTEMS_DIR / f"{system}.ssd"
    _, components, _, _ = parse_ssd(path.read_bytes(), str(path))
    rig, controller = components["rig"].parameters, components["controller"].parameters
    assert set(rig) == set(RIG_START.values()) and set(controller) == set(OBSERVER_START.values())
    assert controller == observer_start({state: rig[RIG_START[state]] for state in MEASURED_STATES})


def test_the_scenarios_start_the_observer_with_the_defined_names(systems, tmp_path):
    from ip3d.cosim.scenario import build_system, load_scenario

    path = tmp_path / "start.toml"
    path.write_text(f'system = "{systems["LQRLoop"]}"\nduration = 0.01\n[initial]\npsi_deg = 2.0\nx = 0.03\n'
                    '[sensor]\nkind = "direct"\n')
    system, ssp = build_system(load_scenario(path))
    try:
        rig, controller = system.blocks["rig"].parameters, system.blocks["controller"].parameters
    finally:
        ssp.cleanup()
    assert rig[RIG_START["psi"]] == pytest.approx(np.radians(2.0)) and rig[RIG_START["x"]] == 0.03
    assert {name: controller[name] for name in OBSERVER_START.values()} == observer_start(
        {state: rig[RIG_START[state]] for state in MEASURED_STATES})


# ---- the comparison plot ----
def test_the_comparison_title_names_the_scenarios_compared(tmp_path):
    from ip3d.cosim.plots import comparison_title
    from ip3d.cosim.scenario import load_scenario

    first = tmp_path / "first.toml"
    first.write_text('label = "A"\nsystem = "LQRLoop"\nduration = 1.0\n[initial]\npsi_deg = 2.0\n'
                     '[[setpoint]]\ntime = 0.5\ny_ref = 0.02\n')
    second = tmp_path / "second.toml"
    second.write_text('label = "B"\nsystem = "MRACLoop"\nduration = 1.0\n[initial]\ntheta_deg = 1.5\n')
    a, b = load_scenario(first), load_scenario(second)
    title = comparison_title({"A": a, "B": b}, {"A": "ok", "B": "fell"})
    heading, what = title.split("\n")
    assert heading == "A (first.toml) and B (second.toml, fell): co-simulated FMUs"
    assert what == ("A: start psi 2, theta 0 deg, x 0, y 0 cm; y_ref 2 cm at 0.5 s | "
                    "B: start psi 0, theta 1.5 deg, x 0, y 0 cm")
    assert comparison_title({"A": a}).split("\n") == ["A (first.toml): co-simulated FMUs",
                                                      "start psi 2, theta 0 deg, x 0, y 0 cm; y_ref 2 cm at 0.5 s"]
