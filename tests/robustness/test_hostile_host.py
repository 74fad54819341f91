"""The generic hostile host (scripts/robustness/c_host/hostile_host.c, driven through
hostile_host.py) on every native FMU, FMI 2.0 and FMI 3.0, Co-Simulation and Model Exchange:
call sequences, hostile
values, a sweep of every settable variable, crafted states with a recomputed CRC-32, ME state
jumps with a bounded event iteration, and threads compared with sequential runs.

Oracles: the finiteness of every Real output, local, derivative and event indicator read with
status OK (no model output may be inf or NaN), the FMI rule that an error comes with a
logged message, the declared ranges of the modelDescription (a value outside them must be
refused), bit-identical digests of the same sequence run in a thread and alone, and the
sanitizers' and valgrind's reports. A fake FMU with planted bugs shows that each count can
become non-zero.

The FMU is built from its sources/ with ASan + UBSan (no recovery: a report ends the child
process and counts as a crash, and its text fails the test); one valgrind run per FMU uses the
FMU's own binary, errors counted only in frames of that library (memcheck.py).
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import hostile_host as hh
import pytest
from memcheck import memcheck
from optional_tools import VALGRIND as VALGRIND_TOOL
from optional_tools import requires
from robustness_support import registry_identifiers, unzip_fmu
from sanitized_states import SANITIZE, build_sanitized_library

VARIANTS = hh.variants()
#: Few sequences: the CI run; scripts/robustness_report.py makes the large one.
CI_ARGS = ("--sequences", "8", "--steps", "30", "--threads", "3", "--sweep", "3", "--seed", "21")
CI_STATES = 12


@pytest.fixture(scope="module")
def hosts(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    if shutil.which("gcc") is None:
        pytest.skip("gcc is not installed (Debian package 'gcc')")
    out = tmp_path_factory.mktemp("hostile_host")
    try:
        return {"asan": hh.compile_host(out, sanitized=True),
                "plain": hh.compile_host(out, sanitized=False)}
    except subprocess.CalledProcessError as e:
        pytest.fail(f"hostile_host.c does not compile cleanly:\n{e.stderr}")


def _fmu(path: Path):
    if not path.exists() and path.parent.name == "fmi3" and path.stem not in (
            registry_identifiers() or []):
        pytest.skip(f"{path} is not built (and gearfmu.build cannot build it)")
    return unzip_fmu(str(hh.current_variant(path)))


def _report(run: hh.HostRun) -> str:
    return f"{run.counts}\n" + "\n".join(run.findings[:40]) + f"\n{run.stderr[-3000:]}"


@pytest.mark.parametrize("path", VARIANTS, ids=[hh.variant_id(p) for p in VARIANTS])
def test_hostile_host_under_sanitizers(path: Path, hosts: dict[str, Path], tmp_path: Path):
    fmu = _fmu(path)
    library = build_sanitized_library(fmu, tmp_path / f"{fmu.model_identifier}_asan.so", "-O0")
    model = hh.write_model(fmu, library, tmp_path / "model.txt")
    states = hh.crafted_states(hosts["asan"], model, fmu, tmp_path, seed=21, n=CI_STATES)
    run = hh.run_host(hosts["asan"], model, *CI_ARGS, "--states", str(states))
    assert run.returncode == 0 and run.counts, _report(run)
    assert not run.sanitizer, f"sanitizer reports {run.sanitizer}:\n{_report(run)}"
    assert run.counts["sequences"] > 0 and run.counts["thread_runs"] > 0, run.counts
    assert run.counts["states"] == CI_STATES * (bool(fmu.md.coSimulation)
                                                + bool(fmu.md.modelExchange)), run.counts
    assert not run.failures, f"{run.failures}:\n{_report(run)}"


needs_valgrind = requires(VALGRIND_TOOL)


@needs_valgrind
@pytest.mark.parametrize("path", VARIANTS, ids=[hh.variant_id(p) for p in VARIANTS])
def test_hostile_host_under_valgrind(path: Path, hosts: dict[str, Path], tmp_path: Path):
    """The FMU's own binary, in-process (--no-fork, so that valgrind sees every job)."""
    fmu = _fmu(path)
    library = hh.binary(fmu)
    model = hh.write_model(fmu, library, tmp_path / "model.txt")
    states = hh.crafted_states(hosts["plain"], model, fmu, tmp_path, seed=5, n=4)
    # a fixed seed and no sweep: a stiff hostile parameter can make one step take a second
    # natively (the integrator's step limit then discards it), a minute under valgrind
    r = memcheck([str(hosts["plain"]), str(model), "--no-fork", "--seed", "5", "--sequences",
                  "3", "--steps", "15", "--threads", "2", "--sweep", "0", "--states",
                  str(states)], library, tmp_path)
    assert r.returncode == 0, r.log_tail
    assert not r.invalid, "invalid accesses in the FMU:\n" + "\n".join(r.invalid)
    assert not r.definitely_lost, "definite leaks in the FMU:\n" + "\n".join(r.definitely_lost)


# ---- the harness can fail: a fake FMU with planted bugs -----------------------------------------
FAKE_FMU = r"""
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include "fmi2Functions.h"
/* One Real input (vr 1, declared 0..1), one Real output (vr 2), one state, one indicator.
 * Planted: output = 1/input (inf at 0, accepted with OK), a NaN event indicator for an
 * input above 1; a NaN input is refused without a
 * message; an input above 1 is accepted; NewDiscreteStates always needs another iteration;
 * input = -1e300 crashes, 1e300 writes past a block (found by ASan); and the output counts
 * the instances of the process (global state: a sequence run again gives other values). */
typedef struct { fmi2CallbackFunctions cb; double u; long serial; } F;
static long instances;
#define S(name) fmi2Status name
static double out_of(F *f) { return 1.0 / f->u + (double)f->serial; }
fmi2Component fmi2Instantiate(fmi2String n, fmi2Type t, fmi2String g, fmi2String r,
                              const fmi2CallbackFunctions *cb, fmi2Boolean v, fmi2Boolean l) {
    F *f; (void)n; (void)r; (void)v; (void)l;
    if (strcmp(g, "{fake}")) { cb->logger(cb->componentEnvironment, "", fmi2Error, "", "guid");
                               return NULL; }
    (void)t;
    f = calloc(1, sizeof *f); f->cb = *cb; f->u = 0.5;
    f->serial = __atomic_add_fetch(&instances, 1, __ATOMIC_SEQ_CST);
    return f;
}
void fmi2FreeInstance(fmi2Component c) { free(c); }
const char *fmi2GetTypesPlatform(void) { return "default"; }
const char *fmi2GetVersion(void) { return "2.0"; }
static fmi2Status refuse(fmi2Component c) {
    F *f = c; f->cb.logger(f->cb.componentEnvironment, "", fmi2Error, "", "refused");
    return fmi2Error;
}
S(fmi2SetReal)(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    F *f = c;
    if (n != 1 || vr[0] != 1) return refuse(c);
    if (v[0] == -1e300) abort();
    if (v[0] == 1e300) { char *p = malloc(4); p[4] = 1; free(p); } /* heap overflow */
    if (isnan(v[0])) return fmi2Error; /* planted: no message */
    if (v[0] < 0.0) return refuse(c);
    f->u = v[0]; /* planted: above the declared max 1 accepted; 0 accepted */
    return fmi2OK;
}
S(fmi2GetReal)(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    size_t k; for (k = 0; k < n; k++) v[k] = vr[k] == 2 ? out_of(c) : ((F *)c)->u;
    return fmi2OK;
}
S(fmi2DoStep)(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean b) {
    (void)t; (void)b; return h > 0.0 ? fmi2OK : refuse(c);
}
S(fmi2NewDiscreteStates)(fmi2Component c, fmi2EventInfo *e) {
    (void)c; memset(e, 0, sizeof *e); e->newDiscreteStatesNeeded = fmi2True; return fmi2OK;
}
S(fmi2GetDerivatives)(fmi2Component c, fmi2Real d[], size_t n) {
    (void)c; if (n) d[0] = 0.0; return fmi2OK;
}
S(fmi2GetEventIndicators)(fmi2Component c, fmi2Real z[], size_t n) {
    if (n) z[0] = ((F *)c)->u > 1.0 ? NAN : 1.0; /* planted: NaN above the range */
    return fmi2OK;
}
S(fmi2GetContinuousStates)(fmi2Component c, fmi2Real x[], size_t n) {
    (void)c; if (n) x[0] = 0.0; return fmi2OK;
}
#define ERR_ANY(name, ...) S(name)(fmi2Component c, __VA_ARGS__) { return refuse(c); }
S(fmi2SetupExperiment)(fmi2Component c, fmi2Boolean a, fmi2Real b, fmi2Real d, fmi2Boolean e,
                       fmi2Real g) { (void)c; (void)a; (void)b; (void)d; (void)e; (void)g;
                                     return fmi2OK; }
S(fmi2EnterInitializationMode)(fmi2Component c) { (void)c; return fmi2OK; }
S(fmi2ExitInitializationMode)(fmi2Component c) { (void)c; return fmi2OK; }
S(fmi2Terminate)(fmi2Component c) { (void)c; return fmi2OK; }
S(fmi2Reset)(fmi2Component c) { (void)c; return fmi2OK; }
S(fmi2EnterEventMode)(fmi2Component c) { (void)c; return fmi2OK; }
S(fmi2EnterContinuousTimeMode)(fmi2Component c) { (void)c; return fmi2OK; }
S(fmi2SetTime)(fmi2Component c, fmi2Real t) { return isfinite(t) ? fmi2OK : refuse(c); }
S(fmi2SetContinuousStates)(fmi2Component c, const fmi2Real x[], size_t n) {
    return n && isfinite(x[0]) ? fmi2OK : refuse(c);
}
S(fmi2CompletedIntegratorStep)(fmi2Component c, fmi2Boolean a, fmi2Boolean *e, fmi2Boolean *t) {
    (void)c; (void)a; *e = fmi2False; *t = fmi2False; return fmi2OK;
}
ERR_ANY(fmi2SetDebugLogging, fmi2Boolean a, size_t n, const fmi2String s[])
ERR_ANY(fmi2GetInteger, const fmi2ValueReference v[], size_t n, fmi2Integer x[])
ERR_ANY(fmi2GetBoolean, const fmi2ValueReference v[], size_t n, fmi2Boolean x[])
ERR_ANY(fmi2GetString, const fmi2ValueReference v[], size_t n, fmi2String x[])
ERR_ANY(fmi2SetInteger, const fmi2ValueReference v[], size_t n, const fmi2Integer x[])
ERR_ANY(fmi2SetBoolean, const fmi2ValueReference v[], size_t n, const fmi2Boolean x[])
ERR_ANY(fmi2SetString, const fmi2ValueReference v[], size_t n, const fmi2String x[])
ERR_ANY(fmi2GetFMUstate, fmi2FMUstate *s)
ERR_ANY(fmi2SetFMUstate, fmi2FMUstate s)
ERR_ANY(fmi2FreeFMUstate, fmi2FMUstate *s)
ERR_ANY(fmi2SerializedFMUstateSize, fmi2FMUstate s, size_t *n)
ERR_ANY(fmi2SerializeFMUstate, fmi2FMUstate s, fmi2Byte b[], size_t n)
ERR_ANY(fmi2DeSerializeFMUstate, const fmi2Byte b[], size_t n, fmi2FMUstate *s)
ERR_ANY(fmi2GetDirectionalDerivative, const fmi2ValueReference a[], size_t n,
        const fmi2ValueReference b[], size_t m, const fmi2Real x[], fmi2Real y[])
ERR_ANY(fmi2SetRealInputDerivatives, const fmi2ValueReference v[], size_t n,
        const fmi2Integer o[], const fmi2Real x[])
ERR_ANY(fmi2GetRealOutputDerivatives, const fmi2ValueReference v[], size_t n,
        const fmi2Integer o[], fmi2Real x[])
S(fmi2CancelStep)(fmi2Component c) { return refuse(c); }
ERR_ANY(fmi2GetStatus, const fmi2StatusKind k, fmi2Status *s)
ERR_ANY(fmi2GetRealStatus, const fmi2StatusKind k, fmi2Real *s)
ERR_ANY(fmi2GetIntegerStatus, const fmi2StatusKind k, fmi2Integer *s)
ERR_ANY(fmi2GetBooleanStatus, const fmi2StatusKind k, fmi2Boolean *s)
ERR_ANY(fmi2GetStringStatus, const fmi2StatusKind k, fmi2String *s)
"""


def _fake_fmu(tmp_path: Path, flags: tuple[str, ...]) -> Path:
    from robustness_support import fmi_headers

    source = tmp_path / "fake.c"
    source.write_text(FAKE_FMU)
    library = tmp_path / ("fake_asan.so" if flags else "fake.so")
    subprocess.run(["gcc", "-std=c99", "-shared", "-fPIC", *flags, f"-I{fmi_headers()}",
                    str(source), "-o", str(library), "-lm"], check=True, capture_output=True,
                   text=True)
    model = tmp_path / f"model_{library.stem}.txt"
    model.write_text(f"fmi 2\nlibrary {library}\ntoken {{fake}}\nkinds cs me\nstates 1\n"
                     "indicators 1\nvar 1 R input continuous 0 1 0.5 u\n"
                     "var 2 R output continuous - - - y\n")
    return model


def test_the_harness_finds_planted_bugs(hosts: dict[str, Path], tmp_path: Path) -> None:
    """A fake FMU that returns OK with an infinite output, refuses without a message, accepts
    a value above its declared maximum, never ends its event iteration, crashes on one value
    and counts its instances (global state): every one of these counts is non-zero; built
    with the sanitizers, its heap overflow is reported."""
    model = _fake_fmu(tmp_path, ())
    run = hh.run_host(hosts["plain"], model, "--sequences", "6", "--steps", "30", "--threads",
                      "2")
    assert run.returncode == 0, run.stderr
    c = run.counts
    assert c["violations"] > 0 and any("output y = inf" in f for f in run.findings), c
    assert any("event indicator 0 = nan" in f for f in run.findings), c
    assert c["missing_messages"] > 0 and c["accepted_illegal"] > 0, c
    assert c["hangs"] > 0 and c["crashes"] > 0 and c["thread_mismatches"] > 0, c
    assert not run.sanitizer
    run = hh.run_host(hosts["asan"], _fake_fmu(tmp_path, SANITIZE), "--sequences", "0")
    assert "AddressSanitizer" in run.sanitizer and run.counts["crashes"] >= 1, run.counts
