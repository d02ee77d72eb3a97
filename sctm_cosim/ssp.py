"""PPRSystem.ssp: PPRPlant.fmu closed by PPRController.fmu, as an SSP 1.0 system description.

What: one archive (System Structure and Parameterization, SSP 1.0) that a co-simulation tool
loads as the whole coupled system: ``SystemStructure.ssd`` names the two components, their
connectors and the eight connections (the plant's six state outputs to the controller's inputs
of the same names, the controller's ``fx``, ``fy`` back to the plant), the default experiment
(and, as an Open Simulation Platform annotation, libcosim's fixed-step algorithm and its step);
``resources/`` holds both FMUs and, where values are given, one parameter set (``.ssv``) per
component that its ``ParameterBinding`` applies before initialisation. libcosim loads it as it
is (``CosimExecution.from_ssp_file``): no OSP configuration file is needed beside it.

Why written with the standard library and not pyssp-standard (0.9.1): its ``add_parameter``
fails on a Real without a unit, a parameter set's name cannot be set through its API, and its
annotation helper declares the ``osp`` namespace on the annotation's child, which libcosim
refuses ("Unknown algorithm: <xmlattr>"): libcosim reads the tags by their literal prefixes, so
this module declares every namespace on the root with the prefixes ``ssd``, ``ssc``, ``ssv``
and ``osp``. The files follow the SSP 1.0 schema; the tests validate them against the schema
that fmpy ships (``fmpy.ssp``) and run the archive in libcosim.
"""

from __future__ import annotations

import io
import math
import numbers
import zipfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

from .atomic import atomic_write_bytes

SSP_NAME = "PPRSystem.ssp"
PLANT, CONTROLLER = "plant", "controller"
"""The components' names in the system (and so in a tool's variable names, e.g. plant.x)."""
STATE = ("x", "y", "theta", "vx", "vy", "omega")
FORCES = ("fx", "fy")
CONNECTIONS = tuple((PLANT, n, CONTROLLER, n) for n in STATE) + tuple((CONTROLLER, n, PLANT, n) for n in FORCES)
"""(start element, start connector, end element, end connector): output to input."""
NAMESPACES = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
}
_BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
_SSP_TYPES = {"Real": "Real", "Float64": "Real", "Integer": "Integer", "Int32": "Integer", "Boolean": "Boolean"}
"""The SSP type of an FMI 2.0 (or FMI 3.0) variable type."""

ParameterValue = float | int | bool


@dataclass(frozen=True)
class _Variable:
    name: str
    causality: str
    type: str
    """SSP's name for the FMI type (Real, Integer, Boolean; the FMI name where SSP 1.0 has none)."""
    unit: str | None


@dataclass(frozen=True)
class _Model:
    """What the system needs of one FMU's modelDescription.xml."""

    name: str
    """The component's name in the system."""
    fmu: str
    """The FMU's file name, PPRPlant.fmu or PPRController.fmu (in resources/ and in messages)."""
    path: Path
    variables: dict[str, _Variable]
    units: dict[str, dict[str, str]]
    """Unit name -> the ssc:BaseUnit attributes (exponents, factor, offset) that differ from the default."""


def _read_model(path: str | Path, name: str, fmu_name: str) -> _Model:
    """The FMU's variables and units; FileNotFoundError or ValueError naming the file."""
    from fmpy import read_model_description

    fmu = Path(path)
    if not fmu.is_file():
        raise FileNotFoundError(f"{fmu}: no such FMU ({fmu_name} is needed to write {SSP_NAME}; "
                                "`sctm-cosim export-fmu DIR` writes both)")
    try:
        md = read_model_description(str(fmu), validate=False)
    except Exception as exc:   # fmpy raises whatever its zip and XML readers raise
        raise ValueError(f"{fmu}: not a readable FMU ({exc})") from None
    variables = {}
    for v in md.modelVariables:
        if v.causality in ("input", "output") and v.type not in _SSP_TYPES:
            raise ValueError(f"{fmu}: {v.causality} {v.name!r} is of type {v.type}, which SSP 1.0 cannot connect")
        variables[v.name] = _Variable(v.name, v.causality, _SSP_TYPES.get(v.type, v.type), v.unit)
    return _Model(name, fmu_name, fmu, variables, {u.name: _base_unit(u.baseUnit) for u in md.unitDefinitions})


def _base_unit(base: Any) -> dict[str, str]:
    """The ssc:BaseUnit attributes of an fmpy BaseUnit (None: dimensionless), defaults left out."""
    if base is None:
        return {}
    attrs = {k: str(getattr(base, k)) for k in _BASE_UNITS if getattr(base, k)}
    if base.factor != 1.0:
        attrs["factor"] = repr(float(base.factor))
    if base.offset != 0.0:
        attrs["offset"] = repr(float(base.offset))
    return attrs


def _check_connectors(plant: _Model, controller: _Model) -> None:
    """Every connection joins an output to an input of the same type (ValueError if not)."""
    models = {PLANT: plant, CONTROLLER: controller}
    for start, out, end, inp in CONNECTIONS:
        for element, name, causality in ((start, out, "output"), (end, inp, "input")):
            v = models[element].variables.get(name)
            if v is None or v.causality != causality or v.type != "Real":
                raise ValueError(f"{models[element].path}: has no Real {causality} {name!r}, "
                                 f"so it is not a {models[element].fmu}")


def _ssv_value(model: _Model, v: _Variable, value: ParameterValue) -> tuple[str, str]:
    """(ssv element, value text) of one parameter value, checked against the variable's type."""
    if v.type == "Boolean" and isinstance(value, bool):
        return "ssv:Boolean", "true" if value else "false"
    if v.type == "Integer" and isinstance(value, numbers.Integral) and not isinstance(value, bool):
        return "ssv:Integer", str(int(value))
    if v.type == "Real" and isinstance(value, numbers.Real) and not isinstance(value, bool):
        if not math.isfinite(value):
            raise ValueError(f"parameter {v.name!r} = {value}: not a finite number")
        return "ssv:Real", repr(float(value))
    raise TypeError(f"parameter {v.name!r} of {model.fmu} is {v.type}, not {type(value).__name__} ({value!r})")


def _route(parameters: Mapping[str, ParameterValue], models: list[_Model]) -> dict[str, dict[str, tuple[str, str]]]:
    """Component name -> {variable: (ssv element, value)}: each value goes to every component that
    has a parameter of that name (the robot's masses and damping to both, so the controller's model
    is the plant) or an input that no connection drives (the controller's law, ``controller``)."""
    driven = {(end, name) for _, _, end, name in CONNECTIONS}
    routed: dict[str, dict[str, tuple[str, str]]] = {m.name: {} for m in models}
    for name, value in parameters.items():
        takers = [m for m in models if name in m.variables and (m.variables[name].causality == "parameter" or (
            m.variables[name].causality == "input" and (m.name, name) not in driven))]
        if not takers:
            raise ValueError(f"unknown parameter {name!r}: neither {models[0].fmu} nor {models[1].fmu} "
                             "has a parameter or an unconnected input of that name")
        for m in takers:
            routed[m.name][name] = _ssv_value(m, m.variables[name], value)
    return routed


def _parameter_set(name: str, values: dict[str, tuple[str, str]]) -> bytes:
    """An SSP 1.0 parameter set file (.ssv)."""
    root = ET.Element("ssv:ParameterSet", {"xmlns:ssv": NAMESPACES["ssv"], "xmlns:ssc": NAMESPACES["ssc"],
                                           "version": "1.0", "name": name})
    params = ET.SubElement(root, "ssv:Parameters")
    for var, (tag, text) in values.items():
        ET.SubElement(ET.SubElement(params, "ssv:Parameter", name=var), tag, value=text)
    return _xml(root)


def _component(parent: ET.Element, model: _Model, bound: bool) -> set[str]:
    """One ssd:Component with a connector for each input and output; the units it uses."""
    comp = ET.SubElement(parent, "ssd:Component", {"name": model.name, "type": "application/x-fmu-sharedlibrary",
                                                   "source": f"resources/{model.fmu}",
                                                   "implementation": "CoSimulation"})
    connectors, used = ET.SubElement(comp, "ssd:Connectors"), set()
    for v in model.variables.values():
        if v.causality not in ("input", "output"):
            continue
        kind = ET.SubElement(ET.SubElement(connectors, "ssd:Connector", name=v.name, kind=v.causality), f"ssc:{v.type}")
        if v.type == "Real" and v.unit in model.units:
            kind.set("unit", v.unit)
            used.add(v.unit)
    if bound:
        ET.SubElement(ET.SubElement(comp, "ssd:ParameterBindings"), "ssd:ParameterBinding",
                      source=f"resources/{model.name}.ssv")
    return used


def _system_structure(models: list[_Model], bound: set[str], step_size: float, stop_time: float) -> bytes:
    """SystemStructure.ssd: the two components, the connections, the units, the default experiment."""
    root = ET.Element("ssd:SystemStructureDescription", {
        **{f"xmlns:{p}": uri for p, uri in NAMESPACES.items() if p != "ssv"},
        "version": "1.0", "name": "PPRSystem", "generationTool": "sctm-cosim"})
    system = ET.SubElement(root, "ssd:System", name="PPRSystem", description=(
        "PPRPlant closed by PPRController: the state to the controller, the forces to the plant"))
    elements, used = ET.SubElement(system, "ssd:Elements"), set()
    for m in models:
        used |= _component(elements, m, m.name in bound)
    connections = ET.SubElement(system, "ssd:Connections")
    for start, out, end, inp in CONNECTIONS:
        ET.SubElement(connections, "ssd:Connection", startElement=start, startConnector=out,
                      endElement=end, endConnector=inp)
    if used:   # the schema wants at least one Unit in Units
        units = ET.SubElement(root, "ssd:Units")
        for name in sorted(used):
            attrs = next(m.units[name] for m in models if name in m.units)
            ET.SubElement(ET.SubElement(units, "ssc:Unit", name=name), "ssc:BaseUnit", attrs)
    experiment = ET.SubElement(root, "ssd:DefaultExperiment", startTime="0.0", stopTime=repr(stop_time))
    annotation = ET.SubElement(ET.SubElement(experiment, "ssd:Annotations"), "ssc:Annotation",
                               type="com.opensimulationplatform")
    ET.SubElement(ET.SubElement(annotation, "osp:Algorithm"), "osp:FixedStepAlgorithm", baseStepSize=repr(step_size))
    return _xml(root)


def _xml(root: ET.Element) -> bytes:
    ET.indent(root)
    text: bytes = ET.tostring(root, encoding="utf-8", xml_declaration=True)
    return text + b"\n"


def _archive(files: dict[str, bytes]) -> bytes:
    """The zip archive, byte for byte the same for the same content (fixed dates); the FMUs, zip
    archives themselves, are stored, the XML files deflated."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        for name, data in files.items():
            info = zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_STORED if name.endswith(".fmu") else zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            archive.writestr(info, data)
    return buffer.getvalue()


def write_system_ssp(directory: str | Path, plant_fmu: str | Path, controller_fmu: str | Path,
                     parameters: Mapping[str, ParameterValue] | None = None, overwrite: bool = False, *,
                     step_size: float = 1e-3, stop_time: float = 20.0) -> Path:
    """Write ``directory/PPRSystem.ssp``: ``plant_fmu`` (a PPRPlant.fmu) closed by
    ``controller_fmu`` (a PPRController.fmu), and return its path.

    ``parameters`` (name -> value, of the variable's type: float, int, bool) are start values:
    each goes to every component with a parameter of that name (``x0`` .. ``omega0`` and
    ``step_size`` to the plant, the laws' gains, goal and limits to the controller, the robot's
    ``m_x`` .. ``d_theta`` to both) or with an input no connection drives (``controller``, the
    law at the start; a tool changes it during the run). They are written as one parameter set
    per component (``resources/plant.ssv``, ``resources/controller.ssv``), bound to it; the FMUs
    check the values when the tool initialises them. Without parameters the FMUs' own start
    values hold (Case 1's start, law 1). ``step_size`` (s) is the fixed communication step the
    default experiment asks of libcosim, ``stop_time`` (s) its end. The FMUs may be FMI 2.0 or
    FMI 3.0 ones (SSP gives their types the same names); libcosim runs FMI 2.0 FMUs only.

    Raises FileExistsError if the file exists and ``overwrite`` is false, FileNotFoundError for a
    missing FMU, ValueError for a file that is not the FMU it should be, an unknown parameter or a
    bad step, TypeError for a value of the wrong type. The archive is written atomically.
    """
    target = Path(directory) / SSP_NAME
    if target.exists() and not overwrite:
        raise FileExistsError(f"{target} already exists; pass --force (overwrite=True) to replace it")
    for label, value in (("step_size", step_size), ("stop_time", stop_time)):
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"{label} = {value}: must be a positive number of seconds")
    models = [_read_model(plant_fmu, PLANT, "PPRPlant.fmu"),
              _read_model(controller_fmu, CONTROLLER, "PPRController.fmu")]
    _check_connectors(*models)
    routed = {k: v for k, v in _route(parameters or {}, models).items() if v}
    files = {"SystemStructure.ssd": _system_structure(models, set(routed), float(step_size), float(stop_time))}
    files.update({f"resources/{name}.ssv": _parameter_set(name, values) for name, values in routed.items()})
    files.update({f"resources/{m.fmu}": m.path.read_bytes() for m in models})
    Path(directory).mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(target, _archive(files))
    return target
