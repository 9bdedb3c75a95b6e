"""``ip3d simulate``: run the default scenarios and write results and plots."""
from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def add_commands(commands) -> None:
    simulate = commands.add_parser("simulate", help="run the default simulations, write results/ and plots",
                                   description="Build the FMUs if needed, then simulate. For now: the "
                                               "open-loop fall of the rod from a small tilt.")
    simulate.add_argument("--out", type=Path, default=ROOT / "results", help="results directory")
    simulate.set_defaults(run=run_simulate)


def run_simulate(args) -> int:
    from fmus import build
    from fmus.frontend import ModelicaError

    print("Building FMUs:")
    try:
        results = {r.name: r for r in build.build_fmus(["Rig"])}
    except (ModelicaError, build.BuildError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    from . import open_loop

    print("Simulating:")
    open_loop.run(results["Rig"].path, args.out)
    return 0
