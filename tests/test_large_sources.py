"""Generated C above build.LARGE_SOURCE is compiled with -O0 (cc -O2 took over 8 min on
MSL's DifferenceAmplifier, 2.9 MB): the FMU runs as the -O2 one does, bit for bit (the
same IEEE arithmetic on x86-64: ISO C, no contraction into FMA)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
from fmpy import simulate_fmu

from ip3d.fmus import build

FEATURES = Path(__file__).parent / "modelica" / "Features"


def test_large_generated_sources_compile_without_optimization_and_run_alike(tmp_path, monkeypatch):
    commands = []
    original = build._run_compiler

    def recording(command, temporary):
        commands.append(command)
        return original(command, temporary)

    monkeypatch.setattr(build, "_run_compiler", recording)
    optimized = build.build_class("Features.StiffDecay", FEATURES, tmp_path / "O2").path
    assert not any("-O0" in command for command in commands)
    monkeypatch.setattr(build, "LARGE_SOURCE", 0)  # every generated file counts as large
    commands.clear()
    unoptimized = build.build_class("Features.StiffDecay", FEATURES, tmp_path / "O0", force=True).path
    compiled = {Path(c[c.index("-o") - 1]).name for c in commands if "-O0" in c}
    assert compiled == {"model.c", "model_equations.c"}, commands
    for fmi_type in ("CoSimulation", "ModelExchange"):
        a = simulate_fmu(str(optimized), fmi_type=fmi_type, output_interval=0.01, output=["x", "y", "t_cross"])
        b = simulate_fmu(str(unoptimized), fmi_type=fmi_type, output_interval=0.01, output=["x", "y", "t_cross"])
        for name in ("time", "x", "y", "t_cross"):
            np.testing.assert_array_equal(a[name], b[name], err_msg=f"{fmi_type} {name}")
