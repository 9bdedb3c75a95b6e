"""The design stage: Rig FMU -> `ip3d design --write-modelica` (Controllers/Design.mo) -> controller FMUs."""
from __future__ import annotations

import ast
import subprocess
import sys

import pytest

from ip3d.cosim.design.modelica_design import DESIGN_FILE, WRITE_COMMAND, write_design
from ip3d.fmus.build import CATALOG, BuildError, build_fmus, load_catalog
from tests.conftest import ROOT, copy_environment, copy_of_the_checkout, edit, git_status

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


def test_cli_design_stage_reports_up_to_date_and_refuses_a_bad_config(tmp_path, fmu_paths):
    copy = copy_of_the_checkout(tmp_path / "repo")  # the command writes Design.mo when it changed: not here
    env = copy_environment(copy)
    ok = subprocess.run([sys.executable, "-m", "ip3d.cli", "design", "--write-modelica"], cwd=copy, env=env,
                        capture_output=True, text=True, timeout=300)
    assert ok.returncode == 0, ok.stderr
    assert f"{copy / 'modelica' / 'InvertedPendulum3D' / DESIGN_FILE}: up to date" in ok.stderr and ok.stdout == ""
    assert git_status(copy) == ""
    bad = tmp_path / "bad.toml"
    bad.write_text("[lqr]\nS = 1\n")
    refused = subprocess.run([sys.executable, "-m", "ip3d.cli", "design", "--write-modelica", "--config", str(bad)],
                             cwd=copy, env=env, capture_output=True, text=True, timeout=300)
    assert refused.returncode == 2 and "error:" in refused.stderr and "unknown key lqr.S" in refused.stderr
    assert "Traceback" not in refused.stderr


# ---- the written design is the same on every machine (docs/fmus.md, "The design stage") ----

def _noisy_linearization(monkeypatch, relative: float, seed: int):
    """The Rig's linearization with every entry moved by ``relative`` noise (its zeros stay zero, as
    the Jacobian's structural zeros are exact on every machine)."""
    import numpy as np

    import ip3d.cosim.design.linearize

    exact = ip3d.cosim.design.linearize.linearize_fmu
    rng = np.random.default_rng(seed)

    def noisy(path, *args, **kwargs):
        A, B = exact(path, *args, **kwargs)
        return (A * (1 + relative * rng.standard_normal(A.shape)), B * (1 + relative * rng.standard_normal(B.shape)))

    monkeypatch.setattr(ip3d.cosim.design.linearize, "linearize_fmu", noisy)


@pytest.mark.parametrize("seed", range(4))
def test_noise_in_the_linearization_leaves_the_written_design_byte_identical(package_copy, fmu_paths, monkeypatch, seed):
    from ip3d.fmus.build import FMU_DIR

    design_file = package_copy / DESIGN_FILE
    committed = design_file.read_bytes()
    assert not write_design(package_copy, FMU_DIR, **QUIET)  # the committed file is current
    # 1e-13 of every entry of A and B: far above the Jacobian's own noise between machines (an ulp, 1e-16) and
    # as large as what two BLAS kernels change in the design (5e-14 to 1e-13); the transforms amplify it a
    # hundredfold (Tinv_y moves by 1.4e-11 of itself, an eighth of its written step)
    _noisy_linearization(monkeypatch, 1e-13, seed)
    assert not write_design(package_copy, FMU_DIR, **QUIET)
    assert design_file.read_bytes() == committed


def test_the_written_design_has_exact_zeros_where_the_planes_decouple(package_copy, fmu_paths, monkeypatch):
    from ip3d.cosim.design.modelica_design import read_design_numbers

    numbers = read_design_numbers((package_copy / DESIGN_FILE).read_text())
    K, L, T = numbers["K"], numbers["L"], numbers["Tinv_x"]
    assert not K[0, 4:].any() and not K[1, :4].any()  # no Vx from the yz plane, no Vy from the xz plane
    assert not L[4:, :2].any() and not L[:4, 2:].any()
    assert (T[1::2, 0::2] == 0).all() and (T[0::2, 1::2] == 0).all()  # positions and velocities apart
    assert (numbers["Tinv_y"] != 0).sum() == (T != 0).sum() == 6


def test_a_design_change_beyond_the_written_step_rewrites_it(package_copy, fmu_paths, monkeypatch):
    from ip3d.fmus.build import FMU_DIR

    _noisy_linearization(monkeypatch, 1e-7, 0)  # a change of the model, not noise: the file must follow it
    assert write_design(package_copy, FMU_DIR, **QUIET)


def test_the_written_design_is_the_same_under_two_blas_kernels(fmu_paths, tmp_path):
    """The design from the Rig FMU under two OpenBLAS kernels: other rounding, the same file."""
    import json

    script = ("import json, sys; from pathlib import Path; from ip3d.cosim.design.controllers import design_from_fmu; "
              "from ip3d.cosim.design.modelica_design import design_package_text, same_design; "
              "d = design_from_fmu(sys.argv[1]); print(json.dumps({'K11': float(d.K[0, 0]), "
              "'p14': float(d.mrac['x'].P[0, 3]), 'text': design_package_text(d), "
              "'committed': same_design(Path(sys.argv[2]).read_text(), d)}))")
    runs = {}
    for kernel in ("Prescott", "Haswell"):
        env = {**copy_environment(ROOT), "OPENBLAS_CORETYPE": kernel}
        done = subprocess.run([sys.executable, "-c", script, str(fmu_paths["Rig"]),
                               str(ROOT / "modelica" / "InvertedPendulum3D" / DESIGN_FILE)],
                              env=env, cwd=tmp_path, capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, done.stderr
        runs[kernel] = json.loads(done.stdout)
    assert runs["Prescott"]["text"] == runs["Haswell"]["text"]
    assert runs["Prescott"]["committed"] and runs["Haswell"]["committed"]  # the committed file is this design
    # what the kernels changed (for the record; it depends on the machine's CPU: 5e-14 in K, 1.5e-9 in p14 here)
    print({kernel: (run["K11"], run["p14"]) for kernel, run in runs.items()})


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
