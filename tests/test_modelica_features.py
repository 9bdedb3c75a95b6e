"""The Modelica feature suite: small models of tests/modelica/Features, each built with
``ip3d build --class`` and run in Co-Simulation (our integrator) and Model Exchange (FMPy's
CVODE with our event indicators), compared with an analytic answer or a solve_ivp written
here; and the exact error of every construct that stays unsupported."""
from __future__ import annotations

import functools
import shutil
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from scipy.integrate import solve_ivp

from ip3d.fmus.build import BuildError, build_class
from ip3d.fmus.frontend import ModelicaError
from tests.conftest import initialized_model_exchange, one_model_package, recording_callbacks

FEATURES = Path(__file__).parent / "modelica" / "Features"
BOTH = ["CoSimulation", "ModelExchange"]


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    out = tmp_path_factory.mktemp("features")

    @functools.cache  # each model built once per module
    def fmu(name: str) -> Path:
        return build_class(f"Features.{name}", FEATURES, out).path

    return fmu


def final_arrays(result):
    """The end values of a result's array variables: ``got(name, n)`` (a vector) and
    ``matrix(name, rows, cols)``."""
    final = {name: result[name][-1] for name in result.dtype.names}

    def got(name, n):
        return np.array([final[f"{name}[{i}]"] for i in range(1, n + 1)])

    def matrix(name, rows, cols):
        return np.array([[final[f"{name}[{i},{j}]"] for j in range(1, cols + 1)] for i in range(1, rows + 1)])

    return got, matrix


def run(path, fmi_type, **options):
    options.setdefault("relative_tolerance", 1e-10)
    return simulate_fmu(str(path), fmi_type=fmi_type, **options)


# ---- hybrid benchmarks ----------------------------------------------------------------------

G, E = 9.81, 0.8


def ball_height(t):
    """Analytic height of the bouncing ball (h0 = 1, v0 = 0) and its impact times."""
    v1 = np.sqrt(2 * G)
    impacts = [np.sqrt(2 / G)]
    for k in range(1, 30):
        impacts.append(impacts[-1] + 2 * E ** k * v1 / G)
    impacts = np.array(impacts)
    h = np.empty_like(t)
    for i, ti in enumerate(t):
        k = np.searchsorted(impacts, ti, side="right") - 1
        if k < 0:
            h[i] = 1 - G / 2 * ti ** 2
        else:
            s = ti - impacts[k]
            h[i] = E ** (k + 1) * v1 * s - G / 2 * s ** 2
    return h, impacts


@pytest.mark.parametrize("fmi_type", BOTH)
def test_bouncing_ball_impacts_to_1e8_over_ten_bounces(built, fmi_type):
    _, impacts = ball_height(np.zeros(1))
    stop = (impacts[9] + impacts[10]) / 2  # ten impacts
    result = run(built("BouncingBall"), fmi_type, stop_time=stop, output_interval=1e-3,
                 relative_tolerance=1e-12, output=["h", "v", "bounces"])
    h, _ = ball_height(result["time"])
    # a misplaced impact by dt shifts the height after it by about v*dt (v up to 4.4 m/s)
    assert np.abs(result["h"] - h).max() < 1e-8 * 4.4
    assert result["bounces"][-1] == 10
    assert result["h"].min() > -1e-9


@pytest.mark.parametrize("fmi_type", BOTH)
def test_staircase_counts_time_events(built, fmi_type):
    result = run(built("Staircase"), fmi_type, stop_time=1.0, output_interval=0.05, output=["count", "y"])
    t = result["time"]
    inside = np.abs((t / 0.25) - np.round(t / 0.25)) > 1e-6  # away from the ticks themselves
    expected = np.floor(t / 0.25 + 1e-9) + 1  # sample(0, 0.25) fires at 0, 0.25, ...
    assert np.array_equal(result["count"][inside], expected[inside])
    assert np.allclose(result["y"][inside], 0.5 * expected[inside])


@pytest.mark.parametrize("fmi_type", BOTH)
def test_sampled_controller_holds_between_samples(built, fmi_type):
    k, Ts = 2.0, 0.1
    result = run(built("SampledP"), fmi_type, stop_time=1.0, output_interval=0.01, output=["x", "u"])
    # exact solution: u = -k x(t_j) held on [t_j, t_j+1), x relaxes towards u
    x_tick = [1.0]
    for _ in range(12):
        u = -k * x_tick[-1]
        x_tick.append(u + (x_tick[-1] - u) * np.exp(-Ts))
    t = result["time"]
    j = np.floor(t / Ts + 1e-9).astype(int)
    u = -k * np.array(x_tick)[j]
    x = u + (np.array(x_tick)[j] - u) * np.exp(-(t - j * Ts))
    away = np.abs(t / Ts - np.round(t / Ts)) > 1e-6
    assert np.abs(result["x"][away] - x[away]).max() < 1e-7
    assert np.abs(result["u"][away] - u[away]).max() < 1e-7


# ME with CVODE too: it lands the switch-off exactly on T = high, where T < high takes the
# value of the side T moves to (fmus/events.py); before that rule the relay stayed off
@pytest.mark.parametrize("fmi_type, options, margin", [
    ("CoSimulation", {}, 1e-6),
    ("ModelExchange", {}, 1e-6),
    ("ModelExchange", {"solver": "Euler", "step_size": 1e-4}, 1e-3)])
def test_relay_with_hysteresis_switches_at_its_thresholds(built, fmi_type, options, margin):
    result = run(built("Relay"), fmi_type, stop_time=5.0, output_interval=1e-3, output=["T", "on"], **options)
    T, on = result["T"], result["on"].astype(bool)
    assert T.max() < 0.6 + margin and T[result["time"] > 1].min() > 0.4 - margin
    # the analytic first switch-off: T = 1 - exp(-t) reaches 0.6 at t = ln 2.5
    first_off = result["time"][np.argmax(~on)]
    assert abs(first_off - np.log(2.5)) < 2e-3
    switches = np.count_nonzero(np.diff(on.astype(int)))
    assert switches >= 6


@pytest.mark.parametrize("fmi_type", BOTH)
def test_coulomb_friction_against_solve_ivp(built, fmi_type):
    m, F, c, k = 1.0, 0.5, 0.1, 1.0

    def rhs(t, y, sign):
        x, v = y
        return [v, (-k * x - c * v - F * sign) / m]

    # the mass starts sliding (v < 0) and slides until v returns to zero; there, with
    # |k x| < F, this friction law (without stiction) chatters, so the comparison ends there
    stop = lambda t, y, sign: y[1]
    stop.terminal, stop.direction = True, 1
    first = solve_ivp(rhs, (0.0, 5.0), [1.0, -0.2], args=(-1.0,), events=stop, rtol=1e-11, atol=1e-12,
                      dense_output=True)
    until = first.t[-1]
    result = run(built("Friction"), fmi_type, stop_time=until - 1e-3, output_interval=0.01, output=["x", "v", "f"])
    t = result["time"]
    mask = t > 0
    expected = first.sol(t[mask])
    assert np.abs(result["x"][mask] - expected[0]).max() < 1e-6
    assert np.allclose(result["f"][mask], -F)


# ---- Integer, Boolean, enumerations; edge, change, elsewhen, initial(), functions -----------------

def discrete_expectations(t, steps=3, hold_from=None, offset=0):
    ticks = np.floor(t / 0.1 + 1e-9).astype(int)
    if hold_from is not None:
        ticks = np.minimum(ticks, int(np.floor(hold_from / 0.1 + 1e-9)))
    gear = np.where(ticks >= 2 * steps, 3, np.where(ticks >= steps, 2, 1))
    changes = (gear > 1).astype(int) + (gear > 2).astype(int) + np.where(t > 0.95, 100, 0)
    return {"count": ticks + offset, "gear": gear, "changes": changes, "rises": (t > 0.55).astype(int),
            "crossed": t > 0.55, "started": np.full_like(ticks, 7), "q": ticks // steps, "r": ticks % steps,
            "big": np.maximum(ticks, steps), "m": np.mod(-ticks, steps)}


def away_from_events(t):
    return (np.abs(t / 0.1 - np.round(t / 0.1)) > 1e-6) & (np.abs(t - 0.55) > 1e-6) & (np.abs(t - 0.95) > 1e-6)


@pytest.mark.parametrize("fmi_type", BOTH)
def test_discrete_variables_events_and_functions(built, fmi_type):
    result = run(built("Discrete"), fmi_type, stop_time=1.0, output_interval=0.05)
    t = result["time"]
    keep = away_from_events(t)
    for name, values in discrete_expectations(t).items():
        assert np.array_equal(result[name][keep], values[keep]), name


@pytest.mark.parametrize("fmi_type", BOTH)
def test_integer_and_boolean_inputs_and_parameters(built, fmi_type):
    inputs = np.array([(0.0, False, 5), (0.45, False, 5), (0.45, True, 5), (2.0, True, 5)],
                      dtype=[("time", float), ("hold", bool), ("offset", np.int32)])
    result = run(built("Discrete"), fmi_type, stop_time=1.0, output_interval=0.05, input=inputs,
                 start_values={"steps": 2})
    t = result["time"]
    keep = away_from_events(t) & (np.abs(t - 0.45) > 1e-6)
    expected = discrete_expectations(t, steps=2, hold_from=0.45, offset=5)
    for name in ("count", "q", "r", "gear"):
        assert np.array_equal(result[name][keep], expected[name][keep]), name
    # a Boolean parameter switches the counting off; an Integer outside min/max is refused
    off = run(built("Discrete"), fmi_type, stop_time=0.5, output_interval=0.05, start_values={"enabled": False})
    assert (off["count"] == 0).all()
    with pytest.raises(Exception):
        run(built("Discrete"), fmi_type, stop_time=0.5, start_values={"steps": 11})


def test_enumeration_is_a_type_definition(built):
    from fmpy import read_model_description

    description = read_model_description(str(built("Discrete")))
    gear_type = {t.name: t for t in description.typeDefinitions}["Features.Gear"]
    assert [(item.name, int(item.value)) for item in gear_type.items] == [("park", 1), ("slow", 2), ("fast", 3)]
    gear = {v.name: v for v in description.modelVariables}["gear"]
    assert gear.type == "Enumeration" and gear.declaredType.name == "Features.Gear"


@pytest.mark.parametrize("name", ["BouncingBall", "Staircase", "SampledP", "Relay", "Friction", "Discrete",
                                  "SteadyState", "Guarded", "NonlinearLoop", "FreeParameter", "Sawtooth",
                                  "Slices", "IntegerInContinuous", "PreInitial", "Builtins", "Thermostat", "Thresholds",
                                  "ForEquations", "InitialAlgorithm", "NestedLoops"])
def test_feature_fmus_pass_fmpy_validation(built, name):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(built(name))) == []


# ---- integer(), mod(), rem(), div() of a continuous ramp: held between their events ------------

@pytest.mark.parametrize("fmi_type", BOTH)
def test_integer_functions_of_a_continuous_variable_generate_events(built, fmi_type):
    result = run(built("Sawtooth"), fmi_type, stop_time=2.5, output_interval=0.1,
                 output=["x", "whole", "wrapped", "remainder", "quotient"])
    x = result["x"]
    assert np.allclose(x, -1.05 + 0.9 * result["time"], rtol=1e-9, atol=1e-12)
    away = np.abs(2 * x - np.round(2 * x)) > 1e-6
    assert np.array_equal(result["whole"][away], np.floor(x[away]))
    assert np.abs(result["wrapped"][away] - np.mod(x[away], 0.5)).max() < 1e-9
    assert np.abs(result["remainder"][away] - np.fmod(x[away], 0.5)).max() < 1e-9
    assert np.array_equal(result["quotient"][away], np.trunc(x[away] / 0.5))


# ---- initialization ------------------------------------------------------------------------------

@pytest.mark.parametrize("fmi_type", BOTH)
def test_steady_state_initialization(built, fmi_type):
    result = run(built("SteadyState"), fmi_type, stop_time=1.0, output_interval=0.25, output=["h", "v", "q_out"])
    # der(h) = q_in - k sqrt(h) = 0 at the start: h = (q_in/k)^2, and it stays there
    assert np.allclose(result["h"], (0.3 / 0.5) ** 2, rtol=1e-10, atol=1e-12)
    assert np.allclose(result["q_out"], 0.3, rtol=1e-10)
    assert np.allclose(result["v"], 0.2 * np.exp(-result["time"]), rtol=1e-7)  # fixed start kept


@pytest.mark.parametrize("fmi_type", BOTH)
def test_fixed_false_parameter_from_the_initial_equations(built, fmi_type):
    result = run(built("FreeParameter"), fmi_type, stop_time=1.0, output_interval=0.5, output=["x", "y", "k", "k2"])
    # y(0) = k x0 + 2k x0^2 = target: k = 2 / (0.5 + 0.5) = 2, and k2 = 2k follows it
    assert result["k"][0] == pytest.approx(2.0, rel=1e-12) and result["k2"][0] == pytest.approx(4.0, rel=1e-12)
    assert result["y"][0] == pytest.approx(2.0, rel=1e-12)
    with pytest.raises(Exception):  # it is calculated, not set
        run(built("FreeParameter"), fmi_type, stop_time=0.5, start_values={"k": 3.0})


def test_initial_equations_without_solution_are_an_fmu_error(tmp_path):
    package = one_model_package(tmp_path, "NoSolution", "  Real x(start = 1);\ninitial equation\n  x*x = -1;\n"
                                                         "equation\n  der(x) = -x;\n")
    fmu = build_class("NoSolution.M", package, tmp_path / "out").path
    messages = []
    with pytest.raises(Exception):
        simulate_fmu(str(fmu), stop_time=1.0, logger=lambda *args: messages.append(args[-1]), debug_logging=True)
    text = " ".join(m.decode() if isinstance(m, bytes) else str(m) for m in messages)
    assert "the initial equations have no solution Newton's method finds" in text and "the first x" in text


@pytest.mark.parametrize("fmi_type", BOTH)
def test_assert_stops_with_its_message_and_warns(built, fmi_type):
    messages = []
    with pytest.raises(Exception):
        run(built("Guarded"), fmi_type, stop_time=2.0, output_interval=0.1,
            logger=lambda *args: messages.append((args[-3], args[-1])))
    text = [(status, m.decode() if isinstance(m, bytes) else str(m)) for status, m in messages]
    warnings = [m for status, m in text if "assert (warning)" in m]
    errors = [m for status, m in text if "assert failed" in m]
    # the warning once, when the level passes 0.5 (t = 0.5); the error when it reaches 0 (t = 1)
    assert len(warnings) == 1 and "the level is low" in warnings[0] and "Guarded.mo:8" in warnings[0]
    assert len(errors) == 1 and "the tank ran dry" in errors[0] and "Guarded.mo:7" in errors[0]
    t_warn = float(warnings[0].split(" at t = ")[1].split(":")[0])
    t_fail = float(errors[0].split(" at t = ")[1].split(":")[0])
    assert 0.5 - 1e-9 <= t_warn <= 0.6 + 1e-9 and 1.0 - 1e-9 <= t_fail <= 1.1 + 1e-9  # within one output step


# ---- nonlinear algebraic loops --------------------------------------------------------------------

@pytest.mark.parametrize("fmi_type", BOTH)
def test_nonlinear_loop_is_solved_with_its_derivative(built, fmi_type):
    result = run(built("NonlinearLoop"), fmi_type, stop_time=1.0, output_interval=0.1, output=["x", "y", "z"])
    x, y = result["x"], result["y"]
    assert np.allclose(x, 2 * np.exp(-result["time"]), rtol=1e-7)
    assert np.abs(y ** 3 + y - x).max() < 1e-12
    assert np.allclose(result["z"], 2 * y, rtol=1e-14)


def test_nonlinear_loop_directional_derivative(built):
    fmu, refs = initialized_model_exchange(built("NonlinearLoop"), "loop")
    y = fmu.getReal([refs["y"]])[0]
    # implicit function: dy/dx = 1 / (3 y^2 + 1), z = 2 y
    assert fmu.getDirectionalDerivative([refs["z"]], [refs["x"]], [1.0])[0] == pytest.approx(2 / (3 * y * y + 1), rel=1e-12)
    fmu.terminate()
    fmu.freeInstance()


def test_nonlinear_loop_without_solution_is_an_fmu_error(tmp_path):
    package = one_model_package(tmp_path, "NoRoot", "  Real x(start = 1, fixed = true);\n  Real y(start = 1);\n"
                                                    "equation\n  der(x) = -x;\n  y*y + 1 = x;\n")
    fmu = build_class("NoRoot.M", package, tmp_path / "out").path
    for fmi_type in BOTH:
        messages = []
        with pytest.raises(Exception):
            simulate_fmu(str(fmu), fmi_type=fmi_type, stop_time=1.0, logger=lambda *args: messages.append(args[-1]))
        text = " ".join(m.decode() if isinstance(m, bytes) else str(m) for m in messages)
        assert "the nonlinear algebraic loop in y did not converge" in text and "M.mo:7" in text, text


@pytest.mark.parametrize("fmi_type", BOTH)
def test_op_amp_loops_limits_and_hysteresis(built, fmi_type):
    # u = -2 cos(2 pi t); the amplifier: amp = V0 (u - amp/2) in its limits (Newton from the start
    # values cycled between the two limits: refused at the start before the line search); the
    # inverting Schmitt trigger: +Vs while u < k Vs = 1, -Vs from t = 1/3 (u = 1) until u = -1 at
    # t = 5/6; between, both limits are solutions and the last accepted one (the warm start) holds
    result = run(built("OpAmpLoops"), fmi_type, stop_time=1.0, output_interval=0.01, output=["u", "amp", "trigger"])
    t = result["time"]
    assert np.abs(result["amp"] - 2 * result["u"] * 1000 / 1002).max() < 1e-12
    away = (np.abs(t - 1 / 3) > 0.01) & (np.abs(t - 5 / 6) > 0.01)
    expected = np.where((t > 1 / 3) & (t < 5 / 6), -10.0, 10.0)
    assert np.array_equal(result["trigger"][away], expected[away])


def test_op_amp_loops_warm_start_is_part_of_the_fmu_state(built):
    # at t = 0.25 (u = 0) both limits solve the trigger's loop: the one it came from holds; a
    # state saved there and set again after the trigger switched to -Vs gives +Vs again
    fmu, refs = initialized_model_exchange(built("OpAmpLoops"), "warm")
    fmu.enterContinuousTimeMode()

    def at(t):
        fmu.setTime(t)
        fmu.completedIntegratorStep()
        return fmu.getReal([refs["trigger"]])[0]

    assert at(0.25) == 10.0
    saved = fmu.getFMUstate()
    blob = fmu.serializeFMUstate(saved)
    assert [at(t) for t in (0.4, 0.5, 0.6)] == [-10.0, -10.0, -10.0]
    fmu.setFMUstate(saved)
    assert fmu.getReal([refs["trigger"]])[0] == 10.0
    assert at(0.6) == -10.0
    restored = fmu.deSerializeFMUstate(blob)
    fmu.setFMUstate(restored)
    assert fmu.getReal([refs["trigger"]])[0] == 10.0
    fmu.freeFMUstate(saved)
    fmu.freeFMUstate(restored)
    fmu.terminate()
    fmu.freeInstance()


# ---- two nonlinear loops in a chain: derivatives by the implicit function theorem -----------------
# NestedLoops.mo: loop 1 (y, z) of the states, loop 2 (v, w) of y, z and time; the derivatives
# read loop 2, the initial equation v = 0.6 fixes x2(0), the relation v < 0.8 is an event.
# Each loop's Jacobian (3a^2 + 1, 1; -1, 3b^2 + 1) has a positive determinant: one solution.

def _loop(a3, b3):
    """The solution (a, b) of a^3 + a + b = a3, b^3 + b - a = b3 (Newton's method here)."""
    ab = np.array([0.5, 0.0])
    for _ in range(100):
        residual = np.array([ab[0] ** 3 + ab[0] + ab[1] - a3, ab[1] ** 3 + ab[1] - ab[0] - b3])
        if np.abs(residual).max() <= 1e-15 * (1 + abs(a3) + abs(b3)):
            return ab
        ab = ab - np.linalg.solve(_loop_jacobian(*ab), residual)
    raise AssertionError(f"no solution of the reference's loop at {a3}, {b3}")


def _nested_loops(t, x1, x2):
    y, z = _loop(x1, x2)
    v, w = _loop(y + 0.5 * t, z)
    return y, z, v, w


@functools.cache
def _nested_loops_reference():
    """x2(0) from v(0) = 0.6, the trajectory (a function of t) and the time v reaches 0.8."""
    from scipy.optimize import brentq

    x2_0 = brentq(lambda x2: _nested_loops(0.0, 1.0, x2)[2] - 0.6, -5, 5, xtol=1e-15)

    def rhs(t, x):
        y, z, v, w = _nested_loops(t, *x)
        return [w - x[0], -v]

    def crossing(t, x):
        return _nested_loops(t, *x)[2] - 0.8

    solved = solve_ivp(rhs, (0, 2), [1.0, x2_0], method="DOP853", dense_output=True, events=crossing,
                       rtol=1e-12, atol=1e-12)
    (t_cross,), = solved.t_events
    return x2_0, solved.sol, t_cross


def _loop_jacobian(a, b):
    return np.array([[3 * a * a + 1, 1.0], [-1.0, 3 * b * b + 1]])


@pytest.mark.parametrize("fmi_type", BOTH)
def test_nested_loops_follow_the_reference(built, fmi_type):
    names = ["x1", "x2", "y", "z", "v", "w", "low"]
    result = run(built("NestedLoops"), fmi_type, stop_time=2.0, output_interval=0.1, output=names)
    x2_0, trajectory, t_cross = _nested_loops_reference()
    states = trajectory(result["time"])
    assert result["v"][0] == pytest.approx(0.6, abs=1e-10) and result["x2"][0] == pytest.approx(x2_0, abs=1e-9)
    assert np.allclose(result["x1"], states[0], rtol=1e-7, atol=1e-9)
    assert np.allclose(result["x2"], states[1], rtol=1e-7, atol=1e-9)
    y, z, v, w = (result[name] for name in "yzvw")
    assert np.abs(y ** 3 + y + z - result["x1"]).max() < 1e-12 and np.abs(z ** 3 + z - y - result["x2"]).max() < 1e-12
    assert np.abs(v ** 3 + v + w - y - 0.5 * result["time"]).max() < 1e-12 and np.abs(w ** 3 + w - v - z).max() < 1e-12
    # v < 0.8 holds until the crossing and no longer after it
    t = result["time"]
    assert 0.3 < t_cross < 1.7
    assert all(result["low"][t < t_cross - 1e-6]) and not any(result["low"][t > t_cross + 1e-6])


def test_nested_loops_jacobian_is_the_implicit_function_theorem(built):
    """The generated Jacobian through both loops against the analytic one at the start and at
    a second point: d(y, z)/dx = J1^-1, d(v, w)/dx = J2^-1 J1^-1 (one differentiation each,
    not CasADi's nested derivatives of the rootfinders)."""
    import ctypes

    fmu, refs = initialized_model_exchange(built("NestedLoops"), "nested")
    try:
        fmu.newDiscreteStates()
        fmu.enterContinuousTimeMode()
        for x in (None, [0.4, -2.0]):
            if x is not None:
                fmu.setContinuousStates((ctypes.c_double * 2)(*x), 2)
            x1, x2, y, z, v, w = fmu.getReal([refs[n] for n in ("x1", "x2", "y", "z", "v", "w")])
            assert np.allclose(_nested_loops(0.0, x1, x2), [y, z, v, w], rtol=1e-12, atol=1e-13)
            first = np.linalg.inv(_loop_jacobian(y, z))
            second = np.linalg.solve(_loop_jacobian(v, w), first)
            expected = {"y": first[0], "z": first[1], "v": second[0], "w": second[1],
                        "der(x1)": second[1] - [1.0, 0.0], "der(x2)": -second[0]}
            for name, row in expected.items():
                for k, state in enumerate(("x1", "x2")):
                    got = fmu.getDirectionalDerivative([refs[name]], [refs[state]], [1.0])[0]
                    assert got == pytest.approx(row[k], rel=1e-10, abs=1e-12), (name, state)
    finally:
        fmu.terminate()
        fmu.freeInstance()


def test_nested_loops_build_stays_small(built):
    """Two loops in a chain once gave CasADi's forward derivatives nested through the
    rootfinder calls (``fwd1_fwd1_..._loop0``, MSL's OpAmps.Integrator 476 MB of C): each loop
    is now solved once per function and differentiated once (fmus/loops.py)."""
    import zipfile

    import casadi as ca

    from ip3d.fmus import aliases, codegen, frontend, rumoca_ir, symbolic

    with zipfile.ZipFile(built("NestedLoops")) as fmu:
        code = fmu.read("sources/model_equations.c").decode()
    # (0.14 MB with the loops' damped Newton, fmus/loops.py: a chain and folds of conditionals)
    assert len(code) < 160_000, len(code)
    assert "fwd1_" not in code and "adj1_" not in code
    source = frontend.flatten(FEATURES, "Features.NestedLoops")
    flat = rumoca_ir.read_flat_ir(source, frontend.class_location(FEATURES.resolve(), "Features.NestedLoops"))
    functions = codegen.casadi_functions(symbolic.build_symbolic(
        aliases.merge_aliased_states(flat, aliases.parameter_value(flat))))

    def calls(name):
        f = functions[name]
        return sum(f.instruction_id(k) == ca.OP_CALL for k in range(f.n_instructions()))

    # the two loops' solvers, once each
    assert calls("ode") == 2 and calls("outputs") == 2 and calls("indicators") == 2
    # and one sensitivity of each loop (the implicit function theorem) in the Jacobian
    assert calls("jacobian") == 4


# ---- arrays keep their Modelica meaning ---------------------------------------------------------

@pytest.mark.parametrize("fmi_type", BOTH)
def test_array_operators(built, fmi_type):
    result = run(built("ArrayOps"), fmi_type, stop_time=1.0, output_interval=0.5)
    x = np.exp(-1.0) * np.ones(2)
    A, a = np.array([[1.0, 2.0], [3.0, 4.0]]), np.array([1.0, 2.0])
    got, _ = final_arrays(result)
    assert np.allclose(got("elementwise", 2), a * x, rtol=1e-7)
    assert np.allclose(got("squared", 2), A @ A @ x, rtol=1e-7)
    assert np.allclose(got("unit", 2), x, rtol=1e-7)
    assert np.allclose(got("row", 2), x @ A, rtol=1e-7)
    assert np.allclose(got("scaled", 3), [x[0], 2 * x[0], 3 * x[0]], rtol=1e-7)
    assert np.allclose(got("divided", 2), x / a, rtol=1e-7)


@pytest.mark.parametrize("fmi_type", BOTH)
def test_slices_linspace_and_cat(built, fmi_type):
    result = run(built("Slices"), fmi_type, stop_time=1.0, output_interval=0.5)
    got, matrix = final_arrays(result)
    A, x = np.array([[1.0, 2, 3], [4, 5, 6]]), np.exp(-1.0)
    assert np.array_equal(got("row_part", 2), A[1, 1:3])
    assert np.array_equal(got("column", 2), A[:, 0])
    assert np.array_equal(matrix("sub_block", 2, 2), A[:, 1:3])
    assert np.array_equal(got("row", 3), A[0, :])
    assert np.array_equal(got("spaced", 3), [0, 0.5, 1])
    assert np.allclose(got("joined", 4), [1, 2, x, 2 * x], rtol=1e-7)
    assert np.allclose(matrix("wide", 2, 4), np.hstack([A[:, :2], [[x, 0], [0, x]]]), rtol=1e-7)


@pytest.mark.parametrize("fmi_type, options", [("CoSimulation", {}), ("ModelExchange", {}),
                                               ("ModelExchange", {"relative_tolerance": 1e-4})])
def test_thermostat_at_its_thresholds(built, fmi_type, options):
    # CVODE lands T exactly on 22 and 18: the relations there take the side T moves to
    # (docs/fmus.md, events at thresholds); tests/test_events_at_thresholds.py has the variations
    result = run(built("Thermostat"), fmi_type, stop_time=12.0, output_interval=0.01,
                 output=["T", "t_off", "t_on", "setback", "both"], **options)
    t = result["time"]
    assert np.abs(result["T"] - np.interp(t, [0, 1, 5, 7, 11, 12], [20, 22, 18, 22, 18, 20])).max() < 3e-6
    assert abs(result["t_off"][-1] - 7) < 1e-6 and abs(result["t_on"][-1] - 11) < 1e-6
    assert not result["setback"][t < 6.5 - 1e-9].any() and result["setback"][t > 6.5 + 1e-9].all()
    assert result["both"][-1] == 2


@pytest.mark.parametrize("fmi_type", BOTH)
def test_for_equations_with_der(built, fmi_type):
    result = run(built("ForEquations"), fmi_type, stop_time=1.0, output_interval=0.5,
                 output=[f"x[{i}]" for i in range(1, 5)] + ["A[1,1]", "A[2,3]"])
    for i in range(1, 5):
        assert abs(result[f"x[{i}]"][-1] - np.exp(-0.5 * i)) < 1e-7
    for i, j in ((1, 1), (2, 3)):
        assert abs(result[f"A[{i},{j}]"][-1] - np.exp(-(i + 0.1 * j))) < 1e-7


@pytest.mark.parametrize("fmi_type", BOTH)
def test_builtin_functions(built, fmi_type):
    result = run(built("Builtins"), fmi_type, stop_time=1.0, output_interval=0.5)
    final = {name: result[name][-1] for name in result.dtype.names}
    got, matrix = final_arrays(result)
    a, b, M, x = np.array([1.0, 2, 3]), np.array([-1, 0.5, 2]), np.array([[1.0, 2], [3, 4]]), np.exp(-1.0)
    close = lambda got_value, expected: np.allclose(got_value, expected, rtol=1e-7, atol=1e-9)
    assert close(got("crossed", 3), np.cross(a, b))
    assert close(matrix("diagonal_of", 2, 2), np.diag([1, 2]))
    assert close(matrix("skewed", 3, 3), [[0, -3, 2], [3, 0, -1], [-2, 1, 0]])
    assert close(matrix("outer_product", 2, 3), np.outer([1, 2], a))
    assert close(got("filled", 2), [x, x]) and close(got("zeroed", 2), [x, x]) and close(got("oned", 2), [x, x])
    assert close(matrix("eye", 2, 2), np.eye(2))
    assert (final["total"], final["prod"], final["rows"], final["largest"]) == (6, 6, 22, 3)
    assert close(matrix("transposed", 2, 2), M.T)
    assert close(final["smaller"], min(x, 0.5))
    assert close(final["elementary"], np.sin(x) + np.cos(x) + np.exp(x) + np.log(x + 1) + np.sqrt(x + 1)
                 + np.tanh(x) + np.arctan2(x, 2))
    assert close(final["smoothed"], x ** 2) and close(final["homotopic"], x)
    assert (final["lower"], final["upper"]) == (np.floor(3 * x), np.ceil(3 * x))
    assert close(final["magnitude"], x - 1)


@pytest.mark.parametrize("fmi_type", BOTH)
def test_integer_variables_in_continuous_equations(built, fmi_type):
    result = run(built("IntegerInContinuous"), fmi_type, stop_time=2.5, output_interval=0.05,
                 output=["z", "w", "v", "i", "j", "mode"])
    t = result["time"]
    # z = integral of floor(t), w of 2 above t = 1, v of 3 above t = 1.5
    z = np.where(t < 1, 0, np.where(t < 2, t - 1, 1 + 2 * (t - 2)))
    assert np.abs(result["z"] - z).max() < 1e-6
    assert np.abs(result["w"] - 2 * np.maximum(t - 1, 0)).max() < 1e-6
    assert np.abs(result["v"] - 3 * np.maximum(t - 1.5, 0)).max() < 1e-6
    assert (result["i"][-1], result["j"][-1], result["mode"][-1]) == (2, 2, 3)


@pytest.mark.parametrize("fmi_type", BOTH)
def test_pre_in_an_initial_equation_is_the_discrete_start(built, fmi_type):
    result = run(built("PreInitial"), fmi_type, stop_time=2.0, output_interval=0.05, output=["n"])
    t = result["time"]
    assert np.array_equal(result["n"][t < 0.99], np.full(np.count_nonzero(t < 0.99), 2))
    assert result["n"][-1] == 3
    description = read_model_description(str(built("PreInitial")))
    assert next(v for v in description.modelVariables if v.name == "n").start == "2"


@pytest.mark.parametrize("fmi_type", BOTH)
def test_an_initial_algorithm_sets_the_discrete_state_at_the_start(built, fmi_type):
    """Pulse's counter from its initial algorithm: the period that began at -0.35 s is the
    current one at t = 0 (its pulse already over), so the pulses are [0.15, 0.35), [0.65,
    0.85), ... Without the algorithm (count = 0, T_start = 0) the pulse would be high from 0."""
    result = run(built("InitialAlgorithm"), fmi_type, stop_time=2.0, output_interval=0.01,
                 output=["y", "x", "count", "T_start"], relative_tolerance=1e-10)
    t = result["time"]
    assert (result["count"][0], result["T_start"][0]) == (0, -0.35)
    starts = np.array([0.15, 0.65, 1.15, 1.65])
    inside = ((t[:, None] >= starts + 1e-9) & (t[:, None] < starts + 0.2 - 1e-9)).any(axis=1)
    outside = ~((t[:, None] >= starts - 1e-9) & (t[:, None] <= starts + 0.2 + 1e-9)).any(axis=1)
    assert (result["y"][inside] == 2).all() and (result["y"][outside] == 0).all()
    exact = 2 * np.clip(t[:, None] - starts, 0, 0.2).sum(axis=1)
    assert np.abs(result["x"] - exact).max() < 1e-6
    assert result["count"][-1] == 4 and abs(result["T_start"][-1] - 1.65) < 1e-6


@pytest.mark.parametrize("fmi_type", BOTH)
def test_algorithm_sections_assign_in_order_and_the_later_when_wins(built, fmi_type):
    """y from an if-statement is 2 min(t, 1); on is set at 0.5 s and 2.5 s and reset at 1.5 s
    and 2.5 s by two when-statements of one section: at 2.5 s both fire and the later one (the
    set) wins; n counts the sets; seen := n, read before the section assigns n, is pre(n),
    which the event iteration brings to n."""
    result = run(built("AlgorithmSection"), fmi_type, stop_time=3.0, output_interval=0.05,
                 output=["x", "y", "on", "n", "seen"])
    t = result["time"]
    assert np.abs(result["y"] - 2 * np.minimum(t, 1)).max() < 1e-8
    away = np.min(np.abs(t[:, None] - np.array([0.5, 1.5, 2.5])), axis=1) > 1e-6
    expected_on = ((t >= 0.5) & (t < 1.5)) | (t >= 2.5)
    expected_n = (t >= 0.5).astype(int) + (t >= 2.5)
    assert (result["on"][away] == expected_on[away]).all()
    assert (result["n"][away] == expected_n[away]).all()
    assert (result["seen"] == result["n"]).all()
    assert result["on"][-1] and result["n"][-1] == 2


@pytest.mark.parametrize("fmi_type", BOTH)
def test_a_while_loop_with_a_computed_index_in_a_when_statement(built, fmi_type):
    """find() walks its table with a while loop and reads table[row + 1, 1] at the row it
    computes; called at each sample of an algorithm's when-statement for both its results:
    row = 1, 2, 3, 4 from 0, 1, 2, 3 s, value = 1, 3, 7, 15; x is its integral (18.5 at 3.5 s)."""
    result = run(built("WhileLoop"), fmi_type, stop_time=3.5, output_interval=0.05, output=["row", "value", "x"])
    t = result["time"]
    away = np.abs(t - np.round(t)) > 1e-9
    row = np.minimum(np.floor(t), 3).astype(int) + 1
    assert (result["row"][away] == row[away]).all()
    assert (result["value"][away] == np.array([1, 3, 7, 15])[row[away] - 1]).all()
    exact = np.clip(t, 0, 1) + 3 * np.clip(t - 1, 0, 1) + 7 * np.clip(t - 2, 0, 1) + 15 * np.clip(t - 3, 0, None)
    assert np.abs(result["x"] - exact).max() < 1e-8


@pytest.mark.parametrize("fmi_type", BOTH)
def test_array_comprehensions_and_an_initial_check(built, fmi_type):
    """{i^2 for i in 1:4} are the rates of x; {mod(i + 1, 2.0) for i in 1:4} sums to 2 and
    {2k for k in 5:-2:1} to 18; the function called in the initial algorithm asserts that its
    argument increases: setting times[2] = 5 stops the initialization with its message."""
    path = built("Comprehension")
    result = run(path, fmi_type, stop_time=1.0, output_interval=0.5, output=["x[1]", "x[2]", "x[3]", "x[4]", "z"])
    got, _ = final_arrays(result)
    np.testing.assert_allclose(got("x", 4), [1, 4, 9, 16], rtol=1e-9)
    assert abs(result["z"][-1] - 20) < 1e-9
    messages = []
    with pytest.raises(Exception):
        run(path, fmi_type, stop_time=1.0, start_values={"times[2]": 5.0},
            logger=lambda *args: messages.append(args[-1]))
    text = [m.decode() if isinstance(m, bytes) else str(m) for m in messages]
    assert any("assert failed at t = 0" in m and "the time points must increase" in m and "Comprehension.mo:7" in m
               for m in text), text


def test_array_of_components_with_declaration_equations(built):
    result = run(built("Masses"), "CoSimulation", stop_time=2.0, output_interval=0.5)
    for name, k in (("x1", 1.0), ("x2", 4.0)):
        ode = solve_ivp(lambda t, y: [y[1], -k * y[0] - 0.1 * y[1]], (0, 2), [1, 0], rtol=1e-11, atol=1e-12,
                        t_eval=result["time"])
        assert np.abs(result[name] - ode.y[0]).max() < 1e-7


# ---- refused, with the .mo file and line ----------------------------------------------------------

REFUSED = {
    "initial equations for fixed states": ("  Real x(start = 1, fixed = true);\ninitial equation\n  x = 2;\nequation\n"
                                           "  der(x) = -x;\n",
                                           "1 initial equation(s) for 0 unknown(s)", "x = 2"),
    "fixed = false without initial equations": ("  parameter Real k(fixed = false);\n  Real x(start = 1, fixed = true);\n"
                                                "equation\n  der(x) = -k*x;\n",
                                                "the parameter k has fixed = false but the model has no initial equations",
                                                "parameter Real k(fixed = false)"),
    "delay": ("  Real x(start = 1, fixed = true);\nequation\n  der(x) = -delay(x, 0.1);\n",
              "delay() needs a history buffer", "der(x) = -delay(x, 0.1)"),
    # rumoca's DAE stage refuses them pointing at the class; we name the when clause
    "several samples in one when": ("  Integer n(start = 0);\nequation\n  when {sample(0.25, 0.5), sample(0, 0.75)} then\n"
                                    "    n = pre(n) + 1;\n  end when;\n",
                                    "several sample() in one when clause", "when {sample"),
    "sample or sample": ("  Integer n(start = 0);\nequation\n  when sample(0.25, 0.5) or sample(0, 0.75) then\n"
                         "    n = pre(n) + 1;\n  end when;\n",
                         "write one when clause per sample()", "when sample(0.25, 0.5) or"),
    "sample in elsewhen": ("  Integer n(start = 0);\nequation\n  when sample(0.25, 0.5) then\n    n = pre(n) + 1;\n"
                           "  elsewhen sample(0, 0.75) then\n    n = pre(n) + 10;\n  end when;\n",
                           "several sample() in one when clause", "when sample(0.25, 0.5) then"),
    # initial algorithms: assignments of discrete variables, each once, read after it
    "initial algorithm reading before it assigns (rumoca)": (
        "  discrete Real a(start = 1);\n  discrete Real b;\ninitial algorithm\n  b := a + 1;\n  a := 2;\n"
        "equation\n  when time > 1 then\n    a = 3;\n    b = 4;\n  end when;\n",
        "unsupported initial algorithm in canonical DAE: `b` is determined", None),  # rumoca refuses it first
    "initial algorithm assigning twice": (
        "  discrete Real a;\ninitial algorithm\n  a := 1;\n  a := 2;\nequation\n  when time > 1 then\n"
        "    a = 3;\n  end when;\n",
        "the initial algorithm assigns a twice", "a := 2;"),
    "initial algorithm of a continuous variable (rumoca)": (
        "  Real x;\ninitial algorithm\n  x := 1;\nequation\n  der(x) = -x;\n",
        "unsupported initial algorithm in canonical DAE", None),  # rumoca refuses it first
    "if in an initial algorithm (rumoca)": (
        "  discrete Real a;\ninitial algorithm\n  if time > 0 then\n    a := 1;\n  end if;\nequation\n"
        "  when time > 1 then\n    a = 3;\n  end when;\n",
        "unsupported initial algorithm in canonical DAE", None),  # rumoca's DAE stage refuses it
    # a tool's homotopy method picks the loop's solution at the start; Newton from the start
    # values may take another (MSL's OpAmps.SignalGenerator stayed at its unstable 0 V)
    "homotopy in a nonlinear loop": (
        "  Real v(start = 0);\n  Real x(start = 0, fixed = true);\nequation\n"
        "  0 = homotopy(actual = v^3 - v, simplified = v - 1);\n  der(x) = v;\n",
        "homotopy() with a simplified model in the algebraic loop in v", "0 = homotopy("),
    # rumoca refuses it and names only the class
    "der of an expression": ("  Real x(start = 1, fixed = true);\nequation\n  der(2*x) = -x;\n",
                             "unsupported Flat semantic owner `derivative expression`", "model M"),
    "an initial equation of a discrete variable that no pre value solves": (
        "  parameter Boolean b = true;\n  Boolean a;\n  Real x(start = 0, fixed = true);\ninitial equation\n"
        "  a = b;\nequation\n  der(x) = 1;\n  a = x > 1;\n",
        "must determine the pre() value of one of them", "a = b;"),
}


@pytest.mark.parametrize("case", sorted(REFUSED))
def test_unsupported_construct_is_refused_with_its_line(tmp_path, case):
    body, message, line_text = REFUSED[case]
    package = one_model_package(tmp_path, "Refused", body)
    source = package / "M.mo"
    with pytest.raises(Exception) as caught:
        build_class("Refused.M", package, tmp_path / "out")
    text = str(caught.value)
    assert message in text
    if line_text is not None:
        assert isinstance(caught.value, ModelicaError)
        line = next(n for n, l in enumerate(source.read_text().splitlines(), 1) if line_text in l)
        assert (caught.value.locations[0].file, caught.value.locations[0].line) == (source, line)


def test_redeclare_with_modifier_is_refused(tmp_path):
    package = tmp_path / "Redecl"
    shutil.copytree(FEATURES, package)
    (package / "package.mo").write_text("package Redecl\nend Redecl;\n")
    (package / "Damped.mo").write_text(
        "within Redecl;\nmodel Damped\n  partial model Damper\n    parameter Real c = 1;\n    input Real v;\n"
        "    output Real f;\n  end Damper;\n  model Quad\n    extends Damper;\n  equation\n    f = c*v*abs(v);\n"
        "  end Quad;\n  model Lin\n    extends Damper(c = 2);\n  equation\n    f = c*v;\n  end Lin;\n"
        "  model Mass\n    replaceable model D = Lin constrainedby Damper;\n    D d;\n"
        "    Real x(start = 1, fixed = true);\n    Real v(start = 0, fixed = true);\n  equation\n"
        "    d.v = v;\n    der(x) = v;\n    der(v) = -x - d.f;\n  end Mass;\n"
        "  Mass m(redeclare model D = Quad(c = 0.5));\nend Damped;\n")
    for path in package.glob("*.mo"):
        if path.name not in ("package.mo", "Damped.mo"):
            path.unlink()
    with pytest.raises(ModelicaError) as caught:
        build_class("Redecl.Damped", package, tmp_path / "out")
    assert "modifier of a redeclared class" in caught.value.message
    source = (package / "Damped.mo").read_text().splitlines()
    assert caught.value.locations[0].line == 1 + next(n for n, l in enumerate(source) if "redeclare model D = Quad" in l)


def test_build_any_class_from_the_command_line_as_the_readme_shows(tmp_path, capsys):
    from ip3d.cli import main

    readme = (Path(__file__).parent.parent / "README.md").read_text()
    command = next(line.strip() for line in readme.splitlines() if line.strip().startswith("ip3d build --package"))
    argv = command.split()[1:]
    argv[argv.index("--out") + 1] = str(tmp_path / "out")  # the README's build/features, here in tmp
    argv[argv.index("--package") + 1] = str(FEATURES)
    assert main(argv) == 0
    assert (tmp_path / "out" / "BouncingBall.fmu").is_file()
    from fmpy import read_model_description

    description = read_model_description(str(tmp_path / "out" / "BouncingBall.fmu"))
    assert description.defaultExperiment.stopTime == "3" or float(description.defaultExperiment.stopTime) == 3.0
    assert description.numberOfEventIndicators == 1


@pytest.mark.parametrize("fmi_type", BOTH)
def test_nominal_scales_the_absolute_tolerance_of_a_small_state(built, fmi_type):
    """An oscillation of 1e-6 m at the default tolerance of its experiment (1e-6): FMPy's CVODE
    takes atol = rtol * nominal, our Dormand-Prince ABS_TOL_FACTOR * rtol * nominal; with
    nominal 1 both would call a micrometre noise (MSL's ElasticBearing left its tube so)."""
    from ctypes import POINTER, c_double

    path = built("SmallScale")
    nominals = {v.name: v.nominal for v in read_model_description(str(path)).modelVariables}
    assert (float(nominals["x"]), float(nominals["v"])) == (1e-6, pytest.approx(1e-5, rel=1e-15))
    result = simulate_fmu(str(path), fmi_type=fmi_type, output_interval=0.01, output=["x"])
    t = result["time"]
    np.testing.assert_allclose(result["x"], 1e-6 * np.cos(10 * t), rtol=0, atol=1e-9)
    if fmi_type == "ModelExchange":
        fmu, _ = initialized_model_exchange(path)
        try:
            x_nominal = np.zeros(2)
            fmu.getNominalsOfContinuousStates(x_nominal.ctypes.data_as(POINTER(c_double)), 2)
            assert list(x_nominal) == [1e-6, pytest.approx(1e-5, rel=1e-15)]
        finally:
            fmu.terminate()
            fmu.freeInstance()


@pytest.mark.parametrize("fmi_type", BOTH)
def test_boolean_and_integer_connections_in_either_order(built, fmi_type):
    """connect() of Boolean and Integer connectors: the equation defines whichever side the
    block does not (MSL's SwitchWithArc was refused: "more than one defining equation")."""
    result = run(built("BooleanConnections"), fmi_type, stop_time=1.6, output_interval=0.05,
                 output=["v1", "v2", "v3"])
    t = result["time"]
    away = np.abs(t / 0.25 - np.round(t / 0.25)) > 1e-6  # not on a switching instant
    periods = np.floor(t / 0.5 + 1e-9) + 1  # count after the sample at the start of each period
    expected = np.where(np.mod(t, 0.5) < 0.25, periods, 0.0)
    for name in ("v1", "v2", "v3"):
        np.testing.assert_array_equal(result[name][away], expected[away], err_msg=name)


def test_an_unused_string_is_left_out_and_a_used_one_refused(tmp_path):
    """String variables: those nothing refers to (MSL's signal names for FMU export) are left
    out of the FMU; one an equation uses is refused, naming it and its line."""
    unused = one_model_package(tmp_path, "Labels", '  parameter String label = "cart x" "A name for the signal";\n'
                                                   '  Real x(start = 1, fixed = true);\nequation\n  der(x) = -x;\n')
    path = build_class("Labels.M", unused, tmp_path / "fmus").path
    assert "label" not in [v.name for v in read_model_description(str(path)).modelVariables]
    np.testing.assert_allclose(simulate_fmu(str(path), stop_time=1.0)["x"][-1], np.exp(-1), rtol=1e-6)
    used = one_model_package(tmp_path, "Named", '  function width\n    input String s;\n    output Real y;\n'
                                                '  algorithm\n    y := 1;\n  end width;\n'
                                                '  parameter String label = "cart x";\n  Real x(start = 1, fixed = true);\n'
                                                'equation\n  der(x) = -width(label)*x;\n')
    with pytest.raises(ModelicaError) as refused:
        build_class("Named.M", used, tmp_path / "fmus")
    assert "label has type String, which is not supported" in str(refused.value)
    assert "Named/M.mo:9:" in str(refused.value)


@pytest.mark.parametrize("fmi_type", BOTH)
def test_asserts_in_a_function_hold_in_the_branch_that_runs(built, fmi_type):
    """x = 12 exp(-2 t) down to 0.5 (t = ln(24)/2), then falls at 1/s: the warning of the first
    branch is said at the start, the error of the second fails the run at t = ln(24)/2 + 0.4."""
    messages = []

    def logger(component, instance, status, category, message):
        messages.append((status, message.decode()))

    path = built("FunctionAsserts")
    result = simulate_fmu(str(path), fmi_type=fmi_type, stop_time=1.9, logger=logger, relative_tolerance=1e-8)
    assert result["x"][-1] == pytest.approx(0.5 - (1.9 - np.log(24) / 2), abs=1e-5)
    assert any(status == 1 and "the level is above 10 (" in text for status, text in messages)  # fmi2Warning
    messages.clear()
    with pytest.raises(Exception):
        simulate_fmu(str(path), fmi_type=fmi_type, stop_time=2.5, logger=logger, relative_tolerance=1e-8)
    (failed,) = [text for status, text in messages if "the level fell below 0.1" in text]
    assert "FunctionAsserts.mo:13:" in failed
    when = float(failed.split("at t = ")[1].split(":")[0])
    assert np.log(24) / 2 + 0.4 <= when < np.log(24) / 2 + 0.4 + 0.02


@pytest.mark.parametrize("fmi_type", BOTH)
@pytest.mark.parametrize("start_time", [0.2, 0.3])
def test_initial_equations_of_discrete_variables_take_parameter_values(built, fmi_type, start_time):
    """``pulseStart = startTime`` and ``pre(held) = 2*startTime`` in the initial equations of
    when-assigned variables (MSL's BooleanPulse): their values at the initialization, from the
    parameter as it is set before the run."""
    result = run(built("InitialDiscrete"), fmi_type, stop_time=1.0, output_interval=0.05,
                 start_values={"startTime": start_time}, output=["pulseStart", "held", "x"])
    t = result["time"]
    samples = np.floor((t - start_time) / 0.5 + 1e-9)  # samples before or at t, less one
    away = np.abs((t - start_time) / 0.5 - np.round((t - start_time) / 0.5)) > 1e-6
    expected_start = np.where(t < start_time, start_time, start_time + 0.5 * samples)
    expected_held = 2 * start_time + np.where(t < start_time, 0, samples + 1)
    np.testing.assert_allclose(result["pulseStart"][away], expected_start[away], rtol=0, atol=1e-12)
    np.testing.assert_allclose(result["held"][away], expected_held[away], rtol=0, atol=1e-12)
    # x integrates held: 2 startTime until the first sample, one more after each
    end = 2 * start_time * 1.0 + sum(1.0 - (start_time + 0.5 * k) for k in range(3) if start_time + 0.5 * k < 1.0)
    assert result["x"][-1] == pytest.approx(end, abs=1e-8)


def triangle(t, rising):
    """x of InitialPreValues: from 0.5 at 1/s up (``rising``) or down, turning at 0.6 and 0.4."""
    phase = np.mod(t + (0.5 - 0.4 if rising else 0.6 - 0.5 + 0.2), 0.4)  # 0 at x = 0.4 rising
    return np.where(phase < 0.2, 0.4 + phase, 0.6 - (phase - 0.2))


@pytest.mark.parametrize("fmi_type", BOTH)
@pytest.mark.parametrize("start_on", [True, False])
def test_initial_equations_determine_pre_values_through_the_equations(built, fmi_type, start_on):
    """``pre(on) = startOn`` (a parameter, set before the run) starts a hysteresis inside its
    band on the side it says; ``active = true`` with ``active = localActive = pre(newActive)``
    makes pre(newActive) true (MSL's StateGraph InitialStep), so the step is active from the
    start until t = 0.35; ``pre(newActive) = pre(localActive)`` then gives pre(localActive)."""
    result = run(built("InitialPreValues"), fmi_type, stop_time=1.0, output_interval=0.01,
                 start_values={"startOn": start_on}, output=["x", "y", "on", "active"])
    t = result["time"]
    np.testing.assert_allclose(result["x"], triangle(t, start_on), rtol=0, atol=1e-6)
    away = np.abs(t - 0.35) > 1e-6
    np.testing.assert_array_equal(result["active"][away], t[away] < 0.35)
    assert result["y"][-1] == pytest.approx(0.35, abs=1e-8)


@pytest.mark.parametrize("fmi_type", BOTH)
def test_array_equations_of_discrete_fields_and_for_loops_without_a_template(built, fmi_type):
    """``split.set = fill(flag, n)`` (rumoca's array of the fields on the left) defines each
    discrete field; ``for i in 1:n loop if cardinality(split[i]) == 0 then split[i].reset =
    false; ...`` (rumoca resolves the if and gives the loop without its template) is read
    from its expansion, checked against the source: two branches set after t = 0.5, none
    reset."""
    result = run(built("DiscreteArrayEquations"), fmi_type, stop_time=1.0, output_interval=0.05, output=["count"])
    t = result["time"]
    away = np.abs(t - 0.5) > 1e-6
    np.testing.assert_array_equal(result["count"][away], np.where(t[away] > 0.5, 2, 0))


@pytest.mark.parametrize("fmi_type", BOTH)
def test_fields_of_an_array_of_components_by_a_loop_index_and_whole(built, fmi_type):
    """``port[i - 1].occupied`` in a for loop (the branch ``i == 1`` picked as the index
    makes it constant, so ``port[0]`` is never read) and ``port.occupied`` as a vector
    argument (MSL's StateGraph steps): stage k is reached at t = 0.25 (k + 1)."""
    result = run(built("ComponentArrayFields"), fmi_type, stop_time=1.5, output_interval=0.05, output=["level"])
    t = result["time"]
    away = np.abs(t / 0.25 - np.round(t / 0.25)) > 1e-6
    expected = np.clip(np.floor(t / 0.25) - 1, 0, 3)
    np.testing.assert_array_equal(result["level"][away], expected[away])


@pytest.mark.parametrize("fmi_type", BOTH)
def test_for_loops_and_element_assignments_in_functions(built, fmi_type):
    """A function's for loop over the size of its input, element assignments, a statement
    calling a function of two outputs, a Boolean reduction (MSL's BooleanVectors.anyTrue);
    the parameter c changed before the run reaches r through the loop."""
    path = built("FunctionLoops")
    result = run(path, fmi_type, stop_time=1.0, output_interval=0.05, output=["x", "late", "r[1]", "r[2]", "r[3]"])
    assert [result[f"r[{i}]"][-1] for i in (1, 2, 3)] == [1.0, -1.0, -3.0]
    assert result["x"][-1] == pytest.approx(np.e, rel=1e-7)
    t = result["time"]
    away = np.abs(t - 0.5) > 1e-6
    np.testing.assert_array_equal(result["late"][away], t[away] > 0.5)
    changed = run(path, fmi_type, stop_time=0.1, start_values={"c[1]": 2.0}, output=["r[3]"])
    assert changed["r[3]"][-1] == -4 * 3 + 6


def test_structural_parameters_are_constants_of_the_fmu(built):
    """Parameters rumoca evaluated into the structure (a size, the parameter it is computed
    from, a conditional component's switch: its DAE stage's is_tunable = false) cannot be set:
    a new value would not reach the three states it made. The others stay parameters."""
    path = built("StructuralParameters")
    variables = {v.name: v for v in read_model_description(str(path)).modelVariables}
    assert (variables["m"].causality, variables["m"].variability, variables["m"].start) == ("local", "constant", "2")
    # evaluated at build time (fmus/final_parameters.py): its branches folded, its size fixed
    assert "extra" not in variables and "n" not in variables
    assert variables["side"].causality == "calculatedParameter"
    assert variables["width"].causality == "calculatedParameter"
    assert (variables["k"].causality, variables["k"].variability) == ("parameter", "fixed")
    # a final parameter bound to a tunable one is not structural: it follows it
    assert variables["scale.k"].causality == "calculatedParameter"
    assert simulate_fmu(str(path), stop_time=0.1, start_values={"gain": 5.0}, output=["scaled"])["scaled"][-1] == 5.0
    assert {"x[1]", "x[2]", "x[3]", "z", "v[2]"} <= set(variables) and "x[4]" not in variables and "v[3]" not in variables
    result = simulate_fmu(str(path), stop_time=1.0, start_values={"k": 2.0}, output=["x[3]", "z", "width"])
    assert result["x[3]"][-1] == pytest.approx(np.exp(-2), rel=1e-6) and result["width"][-1] == 2.0
    for name, value in (("m", 4), ("width", 3.0)):  # FMPy refuses them itself
        with pytest.raises(Exception, match=f"could not be set: {name}"):
            simulate_fmu(str(path), stop_time=1.0, start_values={name: value})
    # and so does the FMU, asked directly before its initialization
    from fmpy import extract
    from fmpy.fmi2 import FMU2Model

    messages = []
    callbacks = recording_callbacks(messages)
    description = read_model_description(str(path))
    fmu = FMU2Model(guid=description.guid, unzipDirectory=extract(str(path)),
                    modelIdentifier=description.modelExchange.modelIdentifier, instanceName="structural")
    fmu.instantiate(callbacks=callbacks)
    try:
        with pytest.raises(Exception):
            fmu.setInteger([int(variables["m"].valueReference)], [4])
        assert any("m is a structural parameter" in text for _, text in messages), messages
        fmu.setReal([int(variables["k"].valueReference)], [3.0])  # a parameter like any other
    finally:
        fmu.freeInstance()


# ---- a torn algebraic loop: unknowns without a start value computed from the torn ones --------

@pytest.mark.parametrize("fmi_type", BOTH)
def test_self_heating_resistor_loop_is_torn(built, fmi_type):
    # v = R i, P = v i, R = R0 (1 + alpha (T - T0)), P = G (T - T0): R has no start value, so
    # Newton over every unknown from the starts (R = 0, i = 0) met a singular Jacobian at t = 0
    # (NaN); torn, R is computed from the temperature. Closed form: (R0 alpha / G) P^2 + R0 P = v^2.
    result = run(built("SelfHeating"), fmi_type, stop_time=1.0, output_interval=0.01, output=["v", "P", "R", "T"])
    r0, alpha, g, t0 = 100.0, 1e-3, 50.0, 293.15
    a = r0 * alpha / g
    power = (-r0 + np.sqrt(r0 ** 2 + 4 * a * result["v"] ** 2)) / (2 * a)
    assert np.isfinite(result["P"]).all()
    assert np.allclose(result["P"], power, rtol=1e-8, atol=1e-9)
    assert np.allclose(result["T"], t0 + power / g, rtol=1e-12, atol=1e-9)
    assert np.allclose(result["R"], r0 * (1 + alpha * power / g), rtol=1e-10)


# ---- final structural parameters: evaluated at build time ------------------------------------

@pytest.mark.parametrize("fmi_type", BOTH)
def test_final_boolean_parameter_selects_the_branch_at_build_time(built, fmi_type):
    # coil(final quasiStatic = true): v = if quasiStatic then 0 else L*der(i) has no der(i), so
    # coil.i is algebraic (i = V/R); kept as a parameter, the branch not taken made coil.i a
    # state whose derivative only a zero multiplied (a singular system: NaN at the start)
    result = run(built("QuasiStatic"), fmi_type, stop_time=1.0, output_interval=0.05, output=["i", "j", "E"])
    assert np.allclose(result["i"], 0.5, rtol=1e-12)
    assert np.allclose(result["E"], 2 * 0.5 ** 2 * result["time"], rtol=1e-8, atol=1e-12)
    assert np.allclose(result["j"], 0.5 * (1 - np.exp(-2 / 0.25 * result["time"])), rtol=1e-6, atol=1e-9)
    names = {v.name: v for v in read_model_description(str(built("QuasiStatic"))).modelVariables}
    assert "coil.quasiStatic" not in names  # a constant now: not settable, as in Modelica
    # not final, but its branch decides whether free.j is a state: rumoca evaluated it into the
    # structure (not tunable), so it is folded too, not left settable to no effect
    assert "free.quasiStatic" not in names


@pytest.mark.parametrize("fmi_type", BOTH)
def test_fixed_start_of_a_variable_equal_to_a_state_is_its_initial_equation(tmp_path, fmi_type):
    # wm = w (an alias of the state w), wm(fixed = true, start = 2): the initial equation wm = 2
    # (MLS 8.6) sets w, the state without fixed = true (the start was dropped once: w began at 0)
    package = one_model_package(tmp_path, "FixedAlias", "  Real w(start = 0);\n  Real wm(start = 2, fixed = true);\n"
                                                        "equation\n  der(w) = -w;\n  wm = w;\n")
    path = build_class("FixedAlias.M", package, tmp_path / "out").path
    result = run(path, fmi_type, stop_time=1.0, output=["w", "wm"])
    assert result["w"][0] == pytest.approx(2.0, abs=1e-12)
    assert result["w"][-1] == pytest.approx(2 * np.exp(-1), rel=1e-7)
    # a second fixed start on the state itself over-determines the initialization: refused
    twice = one_model_package(tmp_path, "FixedTwice", "  Real w(start = 0, fixed = true);\n"
                                                      "  Real wm(start = 2, fixed = true);\nequation\n  der(w) = -w;\n  wm = w;\n")
    with pytest.raises((ModelicaError, BuildError)) as refused:
        build_class("FixedTwice.M", twice, tmp_path / "out")
    assert "wm" in str(refused.value)


@pytest.mark.parametrize("fmi_type", BOTH)
def test_initial_equations_see_the_relations_at_the_initialization(built, fmi_type):
    """der(x) = 0 at the start through u = if time < startTime then 1 else 0.4: the relation
    holds at t = 0, so x starts at 1 (the initialization once saw the relation's default,
    false, and started at 0.4: MSL's InverseModel left its tube so)."""
    result = run(built("InitialRelation"), fmi_type, stop_time=1.0, output_interval=0.05, output=["x"])
    t = result["time"]
    expected = np.where(t <= 0.2, 1.0, 0.4 + 0.6 * np.exp(-(t - 0.2) / 0.3))
    np.testing.assert_allclose(result["x"], expected, rtol=0, atol=1e-7)


# ---- parameters calculated at build time, function branches, computed starts (MSL's filters) ---

def test_calculated_non_real_parameters_are_fixed_with_what_they_are_computed_from(built):
    """A Boolean from an enumeration (MSL's with_I), an Integer from a Real and an Integer,
    and a final size from them: evaluated at build time, so neither they nor what they are
    computed from can be set (a new value would not reach the branch or the size)."""
    path = built("CalculatedSwitches")
    variables = {v.name: v for v in read_model_description(str(path)).modelVariables}
    for name in ("gear", "order", "moving", "steps", "nx"):
        assert name not in variables or variables[name].variability == "constant", name
    assert variables["rate"].causality == "calculatedParameter"  # steps = integer(rate) + 2 follows no new rate
    assert (variables["k"].causality, variables["k"].variability) == ("parameter", "fixed")
    assert {"y[1]", "y[4]"} <= set(variables) and "y[5]" not in variables
    for fmi_type in BOTH:
        result = run(path, fmi_type, stop_time=1.0, start_values={"k": 2.0}, output=["x", "y[1]", "y[4]"])
        assert result["x"][-1] == pytest.approx(np.exp(-5), rel=1e-6)  # steps = integer(3.5) + 2
        assert result["y[4]"][-1] == pytest.approx(2 * np.exp(-2), rel=1e-6)
    with pytest.raises(Exception, match="could not be set: rate"):
        simulate_fmu(str(path), stop_time=1.0, start_values={"rate": 7.0})


@pytest.mark.parametrize("fmi_type", BOTH)
def test_function_branches_of_constant_conditions_and_streams_error(built, fmi_type):
    """order = 2 runs only its branch (the order-1 and error branches are not evaluated: c[2]
    would be outside c of the other order); s is assigned only when scale > 1 and read only
    there, so scale = 0.5 set before the run gives c = {1, 2}."""
    path = built("FunctionBranches")
    result = run(path, fmi_type, stop_time=1.0, output=["x", "c[1]", "c[2]"])
    assert (result["c[1]"][-1], result["c[2]"][-1]) == (1.5, 3.0)
    assert result["x"][-1] == pytest.approx(np.exp(-3), rel=1e-6)
    changed = run(path, fmi_type, stop_time=1.0, start_values={"scale": 0.5}, output=["x", "c[2]"])
    assert changed["c[2]"][-1] == 2.0 and changed["x"][-1] == pytest.approx(np.exp(-2), rel=1e-6)


@pytest.mark.parametrize("fmi_type", BOTH)
def test_starts_computed_from_parameters(built, fmi_type):
    """a's guess target/2 = 4.5 leads Newton to the root 3 of a^2 = 9 (not -3); w's fixed
    start w0 = 2 is the initial equation that sets the state x = w/2 = 1."""
    path = built("ComputedStarts")
    variables = {v.name: v for v in read_model_description(str(path)).modelVariables}
    assert float(variables["a"].start) == 4.5
    result = run(path, fmi_type, stop_time=1.0, output=["x", "w", "a"])
    assert result["a"][-1] == pytest.approx(3.0, rel=1e-9) and result["w"][0] == pytest.approx(2.0, rel=1e-9)
    assert result["x"][-1] == pytest.approx(np.exp(-3), rel=1e-6)
    changed = run(path, fmi_type, stop_time=1.0, start_values={"w0": 4.0}, output=["x"])
    assert changed["x"][-1] == pytest.approx(2 * np.exp(-3), rel=1e-6)


@pytest.mark.parametrize("fmi_type", BOTH)
def test_free_parameters_given_explicitly_are_calculated(built, fmi_type):
    """r = 2 w and (p, q, e) = split(r) bind r, p, q (calculated parameters, following w; e
    has size 0);
    the steady state der(x) = r (1 + t - x) = 0 starts x at 1: x(t) = 1 + t - (1 - e^(-r t))/r."""
    path = built("FreeCoefficients")
    variables = {v.name: v for v in read_model_description(str(path)).modelVariables}
    for name in ("r", "p", "q"):  # bound: no start (a Newton unknown's guess) of their own
        assert (variables[name].causality, variables[name].start) == ("calculatedParameter", None), name
    for w in (1.5, 2.0):
        r = 2 * w
        result = run(path, fmi_type, stop_time=1.0, start_values={"w": w}, output=["x", "z", "y", "r"])
        assert result["r"][-1] == r and result["y"][-1] == r + 1
        assert result["x"][0] == pytest.approx(1.0, rel=1e-10)
        assert result["x"][-1] == pytest.approx(2 - (1 - np.exp(-r)) / r, rel=1e-6)
        assert result["z"][-1] == pytest.approx(np.exp(-2 * r), abs=1e-9)
# ---- a stiff model: Co-Simulation switches from Dormand-Prince to Rodas4 ----------------------

@pytest.mark.parametrize("fmi_type", BOTH)
def test_stiff_model_switches_to_rosenbrock_and_keeps_its_events(built, fmi_type):
    # x' = -a (x - sin t) + cos t with a = 1e6 beside y' = x: x = sin t + exp(-a t),
    # y = 1 - cos t + (1 - exp(-a t)) / a, w = max(0, t - 2) (a time event at 2), and
    # `when x > 0.5` fires where sin t rises past 0.5, at pi/6 (x fell below 0.5 at 0.69 us).
    # Dormand-Prince would take about 1e6 steps at its stability border (h |lambda| = 3.3);
    # its stiffness detection hands the run to Rodas4, which keeps the events as it had them.
    messages = []

    def logger(env, instance, status, category, message):
        messages.append(message.decode("utf-8", "replace") if isinstance(message, bytes) else message)

    result = simulate_fmu(str(built("StiffDecay")), fmi_type=fmi_type, relative_tolerance=1e-9, output_interval=0.01,
                          output=["x", "y", "w", "t_cross"], logger=logger, debug_logging=fmi_type == "CoSimulation")
    t, a = result["time"], 1e6
    # where x falls past 0.5 (0.69 us) it moves at 5e5 per second: 2e-12 s of event location is 1e-6
    resolved = (t == 0) | (t > 1e-5)
    np.testing.assert_allclose(result["x"][resolved], (np.sin(t) + np.exp(-a * t))[resolved], rtol=0, atol=1e-6)
    np.testing.assert_allclose(result["y"], 1 - np.cos(t) + (1 - np.exp(-a * t)) / a, rtol=0, atol=1e-6)
    np.testing.assert_allclose(result["w"], np.maximum(0.0, t - 2), rtol=0, atol=1e-9)
    assert result["t_cross"][-1] == pytest.approx(np.pi / 6, abs=1e-7)
    assert np.all(result["t_cross"][t < np.pi / 6 - 1e-9] == -1)
    if fmi_type == "CoSimulation":
        switched = [m for m in messages if "stiffness detected" in m]
        assert len(switched) == 1 and "Rodas4 from here on" in switched[0], messages[-5:]
        assert float(switched[0].split("t = ")[1].split()[0]) < 1e-3  # right after the fast transient


def test_a_non_stiff_model_stays_with_dormand_prince(built):
    # the bouncing ball's trajectory is the test above's; here: no switch in its log
    messages = []

    def logger(env, instance, status, category, message):
        messages.append(message.decode("utf-8", "replace") if isinstance(message, bytes) else message)

    simulate_fmu(str(built("BouncingBall")), fmi_type="CoSimulation", output_interval=0.01, logger=logger,
                 debug_logging=True)
    assert messages and not any("Rodas4" in m for m in messages), messages[-5:]


def test_the_switch_to_rosenbrock_is_part_of_the_fmu_state(built):
    # a state saved before the switch starts again with Dormand-Prince, one saved after it
    # (serialized, into a fresh instance) goes on with Rodas4: both runs repeat bit for bit
    from fmpy import extract
    from fmpy.fmi2 import FMU2Slave

    path = built("StiffDecay")
    description = read_model_description(str(path))
    refs = [v.valueReference for v in description.modelVariables if v.name in ("x", "y")]
    unzipped = extract(str(path))

    def instance(name):
        fmu = FMU2Slave(guid=description.guid, unzipDirectory=unzipped,
                        modelIdentifier=description.coSimulation.modelIdentifier, instanceName=name)
        fmu.instantiate()
        fmu.setupExperiment(tolerance=1e-6, startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        return fmu

    def steps(fmu, t, count, h=0.01):
        values = []
        for _ in range(count):
            fmu.doStep(t, h)
            t += h
            values.append(tuple(fmu.getReal(refs)))
        return values

    fmu = instance("first")
    at_start = fmu.getFMUstate()
    before = steps(fmu, 0.0, 20)  # switches at about 1e-5 s
    later = fmu.getFMUstate()
    blob = fmu.serializeFMUstate(later)
    after = steps(fmu, 0.2, 20)
    fmu.setFMUstate(at_start)
    assert steps(fmu, 0.0, 20) == before
    other = instance("second")
    other.setFMUstate(other.deSerializeFMUstate(blob))
    assert steps(other, 0.2, 20) == after
    for f in (fmu, other):
        f.terminate()
        f.freeInstance()


def test_a_collapsing_dormand_prince_step_is_taken_again_with_rosenbrock(built):
    # with a = 1e20 Dormand-Prince's step would have to stay below 3e-20 s: its step size
    # falls below 1e-14 at once, and the first communication step starts again with Rodas4
    messages = []

    def logger(env, instance, status, category, message):
        messages.append(message.decode("utf-8", "replace") if isinstance(message, bytes) else message)

    result = simulate_fmu(str(built("StiffDecay")), fmi_type="CoSimulation", relative_tolerance=1e-9,
                          output_interval=0.01, start_values={"a": 1e20}, output=["x", "y", "t_cross"],
                          logger=logger, debug_logging=True)
    t = result["time"]
    again = [m for m in messages if "again with Rodas4" in m]
    assert len(again) == 1 and "step size" in again[0] and not any("stiffness detected" in m for m in messages)
    np.testing.assert_allclose(result["x"][t > 0], np.sin(t[t > 0]), rtol=0, atol=1e-6)
    np.testing.assert_allclose(result["y"], 1 - np.cos(t), rtol=0, atol=1e-6)
    assert result["t_cross"][-1] == pytest.approx(np.pi / 6, abs=1e-7)
