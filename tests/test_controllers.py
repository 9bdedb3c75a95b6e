"""Controller blocks and FMUs: design values as defaults, closed loops that balance the rod."""
from __future__ import annotations


import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi2 import FMU2Slave

from ip3d.cosim.design.controllers import design_from_fmu
from ip3d.cosim.interfaces import observer_start
from ip3d.cosim.design.modelica_design import DESIGN_FILE, read_design_numbers, same_design, step_of, write_design
from ip3d.fmus.build import FMU_DIR, PACKAGE_DIR
from tests.conftest import edit

DEG = np.pi / 180


def drive_limit() -> float:
    """The models' drive limit [V]: the Rig FMU's V_max default (Plant.drive_limit)."""
    md = read_model_description(str(FMU_DIR / "Rig.fmu"))
    return float(next(v.start for v in md.modelVariables if v.name == "V_max"))

START = {"psi_0": 3 * DEG, "theta_0": 3 * DEG, "x_0": 0.05, "y_0": 0.05}


def assert_balanced(psi, x, theta, y, vx, vy):
    """Upright and centred at the end, voltages within the drive limit all along."""
    assert np.abs(np.concatenate([psi[-1:], theta[-1:]])).max() < 0.01 * DEG
    assert np.abs(np.concatenate([x[-1:], y[-1:]])).max() < 1e-3
    assert np.abs(np.concatenate([psi, theta])).max() < 10 * DEG
    assert np.abs(np.concatenate([vx, vy])).max() <= drive_limit() + 1e-9


@pytest.mark.parametrize("name", ["ClosedLoopLQR", "ClosedLoopMRAC"])
def test_monolithic_closed_loop_balances(fmu_paths, name):
    result = simulate_fmu(str(fmu_paths[name]), stop_time=5.0, output_interval=1e-3)
    assert result["psi"][0] == pytest.approx(3 * DEG) and result["x"][0] == pytest.approx(0.05)
    assert_balanced(*(result[n] for n in ("psi", "x", "theta", "y", "Vx", "Vy")))


class Instance:
    """An FMU instantiated for Co-Simulation with FMPy, addressed by variable name."""

    def __init__(self, path, workdir, name):
        md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path), str(workdir / name)),
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate()

    def set(self, **values):
        self.fmu.setReal([self.vr[k] for k in values], list(values.values()))

    def get(self, *names):
        return self.fmu.getReal([self.vr[n] for n in names])


def cosimulate(rig_path, controller_path, workdir, controller_parameters=None, duration=5.0, step=1e-3):
    """Rig and controller FMUs stepped side by side, measurements ideal (the rig's outputs)."""
    rig = Instance(rig_path, workdir, "rig")
    controller = Instance(controller_path, workdir, "controller")
    measured = ("psi", "x", "theta", "y")
    try:
        rig.fmu.setupExperiment(startTime=0.0)
        rig.fmu.enterInitializationMode()
        rig.set(**START)
        rig.fmu.exitInitializationMode()
        first = dict(zip(measured, rig.get(*measured)))
        controller.fmu.setupExperiment(startTime=0.0)
        # start the observer at the first measurement, rates zero (as ClosedLoop* do)
        controller.set(**observer_start(first),
                       **(controller_parameters or {}))
        controller.fmu.enterInitializationMode()
        controller.fmu.exitInitializationMode()
        rows = []
        steps = int(round(duration / step))
        for k in range(steps + 1):
            values = rig.get(*measured)
            controller.set(**{f"{n}_m": v for n, v in zip(measured, values)})
            vx, vy = controller.get("Vx", "Vy")
            rows.append([*values, vx, vy])
            if k == steps or not np.all(np.abs(values) < 10):
                break
            rig.set(Vx=vx, Vy=vy)
            t = k * step
            rig.fmu.doStep(t, step)
            controller.fmu.doStep(t, step)
        final_gains = controller.get(*[f"K_x[{i}]" for i in range(1, 5)]) if "K_x[1]" in controller.vr else None
        return np.array(rows).T, final_gains
    finally:
        rig.fmu.freeInstance()
        controller.fmu.freeInstance()


@pytest.mark.parametrize("name", ["LQRController", "MRACController"])
def test_controller_fmu_balances_the_rig_fmu(fmu_paths, tmp_path, name):
    trajectory, _ = cosimulate(fmu_paths["Rig"], fmu_paths[name], tmp_path)
    assert trajectory.shape[1] == 5001
    assert_balanced(*trajectory)


def flipped_gain(fmu_path, prefix):
    md = read_model_description(str(fmu_path))
    return {v.name: -float(v.start) for v in md.modelVariables
            if v.causality == "parameter" and v.name.startswith(prefix)}


@pytest.mark.parametrize("name, prefix", [("LQRController", "K["), ("MRACController", "mrac_x.K0[")])
def test_controller_with_flipped_gain_does_not_balance(fmu_paths, tmp_path, name, prefix):
    flipped = flipped_gain(fmu_paths[name], prefix)
    assert len(flipped) in (4, 16)
    trajectory, _ = cosimulate(fmu_paths["Rig"], fmu_paths[name], tmp_path, flipped, duration=3.0)
    psi = trajectory[0]
    assert np.abs(psi).max() > 30 * DEG


def test_mrac_gains_adapt_from_their_initial_values(fmu_paths, tmp_path):
    md = read_model_description(str(fmu_paths["MRACController"]))
    k0 = np.array([float(v.start) for v in md.modelVariables if v.name.startswith("mrac_x.K0[")])
    trajectory, gains = cosimulate(fmu_paths["Rig"], fmu_paths["MRACController"], tmp_path)
    assert_balanced(*trajectory)
    change = np.abs(np.array(gains) - k0)
    assert change.max() > 1e-6 * np.abs(k0).max()


def test_design_values_are_the_parameter_defaults(fmu_paths):
    result = design_from_fmu(fmu_paths["Rig"])
    md = read_model_description(str(fmu_paths["LQRController"]))
    start = {v.name: float(v.start) for v in md.modelVariables if v.causality == "parameter"}
    K = np.array([[start[f"K[{i},{j}]"] for j in range(1, 9)] for i in range(1, 3)])
    L = np.array([[start[f"L[{i},{j}]"] for j in range(1, 5)] for i in range(1, 9)])
    text = (PACKAGE_DIR / DESIGN_FILE).read_text()
    written = read_design_numbers(text)
    # the FMU's defaults are the file's numbers, exactly: the build compiles the file
    np.testing.assert_array_equal(K, written["K"])
    np.testing.assert_array_equal(L, written["L"])
    # and the file is this design, each number to its written step (1e-9 of its matrix's largest
    # entry: cosim/design/modelica_design.py) and the planes' cross entries exactly zero
    np.testing.assert_allclose(K, result.K, rtol=0, atol=step_of(result.K))
    np.testing.assert_allclose(L, result.L, rtol=0, atol=step_of(result.L))
    assert step_of(result.K) <= 1e-9 * np.abs(result.K).max() and step_of(result.L) <= 1e-9 * np.abs(result.L).max()
    assert not K[0, 4:].any() and not K[1, :4].any() and not L[4:, :2].any() and not L[:4, 2:].any()
    # the text as the writer writes it, but for a number one step off: a value on a rounding boundary
    # rounds the other way on another machine's BLAS, and the file is the same design there
    assert same_design(text, result)


def test_a_changed_plant_changes_the_written_design(package_copy, tmp_path):
    before = (package_copy / DESIGN_FILE).read_text()
    assert not write_design(package_copy, tmp_path, echo=lambda *_: None)  # current: untouched
    edit(package_copy / "Plant" / "Rig.mo", 'b_x = Plant.cart_gain_x "Voltage gain of the x axis',
         'b_x = 0.5 "Voltage gain of the x axis')
    assert write_design(package_copy, tmp_path, echo=lambda *_: None)
    after = (package_copy / DESIGN_FILE).read_text()
    # B[2,1] = -b_x / l: -0.675 before, -1.0 after
    assert "{-0.675, 0.0}" in before and "{-0.675, 0.0}" not in after and "{-1.0, 0.0}" in after
