"""valgrind memcheck of every native FMU (the runs and the report filter; a library of
test_memory.py and of scripts/robustness_report.py).

Two hosts run under valgrind:

- the C host (fmu_host.c): a short run with the FMU-state functions exercised before every
  step and a second run after fmi2Reset; and a run whose start value is refused (error path);
- fmpy in Python (PYTHONMALLOC=malloc, so that Python's own allocator does not hide the
  heap from valgrind): this file run as a script with ``--payload DIR`` makes legal and
  illegal calls (bad values, out-of-sequence calls, corrupted serialised states, get/set/
  free of FMU states, reset, terminate, free).

The interpreter's own reports (CPython and its extension modules make valgrind noisy) are
isolated by valgrind's XML output: only errors with a stack frame in the FMU's shared
library count — invalid reads/writes/frees, uses of uninitialised values, and "definitely
lost" blocks allocated from the FMU's code.

valgrind comes from Debian (.ci/run installs it with apt-get when missing); without it the
tests skip, saying so.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

VALGRIND = shutil.which("valgrind")
#: valgrind error kinds that are memory-safety errors (everything except leaks).
ACCESS_KINDS = ("InvalidRead", "InvalidWrite", "InvalidFree", "MismatchedFree",
                "InvalidJump", "Overlap", "InvalidMemPool", "UninitCondition", "UninitValue",
                "SyscallParam", "ClientCheck", "FishyValue")


#: Every callback structure given to fmpy's logger proxy, kept for the process: the proxy
#: forwards to the logger registered last, which must never be freed.
_PROXIED: list = []


@dataclass
class MemcheckReport:
    """What valgrind found in frames of the FMU's library."""

    invalid: list[str]  # memory-safety errors
    definitely_lost: list[str]  # leaks allocated from the FMU
    lost_bytes: int
    total_errors: int  # all errors valgrind reported (incl. the interpreter's)
    returncode: int
    log_tail: str

    @property
    def clean(self) -> bool:
        return not self.invalid and not self.definitely_lost


def _frames(error: ET.Element) -> list[tuple[str, str]]:
    out = []
    for frame in error.iter("frame"):
        out.append((frame.findtext("obj") or "", frame.findtext("fn") or "?"))
    return out


def parse_memcheck(xml_path: Path, library: Path) -> tuple[list, list, int, int]:
    """(invalid, definitely lost, lost bytes, all errors) with a frame in `library`."""
    tree = ET.parse(xml_path)
    lib = os.path.realpath(library)
    invalid, lost, lost_bytes, total = [], [], 0, 0
    for error in tree.getroot().iter("error"):
        total += 1
        kind = error.findtext("kind") or ""
        frames = _frames(error)
        in_fmu = [fn for obj, fn in frames if obj and os.path.realpath(obj) == lib]
        if not in_fmu:
            continue
        what = (error.findtext("what") or error.findtext("xwhat/text") or kind).strip()
        text = f"{kind}: {what} (in {' <- '.join(in_fmu[:4])})"
        if kind == "Leak_DefinitelyLost":
            lost.append(text)
            lost_bytes += int(error.findtext("xwhat/leakedbytes") or 0)
        elif kind in ACCESS_KINDS:
            invalid.append(text)
    return invalid, lost, lost_bytes, total


def memcheck(cmd: list[str], library: Path, out_dir: Path, env: dict | None = None,
             timeout: float = 900) -> MemcheckReport:
    xml_path = out_dir / "memcheck.xml"
    vg = [VALGRIND or "valgrind", "--tool=memcheck", "--leak-check=full",
          "--show-leak-kinds=definite", "--errors-for-leak-kinds=definite",
          "--track-origins=no", "--num-callers=30", "--keep-debuginfo=yes", "--xml=yes",
          f"--xml-file={xml_path}"]  # keep-debuginfo: stacks of the FMU after dlclose
    proc = subprocess.run([*vg, *cmd], capture_output=True, text=True, timeout=timeout,
                          env=env)
    invalid, lost, lost_bytes, total = parse_memcheck(xml_path, library)
    return MemcheckReport(invalid, lost, lost_bytes, total, proc.returncode,
                          (proc.stdout + proc.stderr)[-2000:])


def fmu_library(fmu) -> Path:
    return fmu.directory / "binaries" / "linux64" / f"{fmu.model_identifier}.so"


def c_host_scenarios(fmu, helpers) -> dict[str, tuple[list[str], int]]:
    """Arguments of the C host under valgrind, with the expected exit code."""
    names = {v.name for v in fmu.md.modelVariables}
    ok = helpers.host_args(fmu, stop=2e-3, step=2e-4)
    scenarios = {"run+states+reset": ([*ok, "--states", "--runs", "2"], 0)}
    inputs = [v for v in fmu.md.modelVariables if v.causality == "input" and v.type == "Real"]
    if inputs:
        bad = helpers.host_args(fmu, stop=1e-3, step=1e-4, reals={inputs[0].name: float("nan")})
        scenarios["refused NaN input"] = (bad, 2)
    if "alpha" in names:
        scenarios["refused alpha"] = (helpers.host_args(fmu, stop=1e-3, step=1e-4,
                                                        reals={"alpha": 2.0}), 2)
    return scenarios


def run_c_host_memcheck(fmu, helpers, host: Path, out_dir: Path) -> dict[str, MemcheckReport]:
    reports = {}
    for label, (args, expected_rc) in c_host_scenarios(fmu, helpers).items():
        d = out_dir / label.replace(" ", "_").replace("+", "_")
        d.mkdir(parents=True, exist_ok=True)
        r = memcheck([str(host), *args], fmu_library(fmu), d)
        assert r.returncode in (expected_rc, 99), f"{label}: exit {r.returncode}\n{r.log_tail}"
        reports[label] = r
    return reports


def run_fmpy_memcheck(fmu, out_dir: Path, mode: str = "--payload") -> MemcheckReport:
    env = dict(os.environ, PYTHONMALLOC="malloc")
    return memcheck([sys.executable, str(Path(__file__).resolve()), mode,
                     str(fmu.directory)], fmu_library(fmu), out_dir, env=env)


def run_fmpy_memcheck_each(fmus: list, out_dir: Path) -> dict[str, MemcheckReport]:
    """The fmpy payload of every FMU, one after the other in one Python under valgrind (its
    start-up under memcheck, ~8 s, is most of a run), one report per FMU: its own library's
    errors and leaks (the libraries are told apart by their paths, as the interpreter's are),
    and as its return code the payload's (-1: the payload never finished, e.g. a crash)."""
    env = dict(os.environ, PYTHONMALLOC="malloc")
    codes = out_dir / "payloads.tsv"
    cmd = [sys.executable, str(Path(__file__).resolve()), "--payloads", str(codes),
           *(str(f.directory) for f in fmus)]
    run = memcheck(cmd, Path(os.devnull), out_dir, env=env)
    lines = codes.read_text().splitlines() if codes.exists() else []
    finished = dict(line.split("\t") for line in lines)
    xml_path = out_dir / "memcheck.xml"
    reports = {}
    for fmu in fmus:
        invalid, lost, lost_bytes, total = parse_memcheck(xml_path, fmu_library(fmu))
        reports[fmu.model_identifier] = MemcheckReport(
            invalid, lost, lost_bytes, total, int(finished.get(str(fmu.directory), -1)),
            run.log_tail)
    return reports


# ---- the payload run under valgrind ---------------------------------------------------------
def payload(fmu_dir: str) -> int:  # pragma: no cover - runs under valgrind
    """Legal and illegal calls through fmpy, and one FMU state the host never frees (left to
    fmi2FreeInstance); exits 0 if the FMU answered as expected."""
    import math
    from ctypes import byref, c_double, c_uint, c_void_p, create_string_buffer

    from fmpy import calloc, free, read_model_description
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import (
        FMU2Slave,
        fmi2CallbackAllocateMemoryTYPE,
        fmi2CallbackFreeMemoryTYPE,
        fmi2CallbackFunctions,
        fmi2CallbackLoggerTYPE,
    )
    from fmpy.logging import addLoggerProxy

    md = read_model_description(os.path.join(fmu_dir, "modelDescription.xml"))
    slave = FMU2Slave(guid=md.guid, unzipDirectory=fmu_dir,
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="memcheck")
    messages = []
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(
        lambda _e, _n, status, _c, msg: messages.append((status, msg)))
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    addLoggerProxy(byref(callbacks))
    _PROXIED.append(callbacks)  # fmpy's proxy keeps one global logger: never free it
    reals = [v for v in md.modelVariables if v.type == "Real"]
    inputs = [v for v in reals if v.causality == "input"]
    params = [v for v in md.modelVariables if v.causality == "parameter"]
    failures = []

    def expect_error(label, fn, *args):
        try:
            fn(*args)
        except FMICallException:
            return
        failures.append(f"{label} was accepted")

    def vrs(vs):
        return [v.valueReference for v in vs]

    for logging_on in (False, True):
        slave.instantiate(callbacks=callbacks, loggingOn=logging_on)
        expect_error("doStep before init", slave.doStep, 0.0, 1e-4)
        expect_error("getReal in instantiated", slave.getReal, vrs(reals))
        slave.setupExperiment(startTime=0.0)
        for v in params:  # bad parameter values, refused at set or at initialisation
            bad = [math.nan] if v.type == "Real" else [-(2**30)]
            try:
                (slave.setReal if v.type == "Real" else slave.setInteger)([v.valueReference],
                                                                          bad)
            except FMICallException:
                continue
            try:
                slave.enterInitializationMode()
                slave.exitInitializationMode()
                failures.append(f"initialisation with {v.name} = {bad[0]} was accepted")
            except FMICallException:
                pass
            slave.reset()
            slave.setupExperiment(startTime=0.0)
        state0 = slave.getFMUstate() if md.coSimulation.canGetAndSetFMUstate else None
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        t = 0.0
        for k in range(20):
            for v in inputs:
                expect_error(f"{v.name} = inf", slave.setReal, [v.valueReference], [math.inf])
            slave.doStep(t, 1e-4)
            t += 1e-4
            slave.getReal(vrs(reals))
            if k == 5 and state0 is not None:
                s = slave.getFMUstate()
                data = slave.serializeFMUstate(s)
                s2 = slave.deSerializeFMUstate(data)
                for bad in (data[: len(data) // 2], b"", bytes(len(data)), data + b"\0" * 8):
                    st = c_void_p()
                    buf = create_string_buffer(bad, max(len(bad), 1))
                    try:
                        slave.fmi2DeSerializeFMUstate(slave.component, buf, len(bad),
                                                      byref(st))
                        if st.value:
                            slave.freeFMUstate(st)
                    except FMICallException:
                        pass
                slave.setFMUstate(s2)
                slave.freeFMUstate(s)
                slave.freeFMUstate(s2)
        if logging_on and state0 is not None:
            # left to fmi2FreeInstance (regression: 692 bytes per state the host never freed
            # were lost before it released them)
            slave.getFMUstate()
        expect_error("doStep with h = 0", slave.doStep, t, 0.0)
        expect_error("doStep at a wrong time", slave.doStep, t + 1.0, 1e-4)
        unknown = (c_uint * 1)(999999)
        value = (c_double * 1)()
        expect_error("getReal of an unknown vr", slave.fmi2GetReal, slave.component, unknown,
                     1, value)
        slave.terminate()
        expect_error("doStep after terminate", slave.doStep, t, 1e-4)
        if state0 is not None:
            slave.freeFMUstate(state0)
        slave.reset()
        slave.fmi2FreeInstance(slave.component)
    slave.fmi2FreeInstance(None)  # FMI 2.0: a NULL instance is ignored
    slave.freeLibrary()
    for f in failures:
        print("FAILED:", f, file=sys.stderr)
    return 1 if failures else 0


if __name__ == "__main__" and len(sys.argv) == 3 and sys.argv[1] == "--payload":
    sys.exit(payload(sys.argv[2]))
if __name__ == "__main__" and len(sys.argv) >= 4 and sys.argv[1] == "--payloads":
    for folder in sys.argv[3:]:  # each FMU's return code on a line of its own
        try:
            code = payload(folder)
        except Exception:
            import traceback

            traceback.print_exc()
            code = 2
        with open(sys.argv[2], "a", encoding="utf-8") as f:
            f.write(f"{folder}\t{code}\n")
