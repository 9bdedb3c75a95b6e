"""``ip3d simulate``: run the default scenarios and write results and plots."""
from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def add_commands(commands) -> None:
    simulate = commands.add_parser("simulate", help="run the default simulations, write results/ and plots",
                                   description="Build the FMUs if needed, then simulate the open-loop fall "
                                               "of the rod and the scenarios (default: LQR and MRAC from 3 deg "
                                               "and 5 cm, then a 5 cm setpoint step); results and plots go "
                                               "to results/.")
    simulate.add_argument("scenarios", nargs="*", type=Path, metavar="SCENARIO",
                          help="scenario TOML files (default: cosim/scenarios/*.toml)")
    simulate.add_argument("--out", type=Path, default=ROOT / "results", help="results directory")
    simulate.set_defaults(run=run_simulate)

    design = commands.add_parser("design", help="design LQR, observer and MRAC from the Rig model",
                                 description="Linearize the Rig FMU at the upright equilibrium and compute "
                                             "the LQR gain, the observer gain and the MRAC design per plane.")
    design.add_argument("--json", action="store_true", help="print the whole design as one JSON object")
    design.add_argument("--config", type=Path, default=None,
                        help="TOML file of design weights (see cosim/design_defaults.toml)")
    design.add_argument("--report", nargs="?", type=Path, const=ROOT / "docs" / "reproduction.md", default=None,
                        metavar="FILE", help="write the reproduction report (default docs/reproduction.md)")
    design.set_defaults(run=run_design)


def run_simulate(args) -> int:
    from fmus import build
    from fmus.frontend import ModelicaError

    from . import open_loop
    from .master import AlgebraicLoopError
    from .scenario import ScenarioError
    from .simulate import default_scenarios, run_all
    from .ssp import SspError, build_systems

    print("Building FMUs:")
    try:
        fmus = {r.name: r.path for r in build.build_fmus()}
        build_systems(build.FMU_DIR, build.FMU_DIR.parent / "systems")
    except (ModelicaError, build.BuildError, SspError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    print("Open loop:")
    open_loop.run(fmus["Rig"], args.out)
    print("Scenarios (co-simulation of the Rig and controller FMUs):")
    try:
        run_all(args.scenarios or default_scenarios(), args.out)
    except (ScenarioError, AlgebraicLoopError, RuntimeError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    return 0


def run_design(args) -> int:
    import json

    import numpy as np

    from fmus import build
    from fmus.frontend import ModelicaError

    from .design import DesignError, design_from_fmu, load_weights

    try:
        weights = load_weights(args.config)
        (rig,) = build.build_fmus(["Rig"], echo=lambda line: print(line, file=sys.stderr))
        result = design_from_fmu(rig.path, weights)
    except (ModelicaError, build.BuildError, DesignError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    if args.report:
        from .report import write_report

        print(f"wrote {write_report(result, args.report, rig.path)}", file=sys.stderr)
    if args.json:
        print(json.dumps(result.to_json(), indent=1))
        return 0
    np.set_printoptions(precision=4, suppress=True, linewidth=120)
    print("LQR gain K (rows Vx, Vy; columns psi, psi_dot, x, x_dot, theta, theta_dot, y, y_dot):")
    print(result.K)
    print("Observer gain L^T (rows psi, x, theta, y):")
    print(result.L.T)
    for name, poles in result.poles.items():
        print(f"{name} poles [1/s]:", np.sort_complex(poles))
    for plane, margins in result.margins.items():
        print(f"plane {plane}: phase margin {margins['phase_margin_deg']:.1f} deg, "
              f"gain reduction margin {margins['gain_margin']:.3f}")
    for plane, m in result.mrac.items():
        print(f"MRAC {plane}: K0 = {m.K0[0]}, matching gain K* = {m.K_match[0]}")
    return 0
