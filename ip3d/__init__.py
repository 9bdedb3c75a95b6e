"""ip3d: the command line that ties the packages together (``ip3d --help``)."""

# The one version of the project: pyproject.toml reads it, the FMUs carry it
# (generationTool, version), `ip3d --version` prints it, and the Modelica package's
# version annotation must equal it (tests/test_cli_convention.py).
__version__ = "0.1.0"
