"""The Modelica-to-FMU pipeline: flatten, solve, generate C, compile, pack.

``build_fmus()`` builds the FMUs that ``modelica/fmus.toml`` lists (or those named) into
``build/fmus/<Name>.fmu``. An FMU is rebuilt only when its flat model or the pipeline
itself changed: the key of a build is a hash of both, stored beside the FMU.
"""
from __future__ import annotations

import fcntl
import functools
import hashlib
import os
import shutil
import subprocess
import time
import tomllib
import uuid
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

from ip3d.paths import CATALOG, FMU_DIR, PACKAGE_DIR, SOURCE_ROOT
from ip3d.paths import WORK_ROOT as ROOT

from ip3d.fmus import aliases, codegen, final_parameters, frontend, initial_parameters, rumoca_ir, symbolic
from ip3d.fmus.flat import FlatModelError
from ip3d.fmus.model_description import Experiment, model_description

__all__ = ["BuildError", "BuildResult", "FmuSpec", "build_fmu", "build_fmus", "load_catalog", "check_libraries",
           "check_generated", "generated_from_lines",
           "fmi_include", "c_compiler",
           "ROOT", "PACKAGE_DIR", "FMU_DIR"]

PLATFORM = "linux64"


class BuildError(Exception):
    """An FMU could not be built; the message names the model and the cause."""


@dataclass
class FmuSpec:
    """One FMU to build: its name, Modelica class and default experiment."""

    name: str
    model_class: str
    experiment: Experiment
    # generated sources the class needs (relative to the package) -> the command that writes them
    requires: dict[str, str] = field(default_factory=dict)
    # the Modelica libraries the class uses beside the package (found through --library or MODELICAPATH)
    libraries: tuple[str, ...] = ()
    # built only when named (``ip3d build NAME``, a scenario's ``rig = NAME``), not by ``make fmus``
    on_demand: bool = False


@dataclass
class BuildResult:
    name: str
    path: Path
    rebuilt: bool
    seconds: float


def load_catalog(path: Path = CATALOG) -> dict[str, FmuSpec]:
    """The FMUs listed in a catalog TOML file (see ``modelica/fmus.toml``)."""
    try:
        data = tomllib.loads(Path(path).read_text())
    except tomllib.TOMLDecodeError as error:
        raise BuildError(f"{path}: {error}") from None
    specs = {}
    for name, entry in data.items():
        if not isinstance(entry, dict) or "class" not in entry:
            raise BuildError(f"{path}: [{name}] needs a 'class' key naming the Modelica class")
        unknown = set(entry) - {"class", "requires", "libraries", "on_demand", *EXPERIMENT_KEYS}
        if unknown:
            raise BuildError(f"{path}: [{name}] has unknown keys {sorted(unknown)}")
        requires = entry.get("requires", {})
        if not isinstance(requires, dict) or not all(isinstance(v, str) for v in requires.values()):
            raise BuildError(f"{path}: [{name}] requires must be a table of generated file = \"command that writes it\"")
        libraries = entry.get("libraries", [])
        if not isinstance(libraries, list) or not all(isinstance(v, str) and v for v in libraries):
            raise BuildError(f"{path}: [{name}] libraries must be a list of library names (e.g. [\"Modelica\"])")
        if not isinstance(entry.get("on_demand", False), bool):
            raise BuildError(f"{path}: [{name}] on_demand must be true or false")
        experiment = Experiment(**{k: float(v) for k, v in entry.items() if k in EXPERIMENT_KEYS})
        specs[name] = FmuSpec(name, entry["class"], experiment, dict(requires), tuple(libraries),
                              entry.get("on_demand", False))
    return specs


EXPERIMENT_KEYS = ("start_time", "stop_time", "tolerance", "step_size")


def check_libraries(spec: FmuSpec, libraries) -> None:
    """Refuse to build ``spec`` without the libraries its catalog entry names, saying where
    a build looks for them (before the front end fails on the first class it cannot find)."""
    from ip3d.fmus.libraries import MODELICAPATH, library_name

    found = {library_name(root) for root in libraries}
    missing = [name for name in spec.libraries if name not in found]
    if missing:
        raise BuildError(f"{spec.name} ({spec.model_class}) needs the Modelica library {', '.join(missing)} (its libraries in the catalog), which "
                         f"this build was not given: point --library at it, or the {MODELICAPATH} variable at "
                         f"the folder that holds it (for MSL 4.0.0: Modelica/, ModelicaServices/ and Complex.mo)")


def fmi_include() -> Path:
    """FMPy's directory of the FMI headers (the FMU sources compile against them)."""
    import fmpy

    return Path(fmpy.__file__).parent / "c-code"


@functools.lru_cache(maxsize=None)
def _pipeline_fingerprint() -> str:
    """Hash of everything besides the model that shapes an FMU."""
    digest = hashlib.sha256()
    here = Path(__file__).parent
    for path in sorted(here.glob("*.py")) + [codegen.SHELL_DIR / n for n in codegen.SHELL_SOURCES]:
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    import casadi
    import rumoca

    digest.update(f"{casadi.__version__} {rumoca.version()} {c_compiler()}".encode())
    return digest.hexdigest()


def c_compiler() -> str:
    """The C compiler: ``$CC``, else ``cc``."""
    return os.environ.get("CC", "cc")


def _tool_versions() -> str:
    import casadi
    import rumoca

    from ip3d import __version__

    return f"ip3d {__version__} (rumoca {rumoca.version()}, CasADi {casadi.__version__})"


C_FLAGS = ("-fPIC", "-O2", "-std=c99", "-fvisibility=hidden", "-Wall", "-Wno-unused-variable",
           "-Wno-unused-function")


def _run_compiler(command: list[str], temporary: Path) -> None:
    # the compiler's temporary files in the build's work folder: a build stopped mid-compile
    # (msl_check's time limit) leaves them there, removed by the next build, not in /tmp
    temporary.mkdir(parents=True, exist_ok=True)
    try:
        completed = subprocess.run(command, capture_output=True, text=True,
                                   env={**os.environ, "TMPDIR": str(temporary)})
    except FileNotFoundError:
        raise BuildError(f"no C compiler: {c_compiler()!r} not found (install gcc, or set CC)") from None
    if completed.returncode != 0:
        raise BuildError(f"C compilation failed:\n{' '.join(command)}\n{completed.stderr}")


@functools.lru_cache(maxsize=None)
def _compiler_identity() -> str:
    try:
        completed = subprocess.run([c_compiler(), "--version"], capture_output=True, text=True)
    except FileNotFoundError:
        raise BuildError(f"no C compiler: {c_compiler()!r} not found (install gcc, or set CC)") from None
    return f"{shutil.which(c_compiler())}\n{completed.stdout}"


def object_cache_dir() -> Path:
    """Where the shell's compiled objects are kept between builds: ``$IP3D_CACHE_DIR``, else
    ``$XDG_CACHE_HOME/ip3d``, else ``~/.cache/ip3d`` (safe to delete)."""
    if os.environ.get("IP3D_CACHE_DIR"):
        return Path(os.environ["IP3D_CACHE_DIR"])
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "ip3d"


def _shell_object(source: Path, sources: Path, temporary: Path) -> Path:
    """The object file of one of the shell's C files, compiled once for every FMU.

    The shell is the same in every FMU (the model reaches it only through the
    ``ip3d_model`` descriptor), so its object is kept under the digest of everything that
    shapes it: the file and every header it can include (the shell's, FMI's), the
    compiler's identity and the flags. About a second of every build's 4 s.
    """
    digest = hashlib.sha256(_compiler_identity().encode() + "\0".join(C_FLAGS).encode())
    for path in [source, *sorted(sources.glob("*.h")), *sorted(fmi_include().glob("*.h"))]:
        digest.update(path.name.encode() + b"\0" + path.read_bytes())
    cached = object_cache_dir() / "objects" / f"{source.stem}-{digest.hexdigest()[:32]}.o"
    if cached.is_file():
        return cached
    built = temporary / f"{source.stem}.o"
    _run_compiler([c_compiler(), "-c", *C_FLAGS, "-I", str(fmi_include()), "-I", str(sources), str(source),
                   "-o", str(built)], temporary)
    try:
        cached.parent.mkdir(parents=True, exist_ok=True)
        partial = cached.with_name(f"{cached.name}.{os.getpid()}.partial")
        shutil.copy(built, partial)
        partial.replace(cached)
    except OSError:
        return built  # no cache (a read-only home): this build's own object
    return cached


def _compile(sources: Path, binary: Path, temporary: Path) -> None:
    binary.parent.mkdir(parents=True, exist_ok=True)
    shell = {name for name in codegen.SHELL_SOURCES if name.endswith(".c")}
    objects = [str(_shell_object(sources / name, sources, temporary)) for name in sorted(shell)]
    generated = [p for p in sorted(sources.glob("*.c")) if p.name not in shell]
    for large in [p for p in generated if p.stat().st_size > LARGE_SOURCE]:
        # straight-line code of megabytes: cc -O2 took over 8 min on MSL's DifferenceAmplifier
        # (2.9 MB), -O0 53 s, on the loaded 2-core VM; the same IEEE arithmetic either way
        built = temporary / f"{large.stem}.o"
        _run_compiler([c_compiler(), "-c", *LARGE_SOURCE_FLAGS, "-I", str(fmi_include()), "-I", str(sources),
                       str(large), "-o", str(built)], temporary)
        generated.remove(large)
        objects.append(str(built))
    command = [c_compiler(), "-shared", *C_FLAGS, "-I", str(fmi_include()), "-I", str(sources),
               *[str(p) for p in generated], *objects, "-o", str(binary), "-lm"]
    _run_compiler(command, temporary)


def _build_description(name: str, files: list[str]) -> str:
    items = "\n".join(f'      <SourceFile name="{f}"/>' for f in files if f.endswith(".c"))
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiBuildDescription fmiVersion="3.0">
  <BuildConfiguration modelIdentifier="{name}" description="FMI 2.0 ME+CS; compile all files as C99 with the FMI 2.0 headers on the include path">
    <SourceFileSet language="C99">
{items}
    </SourceFileSet>
    <Library name="m"/>
  </BuildConfiguration>
</fmiBuildDescription>
"""


# Generated C above this size takes the compiler long enough to say so first [bytes], and is
# compiled without optimization (LARGE_SOURCE_FLAGS).
LARGE_SOURCE = 1_000_000
LARGE_SOURCE_FLAGS = tuple("-O0" if flag == "-O2" else flag for flag in C_FLAGS)


def build_fmu(spec: FmuSpec, package_dir: Path = PACKAGE_DIR, out_dir: Path = FMU_DIR,
              force: bool = False, echo=None, libraries=()) -> BuildResult:
    """Build one FMU (skipped when its key is unchanged, unless ``force``).

    ``echo`` (a print-like callable) hears about the long stages of a large model;
    ``libraries`` are the library roots beside the package (:mod:`ip3d.fmus.libraries`).
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    # one build of an FMU at a time (two terminals, parallel test workers): the second waits
    # here, then finds the FMU up to date instead of rebuilding it over the first one's files
    with open(out_dir / f".{spec.name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        return _build_fmu_locked(spec, package_dir, out_dir, force, echo, libraries)


def _build_fmu_locked(spec: FmuSpec, package_dir: Path, out_dir: Path, force: bool, echo,
                      libraries) -> BuildResult:
    started = time.perf_counter()
    fmu_path = out_dir / f"{spec.name}.fmu"
    key_path = out_dir / f".{spec.name}.key"

    def build_key(flat_key: str) -> str:
        return hashlib.sha256((flat_key + repr(spec.experiment) + _pipeline_fingerprint()).encode()).hexdigest()

    def up_to_date(key: str) -> bool:
        return not force and fmu_path.is_file() and key_path.is_file() and key_path.read_text() == key

    # unchanged sources: the flat IR's key recorded when they were last flattened (no rumoca)
    digest = frontend.source_digest(package_dir, spec.model_class, libraries)
    known = frontend.known_flat_key(package_dir, spec.model_class, libraries, out_dir, digest)
    if known is not None and up_to_date(build_key(known)):
        return BuildResult(spec.name, fmu_path, False, time.perf_counter() - started)
    source = frontend.flatten(package_dir, spec.model_class, libraries, out_dir, digest)
    key = build_key(source.key)
    if up_to_date(key):
        return BuildResult(spec.name, fmu_path, False, time.perf_counter() - started)
    try:
        where = frontend.class_location(Path(package_dir).resolve(), spec.model_class)
        flat = rumoca_ir.read_flat_ir(source, where)
        flat = final_parameters.evaluate_final_parameters(flat)
        flat = initial_parameters.bind_explicit_free_parameters(flat)
        model = symbolic.build_symbolic(aliases.merge_aliased_states(flat, aliases.parameter_value(flat)))
    except FlatModelError as error:
        raise frontend.ModelicaError(f"{spec.name} ({spec.model_class}): {error.message}"
                                     + (f" (in: {error.text})" if error.text else ""),
                                     [error.location] if error.location else []) from None
    except symbolic.ModelStructureError as error:
        raise BuildError(f"{spec.name} ({spec.model_class}): {error}") from None
    except RecursionError:
        raise frontend.ModelicaError(f"{spec.name} ({spec.model_class}): an expression is nested too deeply "
                                     f"for the back end; split it with intermediate variables",
                                     [frontend.class_location(Path(package_dir).resolve(), spec.model_class)]) from None
    guid = "{" + str(uuid.UUID(key[:32])) + "}"
    work = out_dir.parent / "work" / spec.name
    shutil.rmtree(work, ignore_errors=True)
    sources = work / "sources"
    sources.mkdir(parents=True)
    for name in codegen.SHELL_SOURCES:
        shutil.copy(codegen.SHELL_DIR / name, sources / name)
    files = list(codegen.SHELL_SOURCES) + codegen.write_sources(model, guid, spec.experiment.tolerance, sources)
    (sources / "buildDescription.xml").write_text(_build_description(spec.name, files))
    (work / "modelDescription.xml").write_bytes(
        model_description(model, spec.name, guid, spec.experiment, _tool_versions(), files))
    (work / "documentation").mkdir()
    (work / "documentation" / "flat_model.mo").write_text(
        "// rumoca's printed flat model, for reading only: the FMU is built from rumoca's flat IR\n"
        "// (it holds when clauses and algorithms that this print leaves out).\n" + source.text)
    size = sum(path.stat().st_size for path in sources.glob("*.c"))
    if echo is not None and size > LARGE_SOURCE:
        echo(f"  {spec.name}: compiling {size / 1e6:.1f} MB of generated C (a large model: this can take minutes)")
    temporary = work.with_name(f"{spec.name}.tmp")
    shutil.rmtree(temporary, ignore_errors=True)
    _compile(sources, work / "binaries" / PLATFORM / f"{spec.name}.so", temporary)
    shutil.rmtree(temporary, ignore_errors=True)
    out_dir.mkdir(parents=True, exist_ok=True)
    partial = fmu_path.with_suffix(".fmu.partial")
    with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as archive:
        for path in sorted(work.rglob("*")):
            if path.is_file():
                archive.write(path, path.relative_to(work).as_posix())
    partial.replace(fmu_path)
    key_path.write_text(key)
    return BuildResult(spec.name, fmu_path, True, time.perf_counter() - started)


def build_class(model_class: str, package_dir: Path = PACKAGE_DIR, out_dir: Path = FMU_DIR,
                force: bool = False, echo=None, libraries=()) -> BuildResult:
    """Build one class of a package into ``<out_dir>/<last name>.fmu``.

    The class's ``experiment`` annotation (StartTime, StopTime, Tolerance, Interval) gives
    the DefaultExperiment; what it leaves out keeps the defaults of :class:`Experiment`.
    """
    package_dir = Path(package_dir).resolve()
    if not (package_dir / "package.mo").is_file():
        raise BuildError(f"--package {package_dir}: no package.mo there")
    if model_class.split(".")[0] != package_dir.name:
        raise BuildError(f"--class {model_class}: it must start with the package's name {package_dir.name}")
    experiment = frontend.experiment_annotation(package_dir, model_class)
    spec = FmuSpec(model_class.rsplit(".", 1)[-1], model_class, Experiment(**experiment))
    return build_fmu(spec, package_dir, out_dir, force, echo=echo, libraries=libraries)


def build_fmus(names: list[str] | None = None, force: bool = False, package_dir: Path = PACKAGE_DIR,
               out_dir: Path = FMU_DIR, catalog: Path = CATALOG, echo=print, detail=None,
               libraries=()) -> list[BuildResult]:
    """Build the catalog's FMUs (all but those built on demand, or those named), printing
    each one's build time.

    ``echo`` is told each FMU built; ``detail`` each FMU found up to date (default: ``echo``
    too). With a ``detail`` of its own, ``echo`` is told their number in one line instead
    (or the one FMU's line).
    """
    specs = load_catalog(catalog)
    unknown = [n for n in names or [] if n not in specs]
    if unknown:
        raise BuildError(f"unknown FMU {', '.join(unknown)}; {catalog} lists {', '.join(specs)}")
    results, current = [], set()
    for name in names or [n for n, spec in specs.items() if not spec.on_demand]:
        check_libraries(specs[name], libraries)
        for generated, command in specs[name].requires.items():
            if generated not in current:
                check_generated(Path(package_dir), generated, command, needed_by=specs[name].model_class,
                                libraries=libraries, memo_dir=out_dir)
                current.add(generated)
        result = build_fmu(specs[name], package_dir, out_dir, force, echo=echo, libraries=libraries)
        state = "built" if result.rebuilt else "up to date"
        line = f"  {name + '.fmu':<24} {state:<11} {result.seconds:6.2f} s"
        (echo if result.rebuilt or detail is None else detail)(line)
        results.append((result, line))
    current = [line for result, line in results if not result.rebuilt]
    if detail is not None and len(current) == 1:
        echo(current[0])  # one FMU: its line is the count
    elif detail is not None and current:
        echo(f"  {len(current)} FMUs up to date (-v lists them)")
    return [result for result, _ in results]


GENERATED_FROM = "// generated-from: "  # a generated source's record of what it was generated from


def generated_from_lines(model_class: str, model_key: str, files=()) -> list[str]:
    """The header lines by which :func:`check_generated` knows a generated source is current.

    Parameters
    ----------
    model_class : str
        The Modelica class the file was computed from (its flat model's key is recorded).
    model_key : str
        ``frontend.flatten(package_dir, model_class).key`` at generation time.
    files : iterable of Path
        Other inputs (e.g. a weights file); recorded by path (relative to the checkout
        when inside it) and SHA-256.
    """
    lines = [f"{GENERATED_FROM}model {model_class} {model_key}"]
    for path in files:
        path = Path(path).resolve()
        shown = path.relative_to(SOURCE_ROOT) if path.is_relative_to(SOURCE_ROOT) else path
        lines.append(f"{GENERATED_FROM}file {shown.as_posix()} {hashlib.sha256(path.read_bytes()).hexdigest()}")
    return lines


def check_generated(package_dir: Path, generated: str, command: str, needed_by: str, libraries=(),
                    memo_dir: Path | None = None) -> None:
    """Refuse to build from a generated source that is missing or older than its inputs.

    The file's ``// generated-from:`` lines name the model (by its flat model's key) and the
    files it was computed from; any that changed since, or a file without them, is an error
    naming ``command``, the step that writes it (``make fmus`` runs it first). ``memo_dir``
    holds the recorded keys of flat models (:func:`ip3d.fmus.frontend.known_flat_key`).
    """
    path = Path(package_dir) / generated
    run = f"run `{command}` first (make fmus does)"
    if not path.is_file():
        raise BuildError(f"{needed_by} needs the generated {path}, which is missing: {run}")
    records = [line[len(GENERATED_FROM):].split() for line in path.read_text().splitlines()
               if line.startswith(GENERATED_FROM)]
    if not records:
        raise BuildError(f"{needed_by} needs the generated {path}, which does not say what it was "
                         f"generated from: {run}")
    for record in records:
        kind, name, digest = (record + ["", "", ""])[:3]
        if kind == "model":
            if frontend.flat_key(package_dir, name, libraries, memo_dir) != digest:
                raise BuildError(f"{needed_by} needs the generated {path}, which is older than the model "
                                 f"{name} (it changed since): {run}")
        elif kind == "file":
            source = Path(name) if Path(name).is_absolute() else SOURCE_ROOT / name
            if not source.is_file() or hashlib.sha256(source.read_bytes()).hexdigest() != digest:
                raise BuildError(f"{needed_by} needs the generated {path}, which is older than {source} "
                                 f"({'missing now' if not source.is_file() else 'it changed since'}): {run}")
        else:
            raise BuildError(f"{path}: unknown generated-from record {' '.join(record)!r}: {run}")
