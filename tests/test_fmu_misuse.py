"""API misuse against the Rig FMU and the shell's hand-written test models
(tests/c/model_*.c: events, Integer and Boolean variables, a purely continuous model): the
C harness tests/c/fmu_misuse.c (also under valgrind) and the same kind of misuse through
FMPy.

Every misuse must return fmi2Error, log a message with status fmi2Error and leave the
instance usable (or at least freeable); the correct path must stay exact (FMU state and
serialization round trips, reset and re-run reproduce the run bit for bit).
"""
from __future__ import annotations

import math
import re
import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest

import shell_models
from ip3d.fmus.build import c_compiler, fmi_include
from tests.conftest import recording_callbacks

HARNESS = Path(__file__).parent / "c" / "fmu_misuse.c"

# Checks the harness must report: a harness that silently skipped a section fails here.
REQUIRED_CHECKS = {
    "dostep_before_initialization", "get_real_in_instantiated", "enter_initialization_twice",
    "exit_initialization_without_enter", "cs_enter_event_mode", "cs_get_derivatives", "me_do_step",
    "me_get_status", "dostep_zero_step", "dostep_negative_step", "dostep_wrong_communication_point",
    "set_real_unknown_vr", "get_real_unknown_vr", "get_integer_unknown_vr", "set_integer_unknown_vr",
    "get_boolean_unknown_vr", "set_boolean_unknown_vr", "get_string_unknown_vr", "set_string_unknown_vr",
    "get_real_null_vr", "set_real_null_vr", "get_real_null_value", "set_real_null_value",
    "get_fmu_state_null", "set_fmu_state_null", "free_fmu_state_null", "null_component_do_step",
    "null_component_get_real", "null_component_free_instance", "set_real_nan_input",
    "set_real_nan_parameter_instantiated", "set_real_nan_parameter_initialization", "set_real_output",
    "instantiate_wrong_guid", "instantiate_null_callbacks", "deserialize_garbage",
    "set_debug_logging_unknown_category", "correct_100_dosteps", "fmu_state_roundtrip_identical",
    "serialize_roundtrip_identical", "reset_rerun_identical", "get_real_after_terminate_current",
    "get_real_in_error_is_last_good", "allocations_balanced",
    # the event interface, serialization layout and fixed-step refusals (every model)
    "me_new_discrete_states_in_instantiated", "me_new_discrete_states_in_initialization",
    "me_new_discrete_states_in_continuous_time_mode", "me_get_event_indicators_wrong_ni",
    "me_get_event_indicators", "me_event_iteration", "me_enter_event_mode_after_terminate",
    "me_completed_integrator_step_in_event_mode", "cs_new_discrete_states", "deserialize_other_version",
    "deserialize_nan_t_next", "deserialize_bad_tolerance", "dostep_fixed_step_too_many_steps",
    "fixed_step_refusal_names_variable", "fixed_step_refusal_changes_nothing",
    "dostep_fixed_step_over_the_work_bound", "fixed_step_bound_named",
    "free_instance_twice_ignored", "free_instance_unknown_pointer_ignored",
}
# Checks only a model with such variables can report.
MODEL_CHECKS = {
    "bouncing_ball": {"me_get_event_indicators_null", "get_integer_output", "set_integer_output",
                      "set_integer_output_instantiated", "get_integer_after_terminate"},
    "switch": {"set_integer_above_max", "set_integer_parameter_after_initialization", "set_integer_batch_out_of_bounds",
               "rejected_integer_set_changes_nothing", "set_integer_input", "set_boolean_not_true_or_false",
               "set_boolean_negative", "set_boolean_output", "set_boolean_output_instantiated", "boolean_input_value",
               "me_set_discrete_input_in_event_mode", "me_set_same_discrete_input_in_continuous_time_mode", "me_change_discrete_input_in_continuous_time_mode"},
    "decay": set(),
}
# The communication step of the harness's correct runs: the ball bounces within 100 of them.
HARNESS_STEP = {"bouncing_ball": 0.01}


@pytest.fixture(scope="module")
def rig(tmp_path_factory):
    """The Rig FMU extracted, with what the harness needs to know about it."""
    from fmpy import read_model_description

    from ip3d.fmus.build import build_fmus

    (result,) = build_fmus(["Rig"], echo=lambda *args: None)
    root = tmp_path_factory.mktemp("rig_fmu")
    with zipfile.ZipFile(result.path) as archive:
        archive.extractall(root)
    md = read_model_description(str(root / "modelDescription.xml"))
    reals = [v for v in md.modelVariables if v.type == "Real"]
    model_reals = [v for v in reals if not v.name.startswith("solver.")]
    # The shell's layout: the model's reals are 0 .. n-1, solver.fixed_step follows.
    assert sorted(v.valueReference for v in model_reals) == list(range(len(model_reals)))
    parameter = next(v for v in model_reals if v.causality == "parameter")
    inputs = [v for v in model_reals if v.causality == "input"]
    states = {id(d.variable.derivative) for d in md.derivatives}
    # an output that is not a state: the harness uses it as a variable that can never be set
    output = next(v for v in model_reals if v.causality == "output" and id(v) not in states)
    return {
        "dir": root,
        "md": md,
        "binary": root / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so",
        "args": [md.guid, str(len(model_reals)), f"param={parameter.valueReference}",
                 f"input={inputs[0].valueReference}", f"output={output.valueReference}",
                 f"states={len(md.derivatives)}", f"indicators={md.numberOfEventIndicators}",
                 f"integers={sum(v.type in ('Integer', 'Enumeration') for v in md.modelVariables)}",
                 f"booleans={sum(v.type == 'Boolean' for v in md.modelVariables)}"],
        "input": inputs[0],
        "output": output,
    }


@pytest.fixture(scope="module")
def harness(tmp_path_factory):
    """The compiled harness."""
    compiler = shutil.which(c_compiler())
    if compiler is None:
        pytest.skip(f"no C compiler ({c_compiler()})")
    include = fmi_include()
    exe = tmp_path_factory.mktemp("harness") / "fmu_misuse"
    command = [compiler, "-std=c99", "-O1", "-g", "-Wall", "-Wextra", "-I", str(include),
               str(HARNESS), "-o", str(exe), "-ldl", "-lm"]
    completed = subprocess.run(command, capture_output=True, text=True)
    assert completed.returncode == 0, f"{' '.join(command)}\n{completed.stderr}"
    return exe


def _checks(stdout: str) -> tuple[dict[str, bool], list[str]]:
    results, failures = {}, []
    for line in stdout.splitlines():
        if line.startswith("ok "):
            results[line[3:].strip()] = True
        elif line.startswith("FAIL "):
            name = line[5:].split(":", 1)[0]
            results[name] = False
            failures.append(line)
    return results, failures


def _assert_all_ok(completed: subprocess.CompletedProcess, required: set[str] = REQUIRED_CHECKS) -> None:
    results, failures = _checks(completed.stdout)
    assert not failures, "\n".join(failures)
    missing = required - set(results)
    assert not missing, f"checks not reported: {sorted(missing)}\n{completed.stdout[-2000:]}"
    summary = re.search(r"^# (\d+) checks, (\d+) failed", completed.stdout, re.M)
    assert summary, f"no summary line (crash?)\n{completed.stdout[-2000:]}\n{completed.stderr[-2000:]}"
    assert int(summary.group(1)) == len(results) and summary.group(2) == "0"
    assert completed.returncode == 0, completed.stderr[-2000:]


def test_c_harness(rig, harness):
    completed = subprocess.run([str(harness), str(rig["binary"]), *rig["args"]],
                               capture_output=True, text=True, timeout=60)
    _assert_all_ok(completed)
    # the second fmi2FreeInstance and the pointer never instantiated: said, ignored (issue 19)
    refusals = re.findall(r"Rig FMU: fmi2FreeInstance\(0x[0-9a-f]+\): not a live instance \(freed already, or never "
                          r"made by fmi2Instantiate\): ignored", completed.stderr)
    assert len(refusals) == 2, completed.stderr[-2000:]


def _first(variables, **attributes):
    """Value reference of the first variable with these attributes, -1 when none."""
    for v in variables:
        if all(getattr(v, key) == value for key, value in attributes.items()):
            return v.vr
    return -1


def _harness_args(model: shell_models.BuiltModel) -> list[str]:
    """The harness's arguments for a test model, from its variables."""
    reals = [v for v in model.variables if v.type == "Real" and v.name != shell_models.FIXED_STEP]
    integers = [v for v in model.variables if v.type == "Integer"]
    booleans = [v for v in model.variables if v.type == "Boolean"]
    integer_param = next((v for v in integers if v.causality == "parameter" and v.max is not None), None)
    args = [model.guid, str(model.n_model_reals),
            f"param={_first(reals, causality='parameter')}", f"input={_first(reals, causality='input')}",
            f"output={_first(reals, causality='output', variability='continuous')}",
            f"states={sum(v.derivative_of is not None for v in reals)}",
            f"indicators={shell_models.N_EVENT_INDICATORS[model.name]}", f"step={HARNESS_STEP.get(model.name, 1e-3)}",
            f"integers={len(integers)}", f"booleans={len(booleans)}",
            f"integer_input={_first(integers, causality='input')}", f"integer_output={_first(integers, causality='output')}",
            f"boolean_input={_first(booleans, causality='input')}", f"boolean_output={_first(booleans, causality='output')}"]
    if integer_param is not None:
        args += [f"integer_param={integer_param.vr}", f"integer_param_max={int(integer_param.max)}"]
    return args


@pytest.fixture(scope="module")
def test_models(tmp_path_factory):
    root = tmp_path_factory.mktemp("harness_models")
    return {name: shell_models.build(name, root) for name in MODEL_CHECKS}


@pytest.mark.parametrize("name", sorted(MODEL_CHECKS))
def test_c_harness_test_model(test_models, harness, name):
    model = test_models[name]
    completed = subprocess.run([str(harness), str(model.binary), *_harness_args(model)],
                               capture_output=True, text=True, timeout=60)
    _assert_all_ok(completed, REQUIRED_CHECKS | MODEL_CHECKS[name])


@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind not installed")
@pytest.mark.parametrize("name", ["bouncing_ball", "switch"])
def test_c_harness_test_model_valgrind(test_models, harness, name):
    model = test_models[name]
    command = ["valgrind", "--error-exitcode=3", "--leak-check=full", "--errors-for-leak-kinds=definite",
               str(harness), str(model.binary), *_harness_args(model)]
    completed = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert completed.returncode != 3, f"valgrind found errors:\n{completed.stderr[-4000:]}"
    assert re.search(r"ERROR SUMMARY: 0 errors", completed.stderr), completed.stderr[-4000:]
    _assert_all_ok(completed, REQUIRED_CHECKS | MODEL_CHECKS[name])


@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind not installed")
def test_c_harness_valgrind(rig, harness):
    command = ["valgrind", "--error-exitcode=3", "--leak-check=full", "--errors-for-leak-kinds=definite",
               str(harness), str(rig["binary"]), *rig["args"]]
    completed = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert completed.returncode != 3, f"valgrind found errors:\n{completed.stderr[-4000:]}"
    assert re.search(r"ERROR SUMMARY: 0 errors", completed.stderr), completed.stderr[-4000:]
    lost = re.search(r"definitely lost: ([\d,]+) bytes", completed.stderr)
    assert lost is None or lost.group(1) == "0", completed.stderr[-4000:]
    _assert_all_ok(completed)


# ---- the same misuse through FMPy ----

@pytest.fixture
def slave(rig):
    """An initialized FMU2Slave whose logger records (status, message)."""
    from fmpy.fmi2 import FMU2Slave

    messages: list[tuple[int, str]] = []
    callbacks = recording_callbacks(messages)

    md = rig["md"]
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=str(rig["dir"]),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="fmpy_misuse")
    fmu.instantiate(callbacks=callbacks)
    fmu.setupExperiment(tolerance=1e-6, startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    fmu.messages = messages
    fmu.keep_alive = callbacks
    yield fmu


def _errors(fmu) -> list[str]:
    return [m for status, m in fmu.messages if status == 3]


@pytest.mark.parametrize("use_after", [True, False], ids=["use_after", "free_after"])
def test_fmpy_misuse(rig, slave, use_after):
    from fmpy.fmi1 import FMICallException

    vx, out = rig["input"].valueReference, rig["output"].valueReference
    start = slave.getReal([vx])[0]

    with pytest.raises(FMICallException) as raised:
        slave.setReal([vx], [math.nan])
    assert raised.value.status == 3
    assert any("not finite" in m for m in _errors(slave)), slave.messages

    with pytest.raises(FMICallException) as raised:
        slave.doStep(0.0, 0.0)
    assert raised.value.status == 3
    assert any("communicationStepSize" in m for m in _errors(slave)), slave.messages
    n_errors = len(_errors(slave))

    if use_after:
        assert slave.getReal([vx]) == [start]  # the rejected set changed nothing
        slave.setReal([vx], [1.0])
        t = 0.0
        for _ in range(10):
            slave.doStep(t, 1e-3)
            t += 1e-3
        assert math.isfinite(slave.getReal([out])[0])
        assert slave.getRealStatus(2) == pytest.approx(t)  # fmi2LastSuccessfulTime
        slave.terminate()
        assert len(_errors(slave)) == n_errors, slave.messages
    slave.freeInstance()


def test_directional_derivative_of_state_output():
    """A state that is an output is a legal unknown of fmi2GetDirectionalDerivative (its
    row of the Jacobian is the identity); the Cart FMU has such outputs, the Rig none."""
    from fmpy import read_model_description
    from fmpy.fmi2 import FMU2Slave

    from ip3d.fmus.build import build_fmus

    import tempfile

    (result,) = build_fmus(["Cart"], echo=lambda *args: None)
    with tempfile.TemporaryDirectory() as root:
        with zipfile.ZipFile(result.path) as archive:
            archive.extractall(root)
        md = read_model_description(str(Path(root) / "modelDescription.xml"))
        states = [d.variable.derivative for d in md.derivatives]
        state_outputs = [v for v in states if v.causality == "output"]
        inputs = [v for v in md.modelVariables if v.causality == "input"]
        assert state_outputs and inputs
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=root, modelIdentifier=md.coSimulation.modelIdentifier,
                        instanceName="jacobian")
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        known = [v.valueReference for v in states + inputs]
        for k, state in enumerate(state_outputs):
            for j, vr in enumerate(known):
                seed = [0.0] * len(known)
                seed[j] = 2.0
                (value,) = fmu.getDirectionalDerivative([state.valueReference], known, seed)
                assert value == (2.0 if vr == state.valueReference else 0.0), (state.name, vr)
        fmu.terminate()
        fmu.freeInstance()
