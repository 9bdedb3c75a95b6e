"""Golden trajectories: the default scenarios stay inside their tolerance tubes under solver
noise, and leave them for a gain changed by 5 % (``ip3d.cosim.references``)."""
from __future__ import annotations

import numpy as np
import pytest
from fmpy import read_model_description

from ip3d.cosim import references
from ip3d.cosim.master import simulate
from ip3d.cosim.metrics import scenario_summary
from ip3d.cosim.references import Reference, Tube, compare, load_reference_scenario, read_reference, tube
from ip3d.cosim.scenario import SCENARIO_DIR, build_system
from ip3d.fmus.build import FMU_DIR

SCENARIOS = sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))
CONTROLLER_FMU = {"lqr": "LQRController", "mrac": "MRACController"}
# the gain changed by 5 %: LQR psi -> Vx; MRAC x plane's initial adaptive gain on its first state
GAIN = {"lqr": "K[1,1]", "mrac": "mrac_x.K0[1]"}
RK4 = {"solver.fixed_step": 1e-4}


def run(name, tolerance=None, parameters=None):
    """Run scenario ``name`` with the FMUs' integrator tolerance and extra parameters changed."""
    scenario = load_reference_scenario(SCENARIO_DIR / f"{name}.toml")
    for component, values in (parameters or {}).items():
        scenario.parameters[component] = {**scenario.parameters.get(component, {}), **values}
    system, ssp = build_system(scenario)
    try:
        if tolerance is not None:
            for block in system.blocks.values():
                if hasattr(block, "tolerance"):  # the FmuBlocks
                    block.tolerance = tolerance
        return simulate(system, scenario.duration, scenario.step)
    finally:
        ssp.cleanup()


def default_start(fmu, variable):
    md = read_model_description(str(FMU_DIR / f"{fmu}.fmu"))
    return float(next(v.start for v in md.modelVariables if v.name == variable))


def check(name, result):
    return compare(read_reference(name), result.time, result.columns)


def test_every_scenario_has_a_small_reference():
    assert SCENARIOS == ["lqr", "mrac"]
    for name in SCENARIOS:
        reference = read_reference(name)
        assert list(reference.columns) == list(references.SIGNALS)
        assert reference.meta["scenario"] == name and set(reference.meta["summary"]) >= {"peak_tilt_deg"}
        for suffix in ("csv", "json"):
            assert (references.REFERENCE_DIR / f"{name}.{suffix}").stat().st_size < 100_000


@pytest.mark.paper
@pytest.mark.parametrize("name", SCENARIOS)
@pytest.mark.parametrize("variant", ["default", "tolerance 1e-8", "RK4 0.1 ms"])
def test_run_inside_reference_tube(systems, name, variant):
    kwargs = {"default": {}, "tolerance 1e-8": {"tolerance": 1e-8},
              "RK4 0.1 ms": {"parameters": {"rig": RK4, "controller": RK4}}}[variant]
    report = check(name, run(name, **kwargs))
    assert report.ok, "\n".join(map(str, report.violations))
    # solver noise uses a small part of the tube: the tolerances are far from marginal
    assert max(report.usage.values()) < 0.05, report.usage


@pytest.mark.paper
@pytest.mark.parametrize("name", SCENARIOS)
def test_changed_gain_leaves_tube(systems, name):
    gain = GAIN[name]
    changed = 1.05 * default_start(CONTROLLER_FMU[name], gain)
    report = check(name, run(name, parameters={"controller": {gain: changed}}))
    assert report.violations
    assert {v.signal for v in report.violations} >= {"rig.psi", "rig.x", "controller.Vx"}
    assert max(report.usage.values()) > 10  # clearly outside, not at the edge


@pytest.mark.paper
def test_summary_figures_match_reference(systems):
    """The sidecar's figures are those of the current run (what --update would write)."""
    for name in SCENARIOS:
        result = run(name)
        stored = read_reference(name).meta["summary"]
        setpoints = load_reference_scenario(SCENARIO_DIR / f"{name}.toml").setpoints
        for key, value in scenario_summary(result, setpoints).items():
            assert value == pytest.approx(stored[key], rel=1e-3, abs=1e-3), key


# ---- the tube itself, on synthetic signals ----

T = np.arange(0.0, 2.0 + 1e-12, 1e-3)
TUBE = Tube(time_tol=2e-3, rel_tol=1e-3, abs_tol={"": 0.0})


def sine(shift=0.0, offset=0.0):
    """One period of a 1 Hz sine from t = 0.5 s, zero before and after (flat at both ends,
    as a run that starts from the reference's initial state)."""
    t = T - shift
    return np.where((t >= 0.5) & (t <= 1.5), np.sin(2 * np.pi * (t - 0.5)), 0.0) + offset


def synthetic_reference():
    return Reference(T[::5], {"s": sine()[::5]}, {"s": ""})


def test_tube_bounds_are_window_min_max_plus_tolerance():
    t = np.array([0.0, 1.0, 2.0, 3.0])
    lower, upper = tube(t, np.array([0.0, 1.0, 0.0, 0.0]), time_tol=1.0, value_tol=0.1)
    np.testing.assert_allclose(lower, [-0.1, -0.1, -0.1, -0.1])
    np.testing.assert_allclose(upper, [1.1, 1.1, 1.1, 0.1])
    # window ends between the points are read from the linear interpolation
    lower, upper = tube(t, np.array([0.0, 1.0, 0.0, 0.0]), time_tol=0.25, value_tol=0.0, at=[0.5])
    np.testing.assert_allclose([lower[0], upper[0]], [0.25, 0.75])


@pytest.mark.parametrize("shift", [1.5e-3, -1.5e-3, 2e-3])
def test_time_shift_within_time_tol_passes(shift):
    report = compare(synthetic_reference(), T, {"s": sine(shift)}, TUBE)
    assert report.ok, report.violations


@pytest.mark.parametrize("shift", [5e-3, -5e-3])
def test_time_shift_beyond_time_tol_fails(shift):
    report = compare(synthetic_reference(), T, {"s": sine(shift)}, TUBE)
    (violation,) = report.violations
    assert violation.signal == "s" and violation.size > 0
    # the first violation is where the slope is steep: at the start of the sine
    assert 0.5 <= violation.time < 0.55


def test_value_offset_beyond_tube_fails_inside_passes():
    inside = compare(synthetic_reference(), T, {"s": sine(offset=0.9e-3)}, TUBE)
    assert inside.ok and 0.5 < inside.usage["s"] < 1
    outside = compare(synthetic_reference(), T, {"s": sine(offset=1.5e-3)}, TUBE)
    (violation,) = outside.violations
    # where the signal is flat the time window adds nothing: the excess is the offset beyond 1e-3
    assert violation.size == pytest.approx(0.5e-3, rel=1e-3)
    assert violation.count > 0


def test_local_bump_reports_first_time_and_size():
    bumped = sine()
    bumped[(T >= 1.2) & (T <= 1.3)] += 0.01
    (violation,) = compare(synthetic_reference(), T, {"s": bumped}, TUBE).violations
    assert violation.time == pytest.approx(1.2)
    assert violation.size == pytest.approx(0.01 - 1e-3, abs=2e-4)


def test_missing_signal_and_short_run_are_violations():
    reference = synthetic_reference()
    (missing,) = compare(reference, T, {}, TUBE).violations
    assert missing.signal == "s" and missing.size == np.inf
    short = T < 1.0
    (cut,) = compare(reference, T[short], {"s": sine()[short]}, TUBE).violations
    assert cut.time == pytest.approx(1.0)
