"""Start values carried inside an FMU: ``resources/start_values.txt`` and modelDescription.xml.

An importer sets only the values it is given, and the binary starts from the compiled starts of
its variable table. So an FMU that must run a trained policy (``export-fmu --policy``) without
any start value from its user carries them itself: the shared FMI layer reads
``resources/start_values.txt`` (one ``name = value`` a line) when an instance is created and
applies it at every reset, and the modelDescription.xml's ``start`` attributes of those
variables are rewritten to the same text, so the XML and the binary agree.

Every value is checked before anything is written: its variable must be a parameter of the FMU
(names, types and causality are read from the FMU's own modelDescription.xml), and the FMU
itself must initialise with the values (its declared ranges and its initialisation's checks).
"""

from __future__ import annotations

import difflib
import math
import numbers
import re
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Mapping
from xml.sax.saxutils import quoteattr

from .atomic import atomic_write_bytes

if TYPE_CHECKING:
    from .policy import Policy
    from .scenario import Scenario

START_FILE = "resources/start_values.txt"
"""The file in an FMU that the FMI layer reads at instantiation (START_FILE_NAME of fmi_core.h)."""
MODEL_DESCRIPTION = "modelDescription.xml"

StartValues = Mapping[str, float | int | bool]

_KINDS = {"Real": "Real", "Float64": "Real", "Integer": "Integer", "Int32": "Integer", "Boolean": "Boolean"}
"""fmpy's type names (FMI 2.0 and 3.0) of the variable types our FMUs have."""


class StartValueError(ValueError):
    """A start value an FMU cannot carry; the message names the variable and the fix."""


@dataclass(frozen=True)
class Parameter:
    """What a start value's check needs of one variable of the modelDescription.xml."""

    name: str
    kind: str          # Real, Integer or Boolean
    causality: str
    variability: str
    start: str | None  # the start attribute as written


def read_variables(fmu: str | Path) -> dict[str, Parameter]:
    """The FMU's variables by name, from its modelDescription.xml (FMI 2.0 or 3.0)."""
    from fmpy import read_model_description

    md = read_model_description(str(fmu), validate=False)
    out: dict[str, Parameter] = {}
    for v in md.modelVariables:
        start = v.start if v.start is None else str(v.start)
        out[v.name] = Parameter(v.name, _KINDS.get(v.type, v.type), v.causality or "local",
                                v.variability or "continuous", start)
    return out


def value_text(p: Parameter, value: object) -> str:
    """``value`` as start_values.txt and the XML write it (the same text in both): a float as
    Python's repr (read back to the same double), an integer in decimal, a Boolean as true/false;
    StartValueError if the value does not fit the variable's type."""
    where = f"start value {p.name} = {value!r}"
    if p.kind == "Real":
        if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
            raise StartValueError(f"{where}: {p.name} is a Real parameter: give a finite number")
        return repr(float(value))
    if p.kind == "Integer":
        if isinstance(value, numbers.Real) and not isinstance(value, numbers.Integral) and math.isfinite(value) \
                and float(value).is_integer():
            value = int(float(value))
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            raise StartValueError(f"{where}: {p.name} is an Integer parameter: give a whole number")
        if not -2**31 <= int(value) < 2**31:
            raise StartValueError(f"{where}: {p.name} is a 32-bit Integer: give a number in [-2^31, 2^31)")
        return str(int(value))
    if p.kind == "Boolean":
        if isinstance(value, bool) or (isinstance(value, numbers.Integral) and int(value) in (0, 1)):
            return "true" if value else "false"
        raise StartValueError(f"{where}: {p.name} is a Boolean parameter: give true or false")
    raise StartValueError(f"{where}: {p.name} is of type {p.kind}, which no start value here can set")


def start_texts(variables: Mapping[str, Parameter], values: StartValues, fmu_name: str) -> dict[str, str]:
    """Each value's text (``value_text``) after checking that its variable is a parameter of the
    FMU; StartValueError naming the first one that is not, with the names it may have meant."""
    texts: dict[str, str] = {}
    for name, value in values.items():
        p = variables.get(name)
        if p is None:
            near = difflib.get_close_matches(name, list(variables), n=3)
            hint = f" (did you mean {', '.join(near)}?)" if near else ""
            raise StartValueError(f"start value {name}: {fmu_name} has no variable {name!r}{hint}: use a "
                                  "parameter's name as its modelDescription.xml spells it")
        if p.causality != "parameter" or p.variability not in ("fixed", "tunable"):
            raise StartValueError(f"start value {name}: {name!r} is {'an' if p.causality[0] in 'aeiou' else 'a'} "
                                  f"{p.causality} of {fmu_name}, not a parameter: only parameters take a "
                                  "start value that the FMU carries")
        texts[name] = value_text(p, value)
    return texts


def start_file_text(texts: Mapping[str, str], origin: str = "") -> str:
    """resources/start_values.txt for these values: a comment, then one ``name = value`` a line."""
    head = ["# Start values of this FMU's parameters: read by the FMU when it is instantiated, over its",
            "# compiled defaults, and restored by every reset (one `name = value` a line; '#' comments)."]
    if origin:
        head.append(f"# Written by sctm-cosim export-fmu: {origin}")
    return "\n".join([*head, *(f"{n} = {t}" for n, t in texts.items()), ""])


_ATTRS = r'(?:\s+[\w:.-]+\s*=\s*"[^"]*")*'
_FMI2_VARIABLE = re.compile(r"(<ScalarVariable\b" + _ATTRS + r"\s*>)(.*?)(</ScalarVariable\s*>)", re.S)
_FMI3_VARIABLE = re.compile(r"<(Float64|Int32|Boolean)\b(" + _ATTRS + r")(\s*/?>)")
_TYPE_ELEMENT = re.compile(r"<(Real|Integer|Boolean)\b(" + _ATTRS + r")(\s*/?>)")
_NAME = re.compile(r'\sname\s*=\s*"([^"]*)"')
_START = re.compile(r'(\sstart\s*=\s*)"[^"]*"')


def _unescape(text: str) -> str:
    from xml.sax.saxutils import unescape

    return unescape(text, {"&quot;": '"', "&apos;": "'"})


def _with_start(attrs: str, text: str, name: str) -> str:
    """The attributes with their start attribute set to ``text`` (a parameter always has one)."""
    new, n = _START.subn(lambda m: m.group(1) + quoteattr(text), attrs, count=1)
    if n != 1:
        raise StartValueError(f"modelDescription.xml: the variable {name!r} has no start attribute to set")
    return new


def rewrite_model_description(xml: str, texts: Mapping[str, str]) -> str:
    """modelDescription.xml (FMI 2.0 or 3.0) with the start attributes of ``texts``' variables
    set to their texts, every other byte as it was."""
    done: set[str] = set()

    def wanted(attrs: str) -> str | None:
        """The variable's name if ``texts`` sets it (and then it is done), else None."""
        found = _NAME.search(attrs)
        name = _unescape(found.group(1)) if found else ""
        if name not in texts:
            return None
        done.add(name)
        return name

    def variable2(m: re.Match[str]) -> str:
        name = wanted(m.group(1))
        if name is None:
            return m.group(0)
        body = _TYPE_ELEMENT.sub(lambda t: f"<{t.group(1)}{_with_start(t.group(2), texts[name], name)}{t.group(3)}",
                                 m.group(2), count=1)
        return f"{m.group(1)}{body}{m.group(3)}"

    def variable3(m: re.Match[str]) -> str:
        name = wanted(m.group(2))
        if name is None:
            return m.group(0)
        return f"<{m.group(1)}{_with_start(m.group(2), texts[name], name)}{m.group(3)}"

    version = re.search(r'fmiVersion\s*=\s*"([^"]*)"', xml)
    if version is None:
        raise StartValueError("modelDescription.xml has no fmiVersion: it is not an FMI model description")
    if version.group(1).startswith("2."):
        out = _FMI2_VARIABLE.sub(variable2, xml)
    else:
        out = _FMI3_VARIABLE.sub(variable3, xml)
    missing = sorted(set(texts) - done)
    if missing:
        raise StartValueError(f"modelDescription.xml: no variable element for {', '.join(missing)}")
    return out


def fmu_with_start_values(source: str | Path, texts: Mapping[str, str], origin: str = "") -> bytes:
    """The bytes of ``source`` (an FMU) with START_FILE holding ``texts`` (checked values, see
    ``start_texts``) and its modelDescription.xml's start attributes set to them; every other
    entry (binaries, sources) is copied as it is, with its name, date and attributes."""
    import io

    buffer = io.BytesIO()
    with zipfile.ZipFile(source) as zin, zipfile.ZipFile(buffer, "w") as zout:
        infos = [i for i in zin.infolist() if i.filename not in (START_FILE, "resources/")]
        md_info = next((i for i in infos if i.filename == MODEL_DESCRIPTION), None)
        if md_info is None:
            raise StartValueError(f"{source} has no {MODEL_DESCRIPTION}: it is not an FMU")
        has_folders = any(i.is_dir() for i in infos)
        for info in infos:
            data = zin.read(info)
            if info is md_info:
                data = rewrite_model_description(data.decode("utf-8"), texts).encode("utf-8")
            zout.writestr(info, data)
        if has_folders:   # the archive lists its folders: list resources/ too
            folder = zipfile.ZipInfo("resources/", date_time=md_info.date_time)
            folder.external_attr = (0o40755 << 16) | 0x10
            zout.writestr(folder, b"")
        entry = zipfile.ZipInfo(START_FILE, date_time=md_info.date_time)
        entry.compress_type = md_info.compress_type
        entry.external_attr = 0o100644 << 16
        zout.writestr(entry, start_file_text(texts, origin).encode("utf-8"))
    return buffer.getvalue()


def check_start_values(values: StartValues) -> None:
    """StartValueError with PPRSCTM's own reason if it does not initialise with ``values`` (its
    declared ranges, its initialisation's checks: the same checks as the file's at instantiation)."""
    from .fmus import FMUError, FMUInstance, fmu_path

    with FMUInstance(fmu_path("PPRSCTM"), instance_name="export_check") as inst:
        try:
            inst.start(dict(values), stop_time=None)
        except FMUError as exc:
            reason = re.sub(r"^\[\w+\] ", "", str(exc).split("returned status 3: ", 1)[-1])
            raise StartValueError(f"PPRSCTM.fmu refuses these start values: {reason}") from None


def write_fmu_with_start_values(source: str | Path, target: str | Path, values: StartValues,
                                origin: str = "") -> None:
    """``source`` with ``values`` built in (``fmu_with_start_values``), written atomically to ``target``."""
    texts = start_texts(read_variables(source), values, Path(source).name)
    atomic_write_bytes(target, fmu_with_start_values(source, texts, origin))


def export_start_values(scenario: Scenario | None = None, policy: Policy | None = None) -> dict[str, float | int | bool]:
    """PPRSCTM's start values for ``export-fmu --scenario/--policy``: the scenario's
    (``evaluation.fmu_start_values``; with a policy, without its robustness measures: the twin
    replays the input's law, not a policy's), then the policy's; StartValueError if the policy
    cannot run with them: it chooses the law at the sample instants (sample_period > 0); the
    FMU's own starts stand in for a missing scenario."""
    from .fmus import fmu_path

    values: dict[str, float | int | bool] = {}
    if scenario is not None:
        from .evaluation import fmu_start_values

        values.update(fmu_start_values(scenario if policy is None else scenario.without_robustness()))
    if policy is None:
        return values
    values.update(policy.fmu_parameters())
    defaults = read_variables(fmu_path("PPRSCTM"))
    where = f"the scenario {scenario.source}" if scenario is not None else "PPRSCTM.fmu's default"

    def current(name: str) -> float:
        start = defaults[name].start
        return float(values[name]) if name in values else float(start if start is not None else "nan")

    if not current("sample_period") > 0:
        raise StartValueError(f"--policy needs sample_period > 0 (the policy chooses the law at the sample "
                              f"instants), but {where} has sample_period = {current('sample_period')!r}: "
                              "give a --scenario whose time.sample_period is > 0")
    return values
