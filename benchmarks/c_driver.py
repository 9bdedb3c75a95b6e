"""The C driver ``c/dostep_bench.c``: compiled at run time, called as a subprocess."""
from __future__ import annotations

import subprocess
from dataclasses import dataclass, field
from pathlib import Path

from ip3d.fmus.build import c_compiler as compiler, fmi_include

from .fmu_calls import Unpacked, value_references

__all__ = ["SOURCE", "DriverRun", "compiler", "compiler_version", "fmi_include", "compile_driver",
           "run_do_steps", "run_derivatives"]

SOURCE = Path(__file__).parent / "c" / "dostep_bench.c"


@dataclass
class DriverRun:
    """What one run of the driver printed."""

    ns_per_call: list[float]
    values: dict[int, float] = field(default_factory=dict)
    derivatives: list[float] = field(default_factory=list)




def compiler_version() -> str:
    """First line of ``cc --version``, or ``"?"``."""
    try:
        out = subprocess.run([compiler(), "--version"], capture_output=True, text=True).stdout
    except OSError:
        return "?"
    return out.splitlines()[0] if out else "?"


def compile_driver(out_dir: Path) -> Path:
    """Compile the driver with ``cc -O2`` into ``out_dir``.

    Parameters
    ----------
    out_dir : Path
        Directory of the executable (created if missing).

    Returns
    -------
    Path
        The executable.

    Raises
    ------
    RuntimeError
        If the compiler is missing or fails (with its command line and messages).
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    exe = out_dir / "dostep_bench"
    command = [compiler(), "-O2", "-std=c99", "-Wall", "-I", str(fmi_include()),
               str(SOURCE), "-o", str(exe), "-ldl"]
    try:
        completed = subprocess.run(command, capture_output=True, text=True)
    except FileNotFoundError:
        raise RuntimeError(f"no C compiler: {compiler()!r} not found (install gcc, or set CC)") from None
    if completed.returncode != 0:
        raise RuntimeError(f"compiling the C driver failed:\n{' '.join(command)}\n{completed.stderr}")
    return exe


def _run(exe: Path, args: list[str]) -> DriverRun:
    """Run the driver and parse its output lines."""
    completed = subprocess.run([str(exe), *args], capture_output=True, text=True)
    if completed.returncode != 0:
        raise RuntimeError(f"C driver failed ({' '.join([str(exe), *args])}):\n{completed.stderr}")
    run = DriverRun(ns_per_call=[])
    for line in completed.stdout.splitlines():
        key, *words = line.split()
        if key == "ns_per_call":
            run.ns_per_call = [float(w) for w in words]
        elif key == "value":
            run.values[int(words[0])] = float(words[1])
        elif key == "derivatives":
            run.derivatives = [float(w) for w in words]
    return run


def _sets(fmu: Unpacked, start_values: dict[str, float]) -> list[str]:
    """``VR=VALUE`` arguments; ``repr`` round-trips, so C sets the very same doubles."""
    refs, values = value_references(fmu, start_values)
    return [f"{vr}={value!r}" for vr, value in zip(refs, values)]


def run_do_steps(exe: Path, fmu: Unpacked, n_steps: int, step: float, repeats: int,
                 start_values: dict[str, float], read: list[str]) -> DriverRun:
    """Time ``n_steps`` DoSteps of ``step`` from C.

    Parameters
    ----------
    exe : Path
        The compiled driver.
    fmu : Unpacked
    n_steps, step, repeats, start_values, read
        As for ``fmu_calls.time_do_steps``.

    Returns
    -------
    DriverRun
        ``ns_per_call`` per repeat; ``values`` of ``read`` by value reference.
    """
    args = [str(fmu.library), fmu.guid, "cs", str(n_steps), repr(step), str(repeats),
            *_sets(fmu, start_values), *[f"@{fmu.vr[name]}" for name in read]]
    return _run(exe, args)


def run_derivatives(exe: Path, fmu: Unpacked, n_evals: int, repeats: int,
                    start_values: dict[str, float]) -> DriverRun:
    """Time ``n_evals`` SetContinuousStates + GetDerivatives pairs from C.

    Returns
    -------
    DriverRun
        ``ns_per_call`` per repeat; ``derivatives`` of the last evaluation.
    """
    args = [str(fmu.library), fmu.guid, "me", str(n_evals), str(repeats), str(fmu.n_states),
            *_sets(fmu, start_values)]
    return _run(exe, args)
