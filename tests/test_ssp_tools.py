"""The SSP systems in another SSP tool, and the schema check of ``.ssd`` files.

libcosim (the Open Simulation Platform's engine, through ``libcosimpy``) loads the packed
``.ssp`` files as they are: it applies the ``.ssd``'s parameter bindings (to parameters
and inputs only, which is why the observer's start is a set of parameters of the
controller FMUs) and couples the FMUs at a fixed step. It must reproduce our master's run
of the same system. FMPy's ``fmpy.ssp`` ignores the bindings and starts every connector at
0 (tests/test_cosim.py runs it with the bindings passed by hand and its first step emulated).
"""
from __future__ import annotations

import numpy as np
import pytest

from ip3d.cosim.blocks import FmuBlock
from ip3d.cosim.master import Connection, System, simulate
from ip3d.cosim.ssp import NS, SYSTEMS_DIR, SspError, parse_ssd, read_ssp

STEP_NS = 1_000_000  # libcosim's time is integer nanoseconds: 1 ms
DURATION_S = 5.0
SIGNALS = ("psi", "x", "theta", "y")


def _libcosim_run(path, duration_s: float, step_ns: int) -> dict[str, np.ndarray]:
    """The rig's outputs of a libcosim run of the .ssp as loaded: name -> (times [s], values)."""
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    execution = CosimExecution.from_ssp_file(str(path), step_size=step_ns)
    rig = execution.slave_index_from_instance_name("rig")
    references = {}
    for variable in execution.slave_variables(rig):
        name = variable.name.decode() if isinstance(variable.name, bytes) else variable.name
        references[name] = variable.reference
    steps = round(duration_s * 1e9 / step_ns)
    observer = CosimObserver.create_time_series(buffer_size=steps + 10)
    execution.add_observer(observer)
    for name in SIGNALS:
        observer.start_time_series(rig, references[name], CosimVariableType.REAL)
    assert execution.simulate_until(steps * step_ns)
    runs = {}
    for name in SIGNALS:
        times_ns, step_numbers, values = observer.time_series_real_samples(rig, references[name], from_step=0,
                                                                             sample_count=steps + 10)
        runs[name] = (np.asarray(times_ns) * 1e-9, np.asarray(values))
    return runs


def _master_run(path, duration_s: float, step_s: float):
    """Our master's run of the same .ssp: its FMUs, its bindings, its connections."""
    ssp = read_ssp(path)
    try:
        blocks = {name: FmuBlock(name, ssp.fmu_path(name), component.parameters)
                  for name, component in ssp.components.items()}
        return simulate(System(blocks, [Connection(*c) for c in ssp.connections]), duration_s, step_s)
    finally:
        ssp.cleanup()


@pytest.mark.parametrize("name", ["LQRLoop", "MRACLoop"])
def test_libcosim_runs_the_ssp_as_loaded_like_our_master(systems, name):
    theirs = _libcosim_run(systems[name], DURATION_S, STEP_NS)
    ours = _master_run(systems[name], DURATION_S, STEP_NS * 1e-9)
    times, psi = theirs["psi"]
    assert len(times) >= round(DURATION_S / (STEP_NS * 1e-9)) - 1
    # the bindings were applied: the rig and the observer start where the .ssd says
    assert psi[0] == pytest.approx(3 * np.pi / 180, rel=1e-12)
    # and the loop balances: the rod upright again at the end (from zero it fell at 1.4 s)
    assert abs(psi[-1]) < 0.2 * np.pi / 180, psi[-1]
    for signal in SIGNALS:
        times, values = theirs[signal]
        index = np.rint(times / (STEP_NS * 1e-9)).astype(int)
        np.testing.assert_array_equal(ours.time[index], index * (STEP_NS * 1e-9))
        mine = ours[f"rig.{signal}"][index]
        assert np.abs(values - mine).max() < 1e-9 * max(1.0, np.abs(mine).max()), signal


def _ssd_text(name="LQRLoop") -> str:
    return (SYSTEMS_DIR / f"{name}.ssd").read_text(encoding="utf-8")


def _line_of(text: str, needle: str) -> int:
    return text[:text.index(needle)].count("\n") + 1


def test_an_ssd_without_version_is_refused_with_the_schema_message_and_line():
    text = _ssd_text().replace(' version="1.0" name="LQRLoop"', ' name="LQRLoop"', 1)
    line = _line_of(text, 'name="LQRLoop" generationTool')
    with pytest.raises(SspError) as caught:
        parse_ssd(text, "bad.ssd")
    assert str(caught.value).startswith(f"bad.ssd:{line}: not a valid SSP 1.0 system structure: ")
    assert "The attribute 'version' is required but missing" in str(caught.value)


def test_an_unknown_element_is_refused_with_the_schema_message_and_line():
    text = _ssd_text().replace("    <ssd:Connections>", "    <ssd:Bogus/>\n    <ssd:Connections>", 1)
    line = _line_of(text, "<ssd:Bogus/>")
    with pytest.raises(SspError) as caught:
        parse_ssd(text, "bad.ssd")
    message = str(caught.value)
    assert message.startswith(f"bad.ssd:{line}: not a valid SSP 1.0 system structure: ")
    assert f"{{{NS['ssd']}}}Bogus': This element is not expected" in message


def test_malformed_xml_is_refused_with_its_line():
    text = _ssd_text().replace("</ssd:Elements>", "</ssd:Elementz>", 1)
    with pytest.raises(SspError, match=rf"^bad\.ssd:{_line_of(text, '</ssd:Elementz>')}: not well-formed XML"):
        parse_ssd(text, "bad.ssd")


def test_an_invalid_ssd_inside_an_ssp_is_refused_by_the_scenario_reader(tmp_path, systems):
    import zipfile

    bad = tmp_path / "Bad.ssp"
    with zipfile.ZipFile(systems["LQRLoop"]) as source, zipfile.ZipFile(bad, "w") as target:
        for member in source.namelist():
            data = source.read(member)
            if member == "SystemStructure.ssd":
                data = data.replace(b'<ssd:DefaultExperiment startTime="0.0"', b'<ssd:DefaultExperiment start="0.0"')
            target.writestr(member, data)
    with pytest.raises(SspError, match=r"Bad\.ssp:SystemStructure\.ssd:\d+: not a valid SSP 1\.0 system structure: "
                                       r".*attribute 'start' is not allowed"):
        read_ssp(bad)


def test_the_shipped_systems_bind_only_parameters_of_their_fmus(systems):
    """SSP tools apply bindings to parameters (and inputs): every binding must be one."""
    from fmpy import read_model_description

    for name, path in systems.items():
        ssp = read_ssp(path)
        try:
            for component_name, component in ssp.components.items():
                variables = {v.name: v for v in read_model_description(str(ssp.fmu_path(component_name))).modelVariables}
                for parameter in component.parameters:
                    assert variables[parameter].causality == "parameter", (name, component_name, parameter)
        finally:
            ssp.cleanup()
