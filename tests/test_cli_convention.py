"""One convention for every ``ip3d`` subcommand (ip3d/cli.py).

Exit 0 on success, 1 for a failed run, 2 for input refused before any work, with an
``error: ...`` line on stderr and never a traceback; ``--version``; help on every option;
results on stdout, messages on stderr; no progress bar into a redirected stderr.
"""
from __future__ import annotations

import argparse
import io
import json
import subprocess
import sys

import pytest

import ip3d
from ip3d.cli import make_parser, main
from tests.conftest import ROOT


def run(capsys, *argv) -> tuple[int, str, str]:
    """``ip3d ARGV`` in this process: (status, stdout, stderr)."""
    try:
        status = main(list(argv))
    except SystemExit as exit_:  # argparse's usage errors and --version
        status = exit_.code
    out, err = capsys.readouterr()
    return status, out, err


def subcommands() -> dict[str, argparse.ArgumentParser]:
    parser = make_parser()
    (action,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return dict(action.choices)


# Bad arguments for every subcommand: (argv, the message stderr must hold). All are refused
# with status 2 before any build, connection or file is written.
BAD_ARGUMENTS = [
    (["build", "NoSuch"], "error: unknown FMU NoSuch; "),
    (["build", "--class", "Nope.Model"], "error: --class Nope.Model: it must start with the package's name"),
    (["build", "--package", "{tmp}", "--class", "X.Y"], "error: --package {tmp}: no package.mo there"),
    (["simulate", "{tmp}/nosuch.toml"], "error: {tmp}/nosuch.toml: No such file or directory"),
    (["simulate", "--out", "/dev/null"], "error: --out /dev/null: exists and is not a folder"),
    (["sweep", "{tmp}/nosuch.toml"], "error: {tmp}/nosuch.toml: No such file or directory"),
    (["sweep", "{tmp}/nosuch.toml", "--workers", "0"], "error: --workers must be >= 1, got 0"),
    (["sweep-plot", "{tmp}/nosuch"], "error: {tmp}/nosuch: not a folder"),
    (["design", "--config", "{tmp}/nosuch.toml"], "error: {tmp}/nosuch.toml: No such file or directory"),
    (["design", "--report", "{tmp}/no/such/dir/report.md"], "error: --report {tmp}/no/such/dir/report.md: "),
    (["calibrate", "{tmp}/nosuch.png"], "error: {tmp}/nosuch.png: no such file"),
    (["calibrate", "--pitch", "abc", "x.png"], "argument --pitch: invalid float value: 'abc'"),
    (["calibrate", "--pitch", "-1", "x.png"], "error: --pitch: "),
    (["rig", "--udp-port", "99999"], "error: --udp-port must be 0..65535 (an integer), got 99999"),
    (["rig", "--camera-pause", "x"], "error: --camera-pause must be START,DURATION in seconds, got 'x'"),
    (["rig", "--fault", "bogus,1,1"], "error: --fault 'bogus,1,1': the fault is one of "),
    (["bridge", "--rig", "udp://127.0.0.1:1", "--voltage-steps", "bad"],
     "error: --voltage-steps item 'bad' is not TIME:VX:VY"),
    (["bridge"], "the following arguments are required: --rig"),
    (["rig-key", "{tmp}"], "error: {tmp} exists: not replaced"),
    (["plot-log", "{tmp}/nosuch.csv"], "error: {tmp}/nosuch.csv: no such file"),
    (["identify", "{tmp}/nosuch.csv"], "error: {tmp}/nosuch.csv: no such file"),
]


@pytest.mark.parametrize("argv, message", BAD_ARGUMENTS, ids=[" ".join(a) for a, _ in BAD_ARGUMENTS])
def test_bad_arguments_exit_2_with_a_message_before_any_work(capsys, tmp_path, argv, message):
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    message = message.replace("{tmp}", str(tmp_path))
    status, out, err = run(capsys, *argv)
    assert status == 2, (status, out, err)
    assert message in err, err
    assert "Traceback" not in err + out
    assert "Building FMUs" not in err + out  # refused before any build
    assert list(tmp_path.iterdir()) == []  # nothing written
    if argv[0] in ("plot-log", "identify"):  # the file is named once, not twice
        assert err.count("nosuch.csv") == 1, err


def test_every_subcommand_is_fed_bad_arguments():
    assert set(subcommands()) == {argv[0] for argv, _ in BAD_ARGUMENTS}


def test_version(capsys):
    status, out, err = run(capsys, "--version")
    assert (status, out.strip(), err) == (0, f"ip3d {ip3d.__version__}", "")


def test_no_or_an_unknown_subcommand_is_a_usage_error(capsys):
    status, _, err = run(capsys)
    assert status == 2 and "the following arguments are required: COMMAND" in err
    status, _, err = run(capsys, "simulat")
    assert status == 2 and "invalid choice: 'simulat'" in err


def test_an_unexpected_error_is_one_line_with_status_1(capsys, monkeypatch):
    import ip3d.cosim.cli

    def broken(args):
        raise RuntimeError("something nobody expected")

    monkeypatch.setattr(ip3d.cosim.cli, "run_sweep_plot", broken)
    status, out, err = run(capsys, "sweep-plot", ".")
    assert status == 1
    assert err == ("error: ip3d sweep-plot: unexpected RuntimeError: something nobody expected (this is a bug; "
                   "IP3D_TRACEBACK=1 shows where it happened)\n")
    assert "Traceback" not in err


def _options(parser: argparse.ArgumentParser):
    for action in parser._actions:
        if not isinstance(action, (argparse._HelpAction, argparse._VersionAction)):
            yield action




@pytest.mark.parametrize("name", sorted(subcommands()))
def test_every_option_has_help_and_its_default(name):
    parser = subcommands()[name]
    for action in _options(parser):
        label = action.option_strings[0] if action.option_strings else action.dest
        assert action.help, f"ip3d {name} {label} has no help"
        if action.option_strings and action.default not in (None, False, [], argparse.SUPPRESS):
            helped = parser._get_formatter()._get_help_string(action)
            assert "default" in helped.lower(), f"ip3d {name} {label}: help does not give the default"
        if action.type is float:
            assert "[" in action.help, f"ip3d {name} {label}: a number without its unit [...]"


def test_results_on_stdout_messages_on_stderr(capsys, fmu_paths):
    status, out, err = run(capsys, "build", "Rig")
    assert status == 0
    assert err.startswith("Building FMUs:\n")
    assert "Rig.fmu" in out and "Building" not in out


def test_design_json_is_the_only_thing_on_stdout(fmu_paths):
    completed = subprocess.run([sys.executable, "-m", "ip3d.cli", "design", "--json"], capture_output=True,
                               text=True, cwd=ROOT, timeout=300)
    assert completed.returncode == 0, completed.stderr
    assert set(json.loads(completed.stdout)) >= {"A", "B", "K", "L"}


def test_the_progress_bar_is_quiet_when_stderr_is_not_a_terminal(monkeypatch):
    from ip3d.cosim import master

    monkeypatch.setattr(master.wallclock, "perf_counter", iter(range(0, 1000, 5)).__next__)
    redirected = io.StringIO()
    monkeypatch.setattr(sys, "stderr", redirected)
    bar = master._Progress("run", 10.0, True)
    for t in range(10):
        bar.update(float(t))
    bar.close()
    assert redirected.getvalue() == ""

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    terminal = Terminal()
    monkeypatch.setattr(sys, "stderr", terminal)
    bar = master._Progress("run", 10.0, True)
    for t in range(10):
        bar.update(float(t))
    bar.close()
    assert "\r" in terminal.getvalue()  # the same bar does draw on a terminal


def test_the_modelica_package_version_is_the_project_version():
    text = (ROOT / "modelica" / "InvertedPendulum3D" / "package.mo").read_text()
    assert f'version = "{ip3d.__version__}"' in text


@pytest.mark.parametrize("name", sorted(subcommands()))
def test_every_subcommand_takes_quiet_and_verbose(name):
    options = subcommands()[name]._option_string_actions
    assert {"-q", "--quiet", "-v", "--verbose"} <= set(options), name
    assert options["-q"].help and options["-v"].help


@pytest.mark.parametrize("name", sorted(subcommands()))
def test_a_subcommand_usage_error_prints_that_subcommands_usage(capsys, name):
    status, out, err = run(capsys, name, "--bogus")
    assert status == 2 and out == ""
    assert err.startswith(f"usage: ip3d {name} "), err
    assert f"ip3d {name}: error: " in err
    required = [a for a in _options(subcommands()[name]) if a.required]
    if not required:  # else argparse first says what is missing (its own usage, too)
        assert "unrecognized arguments: --bogus" in err
    status, _, err = run(capsys, "simulate", "--bogus")  # the case
    assert status == 2 and err.startswith("usage: ip3d simulate ") and "unrecognized arguments: --bogus" in err


def test_build_lists_what_it_built_and_counts_what_was_up_to_date(capsys, fmu_paths):
    names = ["Rig", "Cart"]
    status, out, err = run(capsys, "build", *names)  # both up to date (the session built them)
    assert status == 0 and err == "Building FMUs:\n"
    assert out == "  2 FMUs up to date (-v lists them)\n"
    status, out, err = run(capsys, "build", "-v", *names)
    assert status == 0 and err == "Building FMUs:\n"
    assert [line.split()[:4] for line in out.splitlines()] == [["Rig.fmu", "up", "to", "date"],
                                                               ["Cart.fmu", "up", "to", "date"]]
    status, out, err = run(capsys, "build", "-q", *names)
    assert (status, out, err) == (0, "", "")


def test_design_stage_is_silent_with_quiet(fmu_paths, tmp_path):
    from tests.conftest import copy_environment, copy_of_the_checkout

    copy = copy_of_the_checkout(tmp_path / "repo")
    quiet = subprocess.run([sys.executable, "-m", "ip3d.cli", "design", "--write-modelica", "-q"], cwd=copy,
                           env=copy_environment(copy), capture_output=True, text=True, timeout=300)
    assert (quiet.returncode, quiet.stdout, quiet.stderr) == (0, "", "")
