"""What importers show of an FMU: names, version, units, display units, build description."""
from __future__ import annotations

import xml.etree.ElementTree as ET
import zipfile

import pytest

import ip3d
from ip3d.fmus.build import PACKAGE_DIR, load_catalog
from ip3d.fmus.frontend import experiment_annotation


def _description(path) -> ET.Element:
    with zipfile.ZipFile(path) as fmu:
        return ET.fromstring(fmu.read("modelDescription.xml"))


@pytest.mark.parametrize("name", ["Rig", "LQRController", "MRACController", "ClosedLoopLQR"])
def test_model_name_version_and_tool(fmu_paths, name):
    root = _description(fmu_paths[name])
    assert root.get("modelName") == load_catalog()[name].model_class  # the class name, dots and underscores kept
    assert root.get("version") == ip3d.__version__
    assert root.get("generationTool").startswith(f"ip3d {ip3d.__version__} (rumoca ")


def test_angles_are_shown_in_degrees(fmu_paths):
    root = _description(fmu_paths["LQRController"])
    units = {u.get("name"): u for u in root.iter("Unit")}
    (deg,) = units["rad"].findall("DisplayUnit")
    assert deg.get("name") == "deg" and float(deg.get("factor")) == pytest.approx(57.29577951308232, rel=1e-15)
    variables = {v.get("name"): v.find("Real") for v in root.iter("ScalarVariable")}
    for name in ("psi_m", "theta_m", "psi_hat", "theta_hat", "psi_hat_0"):
        assert (variables[name].get("unit"), variables[name].get("displayUnit")) == ("rad", "deg"), name
    assert (variables["psi_dot_hat"].get("unit"), variables["psi_dot_hat"].get("displayUnit")) == ("rad/s", "deg/s")
    assert variables["x_m"].get("displayUnit") is None  # metres stay metres


def test_the_observer_start_is_a_set_of_parameters_with_units(fmu_paths):
    variables = {v.get("name"): v for v in _description(fmu_paths["MRACController"]).iter("ScalarVariable")}
    for name, unit in (("psi_hat_0", "rad"), ("psi_dot_hat_0", "rad/s"), ("x_hat_0", "m"), ("x_dot_hat_0", "m/s"),
                       ("theta_hat_0", "rad"), ("y_hat_0", "m")):
        assert variables[name].get("causality") == "parameter", name
        assert variables[name].find("Real").get("unit") == unit, name


def test_the_build_description_names_libm_as_a_library(fmu_paths):
    with zipfile.ZipFile(fmu_paths["Rig"]) as fmu:
        build = ET.fromstring(fmu.read("sources/buildDescription.xml"))
    (configuration,) = build.findall("BuildConfiguration")
    assert [lib.get("name") for lib in configuration.findall("Library")] == ["m"]


@pytest.mark.parametrize("name", ["ClosedLoopLQR", "ClosedLoopMRAC"])
def test_the_examples_have_an_experiment_annotation(name):
    experiment = experiment_annotation(PACKAGE_DIR, f"InvertedPendulum3D.Examples.{name}")
    assert experiment == {"start_time": 0.0, "stop_time": 5.0, "tolerance": 1e-6, "step_size": 0.001}
