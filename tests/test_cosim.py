"""The co-simulation master: ordering, loops, failures, sensor blocks, SSP, agreement."""
from __future__ import annotations

import math
import zipfile

import numpy as np
import pytest

from ip3d.cosim.blocks import FmuBlock, PulseDisturbance, SampledSensor, SetpointSchedule
from ip3d.cosim.interfaces import observer_start
from ip3d.cosim.master import AlgebraicLoopError, Connection, SimulationError, System, evaluation_order, simulate
from ip3d.cosim.scenario import ScenarioError, build_system, load_scenario, run_scenario
from ip3d.cosim.ssp import SspError, read_ssp
from ip3d.fmus.build import FMU_DIR

DEG = math.pi / 180
SCENARIOS = FMU_DIR.parent.parent / "cosim" / "scenarios"


def test_feedthrough_chain_is_evaluated_in_order_without_delay():
    blocks = {  # declared in the wrong order on purpose
        "second": PulseDisturbance("second", 2.0, 0.0, 1.0),
        "first": PulseDisturbance("first", 1.0, 0.5, 1.0),
        "setpoints": SetpointSchedule("setpoints", {"x_ref": 0.0}, [(0.25, {"x_ref": 10.0})]),
    }
    connections = [Connection("setpoints", "x_ref", "first", "u"), Connection("first", "y", "second", "u")]
    system = System(blocks, connections)
    assert evaluation_order(system) == ["setpoints", "first", "second"]
    result = simulate(system, 1.0, 0.05)
    expected = np.where(result.time >= 0.25 - 1e-12, 10.0, 0.0) + np.where(result.time >= 0.5 - 1e-12, 1.0, 0.0) + 2.0
    expected[-1] -= 2.0  # the pulse of 'second' ends at t = 1
    np.testing.assert_allclose(result["second.y"], expected)


def test_algebraic_loop_names_its_ports():
    blocks = {"a": PulseDisturbance("a", 1.0, 0.0, 1.0), "b": PulseDisturbance("b", 1.0, 0.0, 1.0)}
    system = System(blocks, [Connection("a", "y", "b", "u"), Connection("b", "y", "a", "u")])
    with pytest.raises(AlgebraicLoopError) as caught:
        evaluation_order(system)
    assert set(caught.value.ports) == {"a.u", "a.y", "b.u", "b.y"}
    assert "algebraic loop through" in str(caught.value)


def test_bad_connections_are_named():
    blocks = {"a": PulseDisturbance("a", 1.0, 0.0, 1.0)}
    with pytest.raises(ValueError, match=r"a has no output 'z'"):
        System(blocks, [Connection("a", "z", "a", "u")]).check()
    with pytest.raises(ValueError, match=r"no block 'nope'"):
        System(blocks, [Connection("nope", "y", "a", "u")]).check()


def test_sampled_sensor_holds_delays_and_quantizes():
    ramp = SetpointSchedule("ramp", {"x_ref": 0.0}, [(k * 1e-3, {"x_ref": k * 1e-3}) for k in range(1001)])
    sensor = SampledSensor("camera", {"x_ref": "x_m"}, period=0.01, latency=0.02, quantum={"x_ref": 0.004})
    system = System({"ramp": ramp, "camera": sensor}, [Connection("ramp", "x_ref", "camera", "x_ref")])
    result = simulate(system, 0.5, 1e-3)
    t = result.time
    sampled_at = np.maximum(0.0, np.floor((t - 0.02) / 0.01 + 1e-6) * 0.01)
    expected = 0.004 * np.floor(sampled_at / 0.004 + 0.5)
    np.testing.assert_allclose(result["camera.x_m"], expected, atol=1e-12)


def test_sensor_noise_is_reproducible_and_has_the_asked_deviation():
    def run(seed):
        source = SetpointSchedule("s", {"x_ref": 1.0})
        sensor = SampledSensor("enc", {"x_ref": "x_m"}, period=1e-3, noise={"x_ref": 0.01}, seed=seed)
        return simulate(System({"s": source, "enc": sensor}, [Connection("s", "x_ref", "enc", "x_ref")]), 2.0, 1e-3)["enc.x_m"]

    a, b, c = run(1), run(1), run(2)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert abs(np.std(a - 1.0) - 0.01) < 0.001


def test_a_failing_fmu_stops_the_run_and_keeps_the_results(systems):
    scenario = load_scenario(SCENARIOS / "lqr.toml")
    scenario.disturbances = [("Vx", float("nan"), 0.5, 0.1)]
    with pytest.raises(SimulationError) as caught:
        run_scenario(scenario)
    error = caught.value.error
    assert (error.block, error.call) == ("rig", "fmi2SetReal")
    assert error.time == pytest.approx(0.5)
    assert "not finite" in error.detail
    partial = caught.value.result
    assert not partial.complete
    # every row recorded before the failure is kept, the one at 0.5 with the NaN pulse in it
    assert partial.time[-1] == pytest.approx(0.5) and np.all(np.isfinite(partial["rig.psi"]))
    assert np.isnan(partial["disturbance_1.y"][-1]) and np.isfinite(partial["disturbance_1.y"][-2])


@pytest.mark.parametrize("name", ["lqr", "mrac"])
def test_default_scenarios_balance_then_follow_the_step(systems, name):
    scenario = load_scenario(SCENARIOS / f"{name}.toml")
    result = run_scenario(scenario)
    t = result.time
    assert np.abs(result["rig.psi"]).max() < 10 * DEG
    assert abs(result["rig.x"][np.searchsorted(t, 3.9)]) < 1e-3  # centred before the step
    assert result["rig.x"][-1] == pytest.approx(0.05, abs=1e-3)  # at the new setpoint
    assert abs(result["rig.y"][-1]) < 1e-3
    assert np.abs(result["controller.Vx"]).max() <= 24.0 + 1e-9
    # the camera is sampled and held: psi_m changes at most once per frame
    changes = np.count_nonzero(np.diff(result["camera.psi_m"]))
    assert changes <= math.ceil(8.0 * 123) + 1


@pytest.mark.parametrize("controller", ["LQR", "MRAC"])
def test_cosimulation_converges_to_the_monolithic_closed_loop(fmu_paths, controller):
    """Separate Rig and controller FMUs at step h against the ClosedLoop FMU.

    The coupling holds each input for one step (zero-order hold), a first-order error
    e(h) = c h + O(h^2). The tolerance is derived from the step by Richardson: the
    deviation at h must be within 1.25 x 2 |y_h - y_{h/2}| (the estimate of c h), and
    halving the step must halve the deviation.
    """
    from fmpy import simulate_fmu

    start = {"psi_0": 3 * DEG, "theta_0": 3 * DEG, "x_0": 0.05, "y_0": 0.05}
    observer = observer_start({"psi": 3 * DEG, "x": 0.05, "theta": 3 * DEG, "y": 0.05})
    outputs = ("psi", "x", "theta", "y")

    def cosim(h):
        blocks = {"rig": FmuBlock("rig", fmu_paths["Rig"], start),
                  "controller": FmuBlock("controller", fmu_paths[f"{controller}Controller"], observer)}
        connections = [Connection("rig", n, "controller", n + "_m") for n in outputs] + \
                      [Connection("controller", v, "rig", v) for v in ("Vx", "Vy")]
        result = simulate(System(blocks, connections), 5.0, h)
        return np.array([result[f"rig.{n}"][::int(round(1e-3 / h))] for n in outputs])

    reference = simulate_fmu(str(fmu_paths[f"ClosedLoop{controller}"]), stop_time=5.0, output_interval=1e-3,
                             relative_tolerance=1e-9)
    mono = np.array([reference[n] for n in outputs])
    y1, y2, y4 = cosim(1e-3), cosim(5e-4), cosim(2.5e-4)
    deviation = np.abs(y1 - mono).max(axis=1)
    estimate = 2 * np.abs(y1 - y2).max(axis=1)
    assert np.all(deviation <= 1.25 * estimate), (deviation, estimate)
    ratio = np.abs(y1 - mono).max() / np.abs(y2 - mono).max()
    assert 1.6 < ratio < 2.5, ratio
    assert np.abs(y4 - mono).max() < np.abs(y2 - mono).max()


@pytest.mark.parametrize("name", ["LQRLoop", "MRACLoop"])
def test_ssp_is_valid_and_fmpy_ssp_runs_it_like_our_master(systems, name):
    """FMPy's SSP simulation of the FMU-only system agrees with our master.

    fmpy.ssp starts every connector at 0, so in its first step the rig sees zero voltage
    and the controller zero measurements; our run emulates that with pulses of minus the
    initial values during the first step, and then both must agree to solver precision.
    """
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import Parameter, ParameterSet, read_ssd

    path = systems[name]
    read_ssd(str(path), validate=True)  # schema-valid SSP 1.0
    ssp = read_ssp(path)
    parameters = ParameterSet()
    parameters.parameters = []
    for component in ssp.components.values():
        for key, value in component.parameters.items():
            p = Parameter()
            p.name, p.type, p.value = f"{component.name}.{key}", "Real", value
            parameters.parameters.append(p)
    h, duration = 1e-3, 3.0
    theirs = simulate_ssp(str(path), stop_time=duration, step_size=h, parameter_set=parameters)

    blocks = {n: FmuBlock(n, ssp.fmu_path(n), c.parameters) for n, c in ssp.components.items()}
    first = simulate(System(blocks, [Connection(*c) for c in ssp.connections]), h, h)
    blocks = {n: FmuBlock(n, ssp.fmu_path(n), c.parameters) for n, c in ssp.components.items()}
    connections = []
    for k, (source, output, target, inp) in enumerate(ssp.connections):
        pulse = PulseDisturbance(f"zero_{k}", -first[f"{source}.{output}"][0], 0.0, h / 2)
        blocks[pulse.name] = pulse
        connections += [Connection(source, output, pulse.name, "u"), Connection(pulse.name, "y", target, inp)]
    ours = simulate(System(blocks, connections), duration, h)
    ssp.cleanup()
    # fmpy's row at t holds the values after the step from t, i.e. at t + h
    for signal in ("rig.psi", "rig.x", "rig.theta", "rig.y"):
        b = ours[signal][1:]
        a = theirs[signal][:len(b)]  # fmpy may add a last row from accumulated round-off
        assert len(a) == len(b) == round(duration / h)
        assert np.abs(a - b).max() < 1e-9 * max(1.0, np.abs(b).max()), signal


def test_scenario_errors_name_file_and_field(tmp_path, systems):
    def scenario(text):
        path = tmp_path / "s.toml"
        path.write_text(text)
        return path

    with pytest.raises(ScenarioError, match=r"s\.toml: missing field 'duration'"):
        load_scenario(scenario('system = "LQRLoop"\n'))
    with pytest.raises(ScenarioError, match=r"s\.toml: unknown field\(s\) durration"):
        load_scenario(scenario('system = "LQRLoop"\ndurration = 1\n'))
    with pytest.raises(ScenarioError, match=r"\[initial\]: field 'psi_deg' must be a number"):
        load_scenario(scenario('system = "LQRLoop"\nduration = 1\n[initial]\npsi_deg = "3"\n'))
    with pytest.raises(ScenarioError, match=r"\[sensor\]: field 'kind' must be"):
        load_scenario(scenario('system = "LQRLoop"\nduration = 1\n[sensor]\nkind = "vision2"\n'))
    with pytest.raises(ScenarioError, match=r"\[\[disturbance\]\] #1: field 'input' must be"):
        load_scenario(scenario('system = "LQRLoop"\nduration = 1\n[[disturbance]]\ninput = "Vz"\n'))
    with pytest.raises(ScenarioError, match=r"s\.toml: Invalid value \(at line 1"):
        load_scenario(scenario('system = \n'))
    missing = load_scenario(scenario('system = "nowhere.ssp"\nduration = 1\n'))
    with pytest.raises(ScenarioError, match=r"field 'system'.*nowhere\.ssp: no such file"):
        build_system(missing)
    wrong = load_scenario(scenario('system = "LQRLoop"\nduration = 1\n[parameters.rig]\nV_maxx = 3\n'))
    with pytest.raises(ScenarioError, match=r"rig \(Rig\.fmu\): no variable 'V_maxx'"):
        build_system(wrong)


def test_broken_ssp_files_are_named(tmp_path, systems):
    good = systems["LQRLoop"]
    with zipfile.ZipFile(good) as archive:
        ssd = archive.read("SystemStructure.ssd").decode()

    def repack(text, name):
        path = tmp_path / name
        with zipfile.ZipFile(path, "w") as archive:
            archive.writestr("SystemStructure.ssd", text)
        return path

    with pytest.raises(SspError, match=r"bad\.ssp:SystemStructure\.ssd:3: not well-formed XML \(Comment not terminated"):
        read_ssp(repack(ssd[:200], "bad.ssp"))
    broken = ssd.replace('endElement="rig" endConnector="Vx"', 'endElement="rigg" endConnector="Vx"')
    with pytest.raises(SspError, match=r"connection controller\.Vx -> rigg\.Vx: no component 'rigg'"):
        read_ssp(repack(broken, "conn.ssp"))
    with pytest.raises(SspError, match=r"resources/Rig\.fmu is not in the archive"):
        read_ssp(repack(ssd, "nofmu.ssp"))
    (tmp_path / "plain.ssp").write_text("not a zip")
    with pytest.raises(SspError, match="not a zip file"):
        read_ssp(tmp_path / "plain.ssp")
