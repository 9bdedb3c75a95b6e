"""ip3d: the command line that ties the packages together (``ip3d --help``)."""

# The one version of the project: pyproject.toml reads it, the FMUs carry it
# (generationTool, version), `ip3d --version` prints it, and the Modelica package's
# version annotation must equal it (tests/test_cli_convention.py).
__version__ = "0.1.0"


def _checkout_subpackages():
    """In a checkout, ip3d.fmus, ip3d.cosim, ... are the folders beside ip3d/ (installed from a
    wheel they are inside it: pyproject.toml's package-dir)."""
    import os

    checkout = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    if os.path.isfile(os.path.join(checkout, "pyproject.toml")) and checkout not in __path__:
        __path__.append(checkout)


_checkout_subpackages()


def work_root():
    """Where ``build/`` and ``results/`` go (a :class:`pathlib.Path`).

    Run from a checkout (``pip install -e .`` or ``python -m ip3d.cli`` in it): the checkout.
    Installed from a wheel: the current directory, never the installation itself.
    """
    from pathlib import Path

    source = Path(__file__).resolve().parent.parent
    return source if (source / "pyproject.toml").is_file() else Path.cwd()
