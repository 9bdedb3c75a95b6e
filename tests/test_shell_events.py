"""The FMI shell's hybrid part against hand-written test models (tests/c/model_*.c, built by
tests/shell_models.py): state events (bouncing ball) and time events (a sampled model) in
Co-Simulation (the shell's integrators) and Model Exchange (FMPy's CVODE), Integer and
Boolean variables with their setting rules and min/max, the solver.fixed_step refusals,
the event iteration's failures, and FMU states holding the discrete part.
"""
from __future__ import annotations

import ctypes
import math

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.fmi1 import FMICallException

import shell_models
from ip3d.fmus.codegen import shell_constant
from tests.conftest import recording_callbacks

G, E, H0 = 9.81, 0.8, 1.0
N_BOUNCES = 10
IMPACT_TOLERANCE = 1e-8  # s
FMI_ERROR = 3


def impact_times(n=N_BOUNCES):
    """Analytic impact times of the ball dropped from H0 at rest (s)."""
    v1 = math.sqrt(2 * G * H0)
    times = [math.sqrt(2 * H0 / G)]
    for k in range(1, n):
        times.append(times[-1] + 2 * E ** k * v1 / G)
    return np.array(times)


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    root = tmp_path_factory.mktemp("shell_models")
    return {name: shell_models.build(name, root) for name in shell_models.MODELS}


def instantiate(model, kind="CS", name="test"):
    """An FMPy instance of a test model whose logger records (status, message) in .messages."""
    from fmpy.fmi2 import FMU2Model, FMU2Slave

    messages: list[tuple[int, str]] = []
    callbacks = recording_callbacks(messages)
    cls = FMU2Slave if kind == "CS" else FMU2Model
    fmu = cls(guid=model.guid, unzipDirectory=str(model.directory), modelIdentifier=model.model_identifier,
              instanceName=name)
    fmu.instantiate(callbacks=callbacks)
    fmu.messages = messages
    fmu.keep_alive = callbacks
    return fmu


def initialize(fmu, tolerance=1e-8, **reals):
    fmu.setupExperiment(tolerance=tolerance, startTime=0.0)
    fmu.enterInitializationMode()
    for vr, value in reals.items():
        fmu.setReal([int(vr[2:])], [value])
    fmu.exitInitializationMode()


def refused(fmu, call, *args) -> str:
    """Calls a function that must fail with fmi2Error; returns its error message."""
    before = len(fmu.messages)
    with pytest.raises(FMICallException) as raised:
        call(*args)
    assert raised.value.status == FMI_ERROR
    errors = [m for status, m in fmu.messages[before:] if status == FMI_ERROR]
    assert errors, "no error message was logged"
    return errors[-1]


def vr(model, name):
    return model.var(name).vr


# ---- state events: the bouncing ball ----

def cs_impacts(model, fixed_step, step=0.01):
    """Impact times (t_last after each increment of n) and the speeds before them, in CS."""
    fmu = instantiate(model)
    fmu.setReal([vr(model, shell_models.FIXED_STEP)], [fixed_step])
    initialize(fmu)
    n_vr, t_vr, v_impact_vr = vr(model, "n"), vr(model, "t_last"), vr(model, "v_impact")
    times, speeds, t, n = [], [], 0.0, 0
    while len(times) < N_BOUNCES and t < 10:
        fmu.doStep(t, step)
        t += step
        (count,) = fmu.getInteger([n_vr])
        assert count in (n, n + 1), f"{count - n} impacts in one communication step at t = {t}"
        if count == n + 1:
            times.append(fmu.getReal([t_vr])[0])
            speeds.append(fmu.getReal([v_impact_vr])[0])
            n = count
    fmu.terminate()
    fmu.freeInstance()
    return np.array(times), np.array(speeds)


@pytest.mark.parametrize("fixed_step", [0.0, 1e-3], ids=["dormand_prince", "rk4"])
def test_bouncing_ball_cs_impact_times(models, fixed_step):
    times, speeds = cs_impacts(models["bouncing_ball"], fixed_step)
    expected = impact_times()
    assert len(times) == N_BOUNCES
    error = np.abs(times - expected)
    assert error.max() < IMPACT_TOLERANCE, error
    # the speed before impact k is e^(k-1) v1 downwards
    v1 = math.sqrt(2 * G * H0)
    np.testing.assert_allclose(speeds, -v1 * E ** np.arange(N_BOUNCES), rtol=1e-9)


def test_bouncing_ball_me_cvode_impact_times(models):
    model = models["bouncing_ball"]
    expected = impact_times()
    result = simulate_fmu(str(model.directory), fmi_type="ModelExchange", solver="CVode", relative_tolerance=1e-10,
                          stop_time=expected[-1] + 0.05, output_interval=0.01, output=["h", "n", "t_last"])
    n = result["n"]
    assert n[-1] == N_BOUNCES and np.all(np.diff(n) >= 0)
    first_rows = [int(np.argmax(n >= k)) for k in range(1, N_BOUNCES + 1)]
    error = np.abs(result["t_last"][first_rows] - expected)
    assert error.max() < IMPACT_TOLERANCE, error
    # the event rows are at the impacts themselves
    assert np.abs(result["time"][first_rows] - expected).max() < IMPACT_TOLERANCE
    assert result["h"].min() > -1e-6


def test_bouncing_ball_me_event_interface(models):
    """ME by hand: the indicator, the event's pass structure and the reinit reported."""
    model = models["bouncing_ball"]
    fmu = instantiate(model, "ME")
    initialize(fmu)
    info = fmu.newDiscreteStates()
    assert info[0] is False and info[4] is False  # nothing pending, no time event
    fmu.enterContinuousTimeMode()
    z = (ctypes.c_double * 1)()
    fmu.getEventIndicators(z, 1)
    assert z[0] == H0
    message = refused(fmu, fmu.getEventIndicators, (ctypes.c_double * 2)(), 2)
    assert "ni = 2, the model has 1 event indicators" in message
    t1 = impact_times()[0]
    v_before = -G * t1
    fmu.setTime(t1)
    fmu.setContinuousStates((ctypes.c_double * 2)(-1e-12, v_before), 2)
    fmu.getEventIndicators(z, 1)
    assert z[0] == -1e-12
    assert fmu.completedIntegratorStep() == (False, False)
    message = refused(fmu, fmu.newDiscreteStates)
    assert "fmi2NewDiscreteStates: not allowed in state Continuous-Time Mode" in message
    fmu.enterEventMode()
    needed, terminate, _, x_changed, time_defined, _ = fmu.newDiscreteStates()
    assert (needed, terminate, x_changed, time_defined) == (True, False, True, False)
    x = (ctypes.c_double * 2)()
    fmu.getContinuousStates(x, 2)
    assert x[1] == -E * v_before
    assert fmu.getInteger([vr(model, "n")]) == [1]
    assert fmu.getReal([vr(model, "t_last")]) == [t1]
    needed, _, _, x_changed, _, _ = fmu.newDiscreteStates()
    assert (needed, x_changed) == (False, False)  # converged in the second pass
    assert fmu.getInteger([vr(model, "n")]) == [1]
    fmu.enterContinuousTimeMode()
    dx = (ctypes.c_double * 2)()
    fmu.getDerivatives(dx, 2)
    assert list(dx) == [-E * v_before, -G]
    # directional derivative of the energy 1/2 v^2 + g h with d held
    (d_energy,) = fmu.getDirectionalDerivative([vr(model, "energy")], [vr(model, "v"), vr(model, "h")], [1.0, 0.0])
    assert d_energy == pytest.approx(-E * v_before, rel=1e-15)
    fmu.terminate()
    fmu.freeInstance()


# ---- time events: the sampled model ----

def floor_ticks(t, period=0.1):
    """Ticks done by time t: those at k*period <= t (k = 0, 1, ...)."""
    k = math.floor(t / period + 1e-9)
    return k + 1, k * period


@pytest.mark.parametrize("fixed_step", [0.0, 1e-2], ids=["dormand_prince", "rk4"])
@pytest.mark.parametrize("step", [0.1, 0.03], ids=["on_ticks", "between_ticks"])
def test_sampled_cs_ticks(models, fixed_step, step):
    model = models["sampled"]
    fmu = instantiate(model)
    fmu.setReal([vr(model, shell_models.FIXED_STEP)], [fixed_step])
    initialize(fmu)
    xs, ticks = vr(model, "xs"), vr(model, "ticks")
    # the tick at t0 has happened before the first output is read
    assert fmu.getInteger([ticks]) == [1] and fmu.getReal([xs]) == [0.0]
    t = 0.0
    for _ in range(int(round(1.0 / step))):
        fmu.doStep(t, step)
        t += step
        count, last_tick = floor_ticks(t)
        assert fmu.getInteger([ticks]) == [count], t
        # xs holds x at the last tick (x = t): the integration stopped at the tick
        assert fmu.getReal([xs])[0] == pytest.approx(last_tick, abs=1e-12), t
    fmu.terminate()
    fmu.freeInstance()


def test_sampled_me_next_event_time_and_held_values(models):
    model = models["sampled"]
    fmu = instantiate(model, "ME")
    initialize(fmu)
    needed, _, _, _, time_defined, next_time = fmu.newDiscreteStates()
    assert needed is True  # the tick at t0
    needed, _, _, _, time_defined, next_time = fmu.newDiscreteStates()
    assert (needed, time_defined, next_time) == (False, True, 0.1)
    assert fmu.getInteger([vr(model, "ticks")]) == [1]
    fmu.enterContinuousTimeMode()
    # an importer's time one ulp before the tick still takes the tick (the time-event window)
    fmu.setTime(math.nextafter(0.1, 0.0))
    fmu.enterEventMode()
    assert fmu.newDiscreteStates()[0] is True
    needed, _, _, _, time_defined, next_time = fmu.newDiscreteStates()
    assert (needed, time_defined, next_time) == (False, True, 2 * 0.1)
    assert fmu.getInteger([vr(model, "ticks")]) == [2]
    fmu.terminate()
    fmu.freeInstance()

    result = simulate_fmu(str(model.directory), fmi_type="ModelExchange", solver="CVode", relative_tolerance=1e-8,
                          stop_time=1.0, output_interval=0.025, output=["x", "xs", "ticks"])
    for t, x, xs, count in zip(result["time"], result["x"], result["xs"], result["ticks"]):
        assert x == pytest.approx(t, abs=1e-9)
        expected_count, last_tick = floor_ticks(t)
        # at an event FMPy records the row before and the row after the event
        assert count in (expected_count, expected_count - 1), t
        assert xs == pytest.approx(last_tick if count == expected_count else last_tick - 0.1, abs=1e-9), t
    assert result["ticks"][-1] == 11


def test_sampled_fmu_state_holds_discrete_part(models):
    """Saved at 0.25 (next tick 0.3): restored in place and deserialized into another
    instance, the rest of the run is identical bit for bit."""
    model = models["sampled"]
    names = [vr(model, n) for n in ("x", "y", "xs")]

    def run(fmu, t, n):
        rows = []
        for _ in range(n):
            fmu.doStep(t, 0.05)
            t += 0.05
            rows.append((*fmu.getReal(names), *fmu.getInteger([vr(model, "ticks")])))
        return rows

    fmu = instantiate(model)
    initialize(fmu)
    run(fmu, 0.0, 5)
    state = fmu.getFMUstate()
    data = fmu.serializeFMUstate(state)
    first = run(fmu, 0.25, 6)
    fmu.setFMUstate(state)
    assert run(fmu, 0.25, 6) == first
    other = instantiate(model, name="other")
    restored = other.deSerializeFMUstate(data)
    other.setFMUstate(restored)
    assert run(other, 0.25, 6) == first
    assert first[0][3] == 4 and first[-1][3] == 6  # ticks 0.0 .. 0.3 at 0.3, 0.0 .. 0.5 at 0.55
    fmu.freeFMUstate(state)
    other.freeFMUstate(restored)
    fmu.freeInstance()
    other.freeInstance()


# ---- Integer and Boolean variables ----

def test_integer_boolean_rules_and_bounds(models):
    model = models["switch"]
    n_vr, mode_vr = vr(model, "N"), vr(model, "mode")
    enabled_vr, on_vr, positive_vr = vr(model, "enabled"), vr(model, "on"), vr(model, "positive")
    fmu = instantiate(model)
    assert "fmi2GetInteger: not allowed in state Instantiated" in refused(fmu, fmu.getInteger, [n_vr])
    assert "N = 11 is above its max 10" in refused(fmu, fmu.setInteger, [n_vr], [11])
    assert "N = 0 is below its min 1" in refused(fmu, fmu.setInteger, [n_vr], [0])
    assert "mode = 3 is above its max 2" in refused(fmu, fmu.setInteger, [n_vr, mode_vr], [5, 3])
    assert "k = -1 is below its min 0" in refused(fmu, fmu.setReal, [vr(model, "k")], [-1.0])
    assert "u = 10.5 is above its max 10" in refused(fmu, fmu.setReal, [vr(model, "u")], [10.5])
    assert "neither fmi2True (1) nor fmi2False (0)" in refused(fmu, fmu.setBoolean, [on_vr], [2])
    assert "unknown value reference 2 (this FMU has 2 Integer variables)" in refused(fmu, fmu.setInteger, [2], [1])
    assert "unknown value reference 3 (this FMU has 3 Boolean variables)" in refused(fmu, fmu.setBoolean, [3], [True])
    fmu.setupExperiment(tolerance=1e-8, startTime=0.0)
    fmu.enterInitializationMode()
    # the rejected batch changed nothing
    assert fmu.getInteger([n_vr, mode_vr]) == [3, 1]
    assert fmu.getBoolean([enabled_vr, on_vr, positive_vr]) == [True, True, False]
    fmu.setInteger([n_vr, mode_vr], [5, 2])
    message = refused(fmu, fmu.setBoolean, [positive_vr], [True])
    assert "fmi2SetBoolean: positive cannot be set in Initialization Mode" in message
    fmu.exitInitializationMode()

    assert "N cannot be set in Step Complete" in refused(fmu, fmu.setInteger, [n_vr], [4])
    assert "enabled cannot be set in Step Complete" in refused(fmu, fmu.setBoolean, [enabled_vr], [False])
    t = 0.0
    for _ in range(100):
        fmu.doStep(t, 0.05)
        t += 0.05
    x, y = fmu.getReal([vr(model, "x"), vr(model, "y")])
    assert x == pytest.approx(2.0 * (1 - math.exp(-2.0 * t)), rel=1e-6)  # x -> mode * u
    assert y == pytest.approx(5 * x, rel=1e-15)
    assert fmu.getBoolean([positive_vr]) == [True]
    # inputs between steps: "on" off freezes x, mode = 0 then drives it to 0
    fmu.setBoolean([on_vr], [False])
    fmu.doStep(t, 0.5)
    t += 0.5
    assert fmu.getReal([vr(model, "x")]) == [x]
    fmu.setBoolean([on_vr], [True])
    fmu.setInteger([mode_vr], [0])
    fmu.doStep(t, 2.0)
    assert fmu.getReal([vr(model, "x")])[0] == pytest.approx(x * math.exp(-2.0 * 2.0), rel=1e-5)
    assert fmu.getInteger([mode_vr]) == [0]
    fmu.terminate()
    fmu.freeInstance()


def test_integer_input_does_not_change_in_continuous_time_mode(models):
    model = models["switch"]
    fmu = instantiate(model, "ME")
    initialize(fmu)
    fmu.setInteger([vr(model, "mode")], [2])  # Event Mode
    fmu.newDiscreteStates()
    fmu.enterContinuousTimeMode()
    fmu.setInteger([vr(model, "mode")], [2])  # the value it holds: accepted (FMPy sets every input)
    message = refused(fmu, fmu.setInteger, [vr(model, "mode")], [1])
    assert "fmi2SetInteger: mode can change only in Event Mode (it holds 2; got 1 in Continuous-Time Mode)" in message
    fmu.setReal([vr(model, "u")], [0.5])  # a continuous input is
    dx = (ctypes.c_double * 1)()
    fmu.getDerivatives(dx, 1)
    assert dx[0] == 2.0 * (2 * 0.5 - 0.0)
    fmu.terminate()
    fmu.freeInstance()


def test_continuous_only_model(models):
    """A model without hybrid part (n_*_all = n_*, no indicators, trivial event update)."""
    model = models["decay"]
    result = simulate_fmu(str(model.directory), fmi_type="CoSimulation", stop_time=2.0, output_interval=0.1,
                          relative_tolerance=1e-8, output=["x", "y"])
    np.testing.assert_allclose(result["x"], 0.5 * np.exp(-result["time"]), rtol=1e-6)
    np.testing.assert_allclose(result["y"], 2 * result["x"], rtol=1e-15)
    result = simulate_fmu(str(model.directory), fmi_type="ModelExchange", stop_time=2.0, output_interval=0.1,
                          relative_tolerance=1e-8, output=["x"])
    np.testing.assert_allclose(result["x"], 0.5 * np.exp(-result["time"]), rtol=1e-6)


# ---- refusals ----

@pytest.mark.parametrize("fixed_step, step, expected", [
    (1e-11, 0.1, "solver.fixed_step = 1e-11 s would take 1e+10 steps for the communication step 0.1 s "
                 f"(at most {shell_constant('FIXED_STEP_MAX_COUNT'):.0f} per fmi2DoStep)"),
    (1e-13, 1e-6, "solver.fixed_step = 1e-13 s is below the smallest fixed step 1e-12 s"),
])
def test_fixed_step_refused(models, fixed_step, step, expected):
    model = models["decay"]
    fmu = instantiate(model)
    fmu.setReal([vr(model, shell_models.FIXED_STEP)], [fixed_step])
    initialize(fmu)
    x = fmu.getReal([vr(model, "x")])
    assert expected in refused(fmu, fmu.doStep, 0.0, step)
    # refused before any work: still in Step Complete at t = 0 with the same state
    assert fmu.getRealStatus(2) == 0.0  # fmi2LastSuccessfulTime
    assert fmu.getStatus(0) == 0  # fmi2DoStepStatus: fmi2OK
    assert fmu.getReal([vr(model, "x")]) == x
    fmu.freeInstance()


@pytest.fixture(scope="module")
def faulty(tmp_path_factory):
    root = tmp_path_factory.mktemp("faulty")
    return {flag: shell_models.build("sampled", root / flag, (f"-DFIXTURE_{flag.upper()}",))
            for flag in ("never_converges", "stuck_time_event", "nan_at_tick")}


@pytest.mark.parametrize("flag, expected", [
    ("never_converges", "fmi2DoStep: event iteration did not converge at t = 0.30000000000000004 after 100 passes"),
    ("stuck_time_event", "the next time event is still due (t_next = 0.30000000000000004): the model does not advance it"),
    ("nan_at_tick", "fmi2DoStep: the event update gave nan for xs (d[0]) at t = 0.30000000000000004"),
])
def test_event_iteration_failures(faulty, flag, expected):
    model = faulty[flag]
    fmu = instantiate(model)
    initialize(fmu)
    t = 0.0
    for _ in range(2):
        fmu.doStep(t, 0.1)
        t += 0.1
    good = fmu.getReal([vr(model, "xs"), vr(model, "x")])
    assert expected in refused(fmu, fmu.doStep, t, 0.1)
    # the Error state keeps the values of the last good communication point
    assert fmu.getStatus(0) == FMI_ERROR
    assert fmu.getRealStatus(2) == t
    assert fmu.getReal([vr(model, "xs"), vr(model, "x")]) == good
    assert "not allowed in state Error" in refused(fmu, fmu.doStep, t, 0.1)
    fmu.freeInstance()


def test_event_iteration_failure_at_initialization(tmp_path):
    """A never-converging iteration at initialization (from t = 0.25 on): ExitInitializationMode fails."""
    model = shell_models.build("sampled", tmp_path, ("-DFIXTURE_NEVER_CONVERGES",))
    fmu = instantiate(model)
    fmu.setupExperiment(startTime=0.25)
    fmu.enterInitializationMode()
    message = refused(fmu, fmu.exitInitializationMode)
    assert "fmi2ExitInitializationMode: event iteration did not converge at t = 0.25 after 100 passes" in message
    fmu.freeInstance()
