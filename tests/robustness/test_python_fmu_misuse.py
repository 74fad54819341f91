"""GearPairPy.fmu answers a hostile host's misuse like GearPair.fmu does.

Each case (a sequence of raw FMI calls: bad instantiation arguments, NULL components and
arrays, calls out of sequence, non-finite times, bad state pointers and bytes) runs in a
child process of its own against each FMU, through fmpy's low-level fmi2 functions; the
child prints the status of every call. A crash of the FMU ends the child with a signal, and
the test fails with the case's name instead of taking pytest down. The oracle is GearPair.fmu
(the native framework's FMI state machine): both FMUs must give the same statuses, and
every fmi2Error (or NULL instance) must come with a logged message.

The Python FMU's serialised state (the shim's header with a CRC-32 and the slave's JSON) is
also attacked on its own: every single-bit flip, and crafted states (a correct CRC over
values the setters refuse, wrong sizes, wrong types), all refused with fmi2Error, leaving
the instance usable.
"""

from __future__ import annotations

import json
import os
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import pytest

OK, WARNING, DISCARD, ERROR, FATAL = 0, 1, 2, 3, 4
HEADER = struct.Struct("<8sIIdQI")  # the shim's header: magic, version, state, time, size, CRC


# ---------------------------------------------------------------------------------------------
# The child: one case against one unzipped FMU
# ---------------------------------------------------------------------------------------------
def child_main(fmu_dir: str, case: str) -> None:  # pragma: no cover - runs in the child
    from ctypes import (
        POINTER,
        byref,
        c_char,
        c_char_p,
        c_double,
        c_int,
        c_size_t,
        c_uint,
        c_void_p,
        cast,
        create_string_buffer,
    )

    from fmpy.fmi1 import FMICallException
    from fmpy_child import raw_slave

    errors: list[str] = []

    def log(status: int, _category: str, message: str) -> None:
        if status >= ERROR:
            errors.append(message)

    protocol, md, fmu, callbacks, resources = raw_slave(fmu_dir, "misuse", log)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    results: list[list] = []

    def record(label: str, status) -> int:
        said = bool(errors)
        errors.clear()
        # without an instance there is no logger to say why: fmi2*(NULL)
        if status in (ERROR, FATAL, "NULL") and not said and case != "null_component":
            status = f"{status} without a message"
        results.append([label, status])
        return status

    def call(label: str, fn, *args) -> int:
        try:
            status = int(fn(*args))
        except FMICallException as e:
            status = int(e.status)
        return record(label, status)

    guid_of_fmu = md.guid.encode()

    def instantiate(label: str, name=b"misuse", kind=1, guid=guid_of_fmu,
                    location=resources, functions=True):
        c = fmu.fmi2Instantiate(name, kind, guid, location,
                                byref(callbacks) if functions else None, 0, 0)
        record(label, "instance" if c else "NULL")
        return c

    def running(label: str, c, start: float = 0.0) -> None:
        call(f"{label}: setup", fmu.fmi2SetupExperiment, c, 0, 0.0, start, 0, 0.0)
        call(f"{label}: enter", fmu.fmi2EnterInitializationMode, c)
        call(f"{label}: exit", fmu.fmi2ExitInitializationMode, c)

    def step(label: str, c, t: float, h: float = 1e-3) -> int:
        return call(label, fmu.fmi2DoStep, c, t, h, 1)

    real = (c_uint * 1)(vr["x"])
    value = (c_double * 1)()

    if case == "instantiate":
        for label, kwargs in [
            ("NULL resource location", {"location": None}),
            ("non-existent resource location", {"location": b"file:///nonexistent/resources"}),
            ("an existing folder that is not the FMU's", {"location": b"file:///tmp"}),
            ("a resource location that is no URI", {"location": b"resources"}),
            ("NULL callbacks", {"functions": False}),
        ]:  # the native FMU needs no resources: an instance, usable
            c = instantiate(label, **kwargs)
            if c:
                running(label, c)
                step(f"{label}: doStep", c, 0.0)
                fmu.fmi2FreeInstance(c)
        for label, kwargs in [
            ("wrong GUID", {"guid": b"{00000000-0000-0000-0000-000000000000}"}),
            # (fmi2ModelExchange is no misuse of the native FMU, which offers it: not compared)
            ("NULL GUID", {"guid": None}),
            ("NULL instance name", {"name": None}), ("empty instance name", {"name": b""}),
        ]:
            c = instantiate(label, **kwargs)
            if c:
                fmu.fmi2FreeInstance(c)
    elif case == "debug_logging":
        c = instantiate("instance")
        names = (c_char_p * 2)(b"logEvents", b"logAll")
        call("categories known", fmu.fmi2SetDebugLogging, c, 1, 2, names)
        call("an unknown category", fmu.fmi2SetDebugLogging, c, 1, 1,
             (c_char_p * 1)(b"nonsense"))
        call("a NULL category", fmu.fmi2SetDebugLogging, c, 1, 1, (c_char_p * 1)())
        call("categories NULL, nCategories 1", fmu.fmi2SetDebugLogging, c, 1, 1, None)
        call("all off", fmu.fmi2SetDebugLogging, c, 0, 0, None)
        running("still usable", c)
        fmu.fmi2FreeInstance(c)
    elif case == "null_component":
        for name, args in [
            ("SetupExperiment", (0, 0.0, 0.0, 0, 0.0)), ("EnterInitializationMode", ()),
            ("ExitInitializationMode", ()), ("Terminate", ()), ("Reset", ()),
            ("GetReal", (real, 1, value)), ("SetReal", (real, 1, value)),
            ("DoStep", (0.0, 1e-3, 1)), ("SetDebugLogging", (1, 0, None)),
            ("GetFMUstate", (byref(c_void_p()),)), ("SetFMUstate", (None,)),
            ("FreeFMUstate", (byref(c_void_p()),)), ("CancelStep", ()),
        ]:
            call(f"fmi2{name}(NULL)", getattr(fmu, f"fmi2{name}"), None, *args)
        fmu.fmi2FreeInstance(None)
        record("fmi2FreeInstance(NULL)", OK)
    elif case == "null_arrays":
        c = instantiate("instance")
        running("init", c)
        integer = (c_int * 1)()
        boolean = (c_int * 1)()
        string = (c_char_p * 1)()
        for kind, data in [("Real", value), ("Integer", integer), ("Boolean", boolean),
                           ("String", string)]:
            for what in ("Get", "Set"):
                fn = getattr(fmu, f"fmi2{what}{kind}")
                call(f"fmi2{what}{kind}(vr NULL, nvr 1)", fn, c, None, 1, data)
                call(f"fmi2{what}{kind}(value NULL, nvr 1)", fn, c, real, 1, None)
                call(f"fmi2{what}{kind}(NULL, NULL, nvr 0)", fn, c, None, 0, None)
                call(f"fmi2{what}{kind}(NULL, NULL, nvr 3)", fn, c, None, 3, None)
        call("fmi2SetString(a NULL string)", fmu.fmi2SetString, c, real, 1, string)
        step("still usable: doStep", c, 0.0)
        call("still usable: fmi2GetReal", fmu.fmi2GetReal, c, real, 1, value)
        fmu.fmi2FreeInstance(c)
    elif case == "call_sequence":
        c = instantiate("instance")
        status_value = c_int()
        call("fmi2GetReal in instantiated", fmu.fmi2GetReal, c, real, 1, value)
        step("fmi2DoStep in instantiated", c, 0.0)
        call("fmi2ExitInitializationMode in instantiated", fmu.fmi2ExitInitializationMode, c)
        call("fmi2Terminate in instantiated", fmu.fmi2Terminate, c)
        call("fmi2GetStatus in instantiated", fmu.fmi2GetStatus, c, 0, byref(status_value))
        call("setup", fmu.fmi2SetupExperiment, c, 0, 0.0, 0.0, 0, 0.0)
        call("enter", fmu.fmi2EnterInitializationMode, c)
        call("fmi2EnterInitializationMode twice", fmu.fmi2EnterInitializationMode, c)
        call("fmi2SetupExperiment in initialisation", fmu.fmi2SetupExperiment, c, 0, 0.0, 0.0,
             0, 0.0)
        step("fmi2DoStep in initialisation", c, 0.0)
        call("exit", fmu.fmi2ExitInitializationMode, c)
        call("fmi2ExitInitializationMode twice", fmu.fmi2ExitInitializationMode, c)
        call("fmi2EnterInitializationMode when stepping", fmu.fmi2EnterInitializationMode, c)
        step("doStep", c, 0.0)
        last = c_double()
        call("fmi2GetRealStatus(last successful time)", fmu.fmi2GetRealStatus, c, 2,
             byref(last))
        results.append(["last successful time", last.value])
        call("fmi2GetStatus(do step status)", fmu.fmi2GetStatus, c, 0, byref(status_value))
        call("fmi2CancelStep", fmu.fmi2CancelStep, c)
        call("terminate", fmu.fmi2Terminate, c)
        step("fmi2DoStep after fmi2Terminate", c, 1e-3)
        call("fmi2SetReal after fmi2Terminate", fmu.fmi2SetReal, c,
             (c_uint * 1)(vr["T_p"]), 1, (c_double * 1)(1000.0))
        call("fmi2Terminate twice", fmu.fmi2Terminate, c)
        call("fmi2GetReal after fmi2Terminate", fmu.fmi2GetReal, c, real, 1, value)
        call("reset", fmu.fmi2Reset, c)
        running("after reset", c, 0.5)
        step("after reset: doStep from the new start time", c, 0.5)
        fmu.fmi2FreeInstance(c)
    elif case == "bad_times":
        c = instantiate("instance")
        for label, start, stop_defined, stop in [("startTime NaN", float("nan"), 0, 0.0),
                                                 ("startTime inf", float("inf"), 0, 0.0),
                                                 ("stopTime before startTime", 1.0, 1, 0.5)]:
            call(f"fmi2SetupExperiment({label})", fmu.fmi2SetupExperiment, c, 0, 0.0, start,
                 stop_defined, stop)
        running("valid", c)
        for label, t, h in [("t NaN", float("nan"), 1e-3), ("t inf", float("inf"), 1e-3),
                            ("t -inf", -float("inf"), 1e-3), ("h NaN", 0.0, float("nan")),
                            ("h inf", 0.0, float("inf")), ("h 0", 0.0, 0.0),
                            ("h < 0", 0.0, -1e-3), ("t not the FMU's", 0.5, 1e-3),
                            ("h below the time resolution", 0.0, 1e-330)]:
            step(f"fmi2DoStep({label})", c, t, h)
        step("still usable: doStep", c, 0.0)
        fmu.fmi2FreeInstance(c)
    elif case == "state_pointers":
        c = instantiate("instance")
        running("init", c)
        size = c_size_t()
        foreign = create_string_buffer(256)  # zeros: no state of the FMU
        call("fmi2GetFMUstate(NULL)", fmu.fmi2GetFMUstate, c, None)
        call("fmi2SetFMUstate(NULL)", fmu.fmi2SetFMUstate, c, None)
        call("fmi2SetFMUstate(a foreign pointer)", fmu.fmi2SetFMUstate, c, foreign)
        call("fmi2FreeFMUstate(NULL)", fmu.fmi2FreeFMUstate, c, None)
        call("fmi2FreeFMUstate(&NULL)", fmu.fmi2FreeFMUstate, c, byref(c_void_p()))
        call("fmi2FreeFMUstate(a foreign pointer)", fmu.fmi2FreeFMUstate, c,
             byref(cast(foreign, c_void_p)))
        call("fmi2SerializedFMUstateSize(NULL state)", fmu.fmi2SerializedFMUstateSize, c,
             None, byref(size))
        state = c_void_p()
        call("fmi2GetFMUstate", fmu.fmi2GetFMUstate, c, byref(state))
        call("fmi2SerializedFMUstateSize(size NULL)", fmu.fmi2SerializedFMUstateSize, c,
             state, None)
        call("fmi2SerializeFMUstate(bytes NULL)", fmu.fmi2SerializeFMUstate, c, state, None,
             10)
        call("fmi2SerializeFMUstate(a short buffer)", fmu.fmi2SerializeFMUstate, c, state,
             create_string_buffer(8), 8)
        call("fmi2DeSerializeFMUstate(bytes NULL)", fmu.fmi2DeSerializeFMUstate, c, None, 10,
             byref(c_void_p()))
        call("fmi2DeSerializeFMUstate(state NULL)", fmu.fmi2DeSerializeFMUstate, c,
             create_string_buffer(64), 64, None)
        step("doStep", c, 0.0)
        call("fmi2SetFMUstate (back to t = 0)", fmu.fmi2SetFMUstate, c, state)
        step("doStep from the restored time", c, 0.0)
        call("fmi2FreeFMUstate", fmu.fmi2FreeFMUstate, c, byref(state))
        results.append(["the state pointer was cleared", state.value is None])
        fmu.fmi2FreeInstance(c)
    elif case in ("state_bytes", "bit_flips", "crafted"):
        c = instantiate("instance")
        running("init", c)
        step("doStep", c, 0.0)
        state = c_void_p()
        call("fmi2GetFMUstate", fmu.fmi2GetFMUstate, c, byref(state))
        size = c_size_t()
        call("fmi2SerializedFMUstateSize", fmu.fmi2SerializedFMUstateSize, c, state,
             byref(size))
        buffer = create_string_buffer(size.value)
        call("fmi2SerializeFMUstate", fmu.fmi2SerializeFMUstate, c, state, buffer, size.value)
        good = buffer.raw[:size.value]

        def deserialize(label: str, data: bytes, restore: bool = True) -> int:
            raw = create_string_buffer(data, max(1, len(data)))
            restored = c_void_p()
            status = call(label, fmu.fmi2DeSerializeFMUstate, c, cast(raw, POINTER(c_char)),
                          len(data), byref(restored))
            if status in (OK, WARNING) and restore:  # accepted: it must restore and step
                call(f"{label}: restore", fmu.fmi2SetFMUstate, c, restored)
                t = c_double()
                fmu.fmi2GetRealStatus(c, 2, byref(t))
                call(f"{label}: step", fmu.fmi2DoStep, c, t.value, 1e-4, 1)
                fmu.fmi2FreeFMUstate(c, byref(restored))
                fmu.fmi2SetFMUstate(c, state)
                errors.clear()
            return status

        if case == "state_bytes":
            garbage = bytes((i * 7919 + 13) % 256 for i in range(len(good)))
            for label, data in [("garbage", garbage), ("truncated", good[:len(good) // 2]),
                                ("one byte short", good[:-1]), ("empty", b""),
                                ("zeros", bytes(len(good))),
                                ("eight 0xff bytes in the middle",
                                 good[:len(good) // 2] + b"\xff" * 8 + good[len(good) // 2 + 8:])]:
                deserialize(f"fmi2DeSerializeFMUstate({label})", data)
            deserialize("fmi2DeSerializeFMUstate(the valid bytes)", good)
        elif case == "bit_flips":  # statuses only (each flip's status, counted)
            counts: dict[int, int] = {}
            for bit in range(8 * len(good)):
                flipped = bytearray(good)
                flipped[bit // 8] ^= 1 << (bit % 8)
                status = deserialize("flip", bytes(flipped))
                counts[status] = counts.get(status, 0) + 1
            results[:] = [["flips", len(good) * 8], ["statuses", counts]]
        else:  # crafted: the JSON payload edited, the header's size and CRC made consistent
            magic, version, machine, time, _, _ = HEADER.unpack_from(good)
            original = json.loads(good[HEADER.size:])

            def pack(payload: bytes) -> bytes:
                header = HEADER.pack(magic, version, machine, time, len(payload), 0)
                crc = zlib.crc32(header[:-4] + payload)
                return HEADER.pack(magic, version, machine, time, len(payload), crc) + payload

            for label in CRAFTED:
                deserialize(label, pack(craft(original, label)), restore=False)
            deserialize("the valid bytes, re-packed", pack(json.dumps(original).encode()))
            alpha = (c_double * 1)()
            call("still usable: fmi2GetReal(alpha)", fmu.fmi2GetReal, c,
                 (c_uint * 1)(vr["alpha"]), 1, alpha)
            results.append(["alpha unchanged", alpha[0] == original["values"]["alpha"]])
            step("still usable: doStep", c, 1e-3)
        call("fmi2FreeFMUstate", fmu.fmi2FreeFMUstate, c, byref(state))
        fmu.fmi2FreeInstance(c)
    protocol.write(json.dumps(results) + "\n")
    protocol.flush()
    # Every FMI call is done and checked. Leave without the exit handlers: pythonfmu's own
    # library (binaries/*/GearPairPy_pythonfmu.so, not gearfmu's code) reads freed memory at
    # process exit - its destructor finalizePythonInterpreter runs after its static objects
    # were destroyed (valgrind: "Invalid read ... finalizePythonInterpreter", the block freed
    # by __run_exit_handlers) - which glibc sometimes aborts on ("corrupted double-linked
    # list"; docs/python_fmu.md, "Known issue").
    sys.stderr.flush()
    os._exit(0)


#: Crafted states of the Python FMU: each refused although its CRC is right.
CRAFTED = ("alpha = 5", "mu = -1", "rtol = 1", "pulse_mean = 7", "n_max = 1e10", "z_p = 2.5",
           "k_av = NaN", "z_p = 7 (inconsistent gear data)", "a value missing", "an extra field",
           "300 state components", "a NaN state component", "a string state component",
           "tooth 10**9", "contact 5", "300 modes", "an initialised state without solver",
           "negative step size", "infinite time", "not a dict", "deeply nested",
           "experiment tolerance 1")


def craft(state: dict, label: str) -> bytes:
    """The JSON of the decoded state with the change `label` names."""
    s = json.loads(json.dumps(state))
    values, solver = s["values"], s["solver"]
    edits = {
        "alpha = 5": lambda: values.update(alpha=5.0),
        "mu = -1": lambda: values.update(mu=-1.0),
        "rtol = 1": lambda: values.update(rtol=1.0),
        "pulse_mean = 7": lambda: values.update(pulse_mean=7),
        "n_max = 1e10": lambda: values.update(n_max=10**10),
        "z_p = 2.5": lambda: values.update(z_p=2.5),
        "k_av = NaN": lambda: values.update(k_av=float("nan")),
        "z_p = 7 (inconsistent gear data)": lambda: values.update(z_p=7),
        "a value missing": lambda: values.pop("mu"),
        "an extra field": lambda: s.update(extra=1),
        "300 state components": lambda: solver.__setitem__(1, [0.0] * 300),
        "a NaN state component": lambda: solver[1].__setitem__(2, float("nan")),
        "a string state component": lambda: solver[1].__setitem__(2, "0.0"),
        "tooth 10**9": lambda: solver[2].__setitem__(2, 10**9),
        "contact 5": lambda: solver[2].__setitem__(0, 5),
        "300 modes": lambda: solver.__setitem__(2, [1] * 300),
        "an initialised state without solver": lambda: s.update(solver=None),
        "negative step size": lambda: solver.__setitem__(5, -1.0),
        "infinite time": lambda: solver.__setitem__(0, float("inf")),
        "experiment tolerance 1": lambda: s.update(experiment_tolerance=1.0),
    }
    if label == "not a dict":
        return json.dumps([s]).encode()
    if label == "deeply nested":  # deeper than Python's recursion limit
        return b'{"values": ' + b"[" * 100_000 + b"]" * 100_000 + b"}"
    edits[label]()
    return json.dumps(s).encode()


# ---------------------------------------------------------------------------------------------
# The parent (pytest)
# ---------------------------------------------------------------------------------------------
CASES = ("instantiate", "debug_logging", "null_component", "null_arrays", "call_sequence",
         "bad_times", "state_pointers", "state_bytes")


def run_case(fmu_dir: Path, case: str) -> list[list]:
    """The results of one case in a fresh child process; a crash fails the test."""
    proc = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--case",
                           str(fmu_dir), case], capture_output=True, text=True, timeout=600,
                          check=False)
    assert proc.returncode == 0, (f"the FMU in {fmu_dir.name} crashed in case {case!r} (exit "
                                  f"{proc.returncode}):\n{proc.stderr[-3000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def both(gearpair, gearpair_py) -> dict[str, Path]:
    return {"GearPair": gearpair.directory, "GearPairPy": gearpair_py.directory}


@pytest.mark.parametrize("case", CASES)
def test_python_fmu_answers_misuse_like_the_native_fmu(both: dict[str, Path], case: str) -> None:
    native = run_case(both["GearPair"], case)
    python = run_case(both["GearPairPy"], case)
    for label, status in native + python:
        assert "without a message" not in str(status), label
    assert [label for label, _ in python] == [label for label, _ in native]
    differ = [(label, n, p) for (label, n), (_, p) in zip(native, python, strict=True) if n != p]
    assert not differ, "statuses differ (call, GearPair, GearPairPy):\n" + "\n".join(
        map(str, differ))


def test_the_comparison_can_fail(both: dict[str, Path]) -> None:
    """The native FMU really refuses what the cases expect to be refused, and accepts the
    legal calls: the comparison is not between two FMUs that accept everything."""
    statuses = dict(map(tuple, run_case(both["GearPair"], "call_sequence")))
    assert statuses["fmi2DoStep after fmi2Terminate"] == ERROR
    assert statuses["doStep"] == OK
    assert statuses["last successful time"] == pytest.approx(1e-3, abs=1e-15)
    states = dict(map(tuple, run_case(both["GearPair"], "state_bytes")))
    assert states["fmi2DeSerializeFMUstate(garbage)"] == ERROR
    assert states["fmi2DeSerializeFMUstate(the valid bytes)"] == OK


def test_every_bit_flip_of_a_python_state_is_refused(gearpair_py) -> None:
    results = dict(map(tuple, run_case(gearpair_py.directory, "bit_flips")))
    assert results["flips"] > 8 * HEADER.size
    assert results["statuses"] == {str(ERROR): results["flips"]}


def test_crafted_python_states_are_refused_and_the_instance_stays_usable(gearpair_py) -> None:
    results = run_case(gearpair_py.directory, "crafted")
    statuses = dict(map(tuple, results))
    for label in CRAFTED:
        assert statuses[label] == ERROR, (label, statuses[label])
    assert statuses["the valid bytes, re-packed"] == OK  # the test packs like the shim
    assert statuses["alpha unchanged"] is True
    assert statuses["still usable: doStep"] == OK


@pytest.fixture(scope="module")
def sanitized_py(gearpair_py, tmp_path_factory) -> tuple[Path, dict[str, str]]:
    """A copy of the unzipped GearPairPy.fmu whose shim is built with AddressSanitizer and
    UBSan, and the environment that preloads their runtimes into the (unsanitized) Python."""
    import shutil

    from gearfmu.build.pythonfmu import compile_shim

    gcc = shutil.which("gcc")
    runtimes = [subprocess.run([gcc, f"-print-file-name={name}"], capture_output=True,
                               text=True, check=True).stdout.strip() if gcc else name
                for name in ("libasan.so", "libubsan.so")]
    if gcc is None or not all(Path(r).is_file() for r in runtimes):
        pytest.skip("gcc with the AddressSanitizer and UBSan runtimes is needed")
    from gearfmu.fmi.gearpair_table import LOG_CATEGORIES

    folder = tmp_path_factory.mktemp("sanitized") / "GearPairPy"
    shutil.copytree(gearpair_py.directory, folder)
    library = next((folder / "binaries").glob("*/GearPairPy.so"))
    library.unlink()
    compile_shim(library, gearpair_py.md.guid, [name for name, _ in LOG_CATEGORIES],
                 cflags=("-O1", "-g", "-fsanitize=address,undefined", "-fno-omit-frame-pointer"))
    env = {"LD_PRELOAD": " ".join(runtimes), "ASAN_OPTIONS": "detect_leaks=0",
           "UBSAN_OPTIONS": "print_stacktrace=1"}
    return folder, env


@pytest.mark.parametrize("case", [*CASES, "crafted", "bit_flips"])
def test_the_shim_is_clean_under_sanitizers(sanitized_py, case: str) -> None:
    """Every misuse case through a shim built with -fsanitize=address,undefined: no report
    (Python itself is not instrumented; only the shim's own memory and arithmetic are)."""
    folder, env = sanitized_py
    proc = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--case",
                           str(folder), case], capture_output=True, text=True, timeout=900,
                          check=False, env={**os.environ, **env})
    reports = [line for line in proc.stderr.splitlines()
               if "AddressSanitizer" in line or "runtime error" in line]
    assert proc.returncode == 0 and not reports, proc.stderr[-3000:]
    assert json.loads(proc.stdout.strip().splitlines()[-1])  # the case ran to its end


#: Examples of the random call sequences on the Python FMU (fewer than on the native FMU:
#: each call crosses into Python).
PY_EXAMPLES = int(os.environ.get("ROBUSTNESS_PY_EXAMPLES", "300"))


def test_random_call_sequences_on_the_python_fmu(gearpair_py, gearpair_oracle) -> None:
    """The native FMU's state machine (test_call_sequences) plays random FMI call sequences
    on GearPairPy.fmu with the same validity oracle: the same call-sequence rules, value
    checks and state handling."""
    from call_sequences import run_machine
    from test_call_sequences import STEP_COUNT

    stats = run_machine(gearpair_py, gearpair_oracle, PY_EXAMPLES, STEP_COUNT)  # this run's
    assert stats.sequences >= PY_EXAMPLES
    assert stats.calls > 5 * PY_EXAMPLES


if __name__ == "__main__" and len(sys.argv) == 4 and sys.argv[1] == "--case":
    # the child is not under pytest: the harness folder as tests/robustness/conftest.py adds it
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "scripts" / "robustness"))
    child_main(sys.argv[2], sys.argv[3])
