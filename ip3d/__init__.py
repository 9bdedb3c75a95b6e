"""ip3d: the command line that ties the packages together (``ip3d --help``)."""

# The one version of the project: pyproject.toml reads it, the FMUs carry it
# (generationTool, version), `ip3d --version` prints it, and the Modelica package's
# version annotation must equal it (tests/test_cli_convention.py).
__version__ = "0.1.0"


def work_root():
    """Where ``build/`` and ``results/`` go (a :class:`pathlib.Path`).

    Run from a checkout (``pip install -e .`` or ``python -m ip3d.cli`` in it): the checkout.
    Installed from a wheel: the current directory, never the installation itself.
    """
    from pathlib import Path

    source = Path(__file__).resolve().parent.parent
    return source if (source / "pyproject.toml").is_file() else Path.cwd()
