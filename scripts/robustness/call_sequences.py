"""Random FMI 2.0 call sequences against every native FMU, checked against the standard: the
state machine and its worker (a library of test_call_sequences.py and of
scripts/robustness_report.py).

A hypothesis RuleBasedStateMachine plays an FMI master that makes legal and illegal calls in
random order (instantiate, setupExperiment, set/get of every variable with valid and invalid
values incl. NaN/inf and out-of-range values, enter/exit initialisation, doStep of random
sizes incl. zero/negative ones and a wrong current time, get/set/free/serialize/deserialize
of the FMU state incl. corrupted byte strings, reset, terminate, free). After each call the
returned status is compared with what the FMI 2.0 Co-Simulation state machine prescribes for
the state the master has modelled (section 4.2.4 of the standard, "state machine of calling
sequences"), outputs must be finite, and every fmi2Error must come with a logged message.

The model of the standard (the table of which function is allowed in which state):

=============================== =============================================================
call                            allowed in
=============================== =============================================================
fmi2Instantiate                 start (no instance)
fmi2FreeInstance, fmi2Reset,    instantiated, initialization mode, step complete, terminated
fmi2Get/Set/FreeFMUstate,
fmi2(De)SerializeFMUstate
fmi2SetupExperiment,            instantiated
fmi2EnterInitializationMode
fmi2ExitInitializationMode      initialization mode
fmi2DoStep, fmi2Terminate       step complete
fmi2GetReal/Integer             initialization mode, step complete, terminated
fmi2SetReal/Integer             instantiated: variables with initial exact/approx and inputs;
                                initialization mode: initial exact and inputs;
                                step complete: inputs and tunable parameters only
fmi2CancelStep                  step in progress (never reached: no asynchronous steps)
=============================== =============================================================

Rejected calls. The standard lets an FMU that returned fmi2Error enter its error state; this
project's contract (docs/fmu.md) is stricter: a rejected call (a bad value, an illegal call
sequence, a non-positive step) leaves the instance in the state it was in and usable. The
model follows the project's contract, so a rejected call never changes the modelled state.
Values the standard leaves to the FMU are accepted either way, but consistently: a bad
parameter may be refused at fmi2SetReal/fmi2SetInteger or accepted there and refused at
initialisation; a bad input may be refused at fmi2SetReal or at the next fmi2DoStep.

FMU states. The standard leaves open whether an FMU state carries the phase (instantiated,
initialisation, stepping, terminated) it was taken in; the gear-pair FMU restores it, and
the model follows (a restored state brings back its phase, values and time). Serialised
bytes are also fed back corrupted (truncated, empty, extended, garbage, a bad header, eight
0xff bytes inside the payload): refusing them is expected, accepting them is tolerated, but
restoring and stepping an accepted one must not crash, and fmi2Reset must then give a clean
instance again.

Crash detection. The FMU runs in a worker process (fmpy.fmi2.FMU2Slave, low-level calls)
that this test talks to over a pipe. A segmentation fault, an abort or a hang in the FMU
kills or stalls the worker, not pytest; the master sees it as a failed call and hypothesis
shrinks the sequence like any other failure. (fmpy in-process would lose pytest with the
FMU; a fresh process per example would cost ~0.3 s per sequence.) The worker survives
between examples and is restarted only after a crash.

Sequences that failed once are kept below as explicit regression sequences (replayed by
``test_regression_sequences`` in test_call_sequences.py).
"""

from __future__ import annotations

import contextlib
import json
import math
import select
import subprocess
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

# ---------------------------------------------------------------------------------------------
# The worker: runs inside a child process, executes one FMI call per request line.
# ---------------------------------------------------------------------------------------------
OK, WARNING, DISCARD, ERROR, FATAL = 0, 1, 2, 3, 4
STATUS_NAMES = {OK: "OK", WARNING: "Warning", DISCARD: "Discard", ERROR: "Error", FATAL: "Fatal"}


def worker_main(fmu_dir: str) -> None:  # pragma: no cover - runs in the child process
    from ctypes import byref, c_double, c_int, c_size_t, c_uint, c_void_p, create_string_buffer

    from fmpy.fmi1 import FMICallException
    from fmpy_child import raw_slave

    logs: list[list] = []
    protocol, md, slave, callbacks, resources = raw_slave(
        fmu_dir, "robust", lambda *entry: logs.append(list(entry)))
    states: dict[int, c_void_p] = {}
    types = {"Real": c_double, "Integer": c_int}

    def status_of(fn, *args) -> int:
        try:
            res = fn(*args)
        except FMICallException as e:
            return int(e.status)
        return int(res) if isinstance(res, int) else OK

    def comp():
        return slave.component

    for line in sys.stdin:
        req = json.loads(line)
        op = req["op"]
        reply: dict = {}
        null = req.get("null_component", False)
        c = None if null else comp()
        if op == "instantiate":
            guid = req.get("guid", md.guid).encode()
            c_new = slave.fmi2Instantiate(b"robust", req.get("kind", 1), guid, resources,
                                          byref(callbacks), 0, int(req.get("logging", False)))
            if req.get("keep", True):
                slave.component = c_new
            elif c_new:
                slave.fmi2FreeInstance(c_new)
            reply = {"null": not c_new}
        elif op == "free":
            slave.fmi2FreeInstance(c)
            slave.component = None
            states.clear()
            reply = {}
        elif op == "setup":
            reply["status"] = status_of(slave.fmi2SetupExperiment, c, req["tol_defined"],
                                        req["tol"], req["start"], req["stop_defined"],
                                        req["stop"])
        elif op in ("enter", "exit", "terminate", "reset", "cancel"):
            fn = {"enter": slave.fmi2EnterInitializationMode,
                  "exit": slave.fmi2ExitInitializationMode, "terminate": slave.fmi2Terminate,
                  "reset": slave.fmi2Reset, "cancel": slave.fmi2CancelStep}[op]
            reply["status"] = status_of(fn, c)
        elif op in ("set", "get"):
            ctype = types[req["type"]]
            vrs = (c_uint * len(req["vrs"]))(*req["vrs"])
            if op == "set":
                vals = (ctype * len(req["vrs"]))(*req["values"])
                fn = slave.fmi2SetReal if req["type"] == "Real" else slave.fmi2SetInteger
                reply["status"] = status_of(fn, c, vrs, len(req["vrs"]), vals)
            else:
                vals = (ctype * len(req["vrs"]))()
                fn = slave.fmi2GetReal if req["type"] == "Real" else slave.fmi2GetInteger
                reply["status"] = status_of(fn, c, vrs, len(req["vrs"]), vals)
                reply["values"] = list(vals)
        elif op == "do_step":
            reply["status"] = status_of(slave.fmi2DoStep, c, req["t"], req["h"], req["no_set"])
        elif op == "get_state":
            state = c_void_p()
            reply["status"] = status_of(slave.fmi2GetFMUstate, c, byref(state))
            if reply["status"] <= WARNING:
                states[req["id"]] = state
        elif op == "set_state":
            state = states.get(req["id"], c_void_p())
            reply["status"] = status_of(slave.fmi2SetFMUstate, c, state)
        elif op == "free_state":
            state = states.pop(req["id"], c_void_p())
            reply["status"] = status_of(slave.fmi2FreeFMUstate, c, byref(state))
            reply["cleared"] = state.value is None
        elif op == "serialize":
            size = c_size_t()
            state = states.get(req["id"], c_void_p())
            s1 = status_of(slave.fmi2SerializedFMUstateSize, c, state, byref(size))
            data = b""
            s2 = s1
            if s1 <= WARNING:
                buf = create_string_buffer(max(size.value, 1))
                s2 = status_of(slave.fmi2SerializeFMUstate, c, state, buf, size.value)
                data = buf.raw[: size.value]
            reply = {"status": max(s1, s2), "data": data.hex()}
        elif op == "deserialize":
            data = bytes.fromhex(req["data"])
            buf = create_string_buffer(data, max(len(data), 1))
            state = c_void_p()
            reply["status"] = status_of(slave.fmi2DeSerializeFMUstate, c, buf, len(data),
                                        byref(state))
            if reply["status"] <= WARNING:
                states[req["id"]] = state
        elif op == "input_derivatives":
            vrs = (c_uint * 1)(req["vr"])
            order = (c_int * 1)(1)
            vals = (c_double * 1)(0.0)
            reply["status"] = status_of(slave.fmi2SetRealInputDerivatives, c, vrs, 1, order,
                                        vals)
        elif op == "output_derivatives":
            vrs = (c_uint * 1)(req["vr"])
            order = (c_int * 1)(1)
            vals = (c_double * 1)()
            reply["status"] = status_of(slave.fmi2GetRealOutputDerivatives, c, vrs, 1, order,
                                        vals)
        elif op == "directional_derivative":
            unknown = (c_uint * 1)(req["unknown"])
            known = (c_uint * 1)(req["known"])
            seed = (c_double * 1)(1.0)
            out = (c_double * 1)()
            reply["status"] = status_of(slave.fmi2GetDirectionalDerivative, c, unknown, 1,
                                        known, 1, seed, out)
        elif op == "ping":
            reply = {}
        else:
            reply = {"unknown_op": op}
        reply["logs"] = logs[:]
        logs.clear()
        protocol.write(json.dumps(reply) + "\n")


# ---------------------------------------------------------------------------------------------
# The master side (pytest process)
# ---------------------------------------------------------------------------------------------
CALL_TIMEOUT = 120.0  # s; a call that takes longer counts as a hang


class WorkerDiedError(AssertionError):
    """The FMU crashed (or hung) inside the worker process."""


class Worker:
    """A child process that owns the FMU and executes one FMI call per request."""

    def __init__(self, fmu_dir: Path) -> None:
        self.fmu_dir = fmu_dir
        self.stderr = tempfile.TemporaryFile(mode="w+b")  # noqa: SIM115 - closed in close()
        self.proc = subprocess.Popen(
            [sys.executable, str(Path(__file__).resolve()), "--worker", str(fmu_dir)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self.stderr, text=True,
            bufsize=1)
        self.calls = 0
        self.call({"op": "ping"})

    @property
    def alive(self) -> bool:
        return self.proc.poll() is None

    def _stderr_tail(self) -> str:
        self.stderr.seek(0)
        return self.stderr.read().decode("utf-8", "replace")[-3000:]

    def call(self, request: dict) -> dict:
        self.calls += 1
        try:
            self.proc.stdin.write(json.dumps(request) + "\n")
            self.proc.stdin.flush()
        except (BrokenPipeError, OSError):
            pass
        ready, _, _ = select.select([self.proc.stdout], [], [], CALL_TIMEOUT)
        line = self.proc.stdout.readline() if ready else ""
        if not line:
            if self.alive:
                self.proc.kill()
                self.proc.wait()
                what = f"hung for more than {CALL_TIMEOUT:g} s"
            else:
                what = f"died with exit code {self.proc.returncode}"
            raise WorkerDiedError(f"the FMU {what} during {request}\n{self._stderr_tail()}")
        return json.loads(line)

    def close(self) -> None:
        if self.alive:
            with contextlib.suppress(OSError):
                self.proc.stdin.close()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.stderr.close()


# ---- the variables of an FMU ----------------------------------------------------------------
@dataclass(frozen=True)
class Var:
    name: str
    vr: int
    type: str
    causality: str
    variability: str
    initial: str | None
    start: float | int | None
    minimum: float | None
    maximum: float | None

    @property
    def settable_instantiated(self) -> bool:
        return self.causality == "input" or (
            self.variability != "constant" and self.initial in ("exact", "approx"))

    @property
    def settable_initialization(self) -> bool:
        return self.causality == "input" or (
            self.variability != "constant" and self.initial == "exact")

    @property
    def settable_running(self) -> bool:
        return self.causality == "input" or (
            self.causality == "parameter" and self.variability == "tunable")

    def in_declared_range(self, value: float) -> bool:
        if not math.isfinite(value):
            return False
        if self.minimum is not None and value < self.minimum:
            return False
        return self.maximum is None or value <= self.maximum


def _effective_initial(v) -> str | None:
    if v.initial:
        return v.initial
    if v.causality == "input":
        return None
    if v.causality == "parameter" or v.variability == "constant":
        return "exact"
    return "calculated"


def variables_of(md) -> list[Var]:
    out = []
    for v in md.modelVariables:
        if v.type not in ("Real", "Integer"):
            continue  # the gear-pair FMUs have no Boolean/String variables
        conv = float if v.type == "Real" else int
        start = None if v.start is None else conv(float(v.start))
        out.append(Var(v.name, int(v.valueReference), v.type, v.causality, v.variability,
                       _effective_initial(v), start,
                       None if v.min is None else float(v.min),
                       None if v.max is None else float(v.max)))
    return out


# ---- the modelled FMI state -----------------------------------------------------------------
START, INSTANTIATED, INIT, STEP_COMPLETE, TERMINATED = (
    "start", "instantiated", "initializationMode", "stepComplete", "terminated")
#: States in which fmi2FreeInstance, fmi2Reset and the FMU-state functions are allowed.
ANY_INSTANCE = (INSTANTIATED, INIT, STEP_COMPLETE, TERMINATED)
GETTABLE = (INIT, STEP_COMPLETE, TERMINATED)


@dataclass
class Snapshot:
    """What the master knows when it takes an FMU state: to check a restore against."""

    phase: str
    time: float
    values: dict[tuple[str, int], float]  # value of every settable variable
    pending: set[tuple[str, int]]  # invalid values accepted at set, still to be refused
    observed: dict[tuple[str, int], float] | None  # all values as read back (if gettable)
    after_step: dict[float, dict] = field(default_factory=dict)  # h -> values after doStep(h)
    setup_done: bool = True


@dataclass
class Stats:
    sequences: int = 0
    calls: int = 0
    by_call: dict[str, int] = field(default_factory=dict)
    rejected: dict[str, int] = field(default_factory=dict)

    def count(self, name: str, status: int) -> None:
        self.calls += 1
        self.by_call[name] = self.by_call.get(name, 0) + 1
        if status == ERROR:
            self.rejected[name] = self.rejected.get(name, 0) + 1


STATS = Stats()
#: The FMI functions behind each worker operation (for reports).
OP_FUNCTIONS = {
    "instantiate": "fmi2Instantiate (valid, wrong GUID, wrong fmuType)",
    "free": "fmi2FreeInstance", "setup": "fmi2SetupExperiment",
    "enter": "fmi2EnterInitializationMode", "exit": "fmi2ExitInitializationMode",
    "terminate": "fmi2Terminate", "reset": "fmi2Reset", "cancel": "fmi2CancelStep",
    "set": "fmi2SetReal / fmi2SetInteger", "get": "fmi2GetReal / fmi2GetInteger",
    "do_step": "fmi2DoStep", "get_state": "fmi2GetFMUstate", "set_state": "fmi2SetFMUstate",
    "free_state": "fmi2FreeFMUstate",
    "serialize": "fmi2SerializedFMUstateSize + fmi2SerializeFMUstate",
    "deserialize": "fmi2DeSerializeFMUstate (own and corrupted bytes)",
    "input_derivatives": "fmi2SetRealInputDerivatives",
    "output_derivatives": "fmi2GetRealOutputDerivatives",
    "directional_derivative": "fmi2GetDirectionalDerivative",
}
#: Calls that change the instance when they succeed (so it is no longer at a taken state).
CHANGING_OPS = ("instantiate", "free", "setup", "enter", "exit", "terminate", "reset", "set",
                "do_step")


class FmiModel:
    """The master's model of one FMU instance; drives the worker and checks every answer."""

    def __init__(self, worker: Worker, md, oracle=None) -> None:
        self.worker = worker
        self.md = md
        self.oracle = oracle
        self.vars = variables_of(md)
        self.by_vr = {(v.type, v.vr): v for v in self.vars}
        self.settable = [v for v in self.vars if v.causality in ("parameter", "input")]
        self.outputs = [v for v in self.vars if v.causality == "output"]
        cs = md.coSimulation
        self.can_state = bool(cs.canGetAndSetFMUstate)
        self.can_serialize = bool(cs.canSerializeFMUstate)
        self.can_input_derivatives = bool(cs.canInterpolateInputs)
        self.max_output_order = int(cs.maxOutputDerivativeOrder or 0)
        self.directional = bool(cs.providesDirectionalDerivative)
        self.trace: list[str] = []
        self.state = START
        self._reset_values()
        self.snapshots: dict[int, Snapshot] = {}
        self.next_state_id = 1
        self.at_snapshot: Snapshot | None = None  # the instance is exactly at this state

    # ---- bookkeeping --------------------------------------------------------------------
    def _reset_values(self) -> None:
        self.values = {(v.type, v.vr): v.start for v in self.settable}
        self.pending_bad: set[tuple[str, int]] = set()  # accepted at set, must fail later
        self.time = 0.0
        self.setup_done = False
        self.at_snapshot = None

    def named_values(self) -> dict[str, float]:
        return {v.name: self.values[(v.type, v.vr)] for v in self.settable}

    def combination_error(self) -> str | None:
        """Why the current values must be refused at initialisation (None: acceptable)."""
        if self.oracle is not None:
            return self.oracle(self.named_values())
        for key in self.pending_bad:
            return f"{self.by_vr[key].name} = {self.values[key]!r} was accepted at set"
        return None

    def _request(self, request: dict, label: str) -> dict:
        self.trace.append(label)
        reply = self.worker.call(request)
        status = reply.get("status", ERROR if reply.get("null") else OK)
        STATS.count(request["op"], status)
        if status == OK and request["op"] in CHANGING_OPS:
            self.at_snapshot = None
        if status in (ERROR, FATAL):
            errors = [m for m in reply["logs"] if m[0] >= ERROR]
            assert errors, f"{label} returned {STATUS_NAMES[status]} without a logged message"
        return reply

    def _expect(self, label: str, status: int, allowed: tuple[int, ...], why: str) -> None:
        if status not in allowed:
            names = "/".join(STATUS_NAMES[s] for s in allowed)
            raise AssertionError(
                f"{label}: returned {STATUS_NAMES.get(status, status)}, the FMI 2.0 state "
                f"machine prescribes {names} in state {self.state} ({why})\n"
                "sequence:\n  " + "\n  ".join(self.trace))

    # ---- calls --------------------------------------------------------------------------
    def instantiate(self, logging: bool) -> None:
        assert self.state == START
        reply = self._request({"op": "instantiate", "logging": logging},
                              f"fmi2Instantiate(loggingOn={logging})")
        assert not reply["null"], "fmi2Instantiate returned NULL for a valid call"
        self.state = INSTANTIATED
        self._reset_values()

    def instantiate_bad(self, what: str) -> None:
        request = {"op": "instantiate", "keep": False, "logging": True}
        if what == "guid":
            request["guid"] = "{00000000-0000-0000-0000-000000000000}"
        else:
            request["kind"] = 0  # fmi2ModelExchange, which a CS-only FMU does not offer
        if what == "kind" and self.md.modelExchange is not None:
            return
        reply = self._request(request, f"fmi2Instantiate(bad {what})")
        assert reply["null"], f"fmi2Instantiate with a wrong {what} did not return NULL"
        assert reply["logs"], f"fmi2Instantiate with a wrong {what}: no logged message"

    def free(self) -> None:
        self._request({"op": "free"}, "fmi2FreeInstance")
        self.state = START
        self.snapshots.clear()

    def null_component(self, op: str) -> None:
        """A call with c = NULL must fail with fmi2Error and must not crash."""
        request = {"op": op, "null_component": True, "tol_defined": 0, "tol": 0.0,
                   "start": 0.0, "stop_defined": 0, "stop": 0.0, "t": self.time, "h": 1e-3,
                   "no_set": 1, "type": "Real", "vrs": [self.vars[0].vr], "values": [0.0],
                   "id": 0}
        label = f"{op}(c=NULL)"
        self.trace.append(label)
        reply = self.worker.call(request)
        STATS.count(f"{op}(c=NULL)", reply.get("status", OK))
        self._expect(label, reply.get("status", OK), (ERROR,), "no instance")

    def setup(self, start: float, tol: float | None) -> None:
        label = f"fmi2SetupExperiment(start={start!r}, tol={tol!r})"
        reply = self._request({"op": "setup", "tol_defined": int(tol is not None),
                               "tol": tol or 0.0, "start": start, "stop_defined": 0,
                               "stop": 0.0}, label)
        if self.state == INSTANTIATED:
            self._expect(label, reply["status"], (OK,), "allowed in instantiated")
            self.time = start
            self.setup_done = True
        else:
            self._expect(label, reply["status"], (ERROR,), "only allowed in instantiated")

    def enter(self) -> None:
        reply = self._request({"op": "enter"}, "fmi2EnterInitializationMode")
        status = reply["status"]
        if self.state != INSTANTIATED:
            self._expect("fmi2EnterInitializationMode", status, (ERROR,),
                         "only allowed in instantiated")
            return
        # Refusing bad values here already, or only at exit, are both acceptable; a call
        # without fmi2SetupExperiment before it may be refused (the standard requires it).
        bad = self.combination_error()
        allowed = (OK, ERROR) if bad or not self.setup_done else (OK,)
        self._expect("fmi2EnterInitializationMode", status, allowed, bad or "valid values")
        if status == OK:
            self.state = INIT

    def exit(self) -> None:
        reply = self._request({"op": "exit"}, "fmi2ExitInitializationMode")
        status = reply["status"]
        if self.state != INIT:
            self._expect("fmi2ExitInitializationMode", status, (ERROR,),
                         "only allowed in initialization mode")
            return
        bad = self.combination_error()
        if bad:
            self._expect("fmi2ExitInitializationMode", status, (ERROR,),
                         f"invalid values must be refused: {bad}")
        else:
            self._expect("fmi2ExitInitializationMode", status, (OK,), "valid values")
            self.state = STEP_COMPLETE

    def terminate(self) -> None:
        reply = self._request({"op": "terminate"}, "fmi2Terminate")
        if self.state == STEP_COMPLETE:
            self._expect("fmi2Terminate", reply["status"], (OK,), "allowed in step complete")
            self.state = TERMINATED
        else:
            self._expect("fmi2Terminate", reply["status"], (ERROR,), "only after initialisation")

    def reset(self) -> None:
        reply = self._request({"op": "reset"}, "fmi2Reset")
        self._expect("fmi2Reset", reply["status"], (OK,), "allowed in every state of an instance")
        self.state = INSTANTIATED
        self._reset_values()

    def cancel(self) -> None:
        reply = self._request({"op": "cancel"}, "fmi2CancelStep")
        self._expect("fmi2CancelStep", reply["status"], (ERROR,),
                     "only allowed while an asynchronous step is in progress")

    def set_value(self, var: Var, value: float) -> None:
        label = f"fmi2Set{var.type}({var.name}={value!r})"
        reply = self._request({"op": "set", "type": var.type, "vrs": [var.vr],
                               "values": [value]}, label)
        status = reply["status"]
        key = (var.type, var.vr)
        legal_now = {INSTANTIATED: var.settable_instantiated,
                     INIT: var.settable_initialization,
                     STEP_COMPLETE: var.settable_running}.get(self.state, False)
        if var.causality not in ("parameter", "input") or not legal_now:
            self._expect(label, status, (ERROR,),
                         f"{var.causality}/{var.variability} not settable in {self.state}")
            return
        bad = not var.in_declared_range(value)
        if not bad and self.oracle is not None:
            # Refusing at set is fine if the value alone is invalid for the physics (with
            # the other variables at their start values) and still is with the current ones.
            trial = self.named_values() | {var.name: value}
            alone = {v.name: v.start for v in self.settable} | {var.name: value}
            bad = self.oracle(alone) is not None and self.oracle(trial) is not None
        if bad:
            self._expect(label, status, (OK, ERROR), "an invalid value")
            if status == OK:
                self.values[key] = value
                self.pending_bad.add(key)
        else:
            self._expect(label, status, (OK,), "a valid value")
            self.values[key] = value
            self.pending_bad.discard(key)
        if status == OK:
            self.at_snapshot = None

    def set_wrong_vr(self, kind: str) -> None:
        known = {v.vr for v in self.vars if v.type == kind}
        vr = max(known | {0}) + 1000
        label = f"fmi2Set{kind}(unknown vr {vr})"
        reply = self._request({"op": "set", "type": kind, "vrs": [vr],
                               "values": [0.0 if kind == "Real" else 0]}, label)
        self._expect(label, reply["status"], (ERROR,), "unknown value reference")

    def get_all(self) -> dict[tuple[str, int], float] | None:
        values: dict[tuple[str, int], float] = {}
        for kind in ("Real", "Integer"):
            vs = [v for v in self.vars if v.type == kind]
            if not vs:
                continue
            label = f"fmi2Get{kind}(all {len(vs)})"
            reply = self._request({"op": "get", "type": kind, "vrs": [v.vr for v in vs]}, label)
            if self.state not in GETTABLE:
                self._expect(label, reply["status"], (ERROR,), "values not available before "
                             "initialization mode")
                continue
            bad = self.combination_error() if self.state == INIT else None
            if bad:
                # The outputs cannot be computed from invalid values: refusing is fine.
                self._expect(label, reply["status"], (OK, ERROR), f"invalid values: {bad}")
                if reply["status"] != OK:
                    continue
            else:
                self._expect(label, reply["status"], (OK,), "allowed after instantiation")
            for v, x in zip(vs, reply["values"], strict=True):
                values[(v.type, v.vr)] = x
                key = (v.type, v.vr)
                if key in self.values:
                    expected = self.values[key]
                    assert same(x, expected), (f"{label}: {v.name} = {x!r}, but {expected!r} "
                                               "was set\n  " + "\n  ".join(self.trace))
                else:
                    assert math.isfinite(x), (f"{label}: {v.name} = {x!r} is not finite\n  "
                                              + "\n  ".join(self.trace))
        return values if self.state in GETTABLE else None

    def get_wrong_vr(self) -> None:
        vr = max(v.vr for v in self.vars) + 1000
        label = f"fmi2GetReal(unknown vr {vr})"
        reply = self._request({"op": "get", "type": "Real", "vrs": [vr]}, label)
        self._expect(label, reply["status"], (ERROR,), "unknown value reference")

    def do_step(self, h: float, time_error: float, no_set: bool) -> None:
        t = self.time + time_error
        label = f"fmi2DoStep(t={t!r}, h={h!r})"
        reply = self._request({"op": "do_step", "t": t, "h": h, "no_set": int(no_set)}, label)
        status = reply["status"]
        if self.state != STEP_COMPLETE:
            self._expect(label, status, (ERROR,), "only allowed in step complete")
            return
        if not (math.isfinite(h) and h > 0.0) or time_error != 0.0 or not math.isfinite(t):
            why = "a non-positive or non-finite step" if not (math.isfinite(h) and h > 0) \
                else f"the current time is {self.time!r}, not {t!r}"
            self._expect(label, status, (ERROR,), why)
            return
        bad = [k for k in self.pending_bad if self.by_vr[k].causality == "input"]
        if bad:
            self._expect(label, status, (ERROR,), f"input {self.by_vr[bad[0]].name} = "
                         f"{self.values[bad[0]]!r} was accepted and must be refused now")
            return
        self._expect(label, status, (OK,), "a valid step")
        self.time = t + h
        observed = self.get_all()
        snap, self.at_snapshot = self.at_snapshot, None
        if snap is not None and observed is not None:
            # Determinism: the same step from the same FMU state gives the same values.
            before = snap.after_step.setdefault(h, observed)
            for key, x in before.items():
                assert same(observed[key], x), (
                    f"{label} from a restored state: {self.by_vr[key].name} = "
                    f"{observed[key]!r}, but {x!r} the first time\n  " + "\n  ".join(self.trace))

    def get_state(self) -> None:
        sid = self.next_state_id
        self.next_state_id += 1
        reply = self._request({"op": "get_state", "id": sid}, f"fmi2GetFMUstate(#{sid})")
        allowed = (OK,) if self.can_state and self.state in ANY_INSTANCE else (ERROR,)
        self._expect(f"fmi2GetFMUstate(#{sid})", reply["status"], allowed,
                     "capability canGetAndSetFMUstate")
        if reply["status"] == OK:
            observed = self.get_all() if self.state in GETTABLE else None
            self.snapshots[sid] = Snapshot(self.state, self.time, dict(self.values),
                                           set(self.pending_bad), observed,
                                           setup_done=self.setup_done)
            self.at_snapshot = self.snapshots[sid]

    def set_state(self, sid: int) -> None:
        snap = self.snapshots[sid]
        label = f"fmi2SetFMUstate(#{sid} taken in {snap.phase})"
        reply = self._request({"op": "set_state", "id": sid}, label)
        self._expect(label, reply["status"], (OK,), "a state of this instance")
        # The FMU state includes the phase it was taken in (the standard leaves this open;
        # this FMU restores it, and the model follows).
        self.state = snap.phase
        self.setup_done = snap.setup_done
        self.values = dict(snap.values)
        self.pending_bad = set(snap.pending)
        self.time = snap.time
        self.at_snapshot = snap
        observed = self.get_all()
        if snap.observed is not None and observed is not None:
            for key, x in snap.observed.items():
                assert same(observed[key], x), (
                    f"after fmi2SetFMUstate(#{sid}) {self.by_vr[key].name} = {observed[key]!r}"
                    f", but {x!r} when the state was taken\n  " + "\n  ".join(self.trace))

    def set_null_state(self) -> None:
        reply = self._request({"op": "set_state", "id": -1}, "fmi2SetFMUstate(NULL)")
        self._expect("fmi2SetFMUstate(NULL)", reply["status"], (ERROR,), "no state given")

    def free_state(self, sid: int | None) -> None:
        label = f"fmi2FreeFMUstate(#{sid})" if sid else "fmi2FreeFMUstate(NULL)"
        reply = self._request({"op": "free_state", "id": sid or -1}, label)
        # FMI 2.0: a NULL state is ignored.
        self._expect(label, reply["status"], (OK,), "freeing a state (or NULL) is allowed")
        assert reply["cleared"], f"{label} did not set the state pointer to NULL"
        self.snapshots.pop(sid, None)

    def serialize(self, sid: int, corruption: str, position: float = 0.5) -> None:
        label = f"fmi2SerializeFMUstate(#{sid})"
        reply = self._request({"op": "serialize", "id": sid}, label)
        allowed = (OK,) if self.can_serialize else (ERROR,)
        self._expect(label, reply["status"], allowed, "capability canSerializeFMUstate")
        if reply["status"] != OK:
            return
        data = bytes.fromhex(reply["data"])
        corrupt = corrupt_bytes(data, corruption, position)
        new = self.next_state_id
        self.next_state_id += 1
        label = f"fmi2DeSerializeFMUstate({corruption}, {len(corrupt)} bytes -> #{new})"
        reply = self._request({"op": "deserialize", "id": new, "data": corrupt.hex()}, label)
        if corrupt == data:
            self._expect(label, reply["status"], (OK,), "the FMU's own serialisation")
            self.snapshots[new] = self.snapshots[sid]
        else:
            self._expect(label, reply["status"], (OK, ERROR), "corrupted bytes")
            if reply["status"] == OK:
                # Accepting corrupted bytes is only fine if the FMU cannot tell (a changed
                # payload); restoring such a state must not crash (restore_corrupt).
                self.snapshots[new] = Snapshot(CORRUPT, 0.0, {}, set(), None)

    def restore_corrupt(self, sid: int) -> None:
        """Restore an accepted corrupted state, step, read: any status but no crash; then
        fmi2Reset must bring the instance back to a clean instantiated state."""
        label = f"fmi2SetFMUstate(#{sid}, corrupted payload)"
        reply = self._request({"op": "set_state", "id": sid}, label)
        if reply["status"] == OK:
            self.trace.append("fmi2DoStep / fmi2GetReal on it (any status)")
            self.worker.call({"op": "do_step", "t": self.time, "h": 1e-4, "no_set": 1})
            self.worker.call({"op": "get", "type": "Real",
                              "vrs": [v.vr for v in self.vars if v.type == "Real"]})
            self.reset()
            self.get_all()

    def derivatives(self, which: str) -> None:
        reals = [v for v in self.vars if v.type == "Real"]
        inputs = [v for v in reals if v.causality == "input"] or reals
        outputs = [v for v in reals if v.causality == "output"] or reals
        if which == "input":
            reply = self._request({"op": "input_derivatives", "vr": inputs[0].vr},
                                  "fmi2SetRealInputDerivatives")
            ok = self.can_input_derivatives and self.state in (INSTANTIATED, INIT,
                                                               STEP_COMPLETE)
        elif which == "output":
            reply = self._request({"op": "output_derivatives", "vr": outputs[0].vr},
                                  "fmi2GetRealOutputDerivatives")
            ok = self.max_output_order >= 1 and self.state in (STEP_COMPLETE, TERMINATED)
        else:
            reply = self._request({"op": "directional_derivative", "unknown": outputs[0].vr,
                                   "known": inputs[0].vr}, "fmi2GetDirectionalDerivative")
            ok = self.directional and self.state in GETTABLE
        if not ok:
            self._expect(f"{which} derivatives", reply["status"], (ERROR,),
                         "capability flag not set or wrong state")


def same(a: float, b: float) -> bool:
    """Equal, NaN included (a NaN accepted at set reads back as NaN)."""
    return a == b or (isinstance(a, float) and isinstance(b, float)
                      and math.isnan(a) and math.isnan(b))


def corrupt_bytes(data: bytes, how: str, position: float = 0.5) -> bytes:
    """A corrupted copy of serialised bytes (position in [0, 1): where a payload is hit)."""
    if how == "none":
        return data
    if how == "payload":  # eight bytes 0xff (a NaN, or a huge integer) somewhere inside
        k = min(int(position * len(data)), max(len(data) - 8, 0))
        return data[:k] + b"\xff" * min(8, len(data) - k) + data[k + 8:]
    if how == "truncated":
        return data[: len(data) // 2]
    if how == "empty":
        return b""
    if how == "extended":
        return data + b"\x00" * 16
    if how == "garbage":
        return bytes((i * 37 + 11) % 256 for i in range(len(data)))
    if how == "header":
        return bytes([data[0] ^ 0xFF]) + data[1:] if data else b"\xff"
    raise ValueError(how)


CORRUPTIONS = ("none", "none", "truncated", "empty", "extended", "garbage", "header",
               "payload", "payload")
CORRUPT = "corrupt"  # phase of a snapshot made from corrupted bytes the FMU accepted


# ---------------------------------------------------------------------------------------------
# The hypothesis state machine
# ---------------------------------------------------------------------------------------------
def candidate_values(var: Var, has_oracle: bool) -> list[float]:
    """Valid-looking and invalid values of one variable (the model decides which is which)."""
    invalid: list[float] = []
    if var.type == "Real":
        invalid = [math.nan, math.inf, -math.inf]
    if var.minimum is not None:
        invalid.append(var.minimum - max(1.0, abs(var.minimum)))
    if var.maximum is not None:
        invalid.append(var.maximum + max(1.0, abs(var.maximum)))
    start = var.start if var.start is not None else 0
    valid = [start]
    if has_oracle:  # the oracle decides the combinations, so vary the values freely
        if var.type == "Real":
            valid += [start * f for f in (0.5, 0.9, 1.1, 2.0)] + [0.0, -start]
            if var.minimum is not None:
                valid.append(var.minimum)
            if var.maximum is not None:
                valid.append(var.maximum)
        else:
            valid += [start + 1, start - 1, start + 3]
            if var.minimum is not None:
                valid.append(int(var.minimum))
            if var.maximum is not None:
                valid.append(int(min(var.maximum, start + 20)))
    values = valid + invalid
    if var.type == "Integer":
        values = [int(v) for v in values if math.isfinite(v) and abs(v) < 2**31]
    return values


def make_machine(fmu_dir: Path, md, oracle, worker_holder: dict, model_class=None):
    """A RuleBasedStateMachine class bound to one unzipped FMU."""
    from hypothesis import strategies as st
    from hypothesis.stateful import RuleBasedStateMachine, invariant, precondition, rule

    all_vars = variables_of(md)
    settable = [v for v in all_vars if v.causality in ("parameter", "input")]
    others = [v for v in all_vars if v.causality not in ("parameter", "input")]
    has_oracle = oracle is not None

    def worker() -> Worker:
        w = worker_holder.get("worker")
        if w is None or not w.alive:
            if w is not None:
                w.close()
            w = Worker(fmu_dir)
            worker_holder["worker"] = w
        return w

    set_choice = st.one_of(
        st.sampled_from(settable).flatmap(
            lambda v: st.tuples(st.just(v), st.sampled_from(candidate_values(v, has_oracle)))),
        st.sampled_from(others).flatmap(
            lambda v: st.tuples(st.just(v), st.just(0.0 if v.type == "Real" else 0))),
    ) if others else st.sampled_from(settable).flatmap(
        lambda v: st.tuples(st.just(v), st.sampled_from(candidate_values(v, has_oracle))))
    step_sizes = st.sampled_from([1e-6, 1e-5, 1e-4, 1e-4, 1e-3, 1e-3, 3.7e-3, 1e-2])
    bad_steps = st.sampled_from([0.0, -0.0, -1e-4, -1.0, math.nan, math.inf])

    class FmiCallSequences(RuleBasedStateMachine):
        def __init__(self) -> None:
            super().__init__()
            STATS.sequences += 1
            self.m = (model_class or FmiModel)(worker(), md, oracle)

        # -- life cycle --
        @precondition(lambda self: self.m.state == START)
        @rule(logging=st.booleans())
        def instantiate(self, logging):
            self.m.instantiate(logging)

        @precondition(lambda self: self.m.state == START)
        @rule(what=st.sampled_from(["guid", "kind"]))
        def instantiate_bad(self, what):
            self.m.instantiate_bad(what)

        @precondition(lambda self: self.m.state != START)
        @rule()
        def free(self):
            self.m.free()

        @precondition(lambda self: self.m.state in (START, STEP_COMPLETE))
        @rule(op=st.sampled_from(["enter", "exit", "terminate", "reset", "do_step", "get",
                                  "set", "setup", "get_state", "cancel"]))
        def null_component(self, op):
            self.m.null_component(op)

        @precondition(lambda self: self.m.state != STEP_COMPLETE)
        @rule(tol=st.sampled_from([None, 1e-6]), start=st.sampled_from([0.0, 0.25]))
        def initialise(self, tol, start):
            """The legal way to step complete from wherever the instance is (or is not)."""
            if self.m.state in (START,):
                self.m.instantiate(False)
            if self.m.state in (TERMINATED,):
                self.m.reset()
            if self.m.state == INSTANTIATED:
                self.m.setup(start, tol)
                self.m.enter()
            if self.m.state == INIT:
                self.m.exit()

        @precondition(lambda self: self.m.state != START)
        @rule(start=st.sampled_from([0.0, 0.0, 1.5, 1e-3]),
              tol=st.sampled_from([None, 1e-6, 1e-9]))
        def setup(self, start, tol):
            self.m.setup(start, tol)

        @precondition(lambda self: self.m.state != START)
        @rule()
        def enter(self):
            self.m.enter()

        @precondition(lambda self: self.m.state != START)
        @rule()
        def exit(self):
            self.m.exit()

        @precondition(lambda self: self.m.state != START)
        @rule()
        def terminate(self):
            self.m.terminate()

        @precondition(lambda self: self.m.state != START)
        @rule()
        def reset(self):
            self.m.reset()

        @precondition(lambda self: self.m.state != START)
        @rule()
        def cancel(self):
            self.m.cancel()

        # -- values --
        @precondition(lambda self: self.m.state != START)
        @rule(choice=set_choice)
        def set_value(self, choice):
            var, value = choice
            self.m.set_value(var, value)

        @precondition(lambda self: self.m.state != START)
        @rule(kind=st.sampled_from(["Real", "Integer"]))
        def set_wrong_vr(self, kind):
            self.m.set_wrong_vr(kind)

        @precondition(lambda self: self.m.state != START)
        @rule()
        def get_all(self):
            self.m.get_all()

        @precondition(lambda self: self.m.state != START)
        @rule()
        def get_wrong_vr(self):
            self.m.get_wrong_vr()

        # -- stepping (weighted: three rules step validly) --
        @precondition(lambda self: self.m.state != START)
        @rule(h=step_sizes, no_set=st.booleans())
        def do_step(self, h, no_set):
            self.m.do_step(h, 0.0, no_set)

        @precondition(lambda self: self.m.state == STEP_COMPLETE)
        @rule(h=step_sizes, n=st.integers(1, 5))
        def do_steps(self, h, n):
            for _ in range(n):
                self.m.do_step(h, 0.0, True)

        @precondition(lambda self: self.m.state != START)
        @rule(h=bad_steps)
        def do_bad_step(self, h):
            self.m.do_step(h, 0.0, True)

        @precondition(lambda self: self.m.state != START)
        @rule(h=step_sizes, error=st.sampled_from([-1e-3, 1e-3, 0.5, -0.5, 1.0]))
        def do_step_wrong_time(self, h, error):
            self.m.do_step(h, error, True)

        # -- FMU states --
        @precondition(lambda self: self.m.state != START)
        @rule()
        def get_state(self):
            self.m.get_state()

        @precondition(lambda self: self.m.state != START and any(
            s.phase != CORRUPT for s in self.m.snapshots.values()))
        @rule(data=st.data())
        def set_state(self, data):
            ids = sorted(k for k, s in self.m.snapshots.items() if s.phase != CORRUPT)
            self.m.set_state(data.draw(st.sampled_from(ids), label="state"))

        @precondition(lambda self: self.m.state != START and any(
            s.phase == CORRUPT for s in self.m.snapshots.values()))
        @rule(data=st.data())
        def restore_corrupt(self, data):
            ids = sorted(k for k, s in self.m.snapshots.items() if s.phase == CORRUPT)
            self.m.restore_corrupt(data.draw(st.sampled_from(ids), label="state"))

        @precondition(lambda self: self.m.state != START)
        @rule()
        def set_null_state(self):
            self.m.set_null_state()

        @precondition(lambda self: self.m.state != START)
        @rule(data=st.data())
        def free_state(self, data):
            ids = sorted(self.m.snapshots)
            sid = data.draw(st.sampled_from([*ids, None]), label="state")
            self.m.free_state(sid)

        @precondition(lambda self: self.m.state != START and any(
            s.phase != CORRUPT for s in self.m.snapshots.values()))
        @rule(data=st.data(), corruption=st.sampled_from(CORRUPTIONS),
              position=st.floats(0.0, 0.999))
        def serialize(self, data, corruption, position):
            ids = sorted(k for k, s in self.m.snapshots.items() if s.phase != CORRUPT)
            self.m.serialize(data.draw(st.sampled_from(ids), label="state"), corruption,
                             position)

        @precondition(lambda self: self.m.state != START)
        @rule(which=st.sampled_from(["input", "output", "directional"]))
        def derivatives(self, which):
            self.m.derivatives(which)

        @invariant()
        def worker_alive(self):
            assert self.m.worker.alive, "the worker process died"

        def teardown(self):
            m = self.m
            if m.worker.alive and m.state != START:
                for sid in list(m.snapshots):
                    m.worker.call({"op": "free_state", "id": sid})
                m.worker.call({"op": "free"})

    return FmiCallSequences


# ---------------------------------------------------------------------------------------------
# Regression sequences (minimal failing sequences found earlier, replayed call by call)
# ---------------------------------------------------------------------------------------------
#: Each entry: (what it once showed, [(method of FmiModel, args)]); set_value takes the
#: variable's name. Kept so that the same sequence keeps being checked, call by call.
REGRESSIONS: list[tuple[str, list[tuple[str, tuple]]]] = [
    # Found by the machine on its first runs; the FMU was right, the model too strict: in
    # initialization mode, with values that cannot initialise (z_p = 7 breaks
    # r_p/r_g = z_p/z_g), fmi2GetReal returns fmi2Error (with a message) because the outputs
    # cannot be computed. The model now accepts OK or Error there.
    ("fmi2GetReal in initialization mode with inconsistent parameters",
     [("instantiate", (False,)), ("enter", ()), ("set_value", ("z_p", 7)), ("get_all", ()),
      ("set_value", ("z_p", 6)), ("get_all", ()), ("exit", ()), ("do_step", (1e-4, 0.0, True)),
      ("free", ())]),
    # A refused value while stepping leaves the instance usable; a restored state steps the
    # same way again (determinism) after a rejected step and a rejected input.
    ("rejections in step complete, then a restored state",
     [("instantiate", (True,)), ("setup", (0.0, None)), ("enter", ()), ("exit", ()),
      ("get_state", ()), ("do_step", (1e-3, 0.0, True)), ("set_value", ("alpha", 2.0)),
      ("do_step", (-1e-3, 0.0, True)), ("do_step", (1e-3, 0.5, True)), ("set_state", (1,)),
      ("do_step", (1e-3, 0.0, True)), ("serialize", (1, "truncated")),
      ("serialize", (1, "none")), ("set_state", (3,)), ("do_step", (1e-3, 0.0, True)),
      ("terminate", ()), ("free", ())]),
]


def replay(model: FmiModel, steps: list[tuple[str, tuple]]) -> None:
    for method, args in steps:
        if method == "set_value":
            name, value = args
            args = (next(v for v in model.vars if v.name == name), value)
        getattr(model, method)(*args)


# ---------------------------------------------------------------------------------------------
# pytest entry points
# ---------------------------------------------------------------------------------------------
def run_machine(fmu, oracle, max_examples: int, steps: int, derandomize: bool = True,
                model_class=None, shrink: bool = True) -> Stats:
    """Run the state machine on one unzipped FMU; returns the call statistics of this run."""
    from hypothesis import HealthCheck, Phase, settings
    from hypothesis.stateful import run_state_machine_as_test

    STATS.__init__()  # the counters of this run only
    holder: dict = {}
    machine = make_machine(fmu.directory, fmu.md, oracle, holder, model_class)
    phases = list(Phase) if shrink else [Phase.explicit, Phase.generate]
    try:
        run_state_machine_as_test(
            machine,
            settings=settings(max_examples=max_examples, stateful_step_count=steps,
                              deadline=None, derandomize=derandomize, phases=phases,
                              suppress_health_check=list(HealthCheck), database=None))
    finally:
        if holder.get("worker") is not None:
            holder["worker"].close()
    return STATS


if __name__ == "__main__" and len(sys.argv) == 3 and sys.argv[1] == "--worker":
    worker_main(sys.argv[2])
