"""Libraries beside the package (ip3d.fmus.libraries): --library and MODELICAPATH, and what the
build refuses before any work."""
from __future__ import annotations

from pathlib import Path

import pytest

from ip3d.fmus.libraries import LibraryError, library_roots
from ip3d.cli import main


def make_library(folder: Path, name: str) -> Path:
    (folder / name).mkdir(parents=True)
    (folder / name / "package.mo").write_text(f"package {name}\nend {name};\n")
    return folder / name


def test_a_library_a_single_file_and_a_folder_of_libraries(tmp_path):
    one = make_library(tmp_path / "a", "Modelica")
    services = make_library(tmp_path / "a", "ModelicaServices")
    complex_file = tmp_path / "a" / "Complex.mo"
    complex_file.write_text("operator record Complex\nend Complex;\n")
    assert library_roots([one], environ={}) == [one.resolve()]
    assert library_roots([complex_file], environ={}) == [complex_file.resolve()]
    # a folder of libraries, as an MSL checkout or an OpenModelica MODELICAPATH entry
    assert library_roots([tmp_path / "a"], environ={}) == sorted(p.resolve() for p in (one, services, complex_file))


def test_modelicapath_folders_after_the_options_and_the_package_itself_left_out(tmp_path):
    user = make_library(tmp_path / "user", "MyLib")
    msl = make_library(tmp_path / "path", "Modelica")
    own = make_library(tmp_path / "path", "Pkg")
    environ = {"MODELICAPATH": f"{tmp_path / 'path'}:{tmp_path / 'missing'}"}
    assert library_roots([user], environ=environ, package_dir=own) == [user.resolve(), msl.resolve()]


def test_two_libraries_of_one_name_are_refused(tmp_path):
    first = make_library(tmp_path / "x", "Modelica")
    second = make_library(tmp_path / "y", "Modelica")
    with pytest.raises(LibraryError, match="two libraries named Modelica"):
        library_roots([first, second], environ={})


def test_a_library_that_is_not_one_is_refused_before_any_work(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    code = main(["build", "--class", "InvertedPendulum3D.Plant.Rig", "--library", str(tmp_path / "empty"),
                 "--out", str(tmp_path / "out")])
    assert code == 2
    assert "--library" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
