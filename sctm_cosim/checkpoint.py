"""GA checkpoints: one file that lets ``run_ga(..., resume=True)`` continue a run exactly.

File format (version 3)
-----------------------
::

    MAGIC               19 bytes  b"SCTM-GA-CHECKPOINT\\n"
    version             4 bytes   big-endian unsigned, CHECKPOINT_VERSION
    payload length      8 bytes   big-endian unsigned
    sha256              32 bytes  of version + length + payload
    payload             pickle (protocol 5) of plain data only

The header lets a reader tell apart "not a checkpoint" (bad magic), "written by another
format version", "truncated" (fewer payload bytes than the header promises) and "corrupt"
(the digest does not match).  The payload holds only built-in types (dict, list, tuple,
str, bytes, int, float, bool, None): genes are ``int8`` bytes, evaluations and logbook
records are dicts.  It is read by an unpickler that refuses every class or function
reference, so loading a checkpoint cannot run code even if the file was tampered with,
and the file does not depend on DEAP's or numpy's pickling internals.

The scenario fingerprint is the sha256 of ``scenario.to_toml()`` of the scenario with the
GA's ``generations``, ``seed`` and ``checkpoint_every`` set to fixed values: those three
do not change what a generation of the "paper" profile computes, so such a run can be
extended (more generations) or checkpointed at another interval.  Every run stores the
generations it was started with in ``settings["target_generations"]``: a resume without
generations runs to them (so the resume command a run prints needs none), and an "sctm"
run, whose budget is its generations, refuses others.  The seed is checked on its own so the message can say so.  The scenario's TOML is stored too, so a refusal names the fields that differ.

Files are written atomically: a temporary file in the same directory, flushed and
fsync'ed, then ``os.replace`` over the target (and the directory fsync'ed), so a crash
or a signal while writing leaves the previous checkpoint intact.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import pickle
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import tomllib

from .atomic import atomic_write_bytes
from .scenario import Scenario

MAGIC = b"SCTM-GA-CHECKPOINT\n"
CHECKPOINT_VERSION = 3
"""2: the "paper" profile's mutation draws by geometric skipping and "sctm" has the hold move
(a version-1 run would continue with other operators); "sctm" runs store their budget.
3: "sctm" restarts a population stuck in an obstacle (a version-2 run may have passed a
generation where this version restarts), and both profiles evaluate the laws in their
inverse-dynamics form, which differs from version 2's in the last bits."""
_HEADER = struct.Struct(">IQ32s")
_HEADER_SIZE = len(MAGIC) + _HEADER.size

_WHAT_TO_DO = ("delete it (or pass another checkpoint path) and start a fresh run without resume, "
               "or resume from a backup copy")


class CheckpointError(RuntimeError):
    """A checkpoint that cannot be used; the message says what is wrong and what to do."""

    def __init__(self, path: str | Path, problem: str, advice: str = _WHAT_TO_DO):
        self.path = Path(path)
        self.problem = problem
        super().__init__(f"checkpoint {path}: {problem}; {advice}")


@dataclass
class CheckpointData:
    """Everything needed to continue a GA run after ``generation`` (plain data only).

    ``population`` and ``hall_of_fame`` are lists of ``(genes, evaluation)`` with genes as
    int8 bytes and the evaluation as a dict of ``Evaluation`` fields; ``population`` is in
    the GA's order (elites first), ``hall_of_fame`` best first.  ``rng_state`` is
    ``random.Random.getstate()`` after the generation's variation.
    """

    fingerprint: str
    scenario_toml: str
    scenario_name: str
    profile: str
    seed: int
    generation: int
    rng_state: tuple[Any, ...]   # random.Random.getstate()
    population: list[tuple[bytes, dict[str, Any]]]
    hall_of_fame: list[tuple[bytes, dict[str, Any]]]
    logbook: list[dict[str, Any]]
    evaluations: int
    failed: int
    wall_time: float
    settings: dict[str, Any] = field(default_factory=dict)


# --------------------------------------------------------------------------- fingerprint


def _normalised(scenario: Scenario) -> Scenario:
    ga = dataclasses.replace(scenario.ga, generations=1, seed=0, checkpoint_every=1)
    return scenario.with_overrides(ga=ga)


def normalised_toml(scenario: Scenario) -> str:
    """The scenario's TOML with ga.generations, ga.seed and ga.checkpoint_every set to fixed
    values: what a checkpoint stores and fingerprints."""
    return _normalised(scenario).to_toml()


def fingerprint_of(toml: str) -> str:
    """sha256 (hex) of a normalised scenario's TOML."""
    return hashlib.sha256(toml.encode()).hexdigest()


def scenario_fingerprint(scenario: Scenario) -> str:
    """sha256 (hex) of the scenario's TOML, ignoring ga.generations, ga.seed, ga.checkpoint_every."""
    return fingerprint_of(normalised_toml(scenario))


def _flatten(value: Any, prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    if isinstance(value, dict):
        for k, v in value.items():
            out |= _flatten(v, f"{prefix}.{k}" if prefix else str(k))
    elif isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
        for i, v in enumerate(value):
            out |= _flatten(v, f"{prefix}[{i}]")
    else:
        out[prefix] = value
    return out


def _differences(stored_toml: str, scenario: Scenario) -> list[str]:
    try:
        old = _flatten(tomllib.loads(stored_toml))
    except tomllib.TOMLDecodeError:
        return []
    new = _flatten(_normalised(scenario).to_dict())
    keys = sorted(set(old) | set(new))
    return [k for k in keys if old.get(k, "<missing>") != new.get(k, "<missing>")]


# --------------------------------------------------------------------------- writing


def encode_checkpoint(data: CheckpointData) -> bytes:
    """The checkpoint file's bytes for ``data``."""
    payload = pickle.dumps(dataclasses.asdict(data), protocol=5)
    digest = hashlib.sha256(struct.pack(">IQ", CHECKPOINT_VERSION, len(payload)) + payload).digest()
    return MAGIC + _HEADER.pack(CHECKPOINT_VERSION, len(payload), digest) + payload


def save_checkpoint(path: str | Path, data: CheckpointData) -> Path:
    """Write ``data`` to ``path`` atomically (temp file in the same directory, fsync, os.replace)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(path, encode_checkpoint(data))
    return path


# --------------------------------------------------------------------------- reading


class _PlainUnpickler(pickle.Unpickler):
    """Unpickles built-in containers and scalars only; any class reference is refused."""

    def find_class(self, module: str, name: str) -> Any:
        raise pickle.UnpicklingError(f"refers to {module}.{name}; a checkpoint holds plain data only")


def decode_checkpoint(blob: bytes, path: str | Path = "<bytes>") -> CheckpointData:
    """Check the header, version, length and digest of a checkpoint's bytes and decode it."""
    if len(blob) < len(MAGIC):
        if MAGIC.startswith(blob):
            raise CheckpointError(path, f"truncated: only {len(blob)} bytes, shorter than the header")
        raise CheckpointError(path, "not an sctm-cosim GA checkpoint (no SCTM-GA-CHECKPOINT header)")
    if not blob.startswith(MAGIC):
        raise CheckpointError(path, "not an sctm-cosim GA checkpoint (no SCTM-GA-CHECKPOINT header)")
    if len(blob) < _HEADER_SIZE:
        raise CheckpointError(path, f"truncated: {len(blob)} bytes, shorter than the {_HEADER_SIZE}-byte header")
    version, length, digest = _HEADER.unpack_from(blob, len(MAGIC))
    if version != CHECKPOINT_VERSION:
        raise CheckpointError(
            path, f"wrong format version {version}: this sctm-cosim reads checkpoint version "
                  f"{CHECKPOINT_VERSION}",
            "resume it with the sctm-cosim release that wrote it, or start a fresh run without resume")
    payload = blob[_HEADER_SIZE:]
    if len(payload) < length:
        raise CheckpointError(path, f"truncated: the header promises {length} payload bytes, "
                                    f"the file has {len(payload)} (was the write cut short?)")
    if len(payload) > length:
        raise CheckpointError(path, f"corrupt: {len(payload) - length} unexpected bytes after the payload")
    if hashlib.sha256(struct.pack(">IQ", version, length) + payload).digest() != digest:
        raise CheckpointError(path, "corrupt: the payload's sha256 does not match the header "
                                    "(the file was damaged or modified)")
    try:
        raw = _PlainUnpickler(io.BytesIO(payload)).load()
    except Exception as exc:
        raise CheckpointError(path, f"corrupt: the payload cannot be decoded ({exc})") from None
    if not isinstance(raw, dict):
        raise CheckpointError(path, "corrupt: the payload is not a checkpoint record")
    names = {f.name for f in dataclasses.fields(CheckpointData)}
    missing = sorted(n for n in names if n not in raw and n != "settings")
    if missing:
        raise CheckpointError(path, f"corrupt: the payload lacks {', '.join(missing)}")
    return CheckpointData(**{k: v for k, v in raw.items() if k in names})


def read_checkpoint(path: str | Path) -> CheckpointData:
    """Read and verify a checkpoint file (no scenario check); raises CheckpointError."""
    try:
        blob = Path(path).read_bytes()
    except FileNotFoundError:
        raise CheckpointError(path, "does not exist",
                              "run without resume to start a new run that writes it") from None
    except OSError as exc:
        raise CheckpointError(path, f"cannot be read ({exc.strerror or exc})",
                              "check the path and its permissions") from None
    return decode_checkpoint(blob, path)


def load_checkpoint(path: str | Path, scenario: Scenario, *, profile: str | None = None,
                    seed: int | None = None) -> CheckpointData:
    """Read a checkpoint and check it belongs to ``scenario`` (and ``profile``/``seed`` if given).

    Raises CheckpointError naming the problem: missing, not a checkpoint, wrong version,
    truncated, corrupt, another scenario (with the differing fields), another profile or seed.
    """
    return check_checkpoint(read_checkpoint(path), path, scenario, profile=profile, seed=seed)


def check_checkpoint(data: CheckpointData, path: str | Path, scenario: Scenario, *, profile: str | None = None,
                     seed: int | None = None) -> CheckpointData:
    """``load_checkpoint``'s checks on checkpoint ``data`` already read from ``path``; returns it."""
    fingerprint = scenario_fingerprint(scenario)
    if data.fingerprint != fingerprint:
        diff = _differences(data.scenario_toml, scenario)
        shown = ", ".join(diff[:6]) + (f" and {len(diff) - 6} more" if len(diff) > 6 else "")
        raise CheckpointError(
            path, f"belongs to another scenario ('{data.scenario_name}', fingerprint "
                  f"{data.fingerprint[:12]}, not {fingerprint[:12]} of "
                  f"'{scenario.name}' from {scenario.source})" + (f"; differing fields: {shown}" if shown else ""),
            "resume with the scenario file that started the run, or start a fresh run without resume")
    if profile is not None and data.profile != profile:
        raise CheckpointError(path, f"was written with GA profile '{data.profile}', not '{profile}'",
                              f"resume with profile='{data.profile}', or start a fresh run")
    if seed is not None and data.seed != seed:
        raise CheckpointError(path, f"was written with seed {data.seed}, not {seed}",
                              f"resume with seed={data.seed} (or seed=None), or start a fresh run")
    n = scenario.gene_count
    for genes, _ in data.population + data.hall_of_fame:
        if len(genes) != n:
            raise CheckpointError(path, f"corrupt: a chromosome has {len(genes)} genes, the scenario {n}")
    return data
