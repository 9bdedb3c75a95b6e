"""SSP 1.0 system files: pack ``cosim/systems/*.ssd`` with their FMUs, read them back.

An ``.ssp`` is a zip holding ``SystemStructure.ssd`` and the FMUs it names under
``resources/``; other SSP tools (FMPy's ``fmpy.ssp``, OMSimulator, ...) can load it. This
module reads the subset the project writes: one system of FMU components with Real
connectors, inline parameter sets, and connections.
"""
from __future__ import annotations

import shutil
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["SspError", "SspSystem", "SspComponent", "pack_ssp", "build_systems", "read_ssp", "SYSTEMS_DIR"]

SYSTEMS_DIR = Path(__file__).with_name("systems")
NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
      "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues"}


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


def parse_ssd(text: str, where: str) -> tuple[str, dict, list, float | None]:
    """Components, connections and stop time of SSD text (``where`` names it in errors)."""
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
        source = _attribute(element, "source", f"{where}: component {cname}")
        if cname in components:
            raise SspError(f"{where}: two components named {cname!r}")
        component = SspComponent(cname, source)
        for connector in element.findall("ssd:Connectors/ssd:Connector", NS):
            kind = _attribute(connector, "kind", f"{where}: component {cname}")
            port = _attribute(connector, "name", f"{where}: component {cname}")
            if kind == "input":
                component.inputs.append(port)
            elif kind == "output":
                component.outputs.append(port)
        for parameter in element.findall(".//ssv:Parameter", NS):
            pname = _attribute(parameter, "name", f"{where}: component {cname}")
            real = parameter.find("ssv:Real", NS)
            if real is None:
                raise SspError(f"{where}: component {cname}, parameter {pname}: only ssv:Real values are supported")
            try:
                component.parameters[pname] = float(_attribute(real, "value", f"{where}: parameter {pname}"))
            except ValueError:
                raise SspError(f"{where}: component {cname}, parameter {pname}: value {real.get('value')!r} "
                               "is not a number") from None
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
    return name, components, connections, float(stop) if stop else None


def pack_ssp(ssd: Path, fmu_dir: Path, out: Path) -> Path:
    """Zip ``ssd`` (as SystemStructure.ssd) with the FMUs it names, taken from ``fmu_dir``."""
    ssd, fmu_dir, out = Path(ssd), Path(fmu_dir), Path(out)
    _, components, _, _ = parse_ssd(ssd.read_text(), str(ssd))
    out.parent.mkdir(parents=True, exist_ok=True)
    partial = out.with_suffix(".ssp.partial")
    with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.write(ssd, "SystemStructure.ssd")
        for component in components.values():
            fmu = fmu_dir / Path(component.source).name
            if not fmu.is_file():
                raise SspError(f"{ssd}: component {component.name} needs {fmu}, which is not built")
            archive.write(fmu, component.source)
    partial.replace(out)
    return out


def build_systems(fmu_dir: Path, out_dir: Path, echo=print) -> dict[str, Path]:
    """Pack every ``cosim/systems/*.ssd`` into ``out_dir/<Name>.ssp``."""
    built = {}
    for ssd in sorted(SYSTEMS_DIR.glob("*.ssd")):
        built[ssd.stem] = pack_ssp(ssd, fmu_dir, Path(out_dir) / f"{ssd.stem}.ssp")
        echo(f"  {ssd.stem + '.ssp':<24} packed")
    return built


def read_ssp(path: Path) -> SspSystem:
    """Extract an ``.ssp`` to a temporary folder and read its system (call ``cleanup()``)."""
    path = Path(path)
    if not path.is_file():
        raise SspError(f"{path}: no such file")
    try:
        archive = zipfile.ZipFile(path)
    except zipfile.BadZipFile:
        raise SspError(f"{path}: not an SSP archive (not a zip file)") from None
    with archive:
        if "SystemStructure.ssd" not in archive.namelist():
            raise SspError(f"{path}: no SystemStructure.ssd in the archive")
        text = archive.read("SystemStructure.ssd").decode("utf-8")
        name, components, connections, stop = parse_ssd(text, f"{path}:SystemStructure.ssd")
        for component in components.values():
            if component.source not in archive.namelist():
                raise SspError(f"{path}: component {component.name}: {component.source} is not in the archive")
        unzipped = Path(tempfile.mkdtemp(prefix="ip3d-ssp-"))
        archive.extractall(unzipped)
    return SspSystem(name, components, connections, stop, unzipped)
