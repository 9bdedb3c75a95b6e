"""The design stage: Rig FMU -> `ip3d design --write-modelica` (Controllers/Design.mo) -> controller FMUs."""
from __future__ import annotations

import ast
import subprocess
import sys

import pytest

from ip3d.cosim.design.modelica_design import DESIGN_FILE, WRITE_COMMAND, write_design
from ip3d.fmus.build import CATALOG, BuildError, build_fmus, load_catalog
from tests.conftest import ROOT, edit

QUIET = {"echo": lambda *_: None}


def test_fmus_does_not_import_cosim_nor_import_from_strings():
    for path in sorted((ROOT / "fmus").glob("*.py")):
        tree = ast.parse(path.read_text(), str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                names = [node.module or ""]
            else:
                continue
            assert not any(n == "cosim" or n.startswith("cosim.") for n in names), f"{path}:{node.lineno} imports cosim"
            assert "importlib" not in names, f"{path}:{node.lineno} imports importlib"
    assert "cosim." not in CATALOG.read_text()


def test_the_catalog_declares_the_design_file_of_every_controller():
    specs = load_catalog()
    needing = {name for name, spec in specs.items() if spec.requires}
    assert {"LQRController", "MRACController", "ClosedLoopLQR", "ClosedLoopMRACSampled"} <= needing
    assert "Rig" not in needing
    assert all(spec.requires == {DESIGN_FILE.as_posix(): WRITE_COMMAND} for name, spec in specs.items() if name in needing)


def test_make_fmus_runs_the_design_between_the_rig_and_the_controllers():
    dry = subprocess.run(["make", "-n", "-W", ".venv/.installed", "fmus"], cwd=ROOT, capture_output=True, text=True)
    assert dry.returncode == 0, dry.stderr
    steps = [line.split("/")[-1] for line in dry.stdout.splitlines() if "ip3d " in line]
    assert steps == ["ip3d build Rig", "ip3d design --write-modelica", "ip3d build"]


def test_a_controller_build_refuses_a_design_older_than_the_rig(package_copy, tmp_path):
    out = tmp_path / "fmus"
    edit(package_copy / "Plant" / "Rig.mo", 'b_x = Plant.cart_gain_x "Voltage gain of the x axis',
         'b_x = 0.5 "Voltage gain of the x axis')
    with pytest.raises(BuildError) as refused:
        build_fmus(["LQRController"], package_dir=package_copy, out_dir=out, **QUIET)
    message = str(refused.value)
    assert "older than the model InvertedPendulum3D.Plant.Rig" in message
    assert f"run `{WRITE_COMMAND}` first" in message and "Controllers/Design.mo" in message
    assert not (out / "LQRController.fmu").exists()
    # the design stage makes it current, and the build then goes through
    assert write_design(package_copy, out, **QUIET)
    (result,) = build_fmus(["LQRController"], package_dir=package_copy, out_dir=out, **QUIET)
    assert result.path.is_file()


def test_a_missing_or_unstamped_design_is_refused(package_copy, tmp_path):
    design_file = package_copy / DESIGN_FILE
    text = design_file.read_text()
    design_file.unlink()
    with pytest.raises(BuildError, match=f"which is missing: run `{WRITE_COMMAND}` first"):
        build_fmus(["MRACController"], package_dir=package_copy, out_dir=tmp_path, **QUIET)
    design_file.write_text("\n".join(line for line in text.splitlines() if not line.startswith("// generated-from")))
    with pytest.raises(BuildError, match="does not say what it was generated from"):
        build_fmus(["MRACController"], package_dir=package_copy, out_dir=tmp_path, **QUIET)


def test_changed_weights_make_the_design_stale(package_copy, tmp_path):
    weights = tmp_path / "weights.toml"
    weights.write_text("[mrac]\nwn = 20.0\n")
    write_design(package_copy, tmp_path, config=weights, **QUIET)
    assert f"file {weights.resolve().as_posix()} " in (package_copy / DESIGN_FILE).read_text()
    weights.write_text("[mrac]\nwn = 15.0\n")
    with pytest.raises(BuildError, match=f"older than {weights.resolve()} \\(it changed since\\)"):
        build_fmus(["LQRController"], package_dir=package_copy, out_dir=tmp_path, **QUIET)


def test_cli_design_stage_reports_up_to_date_and_refuses_a_bad_config(tmp_path):
    ok = subprocess.run([sys.executable, "-m", "ip3d.cli", "design", "--write-modelica"], cwd=ROOT,
                        capture_output=True, text=True, timeout=300)
    assert ok.returncode == 0, ok.stderr
    assert "Design.mo: up to date" in ok.stderr and ok.stdout == ""
    bad = tmp_path / "bad.toml"
    bad.write_text("[lqr]\nS = 1\n")
    refused = subprocess.run([sys.executable, "-m", "ip3d.cli", "design", "--write-modelica", "--config", str(bad)],
                             cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert refused.returncode == 2 and "error:" in refused.stderr and "unknown key lqr.S" in refused.stderr
    assert "Traceback" not in refused.stderr


# ---- one drive limit: Plant.drive_limit, read from the FMUs by everything that runs them ----

def _v_max_default(fmu) -> float:
    from fmpy import read_model_description

    return float(next(v.start for v in read_model_description(str(fmu)).modelVariables if v.name == "V_max"))


def test_every_v_max_of_the_package_defaults_to_the_one_drive_limit():
    import re

    package = ROOT / "modelica" / "InvertedPendulum3D"
    declarations = [(path.relative_to(package).as_posix(), line.strip()) for path in sorted(package.rglob("*.mo"))
                    for line in path.read_text().splitlines() if re.search(r"parameter\s+\S+\s+V_max\b", line)]
    assert len(declarations) >= 10
    assert all("= Plant.drive_limit" in line for _, line in declarations), declarations
    assert re.search(r"constant Units\.Voltage drive_limit = 24\b", (package / "Plant" / "package.mo").read_text())
    for scenario in sorted((ROOT / "cosim" / "scenarios").glob("*.toml")):
        assert not re.search(r"^\s*V_max\s*=", scenario.read_text(), re.M), f"{scenario} overrides V_max"


def test_the_fmus_the_bridge_and_the_virtual_rig_share_the_drive_limit(fmu_paths):
    from ip3d.hardware_io.bridge import BridgeConfig
    from ip3d.hardware_io.virtual_rig import RigConfig, VirtualRig

    limits = {name: _v_max_default(fmu_paths[name]) for name in ("Rig", "Cart", "LQRController", "MRACController")}
    assert set(limits.values()) == {24.0}, limits
    for override, expected in ((None, 24.0), (12.0, 12.0)):
        rig = VirtualRig(RigConfig(plant=fmu_paths["Cart"], max_voltage=override, udp_port=0, camera_port=0,
                                   serial=False, camera=False))
        try:
            assert rig.max_voltage == expected and rig.limits.max_voltage == expected
            assert rig.plant.parameters["V_max"] == expected  # what the plant clamps at
        finally:
            rig.close()
    open_loop = BridgeConfig(fmu=None, rig="udp://127.0.0.1:9", camera=None, voltage_steps=[(0.0, 30.0, 0.0)])
    from ip3d.hardware_io.options import OptionError

    with pytest.raises(OptionError, match="beyond --v-max 24 V"):  # the Rig FMU's limit, before connecting
        open_loop.check()
    explicit = BridgeConfig(fmu=None, rig="udp://127.0.0.1:9", camera=None, v_max=36.0,
                            voltage_steps=[(0.0, 30.0, 0.0)])
    explicit.check()
    assert explicit.v_max == 36.0
