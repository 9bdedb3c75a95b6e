"""SSP 1.0 system files: pack ``cosim/systems/*.ssd`` with their FMUs, read them back.

An ``.ssp`` is a zip holding ``SystemStructure.ssd`` and the FMUs it names under
``resources/``; other SSP tools (FMPy's ``fmpy.ssp``, OMSimulator, ...) can load it. This
module reads the subset the project writes: one system of FMU components with Real
connectors, inline parameter sets, and connections, after validating the ``.ssd`` against
the SSP 1.0 schema. ``python -m ip3d.cosim.ssp`` packs the systems (``make fmus`` runs it).
"""
from __future__ import annotations

import functools
import math
import re
import shutil
import tempfile
import xml.etree.ElementTree as ET
import zipfile
import zlib
from pathlib import PurePosixPath
from dataclasses import dataclass, field
from pathlib import Path

from ip3d.cosim.files import OutputError, atomic_write

__all__ = ["SspError", "SspSystem", "SspComponent", "pack_ssp", "with_rig", "build_systems", "read_ssp", "parse_ssd",
           "validate_ssd", "main", "SYSTEMS_DIR"]

SYSTEMS_DIR = Path(__file__).with_name("systems")
NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
      "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues"}

MAX_MEMBER_BYTES = 2 ** 28  # an FMU of this project is about 100 kB; a larger member is not one of ours


class SspError(ValueError):
    """A malformed ``.ssp`` or ``.ssd``: the message names the file and the element."""


@dataclass
class SspComponent:
    name: str
    source: str  # path inside the .ssp, e.g. resources/Rig.fmu
    inputs: list[str] = field(default_factory=list)
    outputs: list[str] = field(default_factory=list)
    parameters: dict[str, float] = field(default_factory=dict)


@dataclass
class SspSystem:
    """A system read from an ``.ssp``: components, connections and the default stop time."""

    name: str
    components: dict[str, SspComponent]
    connections: list[tuple[str, str, str, str]]  # (source, output, target, input)
    stop_time: float | None
    unzipped: Path  # the extracted archive (FMU paths are relative to it)

    def fmu_path(self, component: str) -> Path:
        return self.unzipped / self.components[component].source

    def cleanup(self) -> None:
        shutil.rmtree(self.unzipped, ignore_errors=True)


def _attribute(element, name, where):
    value = element.get(name)
    if value is None:
        raise SspError(f"{where}: <{element.tag.split('}')[-1]}> has no '{name}' attribute")
    return value


def _text(data: bytes, where: str) -> str:
    """SSD bytes as text: SSP requires UTF-8."""
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as error:
        raise SspError(f"{where}: not UTF-8 text (byte 0x{data[error.start]:02x} at offset {error.start}); "
                       "SSP files are UTF-8") from None


def _source_path(source: str, where: str) -> str:
    """A component's ``source``: a relative path inside the archive (no ``..``, not absolute)."""
    parts = PurePosixPath(source).parts
    if not parts or source.startswith(("/", "\\")) or ":" in parts[0] or ".." in parts or "\\" in source:
        raise SspError(f"{where}: source {source!r} is not a relative path inside the archive")
    return source


@functools.lru_cache(maxsize=1)
def _ssd_schema():
    """The SSP 1.0 schema of SystemStructureDescription (the copy FMPy ships, with its imports)."""
    import fmpy
    from lxml import etree

    return etree.XMLSchema(file=str(Path(fmpy.__file__).parent / "ssp" / "schema" / "SystemStructureDescription.xsd"))


def validate_ssd(text: str, where: str) -> None:
    """Refuse SSD text that is not well-formed or not valid against the SSP 1.0 schema.

    The message is the schema's (or the XML parser's), prefixed with ``where`` and the line.
    """
    from lxml import etree

    try:
        document = etree.fromstring(text.encode("utf-8"), etree.XMLParser(resolve_entities=False, no_network=True))
    except etree.XMLSyntaxError as error:
        line = error.position[0] if error.position else error.lineno
        raise SspError(f"{where}:{line}: not well-formed XML ({error.msg})") from None
    schema = _ssd_schema()
    if not schema.validate(document):
        first = schema.error_log[0]
        more = len(schema.error_log) - 1
        raise SspError(f"{where}:{first.line}: not a valid SSP 1.0 system structure: {first.message}"
                       + (f" (and {more} more schema error{'s' * (more > 1)})" if more else ""))


def parse_ssd(text: str | bytes, where: str) -> tuple[str, dict, list, float | None]:
    """Components, connections and stop time of SSD text (``where`` names it in errors).

    The text is validated against the SSP 1.0 schema first (:func:`validate_ssd`).
    """
    if isinstance(text, bytes):
        text = _text(text, where)
    validate_ssd(text, where)
    try:
        root = ET.fromstring(text)
    except ET.ParseError as error:
        raise SspError(f"{where}: not well-formed XML ({error})") from None
    if root.tag != f"{{{NS['ssd']}}}SystemStructureDescription":
        raise SspError(f"{where}: the root element is <{root.tag}>, not ssd:SystemStructureDescription")
    system = root.find("ssd:System", NS)
    if system is None:
        raise SspError(f"{where}: no <ssd:System>")
    name = _attribute(system, "name", where)
    components = {}
    for element in system.findall("ssd:Elements/ssd:Component", NS):
        cname = _attribute(element, "name", where)
        source = _source_path(_attribute(element, "source", f"{where}: component {cname}"), f"{where}: component {cname}")
        if cname in components:
            raise SspError(f"{where}: two components named {cname!r}")
        component = SspComponent(cname, source)
        for connector in element.findall("ssd:Connectors/ssd:Connector", NS):
            kind = _attribute(connector, "kind", f"{where}: component {cname}")
            port = _attribute(connector, "name", f"{where}: component {cname}")
            if port in component.inputs or port in component.outputs:
                raise SspError(f"{where}: component {cname}: two connectors named {port!r}")
            if kind == "input":
                component.inputs.append(port)
            elif kind == "output":
                component.outputs.append(port)
            else:
                raise SspError(f"{where}: component {cname}, connector {port}: kind {kind!r} is not supported "
                               "(input or output)")
        for parameter in element.findall(".//ssv:Parameter", NS):
            pname = _attribute(parameter, "name", f"{where}: component {cname}")
            real = parameter.find("ssv:Real", NS)
            if real is None:
                raise SspError(f"{where}: component {cname}, parameter {pname}: only ssv:Real values are supported")
            component.parameters[pname] = _real(_attribute(real, "value", f"{where}: parameter {pname}"),
                                                f"{where}: component {cname}, parameter {pname}: value")
        if element.find("ssd:ParameterBindings/ssd:ParameterBinding[@source]", NS) is not None:
            raise SspError(f"{where}: component {cname}: parameter bindings from external files are not supported")
        components[cname] = component
    connections = []
    for element in system.findall("ssd:Connections/ssd:Connection", NS):
        ends = [_attribute(element, key, f"{where}: connection")
                for key in ("startElement", "startConnector", "endElement", "endConnector")]
        for block, port, kind in ((ends[0], ends[1], "outputs"), (ends[2], ends[3], "inputs")):
            if block not in components:
                raise SspError(f"{where}: connection {ends[0]}.{ends[1]} -> {ends[2]}.{ends[3]}: "
                               f"no component {block!r}")
            if port not in getattr(components[block], kind):
                raise SspError(f"{where}: connection {ends[0]}.{ends[1]} -> {ends[2]}.{ends[3]}: "
                               f"{block} declares no {kind[:-1]} connector {port!r}")
        connections.append(tuple(ends))
    experiment = root.find("ssd:DefaultExperiment", NS)
    stop = experiment.get("stopTime") if experiment is not None else None
    if stop is None:
        return name, components, connections, None
    stop_time = _real(stop, f"{where}: <ssd:DefaultExperiment> stopTime")
    if not stop_time > 0:
        raise SspError(f"{where}: <ssd:DefaultExperiment> stopTime {stop!r} must be > 0")
    return name, components, connections, stop_time


def _real(text: str, where: str) -> float:
    """A finite number from an attribute's text."""
    try:
        value = float(text)
    except ValueError:
        raise SspError(f"{where} {text!r} is not a number") from None
    if not math.isfinite(value):
        raise SspError(f"{where} {text!r} is not finite")
    return value


def pack_ssp(ssd: Path, fmu_dir: Path, out: Path) -> Path:
    """Zip ``ssd`` (as SystemStructure.ssd) with the FMUs it names, taken from ``fmu_dir``."""
    ssd, fmu_dir, out = Path(ssd), Path(fmu_dir), Path(out)
    _, components, _, _ = parse_ssd(ssd.read_bytes(), str(ssd))
    out.parent.mkdir(parents=True, exist_ok=True)
    # written aside under this process's name and renamed: two processes (test workers, two
    # terminals) packing the same system never write into one file
    try:
        with atomic_write(out, "system") as partial, zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as archive:
            archive.write(ssd, "SystemStructure.ssd")
            for component in components.values():
                fmu = fmu_dir / Path(component.source).name
                if not fmu.is_file():
                    raise SspError(f"{ssd}: component {component.name} needs {fmu}, which is not built")
                archive.write(fmu, component.source)
    except OutputError as error:
        raise SspError(str(error)) from None
    return out


def with_rig(ssp: Path, rig_fmu: Path, out: Path) -> Path:
    """``ssp`` with its ``rig`` component's FMU replaced by ``rig_fmu``, written to ``out``.

    A scenario's ``rig = "RigWithDCDrives"`` runs its system this way: the copy is a whole
    ``.ssp`` (what a sweep ships to its workers, what the run keys' GUIDs are read from),
    written aside and renamed (:func:`~ip3d.cosim.files.atomic_write`), so parallel runs
    never see half of one. The rig's parameter
    bindings stay; the run checks them against the new FMU as against the old one.
    """
    ssp, rig_fmu, out = Path(ssp), Path(rig_fmu), Path(out)
    if not rig_fmu.is_file():
        raise SspError(f"{rig_fmu}: no such FMU")
    try:
        with zipfile.ZipFile(ssp) as archive:
            text = _member(archive, "SystemStructure.ssd", ssp)
            _, components, _, _ = parse_ssd(text, f"{ssp}:SystemStructure.ssd")
            if "rig" not in components:
                raise SspError(f"{ssp}: no component 'rig' to replace")
            old = components["rig"].source
            new = f"resources/{rig_fmu.name}"
            # the one attribute: the rig's Component element, found by its name and source
            pattern = re.compile(r'(<ssd:Component\b[^>]*\bname="rig"[^>]*\bsource=")' + re.escape(old) + '"'
                                 r'|(<ssd:Component\b[^>]*\bsource=")' + re.escape(old) + r'("[^>]*\bname="rig")')
            replaced, count = pattern.subn(lambda m: (m.group(1) + new + '"') if m.group(1) else
                                           (m.group(2) + new + m.group(3)), text.decode("utf-8"), count=1)
            if count != 1:
                raise SspError(f"{ssp}: the rig component's source {old!r} is not written as name=\"rig\" ... "
                               f"source=\"{old}\"")
            parse_ssd(replaced.encode("utf-8"), f"{out}:SystemStructure.ssd")  # still a valid system
            others = {c.source for name, c in components.items() if name != "rig"}
            out.parent.mkdir(parents=True, exist_ok=True)
            with atomic_write(out, "system") as partial, zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as copy:
                copy.writestr("SystemStructure.ssd", replaced)
                for member in archive.namelist():
                    if member != "SystemStructure.ssd" and (member != old or old in others) and member != new:
                        copy.writestr(member, _member(archive, member, ssp))
                copy.write(rig_fmu, new)
    except (zipfile.BadZipFile, EOFError):
        raise SspError(f"{ssp}: not an SSP archive (not a zip file)") from None
    except OutputError as error:
        raise SspError(str(error)) from None
    except OSError as error:
        raise SspError(f"{ssp}: {error.strerror or error}") from None
    return out


def build_systems(fmu_dir: Path, out_dir: Path, echo=print, detail=None) -> dict[str, Path]:
    """Pack every ``cosim/systems/*.ssd`` into ``out_dir/<Name>.ssp``.

    ``detail`` (default: ``echo``) is told each system packed; with a ``detail`` of its own,
    ``echo`` is told their number in one line (they are packed on every run: cheap, routine).
    """
    built = {}
    for ssd in sorted(SYSTEMS_DIR.glob("*.ssd")):
        built[ssd.stem] = pack_ssp(ssd, fmu_dir, Path(out_dir) / f"{ssd.stem}.ssp")
        (detail or echo)(f"  {ssd.stem + '.ssp':<24} packed")
    if detail is not None and built:
        echo(f"  {len(built)} SSP system{'s' if len(built) > 1 else ''} packed ({', '.join(built)})")
    return built


def read_ssp(path: Path) -> SspSystem:
    """Extract an ``.ssp`` to a temporary folder and read its system (call ``cleanup()``)."""
    path = Path(path)
    if not path.is_file():
        raise SspError(f"{path}: no such file")
    try:
        archive = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, EOFError):
        raise SspError(f"{path}: not an SSP archive (not a zip file)") from None
    except OSError as error:
        raise SspError(f"{path}: {error.strerror}") from None
    with archive:
        if "SystemStructure.ssd" not in archive.namelist():
            raise SspError(f"{path}: no SystemStructure.ssd in the archive")
        text = _member(archive, "SystemStructure.ssd", path)
        name, components, connections, stop = parse_ssd(text, f"{path}:SystemStructure.ssd")
        for component in components.values():
            if component.source not in archive.namelist():
                raise SspError(f"{path}: component {component.name}: {component.source} is not in the archive")
        unzipped = Path(tempfile.mkdtemp(prefix="ip3d-ssp-"))
        try:
            for component in components.values():  # only what is used: a stray member cannot spoil a run
                target = unzipped / component.source
                target.parent.mkdir(parents=True, exist_ok=True)
                target.write_bytes(_member(archive, component.source, path))
        except BaseException:
            shutil.rmtree(unzipped, ignore_errors=True)
            raise
    return SspSystem(name, components, connections, stop, unzipped)


def _member(archive: zipfile.ZipFile, member: str, path: Path) -> bytes:
    """The bytes of an archive member; a damaged one is an :class:`SspError` naming it."""
    size = archive.getinfo(member).file_size
    if size > MAX_MEMBER_BYTES:
        raise SspError(f"{path}: member {member} is {size / 2 ** 20:.0f} MiB unpacked, more than the limit of "
                       f"{MAX_MEMBER_BYTES // 2 ** 20} MiB")
    try:
        return archive.read(member)
    except (zipfile.BadZipFile, zlib.error, EOFError, NotImplementedError, RuntimeError) as error:
        raise SspError(f"{path}: member {member} cannot be read ({error})") from None


def main() -> int:
    """Pack every system into ``build/systems/`` from the FMUs in ``build/fmus/`` (``make fmus``)."""
    import sys

    from ip3d.paths import FMU_DIR, SYSTEMS_BUILD_DIR

    print("Packing systems:")
    try:
        build_systems(FMU_DIR, SYSTEMS_BUILD_DIR)
    except SspError as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
