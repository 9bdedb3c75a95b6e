"""Every shell command block of README.md and docs/*.md, run as written where it can run here.

A shell block is an indented code block whose first word is a command (``ip3d``, ``make``,
...). Each is listed in :data:`BLOCKS` by its file and first line: run, or skipped with the
reason it cannot run on this machine; a line of a block that cannot run (a placeholder for
the user's own file or device) is listed with its reason and left out, the rest runs. A
block that is not listed, or a listed one that is gone, fails the test: a new command in
the docs is run or given its reason.

Each block runs in bash (``set -e``, the ``.venv`` active) in a copy of the checkout
(:func:`tests.conftest.copy_of_the_checkout`, with the built FMUs), never in the checkout;
what it writes must go where git ignores it (``git status --porcelain`` of the copy stays
empty), which also checks that ``ip3d design --report`` leaves docs/reproduction.md as it is.
"""
from __future__ import annotations

import re

import pytest

from tests.conftest import ROOT, copy_environment, copy_of_the_checkout, git_status, run_script

DOCUMENTS = ["README.md", *sorted(p.relative_to(ROOT).as_posix() for p in (ROOT / "docs").glob("*.md"))]
COMMANDS = ("ip3d", "make", ".", "mkdir", "sudo", "python", "cc", "while", "git")  # a block starting with one of these is shell

# (file, first line of the block) -> ("run", {line prefix: why it is left out}) or ("skip", why)
BLOCKS = {
    ("README.md", "make simulate"):
        ("skip", "make simulate: tests/test_fresh_clone.py runs it in a copy of the checkout (and checks that it "
                 "stays clean); make test: the suite itself"),
    ("README.md", ". .venv/bin/activate"):
        ("skip", "tests/test_readme_rig_flow.py runs it, with free ports instead of 9100/9101 and its checks of "
                 "the calibration and the log"),
    ("README.md", 'sudo groupadd -f realtime && sudo usermod -aG realtime "$USER"'):
        ("skip", "changes the machine's groups and limits, takes effect at the next login"),
    ("README.md", "ip3d calibrate --camera SOURCE --overlay results/overlay.png"):
        ("run", {"ip3d calibrate --camera SOURCE": "SOURCE is the rig's camera"}),
    ("README.md", "ip3d simulate"):
        ("skip", "ip3d simulate: tests/test_fresh_clone.py runs it (make simulate); my_scenario.toml is the user's "
                 "own; make update-references: tests/test_fresh_clone.py runs it and checks that the references "
                 "stay as they are"),
    ("README.md", "ip3d design"):
        ("run", {"ip3d design --config my.toml": "the user's own weights file",
                 "ip3d design --fmu my_rig.fmu": "the user's own plant FMU (tests/test_design_any_plant.py runs "
                                                 "--fmu with a changed Rig)"}),
    ("README.md", "ip3d build --package tests/modelica/Features --class Features.BouncingBall --out build/features"):
        ("run", {}),
    ("README.md", "git clone --depth 1 --branch v4.0.0 https://github.com/modelica/ModelicaStandardLibrary ~/msl"):
        ("skip", "the clone needs the internet, MyPackage is the user's own: tests/test_msl.py builds a user's "
                 "package with MSL given by --library, tests/test_libraries.py with MODELICAPATH"),
    ("docs/bridge.md", "ip3d rig"):
        ("skip", "a virtual rig in the foreground until Ctrl-C and a bridge against it: the README's rig flow "
                 "runs these (tests/test_readme_rig_flow.py), the Identification block below the steps.csv"),
    ("docs/bridge.md", "ip3d bridge ... --view 8080"):
        ("skip", "'...' stands for the bridge's other options; tests/test_live_view_browser.py runs a bridge with "
                 "--view against a virtual rig and drives the page in Chromium"),
    ("docs/bridge.md", "mkdir -p results && rm -f results/rig.json"):
        ("run", {}),
    ("docs/fmus.md", "mkdir -p results/Rig && cd results/Rig && python -m zipfile -e ../../build/fmus/Rig.fmu ."):
        ("run", {}),
    ("docs/sweeps.md", "ip3d sweep cosim/sweeps/robustness.toml"):
        ("skip", "the robustness sweep is minutes on every core (tests/test_sweep.py runs small sweeps through the "
                 "same command); FILE, HOST and DIR are the user's; sweep-plot needs the first line's results"),
    ("docs/vision.md", "mkdir -p results"):
        ("run", {}),
}

# blocks that start a virtual rig: the fixed ports become free ones (other tests run rigs meanwhile)
WITH_PORTS = {("docs/bridge.md", "mkdir -p results && rm -f results/rig.json")}


def _first_line(line: str) -> str:
    return line.split("  #")[0].strip()


def code_blocks(document: str) -> list[tuple[int, list[str]]]:
    """The indented code blocks of a markdown file outside fences: (line number, lines unindented)."""
    lines = (ROOT / document).read_text(encoding="utf-8").splitlines()
    blocks, fenced, i = [], False, 0
    while i < len(lines):
        if lines[i].startswith("```"):
            fenced = not fenced
        elif not fenced and lines[i].startswith("    ") and (i == 0 or not lines[i - 1].strip()):
            start, block = i, []
            while i < len(lines) and (lines[i].startswith("    ") or not lines[i].strip()):
                block.append(lines[i][4:])
                i += 1
            while block and not block[-1].strip():
                block.pop()
            blocks.append((start + 1, block))
            continue
        i += 1
    return blocks


def shell_blocks() -> dict[tuple[str, str], tuple[int, list[str]]]:
    found = {}
    for document in DOCUMENTS:
        for number, block in code_blocks(document):
            first = _first_line(block[0])
            if first.split()[0] in COMMANDS:
                assert (document, first) not in found, f"{document}:{number}: two blocks start with {first!r}"
                found[(document, first)] = (number, block)
            else:  # a tree, a hex dump, a formula: no command may hide in it
                assert not any(line.startswith("ip3d ") for line in block), f"{document}:{number}: {block[0]!r}"
    return found


def test_every_shell_block_of_the_docs_is_run_or_has_its_reason():
    found = shell_blocks()
    missing = sorted(set(found) - set(BLOCKS))
    stale = sorted(set(BLOCKS) - set(found))
    assert not missing, f"shell blocks without an entry in BLOCKS (run it, or give the reason): {missing}"
    assert not stale, f"entries of BLOCKS whose block is gone: {stale}"
    for key, (verdict, detail) in BLOCKS.items():
        assert verdict in ("run", "skip") and detail is not None, key
        if verdict == "run":
            lines = found[key][1]
            for prefix in detail:
                assert any(line.startswith(prefix) for line in lines), f"{key}: no line starts with {prefix!r}"


def script_of(key, lines: list[str]) -> str:
    """The block as a bash script: continuation lines joined, the listed lines left out, ports freed."""
    _, leave_out = BLOCKS[key]
    joined = "\n".join(lines).replace("\\\n", " ").splitlines()
    kept = [line for line in joined if line.strip() and not any(line.startswith(p) for p in leave_out)]
    if key in WITH_PORTS:
        from tests.test_readme_rig_flow import adapted, free_udp_port

        return adapted([re.sub(r"\s+", " ", line).strip() for line in kept], free_udp_port(), free_udp_port())
    return "set -e\n" + "\n".join(kept) + "\n"


RUNNABLE = sorted(key for key, (verdict, _) in BLOCKS.items() if verdict == "run")


@pytest.mark.parametrize("key", RUNNABLE, ids=[f"{d}:{line[:40]}" for d, line in RUNNABLE])
def test_a_doc_block_runs_as_written_in_a_copy_and_leaves_it_clean(key, tmp_path, fmu_paths):
    number, lines = shell_blocks()[key]
    copy = copy_of_the_checkout(tmp_path / "repo")
    script = script_of(key, lines)
    done = run_script(script, copy, copy_environment(copy), timeout=900)
    said = f"{key[0]}:{number}\n{script}\n{done.stdout}{done.stderr}"
    assert done.returncode == 0, said
    assert "Traceback" not in said
    assert git_status(copy) == "", said  # outputs where git ignores them; committed files as they were
    if key[0] == "docs/fmus.md":  # the rebuilt binary is a complete FMU library
        import ctypes

        library = ctypes.CDLL(str(copy / "results" / "Rig" / "binaries" / "linux64" / "Rig.so"))
        for symbol in ("fmi2Instantiate", "fmi2DoStep", "fmi2GetDirectionalDerivative"):
            assert hasattr(library, symbol), symbol
