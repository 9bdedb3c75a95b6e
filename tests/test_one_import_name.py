"""The distribution claims one top-level import name, ``ip3d``.

The checkout's folders ``fmus/``, ``cosim/``, ``hardware_io/`` and ``modelica/`` are the
subpackages ``ip3d.fmus``, ``ip3d.cosim``, ... (pyproject.toml's package-dir; in a checkout
``ip3d/__init__.py`` finds them beside ``ip3d/``). A module that imported ``cosim`` at the top
level would load a second copy of it beside ``ip3d.cosim`` in a checkout and fail when
installed, so no source does (the wheel's contents: tests/test_wheel.py).
"""
from __future__ import annotations

import ast
import re
import subprocess
import sys

from tests.conftest import ROOT

SUBPACKAGES = ("fmus", "cosim", "hardware_io", "modelica")


def _python_sources():
    listed = subprocess.run(["git", "ls-files", "*.py"], cwd=ROOT, capture_output=True, text=True, check=True)
    return [ROOT / name for name in listed.stdout.split()]


def test_no_source_imports_a_subpackage_by_its_folder_name():
    sources = _python_sources()
    assert any(p.parts[-2:] == ("cosim", "master.py") for p in sources)  # the search sees the product
    found = []
    for path in sources:
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module] if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module
                     else [])
            found += [f"{path.relative_to(ROOT)}:{node.lineno}: {n}" for n in names
                      if n.split(".")[0] in SUBPACKAGES]
    assert not found, "import these as ip3d.<name>:\n" + "\n".join(found)


def test_the_subpackages_are_ip3d_s_and_only_there():
    code = ("import importlib.util, ip3d.fmus.build, ip3d.cosim.master, ip3d.hardware_io.protocol, ip3d.cosim.design.controllers, "
            "ip3d.cosim.sweeps.sweep; import sys; "
            "print(ip3d.fmus.build.__file__); "
            "print(sorted(n for n in sys.modules if n.split('.')[0] in ('fmus', 'cosim', 'hardware_io', 'modelica')))")
    completed = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert completed.returncode == 0, completed.stderr
    first, loaded = completed.stdout.splitlines()
    assert first == str(ROOT / "fmus" / "build.py")  # the checkout's folder, as ip3d.fmus
    assert loaded == "[]"  # nothing loaded under a folder's own name


def test_every_import_of_ip3d_names_a_module_that_exists():
    """Imports inside functions run late (a command's first use): a broken one is found here."""
    missing = []
    for path in _python_sources():
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
            if isinstance(node, ast.ImportFrom) and node.level == 0 and (node.module or "").startswith("ip3d."):
                names = [node.module]
                package = ROOT.joinpath(*node.module.split(".")[1:]) if node.module.split(".")[1] in SUBPACKAGES else None
                if package is not None and (package / "__init__.py").is_file():  # from ip3d.cosim import x
                    init = (package / "__init__.py").read_text(encoding="utf-8")
                    names += [f"{node.module}.{a.name}" for a in node.names
                              if not re.search(rf"^\s*(def |class )?{a.name}\b", init, re.M)]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names if a.name.startswith("ip3d.")]
            else:
                continue
            for name in names:
                parts = name.split(".")[1:]
                base = ROOT if parts[0] in SUBPACKAGES else ROOT / "ip3d"
                target = base.joinpath(*parts)
                if not (target.with_suffix(".py").is_file() or (target / "__init__.py").is_file() or target.is_dir()):
                    missing.append(f"{path.relative_to(ROOT)}:{node.lineno}: {name}")
    assert not missing, "no such module:\n" + "\n".join(missing)
