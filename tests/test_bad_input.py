"""Broken Modelica, broken catalogs and unsupported structures give clear errors."""
from __future__ import annotations

import subprocess
import sys

import pytest

from ip3d.fmus.build import BuildError, build_fmu, load_catalog
from ip3d.fmus.frontend import ModelicaError, flatten
from tests.conftest import ROOT, edit

RIG = "InvertedPendulum3D.Plant.Rig"


def line_of(path, text):
    for number, line in enumerate(path.read_text().splitlines(), 1):
        if text in line:
            return number
    raise AssertionError(f"{text!r} not in {path}")


def test_syntax_error_names_file_and_line(package_copy):
    path = package_copy / "Plant" / "Pendulum3D.mo"
    edit(path, "der(theta) = theta_dot;", "der(theta) = theta_dot")
    with pytest.raises(ModelicaError) as caught:
        flatten(package_copy, RIG)
    error = caught.value
    assert "syntax error" in error.message
    # first the line missing its ';', then where the compiler tripped (the next statement)
    assert [loc.file for loc in error.locations] == [path, path]
    assert error.locations[0].line == line_of(path, "der(theta) = theta_dot")
    assert error.locations[1].line == line_of(path, "cos(theta)*cos(psi)*x_ddot")
    assert f"line {line_of(path, 'der(theta) = theta_dot')} does not end with ';'" in error.message


def test_unbalanced_model_names_file_and_line(package_copy):
    path = package_copy / "Plant" / "Cart.mo"
    edit(path, "  der(y) = y_dot;\n", "")
    with pytest.raises(ModelicaError) as caught:
        flatten(package_copy, "InvertedPendulum3D.Plant.Cart")
    error = caught.value
    assert "unbalanced" in error.message and "equations" in error.message
    assert error.locations[0].file == path
    assert error.locations[0].line == line_of(path, "model Cart")


def test_unknown_class_names_file_and_line(package_copy):
    path = package_copy / "Plant" / "Rig.mo"
    edit(path, "  Cart cart(", "  Kart cart(")
    with pytest.raises(ModelicaError) as caught:
        flatten(package_copy, RIG)
    error = caught.value
    assert "unknown class 'Kart'" in error.message
    assert [(loc.file, loc.line) for loc in error.locations] == [(path, line_of(path, "Kart cart("))]


def test_unknown_name_names_file_and_line(package_copy):
    path = package_copy / "Plant" / "Cart.mo"
    edit(path, "der(x) = x_dot;", "der(x) = x_velocity;")
    with pytest.raises(ModelicaError) as caught:
        flatten(package_copy, "InvertedPendulum3D.Plant.Cart")
    assert "unknown name 'x_velocity'" in caught.value.message
    assert (caught.value.locations[0].file, caught.value.locations[0].line) == (path, line_of(path, "x_velocity"))


def test_ip3d_build_exits_nonzero_with_the_location(package_copy, tmp_path):
    path = package_copy / "Plant" / "Rig.mo"
    edit(path, "  Cart cart(", "  Kart cart(")
    completed = subprocess.run([sys.executable, "-m", "ip3d.cli", "build", "Rig", "--package", str(package_copy),
                                "--out", str(tmp_path / "out")], capture_output=True, text=True, cwd=ROOT)
    assert completed.returncode != 0
    assert f"{path}:{line_of(path, 'Kart cart(')}" in completed.stderr
    assert not (tmp_path / "out" / "Rig.fmu").exists()


def test_nonlinear_algebraic_loop_in_a_plant_is_solved(package_copy, tmp_path):
    """Issue 10: a nonlinear loop is solved by Newton in the FMU (it used to be refused)."""
    import math

    from fmpy import simulate_fmu

    edit(package_copy / "Plant" / "Cart.mo", "Vx_applied = min(max(Vx, -V_max), V_max);",
         "Vx_applied + 0.1*sin(Vx_applied) = min(max(Vx, -V_max), V_max);")
    fmu = build_fmu(load_catalog()["Cart"], package_dir=package_copy, out_dir=tmp_path).path
    result = simulate_fmu(str(fmu), stop_time=0.1, output_interval=0.05, start_values={"Vx": 3.0},
                          output=["Vx_applied", "x_dot"])
    value = result["Vx_applied"][-1]
    assert value + 0.1 * math.sin(value) == pytest.approx(3.0, abs=1e-10)
    assert result["x_dot"][-1] > 0  # the cart accelerates by b_x times the solved voltage


def test_unknown_fmu_name_and_bad_catalog(tmp_path):
    from ip3d.fmus.build import build_fmus

    with pytest.raises(BuildError, match="unknown FMU Nope"):
        build_fmus(["Nope"])
    catalog = tmp_path / "fmus.toml"
    catalog.write_text('[Rig]\nclas = "InvertedPendulum3D.Plant.Rig"\n')
    with pytest.raises(BuildError, match=r"\[Rig\] needs a 'class' key"):
        load_catalog(catalog)
    catalog.write_text('[Rig\n')
    with pytest.raises(BuildError, match="fmus.toml"):
        load_catalog(catalog)


@pytest.mark.parametrize("entry, message", [
    ('libraries = "Modelica"', r"\[X\] libraries must be a list of library names"),
    ('libraries = [""]', r"\[X\] libraries must be a list of library names"),
    ('on_demand = "yes"', r"\[X\] on_demand must be true or false"),
])
def test_bad_catalog_libraries_and_on_demand(tmp_path, entry, message):
    catalog = tmp_path / "fmus.toml"
    catalog.write_text(f'[X]\nclass = "InvertedPendulum3D.Plant.Rig"\n{entry}\n')
    with pytest.raises(BuildError, match=message):
        load_catalog(catalog)


def test_an_on_demand_rig_without_its_library_says_which_and_where_to_point(capsys, monkeypatch):
    """RigWithDCDrives needs MSL: without --library or MODELICAPATH the build stops before the
    front end, naming the library and both ways to give it; ``make fmus`` leaves it out."""
    from ip3d.cli import main
    from ip3d.fmus.build import build_fmus

    monkeypatch.delenv("MODELICAPATH", raising=False)
    assert main(["build", "RigWithDCDrives"]) == 1
    err = capsys.readouterr().err
    assert ("error: RigWithDCDrives (InvertedPendulum3D.Plant.RigWithDCDrives) needs the Modelica library Modelica "
            "(its libraries in the catalog), which this build was not given: point --library at it, or the "
            "MODELICAPATH variable at the folder that holds it") in err, err
    assert "Traceback" not in err
    assert "RigWithDCDrives" not in {r.name for r in build_fmus(echo=lambda *_: None)}  # the default set


@pytest.mark.parametrize("value", ['"Nope"', "3", '"LQRController"'])
def test_a_scenario_rig_that_is_not_a_catalog_rig_is_refused_naming_the_field(tmp_path, value):
    from ip3d.cosim.scenario import ScenarioError, load_scenario

    path = tmp_path / "s.toml"
    path.write_text(f'system = "LQRLoop"\nrig = {value}\nduration = 1.0\n')
    with pytest.raises(ScenarioError, match=r"s\.toml: field 'rig' must name a rig of the FMU catalog \(Rig, "
                                            r"RigWithEndStops, RigWithDCDrives\), got "):
        load_scenario(path)
