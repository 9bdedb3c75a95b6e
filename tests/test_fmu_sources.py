"""An FMU's ``sources/`` builds it elsewhere: FMPy's own build (CMake, the files that
``buildDescription.xml`` names, FMPy's FMI headers) makes a binary that runs as the
shipped one does, in both integrators and through the model's state events."""
from __future__ import annotations

import shutil
import xml.etree.ElementTree as ET
import zipfile

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.build import build_platform_binary

NAME = "RigWithEndStops"  # state events: the shell's integrators and its event location


def test_sources_are_complete_and_rebuild_the_fmu(fmu_paths, tmp_path):
    if shutil.which("cmake") is None:
        pytest.skip("cmake is not installed (FMPy's build_platform_binary runs CMake)")
    fmu = fmu_paths[NAME]
    unzipped = tmp_path / "fmu"
    with zipfile.ZipFile(fmu) as archive:
        archive.extractall(unzipped)
    description = read_model_description(str(unzipped))
    (source_set,) = description.buildConfigurations[0].sourceFileSets
    c_files = sorted(p.name for p in (unzipped / "sources").glob("*.c"))
    # the build description and the model description name every C file of sources/, no other
    assert sorted(source_set.sourceFiles) == c_files
    root = ET.parse(unzipped / "modelDescription.xml").getroot()
    for interface in ("ModelExchange", "CoSimulation"):
        listed = [f.get("name") for f in root.find(interface).find("SourceFiles").findall("File")]
        assert sorted(listed) == c_files, interface
    assert "integrators.c" in c_files
    binary = unzipped / "binaries" / "linux64" / f"{NAME}.so"
    binary.unlink()
    (tmp_path / "cmake").mkdir()
    build_platform_binary(unzipped, tmp_path / "cmake")
    assert binary.is_file()

    start = {"psi_0": 0.05, "theta_0": -0.03}
    inputs = np.array([(0.0, 20.0, -15.0), (2.0, 20.0, -15.0)], dtype=[("time", float), ("Vx", float), ("Vy", float)])
    for solver in ({}, {"solver.fixed_step": 1e-3}):  # Dormand-Prince, RK4
        kwargs = dict(fmi_type="CoSimulation", stop_time=2.0, output_interval=0.01, input=inputs,
                      start_values={**start, **solver})
        shipped = simulate_fmu(str(fmu), **kwargs)
        rebuilt = simulate_fmu(str(unzipped), **kwargs)
        assert shipped["limit_x_pos"].any() and shipped["limit_y_neg"].any()  # the cart reaches the x and the y switch
        for field in shipped.dtype.names:
            # the same C under other flags (CMake's Release): equal on x86-64; the margin
            # leaves room for a compiler that contracts a*b+c into one rounding (FMA)
            expected, got = shipped[field].astype(float), rebuilt[field].astype(float)
            assert np.abs(got - expected).max() <= 1e-9 * max(np.abs(expected).max(), 1.0), (solver, field)
