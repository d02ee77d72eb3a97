"""Property-based fuzzing of the FMI 2.0 Co-Simulation interface of both FMUs.

Random sequences of FMI calls (instantiate with wrong GUIDs / types / names,
setupExperiment with odd times, enter / exit initialisation, get / set of any
type with valid, out-of-range and wrong-type value references and NaN / Inf /
huge / negative / zero / normal values, controller indices -5 .. 10, doStep
with odd communication points and step sizes, get / set / free / serialise /
deserialise of FMU states with truncated, extended and bit-flipped bytes,
terminate, reset, debug logging) are driven through the ctypes loader of
conftest.py.  After every call:

* the status is fmi2OK, fmi2Warning, fmi2Discard or fmi2Error;
* every fmi2Error comes with a new message of category logStatusError that
  names the function;
* a small reference state machine (Instantiated -> InitializationMode ->
  StepComplete -> Terminated, Error after any fmi2Error; the allowed-call
  masks of FMI 2.0 / fmi2_layer.c's BEGIN(...)) predicts the state: a call
  it forbids must return fmi2Error, and so must arguments that are invalid
  whatever the model (NaN / Inf times, h <= 0, wrong current time, unknown or
  wrong-type value references, non-finite or out-of-range values, setting an
  output, a fixed parameter after initialisation, short / long serialised
  states);
* Real values read with fmi2OK are finite.

After every sequence fmi2Reset returns fmi2OK and a standard run (10 steps of
0.01 s, controller 1 / fx = 1) is finite and equals a fresh instance's bit
for bit.

Separately: an accepted (deserialised) state must be as valid as one made by
fmi2GetFMUstate (a real model state, finite time and outputs); doStep must
not run unbounded (checked in a child process with a timeout, since a hang
cannot be caught in-process); and a child process replays a few thousand
seeded random calls, corrupted states included, so that a segfault or a
sanitizer report is a failed test, not a dead pytest.

Calls that would integrate for an unbounded time (huge h against the
internal step or sample period, or steps lost in rounding at a huge time)
are not made in-process; they are counted as "skipped (unbounded)".

Run with ``pytest -s`` to see the number of FMI calls executed.
"""

from __future__ import annotations

import ctypes
import json
import math
import os
import random
import struct
import subprocess
import sys
import time
from collections import Counter

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from conftest import (FMU_NAMES, ROOT, SNAPSHOT_RUN_AT, TESTS, Instance, RawFMU, bits, fmi2CoSimulation,
                      fmi2ModelExchange, resealed)

# ---------------------------------------------------------------- reference state machine

INST, INIT, STEP, FAILED, TERM, ERR = 1, 2, 4, 8, 16, 32
STATE_NAMES = {INST: "Instantiated", INIT: "InitializationMode", STEP: "StepComplete", FAILED: "StepFailed",
               TERM: "Terminated", ERR: "Error"}
ANY = INST | INIT | STEP | FAILED | TERM | ERR
GET = INIT | STEP | FAILED | TERM | ERR
SET = INST | INIT | STEP

# Where FMI 2.0 (section 4.2.4, the Co-Simulation state machine) allows each call.
ALLOWED = {
    "fmi2SetDebugLogging": ANY,
    "fmi2SetupExperiment": INST,
    "fmi2EnterInitializationMode": INST,
    "fmi2ExitInitializationMode": INIT,
    "fmi2Terminate": STEP | FAILED,
    "fmi2Reset": ANY,
    "fmi2GetReal": GET, "fmi2GetInteger": GET, "fmi2GetBoolean": GET,
    "fmi2SetReal": SET, "fmi2SetInteger": SET, "fmi2SetBoolean": SET,
    "fmi2DoStep": STEP,
    "fmi2GetFMUstate": ANY, "fmi2SetFMUstate": ANY, "fmi2FreeFMUstate": ANY,
    "fmi2SerializedFMUstateSize": ANY, "fmi2SerializeFMUstate": ANY, "fmi2DeSerializeFMUstate": ANY,
}

TIME_EPS = 1e-9          # PPR_TIME_EPS: the layer's tolerance on currentCommunicationPoint
HEADER = SNAPSHOT_RUN_AT  # bytes of a serialised state before its Run (magic, version, size, GUID, checksum)
OFF_STATE, OFF_TIME = HEADER, HEADER + 16   # Run.state (uint32) and ModelData.time (double) in a serialised state
MAX_INTERNAL_STEPS = 20_000    # doStep calls needing more RK4 steps / samples are not made in-process

NAN, INF = float("nan"), float("inf")
SPECIAL_REALS = [NAN, INF, -INF, 1e308, -1e308, 1.7976931348623157e308, 5e-324, -5e-324, 1e-300, 0.0, -0.0,
                 1.0, -1.0, 0.5, 1e-6, 1e-9, 1e6, 3.0, -7.25]
SPECIAL_INTS = [0, 1, 2, 3, 4, -1, -5, 10, 8, 9, 2**31 - 1, -2**31]
TIMES = [0.0, 0.0, 1.0, -3.5, 1e6, 1e17, 1e300, -1e300, NAN, INF, -INF, 5e-324]
STEPS = [0.01, 0.01, 0.001, 0.025, 0.0, -0.0, -0.01, NAN, INF, -INF, 1e300, 1e6, 1e-12, 5e-324]
CATEGORIES = [b"logStatusError", b"logStatusWarning", b"logCalls", b"logNoSuchCategory", b""]

COUNTS: Counter = Counter()


class Violation(AssertionError):
    pass


# ---------------------------------------------------------------- choices: hypothesis or a seeded RNG

class HypChooser:
    """Draws from hypothesis (so failures shrink)."""

    def __init__(self, data) -> None:
        self.data = data

    def int(self, lo: int, hi: int) -> int:
        return self.data.draw(st.integers(lo, hi))

    def pick(self, seq):
        return self.data.draw(st.sampled_from(seq))

    def uniform(self, lo: float, hi: float) -> float:
        return self.data.draw(st.floats(lo, hi, allow_nan=False, allow_infinity=False))


class RandChooser:
    """Same interface from random.Random (for the child-process smoke run)."""

    def __init__(self, rng: random.Random) -> None:
        self.rng = rng

    def int(self, lo: int, hi: int) -> int:
        return self.rng.randint(lo, hi)

    def pick(self, seq):
        return seq[self.rng.randrange(len(seq))]

    def uniform(self, lo: float, hi: float) -> float:
        return self.rng.uniform(lo, hi)


# ---------------------------------------------------------------- the fuzzer

def _fmin(x) -> float:
    return float(x) if x is not None else -INF


def _fmax(x) -> float:
    return float(x) if x is not None else INF


class Fuzzer:
    """One instance, its reference model, and the random calls on it.

    ``state`` is the reference model's state (None: unknown, after a
    corrupted state was accepted and restored; the contract checks wait for
    the next fmi2Error, fmi2Reset or restore of a known state).
    """

    def __init__(self, fmu: RawFMU, ch, corrupt_body: bool = False) -> None:
        self.fmu, self.ch, self.corrupt_body = fmu, ch, corrupt_body
        self.lib = fmu.lib
        self.vars = fmu.md.modelVariables
        self.nvars = len(self.vars)
        self.by_vr = {v.valueReference: v for v in self.vars}
        self.vrs_of = {t: [v.valueReference for v in self.vars if v.type == t] for t in ("Real", "Integer", "Boolean")}
        self.trace: list[str] = []
        self.calls = 0
        self.skipped = 0
        self.inst = fmu.instantiate("fuzz")
        if not self.inst.c:
            raise Violation(f"valid fmi2Instantiate returned NULL: {self.inst.messages()}")
        self.state: int | None = INST
        self.tainted = False   # restored a corrupted (accepted) state: its values may be anything
        self.time: float | None = 0.0
        self.stop: float | None = None
        self.snaps: dict[int, tuple | None] = {}   # live FMU state address -> (state, time, stop) or None
        self.blobs: list[tuple[bytes, tuple | None]] = []

    # -- plumbing ------------------------------------------------------
    def fail(self, why: str) -> None:
        tail = "\n  ".join(self.trace[-25:])
        raise Violation(f"{self.fmu.name}: {why}\n  last calls:\n  {tail}\n  log: {self.inst.log[-6:]}")

    def call(self, fname: str, *args, show: str = "", invalid: str = "") -> int:
        """One FMI call with the per-call checks.  ``invalid``: why the
        arguments are invalid whatever the model (then fmi2Error is due)."""
        inst = self.inst
        before = len(inst.log)
        status = getattr(self.lib, fname)(inst.c, *args)
        self.calls += 1
        self.trace.append(f"{fname}({show}) -> {status}  [model state {STATE_NAMES.get(self.state, '?')}]")
        if status not in (0, 1, 2, 3):
            self.fail(f"{fname} returned {status}, not one of fmi2OK/Warning/Discard/Error")
        new = inst.log[before:]
        if status == 3 and not any(s == 3 and cat == "logStatusError" and fname in msg for s, cat, msg in new):
            self.fail(f"{fname} returned fmi2Error without a logStatusError message naming it (new log: {new})")
        if self.state is not None:
            if not self.state & ALLOWED[fname] and status != 3:
                self.fail(f"{fname} is forbidden in state {STATE_NAMES[self.state]} but returned {status}")
            elif invalid and status != 3:
                self.fail(f"{fname}({show}) returned {status}, expected fmi2Error: {invalid}")
        if status == 3:
            self.state = ERR
        return status

    def allowed(self, fname: str) -> bool:
        return self.state is not None and bool(self.state & ALLOWED[fname])

    # -- value references and values -----------------------------------
    def settable(self, typ: str) -> list[int]:
        fixed_ok = self.state in (INST, INIT)
        return [v.valueReference for v in self.vars if v.type == typ and v.causality != "output"
                and (fixed_ok or v.variability != "fixed")]

    def pick_vr(self, typ: str, for_set: bool = False) -> int:
        """Mostly a valid one of the type (settable now, for a set), else any
        variable (wrong type, output, fixed) or one that does not exist."""
        k = self.ch.int(0, 19)
        pool = self.settable(typ) if for_set and k < 12 else self.vrs_of[typ]
        if k < 16 and pool:
            return self.ch.pick(pool)
        if k < 18:
            return self.ch.int(0, self.nvars - 1)
        return self.ch.pick([self.nvars, self.nvars + 1, 4095, 2**31, 2**32 - 1])

    def value(self, vr: int, typ: str):
        """Mostly plausible for the variable, else NaN / Inf / huge / negative / zero / odd."""
        v = self.by_vr.get(vr)
        if v is not None and v.type != typ:
            v = None
        plausible = self.ch.int(0, 9) < 6
        if typ == "Real":
            if not plausible:
                return self.ch.pick(SPECIAL_REALS)
            start = float(v.start) if v is not None and v.start not in (None, "") else 0.0
            return start * self.ch.uniform(0.5, 2.0) if start else self.ch.uniform(-1.0, 1.0)
        if typ == "Integer":
            if not plausible:
                return self.ch.pick(SPECIAL_INTS) if self.ch.int(0, 1) else self.ch.int(-5, 10)
            lo = int(_fmin(v.min)) if v is not None and v.min is not None else 0
            hi = int(_fmax(v.max)) if v is not None and v.max is not None else 3
            return self.ch.int(lo, hi)
        return self.ch.int(0, 1) if plausible else self.ch.pick([2, -1, 255, 2**31 - 1, -2**31])

    def real(self) -> float:
        return self.ch.pick(SPECIAL_REALS) if self.ch.int(0, 2) == 0 else self.ch.uniform(-2.0, 2.0)

    def vr_problem(self, vrs, typ: str) -> str:
        for r in vrs:
            if r >= self.nvars:
                return f"value reference {r} does not exist"
            if self.by_vr[r].type != typ:
                return f"value reference {r} is {self.by_vr[r].type}, not {typ}"
        return ""

    def set_problem(self, vrs, vals, typ: str) -> str:
        p = self.vr_problem(vrs, typ)
        if p:
            return p
        for r, x in zip(vrs, vals):
            v = self.by_vr[r]
            if v.causality == "output":
                return f"{v.name} is an output"
            if v.causality == "parameter" and v.variability == "fixed" and self.state not in (INST, INIT):
                return f"{v.name} is a fixed parameter"
            if typ == "Real" and not math.isfinite(x):
                return f"{v.name} = {x} is not finite"
            if typ != "Boolean" and (x < _fmin(v.min) or x > _fmax(v.max)):
                return f"{v.name} = {x} is outside [{v.min}, {v.max}]"
        return ""

    # -- the operations ------------------------------------------------
    def op_set(self, typ: str, vrs=None, vals=None) -> None:
        if vrs is None:
            n = self.ch.pick([1, 1, 1, 2, 3, 0])
            vrs = [self.pick_vr(typ, for_set=True) for _ in range(n)]
            vals = [self.value(r, typ) for r in vrs]
        n = len(vrs)
        if n == 0 and self.ch.int(0, 1):
            a_vr = a_val = None
        else:
            a_vr = (ctypes.c_uint * max(n, 1))(*vrs)
            a_val = (ctypes.c_double if typ == "Real" else ctypes.c_int) * max(n, 1)
            a_val = a_val(*vals)
        self.call(f"fmi2Set{typ}", a_vr, n, a_val, show=f"{vrs}, {vals}",
                  invalid=self.set_problem(vrs, vals, typ) if self.allowed(f"fmi2Set{typ}") else "")

    def op_get(self, typ: str, vrs=None) -> list | None:
        if vrs is None:
            vrs = [self.pick_vr(typ) for _ in range(self.ch.int(0, 4))]
        n = len(vrs)
        a_vr = (ctypes.c_uint * max(n, 1))(*vrs)
        a_val = ((ctypes.c_double if typ == "Real" else ctypes.c_int) * max(n, 1))()
        status = self.call(f"fmi2Get{typ}", a_vr, n, a_val, show=f"{vrs}", invalid=self.vr_problem(vrs, typ))
        if status != 0:
            return None
        vals = list(a_val)[:n]
        if typ == "Real" and not self.tainted:
            bad = [(self.by_vr[r].name, x) for r, x in zip(vrs, vals) if not math.isfinite(x)]
            if bad:
                self.fail(f"fmi2GetReal returned fmi2OK with non-finite values {bad}")
        return vals

    def op_setup(self, start=None, stop=None, random_stop: bool = True) -> None:
        start = self.ch.pick(TIMES) if start is None else start
        if stop is None and random_stop and self.ch.int(0, 1):
            stop = self.ch.pick([start + 1.0, start + 0.05, start, start - 1.0, NAN, INF, 1e300])
        invalid = ""
        if not math.isfinite(start):
            invalid = "startTime is not finite"
        elif stop is not None and not (math.isfinite(stop) and stop >= start):
            invalid = "stopTime is not finite or < startTime"
        tol_def = self.ch.int(0, 1)
        status = self.call("fmi2SetupExperiment", tol_def, self.ch.pick([1e-6, 0.0, -1.0, NAN]), start,
                           int(stop is not None), 0.0 if stop is None else stop,
                           show=f"start={start}, stop={stop}", invalid=invalid if self.allowed("fmi2SetupExperiment") else "")
        if status == 0 and self.state is not None:
            self.time, self.stop = start, stop

    def op_simple(self, fname: str) -> None:
        status = self.call(fname)
        if status == 0 and self.state is not None:
            self.state = {"fmi2EnterInitializationMode": INIT, "fmi2ExitInitializationMode": STEP,
                          "fmi2Terminate": TERM, "fmi2Reset": INST}[fname]
        if fname == "fmi2Reset":
            if status != 0:
                self.fail("fmi2Reset did not return fmi2OK")
            self.state, self.time, self.stop, self.tainted = INST, 0.0, None, False

    def internal_work(self, t: float, h: float) -> float:
        """Upper bound of the RK4 steps / sample instants doStep(t, h) would take."""
        q = [self.fmu.vr("step_size")]
        if "sample_period" in self.fmu.vars:
            q.append(self.fmu.vr("sample_period"))
        vals = self.op_get("Real", q)
        if vals is None:
            return INF
        hmin = min([vals[0]] + [p for p in vals[1:] if p > 0.0])
        if hmin < 1e3 * math.ulp(abs(t) + abs(h)):   # steps lost in rounding: no progress
            return INF
        return h / hmin

    def op_do_step(self, t=None, h=None) -> None:
        if t is None:
            k = self.ch.int(0, 9)
            now = self.time if self.time is not None else 0.0
            if k < 6:
                t = now
            elif k < 9:
                t = [now + 0.4 * TIME_EPS, now + 0.1, now - 0.01][k - 6]
            else:
                t = self.ch.pick(TIMES)
            h = self.ch.pick(STEPS) if self.ch.int(0, 2) == 0 else self.ch.uniform(1e-4, 0.05)
        if self.state is None or self.tainted:
            self.skipped += 1          # restored a corrupted state: its sampler may make the step unbounded
            return
        invalid = ""
        if not (math.isfinite(h) and h > 0.0):
            invalid = "communicationStepSize must be finite and > 0"
        elif not math.isfinite(t):
            invalid = "currentCommunicationPoint is not finite"
        elif self.time is not None and abs(t - self.time) > 2 * TIME_EPS * max(1.0, abs(t)):
            invalid = f"the FMU is at t = {self.time!r}"
        elif self.stop is not None and t + h > self.stop + 2 * TIME_EPS * max(1.0, abs(t)):
            invalid = "t + h is past stopTime"
        if self.state == STEP and not invalid and self.internal_work(t, h) > MAX_INTERNAL_STEPS:
            self.skipped += 1
            self.trace.append(f"(skipped fmi2DoStep({t!r}, {h!r}): unbounded integration)")
            return
        status = self.call("fmi2DoStep", t, h, self.ch.int(0, 1), show=f"{t!r}, {h!r}",
                           invalid=invalid if self.allowed("fmi2DoStep") else "")
        if status == 0 and self.state is not None:
            self.time = t + h
        elif status == 3 and not invalid:
            self.time = None           # a failed integration leaves the last good time

    def live(self) -> int | None:
        return self.ch.pick(list(self.snaps)) if self.snaps else None  # insertion order: addresses vary by run

    def record(self) -> tuple | None:
        return None if self.state is None or self.tainted else (self.state, self.time, self.stop)

    def op_get_state(self) -> None:
        target = self.live() if self.ch.int(0, 2) == 0 else None
        rec = self.record()
        p = ctypes.c_void_p(target)
        status = self.call("fmi2GetFMUstate", ctypes.byref(p), show=f"*state={target}")
        if status == 0:
            self.snaps[p.value] = rec

    def op_set_state(self) -> None:
        s = self.live()
        if s is None:
            return self.op_get_state()
        status = self.call("fmi2SetFMUstate", s, show=f"{s}")
        if status == 0:
            rec = self.snaps[s]
            if rec is None:
                self.state = self.time = self.stop = None
                self.tainted = True
            else:
                self.state, self.time, self.stop = rec
                self.tainted = False
        elif self.state is not None:
            self.fail("fmi2SetFMUstate refused a live state")

    def op_free_state(self) -> None:
        s = self.live() if self.ch.int(0, 4) else None
        p = ctypes.c_void_p(s)
        status = self.call("fmi2FreeFMUstate", ctypes.byref(p), show=f"{s}")
        if status == 0 and s is not None:
            del self.snaps[s]
            if p.value is not None:
                self.fail("fmi2FreeFMUstate did not set *FMUstate to NULL")

    def op_serialize(self) -> None:
        s = self.live()
        if s is None:
            return
        size = ctypes.c_size_t()
        if self.call("fmi2SerializedFMUstateSize", s, ctypes.byref(size)) != 0:
            return
        n = size.value
        k = self.ch.int(0, 4)
        cap = [n, n, n + 16, n - 1, 0][k]
        buf = (ctypes.c_char * max(cap, 1))()
        status = self.call("fmi2SerializeFMUstate", s, buf if cap else None, cap, show=f"{s}, size={cap} of {n}",
                           invalid="buffer too small or NULL" if cap < n and self.allowed("fmi2SerializeFMUstate") else "")
        if status == 0:
            self.blobs.append((bytes(buf)[:n], self.snaps[s]))

    def mutate(self, blob: bytes) -> tuple[bytes, str]:
        k = self.ch.int(0, 6 if self.corrupt_body else 5)
        b = bytearray(blob)
        if k <= 1:
            return bytes(b), "intact"
        if k == 2:
            return bytes(b[:self.ch.int(0, len(b) - 1)]), "truncated"
        if k == 3:
            return bytes(b) + bytes(self.ch.int(0, 255) for _ in range(self.ch.int(1, 16))), "extended"
        if k == 4:
            return b"", "empty"
        lo = 0 if k == 5 else HEADER
        hi = HEADER if k == 5 else len(b)
        for _ in range(self.ch.int(1, 4)):
            i = self.ch.int(lo, hi - 1)
            b[i] ^= self.ch.int(1, 255)
        if k == 5:
            return bytes(b), "header flipped"
        # a flipped body with its checksum made right again, as a hostile caller can: the values' checks
        return resealed(bytes(b)), "body flipped"

    def op_deserialize(self) -> None:
        if not self.blobs:
            if not self.snaps:
                self.op_get_state()
            self.op_serialize()
            if not self.blobs:
                return
        blob, rec = self.ch.pick(self.blobs)
        data, how = self.mutate(blob)
        target = self.live() if self.ch.int(0, 3) == 0 else None
        buf = (ctypes.c_char * max(1, len(data))).from_buffer_copy(data or b"\0")
        p = ctypes.c_void_p(target)
        invalid = ""
        if how in ("truncated", "extended", "empty") and data != blob:
            invalid = f"{how} serialised state ({len(data)} bytes, not {len(blob)})"
        status = self.call("fmi2DeSerializeFMUstate", buf, len(data), ctypes.byref(p),
                           show=f"{how}, {len(data)} bytes, *state={target}", invalid=invalid)
        if how == "intact" and status != 0 and self.state is not None:
            self.fail("an intact serialised state was refused")
        if status == 0:
            self.snaps[p.value] = rec if how != "body flipped" or data == blob else None

    def op_instantiate(self) -> None:
        k = self.ch.int(0, 4)
        guid, typ, name = self.fmu.guid, fmi2CoSimulation, "second"
        if k == 0:
            guid = self.ch.pick(["", "{00000000-0000-0000-0000-000000000000}", self.fmu.guid[:-1],
                                 self.fmu.guid.upper() + "x", "{" + "f" * 200 + "}"])
        elif k == 1:
            typ = self.ch.pick([fmi2ModelExchange, 2, -1, 7])
        elif k == 2:
            name = ""
        other = Instance(self.fmu, name, guid, typ, bool(self.ch.int(0, 1)))
        self.calls += 1
        self.trace.append(f"fmi2Instantiate(k={k}) -> {other.c}")
        try:
            if k <= 2:
                if other.c:
                    self.fail(f"fmi2Instantiate with a bad argument (case {k}) returned an instance")
                if not any(s == 3 and c == "logStatusError" and "fmi2Instantiate" in m for s, c, m in other.log):
                    self.fail(f"fmi2Instantiate returned NULL without naming itself in the log: {other.log}")
            elif not other.c:
                self.fail(f"a valid fmi2Instantiate returned NULL: {other.log}")
        finally:
            other.free()

    def op_debug_logging(self) -> None:
        cats = [self.ch.pick(CATEGORIES) for _ in range(self.ch.int(0, 3))]
        arr = (ctypes.c_char_p * max(1, len(cats)))(*cats)
        bad = [c for c in cats if c not in CATEGORIES[:3]]
        self.call("fmi2SetDebugLogging", self.ch.int(0, 1), len(cats), arr if cats else None, show=f"{cats}",
                  invalid=f"unknown categories {bad}" if bad else "")

    def op_input(self) -> None:
        """The input that matters: controller -5 .. 10 (PPRSCTM), the forces (PPRPlant)."""
        if self.fmu.name == "PPRSCTM":
            self.op_set("Integer", [self.fmu.vr("controller")], [self.ch.int(-5, 10)])
        else:
            self.op_set("Real", [self.fmu.vr(self.ch.pick(["fx", "fy"]))], [self.real()])

    OPS = ["setup", "enter", "exit", "terminate", "reset", "step", "step", "step", "step", "input", "input",
           "setReal", "setReal", "setInteger", "setBoolean", "getReal", "getReal", "getInteger", "getBoolean",
           "getState", "setState", "freeState", "serialize", "deserialize", "deserialize", "instantiate",
           "debugLogging", "init", "init"]

    RECOVER = ["reset", "reset", "setState", "setState", "deserialize"]
    PROGRESS = {INST: ["init", "init", "setReal", "setup"], INIT: ["exit", "exit", "setReal", "getReal"],
                STEP: ["step", "step", "step", "input", "getReal", "terminate"], TERM: ["reset", "getReal"]}

    FMI_CALLS = {"enter": "fmi2EnterInitializationMode", "exit": "fmi2ExitInitializationMode",
                 "terminate": "fmi2Terminate", "reset": "fmi2Reset"}
    """Operations that are one argument-free FMI call."""
    ACTIONS = {"setup": "op_setup", "step": "op_do_step", "input": "op_input", "getState": "op_get_state",
               "setState": "op_set_state", "freeState": "op_free_state", "serialize": "op_serialize",
               "deserialize": "op_deserialize", "instantiate": "op_instantiate"}
    """Operations that are one op_ method without arguments."""

    def step(self) -> None:
        k = self.ch.int(0, 9)
        if k < 5 and self.state == ERR:          # leave the Error state often, so that all states are visited
            op = self.ch.pick(self.RECOVER)
        elif k < 5 and self.state in self.PROGRESS:
            op = self.ch.pick(self.PROGRESS[self.state])
        else:
            op = self.ch.pick(self.OPS)
        if op in self.FMI_CALLS:
            self.op_simple(self.FMI_CALLS[op])
        elif op in self.ACTIONS:
            getattr(self, self.ACTIONS[op])()
        elif op == "init":   # the usual path, so that StepComplete is reached often
            self.op_setup(start=self.ch.pick([0.0, 0.0, 2.0, -1.0]))
            self.op_simple("fmi2EnterInitializationMode")
            self.op_simple("fmi2ExitInitializationMode")
        elif op[:3] in ("set", "get") and op[3:] in self.vrs_of:
            (self.op_set if op[:3] == "set" else self.op_get)(op[3:])
        else:
            self.op_debug_logging()

    # -- the end of a sequence ------------------------------------------
    def standard_run(self) -> list:
        """setup, init, 10 steps of 0.01 s with controller 1 / fx = 1; all outputs after each step."""
        outs = {t: [v.valueReference for v in self.vars if v.causality == "output" and v.type == t]
                for t in ("Real", "Integer", "Boolean")}
        self.op_setup(start=0.0, random_stop=False)
        if self.fmu.name == "PPRSCTM":
            self.op_set("Integer", [self.fmu.vr("controller")], [1])
        else:
            self.op_set("Real", [self.fmu.vr("fx")], [1.0])
        self.op_simple("fmi2EnterInitializationMode")
        self.op_simple("fmi2ExitInitializationMode")
        rows = []
        for k in range(10):
            t = k * 0.01
            self.op_do_step(t, (k + 1) * 0.01 - t)
            row = []
            for typ, vrs in outs.items():
                vals = self.op_get(typ, vrs)
                if vals is None:
                    self.fail(f"the standard run could not read its {typ} outputs at step {k}")
                row += vals
            rows.append(row)
        if self.state != STEP:
            self.fail("the standard run did not end in StepComplete")
        return bits(rows)

    def finish(self, reference: list) -> None:
        self.op_simple("fmi2Reset")
        if self.standard_run() != reference:
            self.fail("after fmi2Reset the standard run differs from a fresh instance's")
        for s in list(self.snaps):
            p = ctypes.c_void_p(s)
            if self.call("fmi2FreeFMUstate", ctypes.byref(p)) != 0:
                self.fail("could not free a live FMU state")
        self.snaps.clear()
        self.inst.free()

    def close(self) -> None:
        """Frees what is left (after a failure)."""
        if self.inst.c:
            for s in list(self.snaps):
                self.lib.fmi2FreeFMUstate(self.inst.c, ctypes.byref(ctypes.c_void_p(s)))
            self.inst.free()


# ---------------------------------------------------------------- shared helpers

_FMUS: dict[str, RawFMU] = {}
_REFERENCE: dict[str, list] = {}


def get_fmu(name: str) -> RawFMU:
    if name not in _FMUS:
        _FMUS[name] = RawFMU(name)
    return _FMUS[name]


def reference(name: str) -> list:
    if name not in _REFERENCE:
        fz = Fuzzer(get_fmu(name), RandChooser(random.Random(0)))
        rows = fz.standard_run()
        fz.close()
        flat = [x for row in rows for x in row if isinstance(x, str)]
        assert all(math.isfinite(float.fromhex(x)) for x in flat), "the standard run is not finite"
        _REFERENCE[name] = rows
    return _REFERENCE[name]


def run_sequence(name: str, ch, n_ops: int, corrupt_body: bool = False) -> Fuzzer:
    fz = Fuzzer(get_fmu(name), ch, corrupt_body)
    try:
        for _ in range(n_ops):
            fz.step()
        fz.finish(reference(name))
    finally:
        fz.close()
    return fz


@pytest.fixture(scope="module", autouse=True)
def report_counts():
    t0 = time.perf_counter()
    yield
    inproc = sum(v for k, v in COUNTS.items() if k.startswith("calls ") and "child" not in k)
    child = sum(v for k, v in COUNTS.items() if "child" in k)
    print(f"\n[test_fmu_fuzz] FMI calls executed: {inproc} in-process + {child} in the smoke child = "
          f"{inproc + child} ({', '.join(f'{k} = {v}' for k, v in sorted(COUNTS.items()))}); "
          f"{time.perf_counter() - t0:.1f} s")


FUZZ = settings(max_examples=int(os.environ.get("SCTM_FUZZ_EXAMPLES", "300")), deadline=None, derandomize=True,
                database=None, suppress_health_check=list(HealthCheck), print_blob=False)


# ---------------------------------------------------------------- the properties

@pytest.mark.parametrize("name", FMU_NAMES)
@FUZZ
@given(data=st.data())
def test_random_call_sequences_keep_the_contract(name, data):
    """Random FMI call sequences: statuses, error logging, state machine,
    finite outputs, and a clean bit-for-bit rerun after fmi2Reset."""
    n_ops = data.draw(st.integers(1, 40), label="n_ops")
    fz = Fuzzer(get_fmu(name), HypChooser(data))
    try:
        for _ in range(n_ops):
            fz.step()
        fz.finish(reference(name))
    finally:
        COUNTS[f"calls {name}"] += fz.calls
        COUNTS[f"skipped (unbounded) {name}"] += fz.skipped
        fz.close()


VALID_STATES = (INST, INIT, STEP, FAILED, TERM, ERR)


@pytest.mark.parametrize("name", FMU_NAMES)
@pytest.mark.parametrize("part", ["state_word", "values"])
@settings(FUZZ, max_examples=max(50, FUZZ.max_examples // 3))
@given(data=st.data())
def test_accepted_corrupted_states_are_valid_states(name, part, data):
    """fmi2DeSerializeFMUstate on corrupted bytes: if it accepts them, the
    state is one the FMU could have made itself (a single state-machine
    state, a finite time, finite outputs read with fmi2OK)."""
    fz = Fuzzer(get_fmu(name), HypChooser(data))
    try:
        prefix = data.draw(st.sampled_from(["instantiated", "init", "steps", "terminated", "error"]), label="prefix")
        if prefix != "instantiated":
            fz.op_setup(start=0.0, random_stop=False)
            fz.op_simple("fmi2EnterInitializationMode")
        if prefix in ("steps", "terminated", "error"):
            fz.op_input()
            fz.op_simple("fmi2ExitInitializationMode")
            for k in range(data.draw(st.integers(0, 5), label="steps")):
                if fz.state == STEP:
                    fz.op_do_step(fz.time, 0.01)
        if prefix == "terminated":
            fz.op_simple("fmi2Terminate")
        if prefix == "error":
            fz.op_do_step(-1.0, 0.01)
        p = ctypes.c_void_p()
        fz.call("fmi2GetFMUstate", ctypes.byref(p))
        fz.snaps[p.value] = fz.record()
        size = ctypes.c_size_t()
        fz.call("fmi2SerializedFMUstateSize", p, ctypes.byref(size))
        buf = (ctypes.c_char * size.value)()
        fz.call("fmi2SerializeFMUstate", p, buf, size.value)
        b = bytearray(buf)
        how = "state" if part == "state_word" else data.draw(st.sampled_from(["flip", "double"]), label="corruption")
        if how == "flip":       # random bytes of the Run after its state word
            for _ in range(data.draw(st.integers(1, 4))):
                i = data.draw(st.integers(OFF_STATE + 4, len(b) - 1))
                b[i] ^= data.draw(st.integers(1, 255))
        elif how == "double":   # an aligned double of the Run set to a special value
            i = data.draw(st.integers(OFF_TIME // 8, len(b) // 8 - 1)) * 8
            b[i:i + 8] = struct.pack("<d", data.draw(st.sampled_from([NAN, INF, -INF, 1e308, -1.0, 0.0])))
        else:                   # the state word
            b[OFF_STATE:OFF_STATE + 4] = struct.pack("<I", data.draw(st.integers(0, 2**32 - 1)))
        data_b = resealed(bytes(b))   # the checksum made right: what the values' checks see
        cbuf = (ctypes.c_char * len(data_b)).from_buffer_copy(data_b)
        q = ctypes.c_void_p()
        status = fz.call("fmi2DeSerializeFMUstate", cbuf, len(data_b), ctypes.byref(q), show=how)
        if status == 0:
            fz.snaps[q.value] = None
            word = struct.unpack_from("<I", data_b, OFF_STATE)[0]
            t = struct.unpack_from("<d", data_b, OFF_TIME)[0]
            if word not in VALID_STATES:
                fz.fail(f"fmi2DeSerializeFMUstate accepted the state word {word:#x}, which is no state of the "
                        f"FMI state machine (fmi_core.c checks only 'state & ST_ANY')")
            if fz.call("fmi2SetFMUstate", q) != 0:
                fz.fail("fmi2SetFMUstate refused an accepted state")
            fz.state, fz.time, fz.stop, fz.tainted = word, t, None, True
            if word & GET:
                real = fz.vrs_of["Real"]
                vals = (ctypes.c_double * len(real))()
                if fz.call("fmi2GetReal", (ctypes.c_uint * len(real))(*real), len(real), vals) == 0:
                    bad = [(fz.by_vr[r].name, x) for r, x in zip(real, vals) if not math.isfinite(x)]
                    if bad:   # raised here, not in fz.fail, so that hypothesis reports it as a bug of its own
                        raise Violation(f"{name}: after restoring an accepted deserialised state ({how}), fmi2GetReal "
                                        f"returned fmi2OK with non-finite values {bad}: fmi2DeSerializeFMUstate "
                                        f"does not check the outputs")
            if not math.isfinite(t):
                raise Violation(f"{name}: fmi2DeSerializeFMUstate accepted (and fmi2SetFMUstate restored) a state "
                                f"at time {t}")
        fz.finish(reference(name))
    finally:
        COUNTS[f"calls corrupted-state {name}"] += fz.calls
        fz.close()


# ---------------------------------------------------------------- child processes

_HANG_CASES = {
    # doStep(0, 1e300) with the default 0.01 s RK4 step: 1e302 internal steps.
    "huge_step": "i.ok_setup(); r = i.do_step(0.0, 1e300)",
    # At t = 1e17 a 0.01 s RK4 step is lost in rounding (t + 0.01 == t): no progress at all.
    "huge_time": "i.ok_setup(start_time=1e17); r = i.do_step(1e17, 100.0)",
    # step_size may be as small as 1e-6 (its min): doStep(0, 1e4) is 1e10 RK4 steps.
    "small_step_size": "i.ok(i.set({'step_size': 1e-6}), 'set'); i.ok_setup(); r = i.do_step(0.0, 1e4)",
    # sample_period 1e-300 would mean 1e291 sample instants per step: refused at initialisation.
    "tiny_sample_period": "i.ok(i.set({'sample_period': 1e-300}), 'set'); r = i.setup()",
}
_HANG_PARAMS = [(c, n) for c in _HANG_CASES for n in FMU_NAMES if c != "tiny_sample_period" or n == "PPRSCTM"]
HANG_TIMEOUT = 10.0


def _child_env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(TESTS), str(ROOT), env.get("PYTHONPATH", "")])
    return env


@pytest.fixture(scope="module")
def hang_results():
    procs = {}
    for case, name in _HANG_PARAMS:
        code = (f"from conftest import RawFMU\ni = RawFMU({name!r}).instantiate()\n{_HANG_CASES[case]}\n"
                f"print('STATUS', r, repr(i.take_log()))\ni.free()\n")
        procs[(case, name)] = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE,
                                               stderr=subprocess.PIPE, text=True, env=_child_env(), cwd=str(ROOT))
    deadline = time.monotonic() + HANG_TIMEOUT
    out = {}
    for key, p in procs.items():
        try:
            so, se = p.communicate(timeout=max(0.1, deadline - time.monotonic()))
            out[key] = (p.returncode, so, se)
        except subprocess.TimeoutExpired:
            p.kill()
            p.communicate()
            out[key] = (None, "", "")
    return out


@pytest.mark.parametrize("case, name", _HANG_PARAMS)
def test_do_step_work_is_bounded(hang_results, case, name):
    """A doStep that would need an unbounded number of internal steps must
    return (fmi2Error with a reason), not hang the importer."""
    rc, so, se = hang_results[(case, name)]
    assert rc is not None, (
        f"{name}: {_HANG_CASES[case]!r} did not return within {HANG_TIMEOUT} s: rk4_integrate "
        f"(fmu_src/model/integrate.h) has no bound on its internal steps and no check that a step makes progress")
    assert rc == 0, f"child failed (rc {rc}): {se[-3000:]}"
    assert "STATUS" in so


def smoke(seed: int, n_calls: int) -> dict:
    """Seeded random calls on both FMUs (corrupted states included) until
    n_calls calls are made; raises on any property violation."""
    rng = random.Random(seed)
    counts: Counter = Counter()
    while sum(counts.values()) < n_calls:
        name = rng.choice(FMU_NAMES)
        fz = Fuzzer(get_fmu(name), RandChooser(rng), corrupt_body=True)
        try:
            for _ in range(rng.randint(1, 60)):
                fz.step()
            fz.finish(reference(name))
        finally:
            counts[name] += fz.calls
            fz.close()
    return dict(counts)


SMOKE_CALLS = int(os.environ.get("SCTM_FUZZ_SMOKE_CALLS", "5000"))


def test_smoke_random_calls_in_a_child_process():
    """A few thousand seeded random calls in a child process: a segfault, a
    sanitizer report or a hang is a failure here, not a dead pytest."""
    code = (f"import json, test_fmu_fuzz as t\nprint('RESULT', json.dumps(t.smoke(20240601, {SMOKE_CALLS})))\n")
    try:
        r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=_child_env(),
                           cwd=str(ROOT), timeout=300)
    except subprocess.TimeoutExpired:
        pytest.fail("the smoke run hung (more than 300 s)")
    assert r.returncode == 0, f"the smoke child died or failed (rc {r.returncode}):\n{r.stderr[-6000:]}"
    line = next(l for l in r.stdout.splitlines() if l.startswith("RESULT "))
    res = json.loads(line[len("RESULT "):])
    for k, v in res.items():
        COUNTS[f"calls smoke-child {k}"] += v
    print(f"\n[test_fmu_fuzz] smoke child: {sum(res.values())} FMI calls ({res})")
