"""Cost of the co-simulation master (``ip3d.cosim.master``) around the FMPy calls it makes.

Three measurements, each the best of a few repeats with garbage collection off (as in
``fmu_calls``):

* the default scenarios (``cosim/scenarios/*.toml``) through ``ip3d.cosim.scenario``;
* the master's own cost per macro step: ``simulate`` against a plain loop of the FMPy
  calls that it makes for the LQR loop without sensor blocks, on the same FMU instances
  set up the same way (``FmuBlock.start``), so both do the same FMU work;
* the master against FMPy's own SSP master, ``fmpy.ssp.simulate_ssp``, on one ``.ssp``.
"""
from __future__ import annotations

import time
from pathlib import Path

from .fmu_calls import _timed

__all__ = ["pack_systems", "time_scenarios", "time_overhead", "time_against_fmpy", "format_part"]

SCENARIOS = ("lqr", "mrac")
"""The default scenarios, ``cosim/scenarios/<name>.toml``."""
SSP_SYSTEM = "LQRLoop"
"""The system simulated by both masters in the comparison with FMPy."""
BARE_ORDER = ["setpoints", "rig", "controller"]
"""The master's evaluation order for the LQR loop without sensors; ``bare_loop`` copies it."""


def pack_systems(fmu_dir: Path, out_dir: Path, echo=print) -> Path:
    """Pack ``cosim/systems/*.ssd`` with the FMUs of ``fmu_dir`` into ``out_dir``; returns it."""
    from ip3d.cosim.ssp import SspError, build_systems

    try:
        build_systems(fmu_dir, out_dir, echo=echo)
    except SspError as error:
        raise SystemExit(f"{error}: run `make fmus`, or drop --no-build") from None
    return Path(out_dir)


def _scenario(name: str, systems_dir: Path, sensors: bool = True):
    from ip3d.cosim.scenario import SCENARIO_DIR, load_scenario

    scenario = load_scenario(SCENARIO_DIR / f"{name}.toml", systems_dir)
    if not sensors:
        scenario.sensor.enabled = False  # sensor.kind = "direct": no camera, no encoder blocks
    return scenario


def time_scenarios(systems_dir: Path, repeats: int) -> list[dict]:
    """Wall time of ``build_system`` and of ``simulate`` for each default scenario.

    Returns
    -------
    list of dict
        One per scenario: ``label``, ``system``, ``duration`` [s], ``steps``, ``blocks``,
        ``build_s`` and ``simulate_s`` (best seconds).
    """
    from ip3d.cosim.master import simulate
    from ip3d.cosim.scenario import build_system

    rows = []
    for name in SCENARIOS:
        scenario = _scenario(name, systems_dir)
        build, run = [], []
        for _ in range(repeats):
            started = time.perf_counter()
            system, ssp = build_system(scenario)
            build.append(time.perf_counter() - started)
            try:
                run.append(_timed(lambda: simulate(system, scenario.duration, scenario.step)))
            finally:
                ssp.cleanup()
        rows.append({"label": scenario.label, "system": scenario.system.stem, "duration": scenario.duration,
                     "steps": int(round(scenario.duration / scenario.step)), "blocks": len(system.blocks),
                     "build_s": min(build), "simulate_s": min(run)})
    return rows


def bare_loop(system, steps: int, step: float, raw: bool = False) -> list[float]:
    """Start the FMU blocks, make the master's FMI calls for ``steps`` macro steps, stop them.

    Per macro step at t_k, in the master's order (``BARE_ORDER``): rig getReal(all outputs)
    (no direct feedthrough); controller setReal(x_ref, y_ref) (its voltages depend on the
    setpoints at once) and getReal(all outputs); then controller setReal(the 4
    measurements) and rig setReal(Vx, Vy) with the values of t_k; rig doStep, controller
    doStep. The setpoints are computed before the loop; at
    the end time the outputs are read and nothing steps.

    Parameters
    ----------
    raw : bool
        Call the FMI functions with value-reference and value arrays built once (as the
        master does) instead of FMPy's ``getReal``/``setReal``/``doStep``, which build
        them on every call: the floor of what any Python master pays.

    Returns
    -------
    list of float
        The rig's outputs at the end time.
    """
    from fmpy.fmi2 import fmi2Real, fmi2ValueReference

    rig, controller, setpoints = (system.blocks[name] for name in ("rig", "controller", "setpoints"))
    source = {(c.target, c.input): (c.source, c.output) for c in system.connections}

    def refs(block, ports):
        return [block.variables[p].valueReference for p in ports]

    from_rig = [p for p in controller.inputs if source[("controller", p)][0] == "rig"]
    from_setpoints = [p for p in controller.inputs if source[("controller", p)][0] == "setpoints"]
    rig_in, rig_out = refs(rig, rig.inputs), refs(rig, rig.outputs)
    ctl_in, ctl_ref, ctl_out = refs(controller, from_rig), refs(controller, from_setpoints), refs(controller, controller.outputs)
    pick_rig = [rig.outputs.index(source[("controller", p)][1]) for p in from_rig]
    pick_controller = [controller.outputs.index(source[("rig", p)][1]) for p in rig.inputs]
    times = [k * step for k in range(steps + 1)]
    references = [[values[source[("controller", p)][1]] for p in from_setpoints]
                  for values in (setpoints.get_outputs(t) for t in times)]
    rig.start(0.0)
    controller.start(0.0)
    try:
        r, c = rig._fmu, controller._fmu  # the instances FmuBlock.start set up
        if raw:
            def array(kind, values):
                return (kind * len(values))(*values)

            r_in, r_out, c_in, c_ref, c_out = (array(fmi2ValueReference, v)
                                               for v in (rig_in, rig_out, ctl_in, ctl_ref, ctl_out))
            r_inb, r_outb = array(fmi2Real, [0.0] * len(rig_in)), array(fmi2Real, [0.0] * len(rig_out))
            c_inb, c_outb = array(fmi2Real, [0.0] * len(ctl_in)), array(fmi2Real, [0.0] * len(ctl_out))
            c_refb = array(fmi2Real, [0.0] * len(ctl_ref))

            def r_get(_):
                r.fmi2GetReal(r.component, r_out, len(r_out), r_outb)
                return r_outb

            def c_get(_):
                c.fmi2GetReal(c.component, c_out, len(c_out), c_outb)
                return c_outb

            def r_set(_, values):
                r_inb[:] = values
                r.fmi2SetReal(r.component, r_in, len(r_in), r_inb)

            def c_set(refs_, values):
                if refs_ is ctl_ref:
                    c_refb[:] = values
                    c.fmi2SetReal(c.component, c_ref, len(c_ref), c_refb)
                else:
                    c_inb[:] = values
                    c.fmi2SetReal(c.component, c_in, len(c_in), c_inb)

            def r_step(t, h):
                r.fmi2DoStep(r.component, t, h, 1)

            def c_step(t, h):
                c.fmi2DoStep(c.component, t, h, 1)
        else:
            r_set, r_get, r_step = r.setReal, r.getReal, r.doStep
            c_set, c_get, c_step = c.setReal, c.getReal, c.doStep
        for k in range(steps + 1):
            y = r_get(rig_out)
            c_set(ctl_ref, references[k])
            u = c_get(ctl_out)
            if k == steps:
                break
            c_set(ctl_in, [y[i] for i in pick_rig])
            r_set(rig_in, [u[i] for i in pick_controller])
            t = times[k]
            r_step(t, step)
            c_step(t, step)
        return list(y)
    finally:
        rig.stop()
        controller.stop()


def time_overhead(systems_dir: Path, repeats: int) -> dict:
    """``simulate`` against ``bare_loop``: the LQR scenario without sensor blocks.

    Both runs include starting and stopping the two FMUs (extract, instantiate, initialize,
    terminate, free); ``start_s`` is that part alone.

    Returns
    -------
    dict
        ``label``, ``steps``, ``master_s``, ``bare_s``, ``raw_s`` (``bare_loop`` with
        ``raw``), ``start_s`` (best seconds), ``master_final``, ``bare_final`` and
        ``raw_final`` (the rig's outputs at the end time).
    """
    from ip3d.cosim.master import evaluation_order, simulate
    from ip3d.cosim.scenario import build_system

    scenario = _scenario("lqr", systems_dir, sensors=False)
    steps = int(round(scenario.duration / scenario.step))
    system, ssp = build_system(scenario)
    # bare_loop has no fall monitor (a Python block with no outputs): the master runs without it too
    system.blocks.pop("fall", None)
    system.connections = [c for c in system.connections if c.target != "fall"]
    try:
        if evaluation_order(system) != BARE_ORDER:
            raise RuntimeError(f"the master's order is {evaluation_order(system)}, bare_loop assumes {BARE_ORDER}")
        master, bare, raw, start = [], [], [], []
        for _ in range(repeats):
            result, final = {}, {}
            master.append(_timed(lambda: result.update(run=simulate(system, scenario.duration, scenario.step))))
            bare.append(_timed(lambda: final.update(rig=bare_loop(system, steps, scenario.step))))
            raw.append(_timed(lambda: final.update(raw=bare_loop(system, steps, scenario.step, raw=True))))
            start.append(_timed(lambda: [(b.start(0.0), b.stop()) for b in (system.blocks["rig"], system.blocks["controller"])]))
        master_final = [float(result["run"][f"rig.{p}"][-1]) for p in system.blocks["rig"].outputs]
    finally:
        ssp.cleanup()
    return {"label": scenario.label, "steps": steps, "master_s": min(master), "bare_s": min(bare),
            "raw_s": min(raw), "start_s": min(start), "master_final": master_final,
            "bare_final": final["rig"], "raw_final": final["raw"]}


def _ours_on_ssp(path: Path, duration: float, step: float):
    """Our master on an ``.ssp`` as it stands: its components, parameters and connections."""
    from ip3d.cosim.blocks import FmuBlock
    from ip3d.cosim.master import Connection, System, simulate
    from ip3d.cosim.ssp import read_ssp

    ssp = read_ssp(path)
    try:
        blocks = {name: FmuBlock(name, ssp.fmu_path(name), component.parameters)
                  for name, component in ssp.components.items()}
        return simulate(System(blocks, [Connection(*c) for c in ssp.connections]), duration, step)
    finally:
        ssp.cleanup()


def _parameter_set(path: Path):
    """The ``.ssd``'s inline parameters as an FMPy parameter set (``simulate_ssp`` ignores them)."""
    from fmpy.ssp.ssd import Parameter, ParameterSet

    from ip3d.cosim.ssp import read_ssp

    ssp = read_ssp(path)
    ssp.cleanup()
    return ParameterSet(name="ssd", parameters=[
        Parameter(name=f"{name}.{p}", type="Real", value=v)
        for name, component in ssp.components.items() for p, v in component.parameters.items()])


def time_against_fmpy(systems_dir: Path, repeats: int) -> dict:
    """Our master and ``fmpy.ssp.simulate_ssp`` on ``<SSP_SYSTEM>.ssp``, end to end.

    Both read the ``.ssp``, extract and instantiate the FMUs with the ``.ssd``'s parameters,
    run the LQR scenario's duration at its step and clean up. ``simulate_ssp`` steps every
    component and then exchanges all values (Jacobi), one FMI call per connector.

    Returns
    -------
    dict
        ``path``, ``duration``, ``step``, ``ours_s``, ``fmpy_s`` (best seconds),
        ``ours_steps``, ``fmpy_steps``.
    """
    from fmpy.ssp.simulation import simulate_ssp

    scenario = _scenario("lqr", systems_dir)
    path = Path(systems_dir) / f"{SSP_SYSTEM}.ssp"
    parameters = _parameter_set(path)
    ours, theirs, out = [], [], {}
    for _ in range(repeats):
        ours.append(_timed(lambda: out.update(ours=_ours_on_ssp(path, scenario.duration, scenario.step))))
        theirs.append(_timed(lambda: out.update(fmpy=simulate_ssp(str(path), stop_time=scenario.duration,
                                                                  step_size=scenario.step, parameter_set=parameters))))
    return {"path": path, "duration": scenario.duration, "step": scenario.step, "ours_s": min(ours),
            "fmpy_s": min(theirs), "ours_steps": len(out["ours"].time) - 1, "fmpy_steps": len(out["fmpy"])}


def format_part(results: dict, repeats: int) -> list[str]:
    """The lines of part 5 of the table (``results``: ``scenarios``, ``overhead``, ``fmpy``)."""
    lines = [f"5. Co-simulation: ip3d.cosim.master with FMU blocks through FMPy (best of {repeats}, garbage collection off)",
             "  a. Default scenarios through ip3d.cosim.scenario (build_system, then simulate)",
             f"  {'scenario':<8} {'system':<10} {'blocks':>6} {'sim [s]':>8} {'steps':>6} {'build [ms]':>11} "
             f"{'run [s]':>8} {'us/step':>8} {'real-time':>10}"]
    for row in results["scenarios"]:
        lines.append(f"  {row['label']:<8} {row['system']:<10} {row['blocks']:>6} {row['duration']:8g} {row['steps']:>6} "
                     f"{row['build_s'] * 1e3:11.1f} {row['simulate_s']:8.3f} {row['simulate_s'] / row['steps'] * 1e6:8.1f} "
                     f"{row['duration'] / row['simulate_s']:9.1f}x")
    o = results["overhead"]
    master, bare, raw = (o[key] / o["steps"] * 1e6 for key in ("master_s", "bare_s", "raw_s"))
    lines += ["  (run: simulate, including FMU extraction and instantiation; real-time: simulated s per wall s)",
              "",
              f"  b. The master's own cost per macro step: {o['label']} with sensor.kind = \"direct\" "
              f"(rig, setpoints, controller), {o['steps']} steps",
              "     all: rig getReal(11), controller setReal(x_ref, y_ref) + getReal(10); controller setReal(4),",
              "     rig setReal(Vx, Vy);",
              "     rig and controller doStep",
              f"  {'':<48} {'us/step':>8}",
              f"  {'master: simulate(system, ...)':<48} {master:8.2f}",
              f"  {'bare FMI calls, buffers built once (the floor)':<48} {raw:8.2f}",
              f"  {'overhead of the master over the floor':<48} {master - raw:8.2f}",
              f"  {'ratio master/floor':<48} {master / raw:7.2f}x",
              f"  {'bare loop of FMPy getReal/setReal/doStep':<48} {bare:8.2f}",
              f"  (both include FMU start + stop, {o['start_s'] * 1e3:.1f} ms = "
              f"{o['start_s'] / o['steps'] * 1e6:.2f} us/step)",
              ""]
    f = results["fmpy"]
    lines += [f"  c. {f['path'].name}, {f['duration']:g} s at {f['step'] * 1e3:g} ms, the .ssd's parameters, "
              "end to end (read, extract, instantiate, run, clean up)",
              f"  {'master':<48} {'steps':>6} {'wall [s]':>9} {'real-time':>10}",
              f"  {'ours: read_ssp + FmuBlock + simulate':<48} {f['ours_steps']:>6} {f['ours_s']:9.3f} "
              f"{f['duration'] / f['ours_s']:9.1f}x",
              f"  {'FMPy: fmpy.ssp.simulate_ssp':<48} {f['fmpy_steps']:>6} {f['fmpy_s']:9.3f} "
              f"{f['duration'] / f['fmpy_s']:9.1f}x",
              f"  {'ratio FMPy/ours':<48} {'':>6} {f['fmpy_s'] / f['ours_s']:8.2f}x"]
    return lines
