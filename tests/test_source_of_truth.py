"""The FMU's equations come from the .mo files: edit them, rebuild, and the FMU changes."""
from __future__ import annotations

import shutil

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu

from ip3d.fmus import codegen
from ip3d.fmus.build import build_fmu, load_catalog
from tests.conftest import edit


def steady_cart_speed(path, volts=2.0):
    result = simulate_fmu(str(path), stop_time=1.5, output_interval=0.01, start_values={"Vx": volts},
                          output=["x_dot"])
    return result["x_dot"][-1]


@pytest.mark.paper
def test_edited_parameter_default_and_equation_reach_the_fmu(fmu_paths, package_copy, tmp_path):
    spec = load_catalog()["Rig"]
    # one parameter default (in Rig) and one equation (in Cart): the x drive gives twice the force
    edit(package_copy / "Plant" / "Rig.mo", 'a_x = Plant.cart_pole_x "Velocity pole of the x axis',
         'a_x = 20.0 "Velocity pole of the x axis')
    edit(package_copy / "Plant" / "Cart.mo", "x_ddot = -a_x*x_dot + b_x*Vx_applied;",
         "x_ddot = -a_x*x_dot + 2*b_x*Vx_applied;")
    rebuilt = build_fmu(spec, package_dir=package_copy, out_dir=tmp_path / "fmus")
    assert rebuilt.rebuilt

    defaults = {v.name: v.start for v in read_model_description(str(rebuilt.path)).modelVariables}
    assert float(defaults["a_x"]) == 20.0

    original = steady_cart_speed(fmu_paths["Rig"])
    edited = steady_cart_speed(rebuilt.path)
    np.testing.assert_allclose(original, 0.3375 * 2.0 / 14.0056, rtol=1e-4)
    np.testing.assert_allclose(edited, 2 * 0.3375 * 2.0 / 20.0, rtol=1e-4)


def test_unchanged_model_is_not_rebuilt_and_a_changed_one_is(package_copy, tmp_path):
    spec = load_catalog()["Cart"]
    out = tmp_path / "fmus"
    assert build_fmu(spec, package_dir=package_copy, out_dir=out).rebuilt
    assert not build_fmu(spec, package_dir=package_copy, out_dir=out).rebuilt
    # a comment does not change the flat model: still up to date
    edit(package_copy / "Plant" / "Cart.mo", "equation\n", "equation\n  // a comment\n")
    assert not build_fmu(spec, package_dir=package_copy, out_dir=out).rebuilt
    edit(package_copy / "Plant" / "Cart.mo", "V_max(min = 0) = Plant.drive_limit", "V_max(min = 0) = 10")
    assert build_fmu(spec, package_dir=package_copy, out_dir=out).rebuilt


def test_an_unchanged_package_is_found_up_to_date_without_the_front_end(package_copy, tmp_path, monkeypatch):
    """The up-to-date check stands on the digest of the sources (frontend.source_digest): it
    runs no rumoca while every file is as it was, and flattens again after any edit."""
    from ip3d.fmus import frontend

    spec = load_catalog()["Cart"]
    out = tmp_path / "fmus"
    assert build_fmu(spec, package_dir=package_copy, out_dir=out).rebuilt
    flattened = []
    real_flatten = frontend.flatten

    def counting_flatten(*args, **kwargs):
        flattened.append(args[1])
        return real_flatten(*args, **kwargs)

    monkeypatch.setattr(frontend, "flatten", counting_flatten)
    assert not build_fmu(spec, package_dir=package_copy, out_dir=out).rebuilt
    assert flattened == []
    # any file of the package, even one the class does not use, is read again by rumoca
    edit(package_copy / "Plant" / "Rig.mo", "equation\n", "equation\n  // a comment\n")
    assert not build_fmu(spec, package_dir=package_copy, out_dir=out).rebuilt
    assert flattened == [spec.model_class]
    assert not build_fmu(spec, package_dir=package_copy, out_dir=out).rebuilt
    assert flattened == [spec.model_class]
    # a record of another set of sources (a forged digest) is not believed
    memo = next(out.glob(f".{spec.model_class}.flat-key"))
    memo.write_text("0" * 64 + " " + memo.read_text().split()[1] + "\n")
    edit(package_copy / "Plant" / "Cart.mo", "V_max(min = 0) = Plant.drive_limit", "V_max(min = 0) = 10")
    assert build_fmu(spec, package_dir=package_copy, out_dir=out).rebuilt
    assert flattened == [spec.model_class] * 2
    # a library's files are sources too, and so is the class's name
    library = tmp_path / "Lib"
    library.mkdir()
    (library / "package.mo").write_text("package Lib\n  constant Real c = 1;\nend Lib;\n")
    digest = frontend.source_digest(package_copy, spec.model_class, [library])
    assert digest != frontend.source_digest(package_copy, spec.model_class)
    assert digest != frontend.source_digest(package_copy, "InvertedPendulum3D.Plant.Rig", [library])
    edit(library / "package.mo", "c = 1", "c = 2")
    assert digest != frontend.source_digest(package_copy, spec.model_class, [library])


def test_the_shell_is_compiled_once_for_every_fmu(package_copy, tmp_path, monkeypatch):
    """The shell's objects are kept under the digest of their sources, headers, compiler and
    flags (fmus/build.py _shell_object): a second FMU links them, and its binary is the one
    a build without them gives."""
    import zipfile

    from ip3d.fmus import build

    monkeypatch.setenv("IP3D_CACHE_DIR", str(tmp_path / "cache"))
    spec = load_catalog()["Cart"]
    first = build_fmu(spec, package_dir=package_copy, out_dir=tmp_path / "one")
    objects = sorted((tmp_path / "cache" / "objects").glob("*.o"))
    assert [o.name.split("-")[0] for o in objects] == sorted(
        n.removesuffix(".c") for n in codegen.SHELL_SOURCES if n.endswith(".c"))
    stamps = [o.stat().st_mtime_ns for o in objects]
    second = build_fmu(spec, package_dir=package_copy, out_dir=tmp_path / "two")
    assert [o.stat().st_mtime_ns for o in sorted((tmp_path / "cache" / "objects").glob("*.o"))] == stamps

    def binary(result):
        with zipfile.ZipFile(result.path) as archive:
            return archive.read("binaries/linux64/Cart.so")

    assert binary(first) == binary(second)
    # no cache to write (a file where its folder would be): the build's own objects, the same binary
    (tmp_path / "not-a-folder").write_text("")
    monkeypatch.setenv("IP3D_CACHE_DIR", str(tmp_path / "not-a-folder"))
    assert binary(build_fmu(spec, package_dir=package_copy, out_dir=tmp_path / "three", force=True)) == binary(first)
    assert not list((tmp_path / "one").parent.glob("work/*.tmp"))  # the compiler's temporary files went
    # another header beside the shell is another object
    sources = tmp_path / "sources"
    shutil.copytree(tmp_path / "work" / "Cart" / "sources", sources)
    (sources / "ip3d_model.h").write_text((sources / "ip3d_model.h").read_text() + "\n/* changed */\n")
    other = build._shell_object(sources / "fmi2_shell.c", sources, tmp_path / "tmp")
    assert other not in objects and other.is_file()
