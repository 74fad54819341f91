"""The native FMU dist/GearPair.fmu (C framework + gear-pair model).

Oracles: fmpy's and fmu-manipulation-toolbox's validators (structure), the variable table and
GearParameters (interface, start values), the Python TorsionalModel (right-hand side at random
states, through a probe compiled from the FMU's own sources), the nondimensional reference of
the paper's Eq. 16 (gearfmu.reference.steady_state_nondimensional, scipy DOP853) for the steady
state, and the FMU itself across instances, processes, state snapshots and recompilation.
"""

from __future__ import annotations

import math
import multiprocessing
import re
import shutil
import subprocess
import sys
import textwrap
import zipfile
from concurrent.futures import ProcessPoolExecutor
from ctypes import CDLL, byref, c_double, c_int, c_size_t, c_void_p
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import fmi2DoStepStatus, fmi2LastSuccessfulTime, fmi2Terminated
from optional_tools import CMAKE, READELF, require

from gearfmu import build as fmu_build
from gearfmu.fmi.gearpair_table import GEARPAIR_TABLE
from gearfmu.physics import GearParameters, Inputs, Modes, TorsionalModel
from gearfmu.physics.excitations import tooth_index
from gearfmu.reference import speed_holding_torques, steady_state_nondimensional

REPO = Path(__file__).resolve().parents[2]

P = GearParameters()
OK, DISCARD, ERROR = 0, 2, 3
OUTPUTS = ("x", "x_dot", "F_mesh", "theta_p", "omega_p", "theta_g", "omega_g", "k_mesh")
#: The pinned interface (docs/fmu.md): names and value references.
PINNED = {"z_p": 1, "z_g": 2, "a": 3, "b": 4, "r_p": 5, "r_g": 6, "r_ag": 7, "I_p": 8, "I_g": 9,
          "k_av": 10, "k_1": 11, "k_3": 12, "zeta_1": 13, "F_e": 14, "n_max": 15,
          "pulse_mean": 16, "omega_p0": 17, "phase_source": 18,
          "fault_angle": 20, "rtol": 21, "omega_max": 22, "load_control": 23,
          "dyno_bandwidth": 24, "integrator": 25, "T_p": 100, "T_g": 101, "alpha": 102, "mu": 103,
          "x": 200, "x_dot": 201, "F_mesh": 202, "theta_p": 203, "omega_p": 204, "theta_g": 205,
          "omega_g": 206, "k_mesh": 207, "contact": 208, "lambda_friction": 209, "T_load": 210,
          "E_damping": 211, "E_friction": 212, "W_excitation": 213, "P_in": 214, "P_out": 215,
          "W_in": 216, "W_out": 217, "E_stored": 218, "P_excitation": 219}
#: The Model Exchange state variables (locals; theta_p, omega_p and the energies are states as
#: outputs).
PINNED_STATES = {"der_theta_p": 901, "der_omega_p": 903, "q": 904, "der_q": 905, "q_dot": 906,
                 "der_q_dot": 907, "speed_error_int": 908, "der_speed_error_int": 909,
                 "der_E_damping": 911, "der_E_friction": 913, "der_W_excitation": 915,
                 "der_W_in": 917, "der_W_out": 919}
INTEGERS = {"z_p", "z_g", "n_max", "pulse_mean", "phase_source", "load_control", "contact"}

# ---- steady-state comparison with the nondimensional reference (docs/model.md §4b) -----
SETTLE = 0.2  # [s]: 15 time constants 1/(ζ_1 ω_e): the transient is below 1e-6 b
#: name -> (ω̄, α, μ, revolutions recorded, allowed |Δx̄|, hold the speed against friction)
STEADY_CASES = {
    "case2_healthy": (0.7, 0.0, 0.0, 3, 1e-4, False),
    "case2_broken": (0.7, 1.0, 0.0, 3, 1e-4, False),
    "case1_broken_mu0": (0.3, 1.0, 0.0, 2, 1e-4, False),
    "case1_crack_mu": (0.3, 0.2, 0.05, 2, 1e-3, True),
}


def _reference_jobs():
    """(key, function, args, kwargs) of every reference computation (all gearfmu functions, so
    that they run in worker processes)."""
    for name, (omega_bar, alpha, mu, revolutions, _, hold) in STEADY_CASES.items():
        if hold:
            yield (name, "torques", speed_holding_torques, (P, alpha, mu, P.omega_p_for(omega_bar)),
                   {"settle_revolutions": 7, "average_revolutions": 2, "rtol": 1e-9})
        period = 2.0 * math.pi / omega_bar
        yield (name, "steady", steady_state_nondimensional, (P, omega_bar, alpha, mu),
               {"revolutions": revolutions, "rtol": 1e-9, "atol": 1e-11,
                "transient_meshes": math.ceil(SETTLE * P.omega_e / period)})


@pytest.fixture(scope="session")
def steady_references() -> dict[str, dict]:
    """All references at once, on both cores: the record x̄(τ) and the torques (for μ > 0 the
    speed-holding ones of docs/model.md §4b, else the balanced nominal load)."""
    context = multiprocessing.get_context("fork")
    with ProcessPoolExecutor(max_workers=2, mp_context=context) as pool:
        futures = {(name, kind): pool.submit(f, *args, **kwargs)
                   for name, kind, f, args, kwargs in _reference_jobs()}
        done = {key: f.result() for key, f in futures.items()}
    references = {}
    for name, (omega_bar, *_) in STEADY_CASES.items():
        held = done.get((name, "torques"))
        steady = done[(name, "steady")]
        references[name] = {
            "tau": steady.tau, "x_bar": steady.x_bar, "omega_p": P.omega_p_for(omega_bar),
            "torques": (held.T_p, held.T_g) if held else (P.T_p_nominal, P.T_g_nominal)}
    return references


# ---- helpers -----------------------------------------------------------------------------------
def initialise(slave, values: dict | None = None, start_time: float = 0.0) -> None:
    fmu = slave.fmu
    fmu.setupExperiment(startTime=start_time)
    set_values(slave, values or {})
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()


def set_values(slave, values: dict) -> None:
    for name, value in values.items():
        if name in INTEGERS:
            slave.fmu.setInteger([slave.vr[name]], [int(value)])
        else:
            slave.fmu.setReal([slave.vr[name]], [float(value)])


def outputs(slave) -> np.ndarray:
    reals = slave.fmu.getReal([slave.vr[n] for n in OUTPUTS])
    return np.array([*reals, slave.fmu.getInteger([slave.vr["contact"]])[0]])


def run(slave, points, record_from: int = 0) -> np.ndarray:
    """Step through the communication points; outputs at points[record_from:]."""
    rows = []
    if record_from == 0:
        rows.append(outputs(slave))
    for i in range(len(points) - 1):
        slave.fmu.doStep(points[i], points[i + 1] - points[i])
        if i + 1 >= record_from:
            rows.append(outputs(slave))
    return np.array(rows)


def expect_error(slave, call, *args, status: int = ERROR, contains: str = "") -> str:
    """The call fails with `status` and logs a message (containing `contains`)."""
    before = len(slave.log)
    with pytest.raises(FMICallException) as info:
        call(*args)
    assert info.value.status == status
    new = [m for s, _, m in slave.log[before:] if s == status]
    assert new, "no message was logged"
    assert any(contains in m for m in new), new
    return new[-1]


def grid(t_end: float, step: float) -> np.ndarray:
    n = round(t_end / step)
    assert abs(n * step - t_end) < 1e-9 * t_end
    return np.arange(n + 1) * step


# ---- structure -----------------------------------------------------------------------------------
# fmpy's validation and fmutool's check of this FMU (and of every other one the build registers):
# test_fmpy_validate_and_fmutool_check_find_no_problem in tests/platforms/test_platforms.py.
def test_archive_layout(native_fmu: Path, native_md) -> None:
    with zipfile.ZipFile(native_fmu) as zf:
        names = set(zf.namelist())
    assert {"modelDescription.xml", "binaries/linux64/GearPair.so",
            "sources/model_variables.h"} <= names
    # sources/ holds the framework and the model, never the FMI headers (fmpy supplies them)
    assert not any(Path(n).name.startswith("fmi2") for n in names if n.startswith("sources/"))
    listed = set(native_md.buildConfigurations[0].sourceFileSets[0].sourceFiles)
    assert listed == {Path(n).name for n in names if n.startswith("sources/") and
                      n.endswith(".c")}


def test_value_references_agree_everywhere(native_dir: Path, native_md) -> None:
    md_refs = {v.name: v.valueReference for v in native_md.modelVariables}
    header = (native_dir / "sources" / "model_variables.h").read_text()
    header_refs = {m[1]: int(m[2]) for m in re.finditer(r"#define VR_(\w+) (\d+)u", header)}
    table_refs = {v.name: v.vr for v in GEARPAIR_TABLE.fmu_variables}
    assert md_refs == header_refs == table_refs == PINNED | PINNED_STATES
    assert re.search(r'#define FMU_GUID "(.*)"', header)[1] == native_md.guid


def test_start_values_are_table_1(native_md) -> None:
    start = {v.name: v.start for v in native_md.modelVariables}
    for name in ("a", "b", "r_p", "r_g", "r_ag", "I_p", "I_g", "k_av", "k_1", "k_3", "zeta_1",
                 "F_e"):
        assert float(start[name]) == getattr(P, name), name
    assert int(start["z_p"]) == P.z_p and int(start["n_max"]) == P.n_max
    assert float(start["T_p"]) == pytest.approx(P.F_av * P.k_av * P.b * P.r_p, rel=1e-15)
    assert float(start["T_g"]) == pytest.approx(float(start["T_p"]) * P.r_g / P.r_p, rel=1e-15)
    assert float(start["omega_p0"]) == pytest.approx(0.3 * P.omega_e / P.z_p, rel=1e-15)
    assert float(start["mu"]) == 0.05 and float(start["alpha"]) == 0.0
    assert float(start["rtol"]) == 1e-8
    causality = {v.name: v.causality for v in native_md.modelVariables}
    assert {n for n, c in causality.items() if c == "input"} == {"T_p", "T_g", "alpha", "mu"}


def test_library_needs_only_libc_and_libm_and_exports_only_fmi2(native_dir: Path) -> None:
    require(READELF)
    lib = native_dir / "binaries" / "linux64" / "GearPair.so"
    dynamic = subprocess.run(["readelf", "-d", str(lib)], capture_output=True, text=True,
                             check=True).stdout
    needed = set(re.findall(r"\(NEEDED\)\s+Shared library: \[(.+?)\]", dynamic))
    assert needed and needed <= {"libc.so.6", "libm.so.6"}, needed
    symbols = subprocess.run(["nm", "-D", "--defined-only", str(lib)], capture_output=True,
                             text=True, check=True).stdout.split("\n")
    exported = {line.split()[-1] for line in symbols if line.strip()}
    assert all(s.startswith("fmi2") for s in exported), exported
    required = {"fmi2Instantiate", "fmi2FreeInstance", "fmi2DoStep", "fmi2GetReal",
                "fmi2SetReal", "fmi2GetFMUstate", "fmi2SetFMUstate", "fmi2SerializeFMUstate",
                "fmi2DeSerializeFMUstate", "fmi2CancelStep", "fmi2GetRealStatus"}
    assert required <= exported


def test_build_without_compiler_fails_clearly(tmp_path: Path) -> None:
    env = {"PATH": "/usr/bin:/bin", "CC": "/nonexistent/cc", "HOME": str(tmp_path)}
    result = subprocess.run([sys.executable, str(REPO / "build_fmu.py"), "--out",
                             str(tmp_path)], capture_output=True, text=True, env=env,
                            check=False, timeout=120)
    assert result.returncode != 0
    assert "no C compiler found" in result.stderr
    assert "Traceback" not in result.stderr
    assert not list(tmp_path.glob("*.fmu"))


# ---- the C right-hand side equals the Python one -------------------------------------------
PROBE_C = r"""
#include <stdio.h>
#include <stdlib.h>
#include "fmu_model.h"
#include "model_variables.h"
/* Reads lines "ix value" or "t0 value" (until "end"), then lines "t y0..y9 contact friction
 * tooth"; prints the initial state and modes at t0 and, per line, rhs, switching functions,
 * outputs and the modes after a friction switch and after a tooth handover. */
static const fmuVariable vars[] = FMU_VARIABLE_TABLE;
int main(void) {
    double v[FMU_N_VARIABLES], t, t0 = 0.0, y[10], dy[10], g[5];
    static double work[1 << 16];
    int i, ix, modes[3], after[3], signs[5];
    char msg[512], word[64];
    for (i = 0; i < FMU_N_VARIABLES; i++) v[i] = vars[i].start;
    while (scanf("%63s", word) == 1 && word[0] != 'e') {
        if (word[0] == 't') {
            if (scanf("%lf", &t0) != 1) return 2;
            continue;
        }
        ix = atoi(word);
        if (scanf("%lf", &v[ix]) != 1) return 2;
    }
    if (fmu_model.work_size > sizeof(work)) return 3;
    if (fmu_model.check_parameters(v, msg, sizeof msg)) { printf("invalid %s\n", msg); return 4; }
    fmu_model.prepare(work, v);
    fmu_model.set_start_time(work, t0); /* the model works in the local time t - t0 */
    fmu_model.set_inputs(work, v, msg, sizeof msg);
    fmu_model.initial_state(work, 0.0, y);
    fmu_model.initial_modes(work, 0.0, y, modes);
    if (fmu_model.n_states != 10) return 5;
    for (i = 0; i < 10; i++) printf("%.17g ", y[i]);
    printf("%d %d %d\n", modes[0], modes[1], modes[2]);
    while (scanf("%lf", &t) == 1) {
        for (i = 0; i < 10; i++)
            if (scanf("%lf", &y[i]) != 1) return 6;
        if (scanf("%d %d %d", &modes[0], &modes[1], &modes[2]) != 3) return 6;
        t -= t0; /* rows carry the absolute time */
        fmu_model.rhs(work, t, y, modes, dy);
        fmu_model.switches(work, t, y, modes, g);
        fmu_model.outputs(work, t, y, modes, v);
        for (i = 0; i < 10; i++) printf("%.17g ", dy[i]);
        for (i = 0; i < 5; i++) printf("%.17g ", g[i]);
        printf("%.17g %.17g %.17g %.17g %.17g", v[IX_x], v[IX_F_mesh], v[IX_k_mesh],
               v[IX_lambda_friction], v[IX_T_load]);
        printf(" %.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g", v[IX_E_damping],
               v[IX_E_friction], v[IX_W_excitation], v[IX_P_in], v[IX_P_out], v[IX_W_in],
               v[IX_W_out], v[IX_E_stored], v[IX_P_excitation]);
        fmu_model.expected_signs(modes, signs);
        for (i = 0; i < 3; i++) after[i] = modes[i];
        fmu_model.next_modes(work, t, y, after, 2, -signs[2]);
        printf(" %d %d %d", after[0], after[1], after[2]);
        for (i = 0; i < 3; i++) after[i] = modes[i];
        fmu_model.next_modes(work, t, y, after, 3, 1);
        printf(" %d %d %d\n", after[0], after[1], after[2]);
    }
    return 0;
}
"""


@pytest.fixture(scope="module")
def probe(native_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    if shutil.which("gcc") is None:
        pytest.skip("gcc is needed to compile the probe")
    out = tmp_path_factory.mktemp("probe")
    (out / "probe.c").write_text(PROBE_C)
    exe = out / "probe"
    src = native_dir / "sources"
    subprocess.run(["gcc", "-std=c99", "-O2", "-Wall", "-Werror", f"-I{src}",
                    f"-I{fmu_build.fmi_include_dir()}", str(out / "probe.c"),
                    str(src / "model.c"), "-o", str(exe), "-lm"], check=True)
    return exe


@pytest.mark.parametrize("setting", [
    {"alpha": 0.0, "mu": 0.05, "phase_source": 0},
    {"alpha": 1.0, "mu": 0.05, "phase_source": 0, "fault_angle": 0.3, "load_control": 0},
    {"alpha": 0.2, "mu": 0.1, "phase_source": 1, "omega_p0": 432.7, "T_p": -1500.0,
     "dyno_bandwidth": 3.0},
    {"alpha": 0.7, "mu": 0.0, "phase_source": 1, "pulse_mean": 1, "n_max": 7, "b": 0.0,
     "load_control": 0},
    # the phase from the angle with alpha != 0 (stiffness_from_angle) and an odd n_max
    {"alpha": 0.6, "mu": 0.0, "phase_source": 0, "n_max": 7, "fault_angle": -0.4,
     "load_control": 0},
    {"alpha": 0.0, "mu": 0.3, "phase_source": 0, "omega_p0": 0.0, "slow": True},
    {"alpha": 0.3, "mu": 0.05, "phase_source": 1, "t0": 0.0123},  # start time ≠ 0
])
def test_c_right_hand_side_equals_python(probe: Path, setting: dict) -> None:
    """rhs, switching functions, outputs and mode updates (sliding mode included) at random
    states; "slow" draws speeds and sliding velocities near zero, where the sliding mode of
    friction attracts."""
    setting = dict(setting)
    slow = setting.pop("slow", False)
    rng = np.random.default_rng(len(str(setting)))
    params = P.with_changes(**{k: v for k, v in setting.items() if k in ("n_max", "b")},
                            pulse_mean="paper" if setting.get("pulse_mean") else "exact")
    T_p = setting.get("T_p", P.T_p_nominal)
    model = TorsionalModel(params, Inputs(T_p, 0.9 * T_p, setting["alpha"], setting["mu"]),
                           omega_p0=setting.get("omega_p0"),
                           phase_source=("angle", "nominal_time")[setting["phase_source"]],
                           fault_angle=setting.get("fault_angle", 0.0),
                           load_control=("torque", "dynamometer")[setting.get("load_control", 1)],
                           dyno_bandwidth=setting.get("dyno_bandwidth", 0.5))
    t0 = setting.get("t0", 0.0)
    values = {**{k: v for k, v in setting.items() if k != "t0"}, "T_p": T_p, "T_g": 0.9 * T_p}
    lines = [f"t0 {t0!r}", *(f"{GEARPAIR_TABLE.index_of(k)} {v!r}" for k, v in values.items())]
    states = []
    sliding_seen = 0
    for _ in range(300):
        t = rng.uniform(0.0, 2.0)
        speed = rng.uniform(-0.05, 0.05) if slow else rng.uniform(-500.0, 500.0)
        q_dot = rng.uniform(-1e-4, 1e-4) if slow else rng.uniform(-0.2, 0.2)
        y = [rng.uniform(-50.0, 50.0), speed, rng.uniform(-3, 3) * 1e-4, q_dot,
             rng.uniform(-2.0, 2.0), *rng.uniform(-1e3, 1e3, 5)]
        phi = model.phase(t, y)[0]
        contact = int(rng.integers(-1, 2))
        if slow:  # near the static deflection: the mesh force nearly balances the torque
            x0 = model.initial_state()[2]
            y[2] = x0 + params.e_a * math.sin(phi) + rng.uniform(-3e-7, 3e-7)
            contact = 1
        modes = Modes(contact, int(rng.integers(-1, 2)),
                      tooth_index(phi) + int(rng.integers(-1, 2)))
        sliding_seen += model.next_modes(t, y, modes, 2, -model.expected_signs(modes)[2]) \
            .friction == 0
        states.append((t, y, modes))
        lines.append(" ".join(repr(float(u)) for u in (t, *y)) + " " + " ".join(map(str, modes)))
    stdin = ("\n".join(lines[:len(values) + 1]) + "\nend\n" + "\n".join(lines[len(values) + 1:])
             + "\n")
    out = subprocess.run([str(probe)], input=stdin, capture_output=True, text=True, check=True)
    rows = out.stdout.strip().split("\n")
    first = rows[0].split()
    y0 = model.initial_state(t0)
    np.testing.assert_allclose([float(u) for u in first[:10]], y0, rtol=1e-14, atol=1e-300)
    assert tuple(int(u) for u in first[10:]) == tuple(model.initial_modes(t0, y0))
    if slow:
        assert sliding_seen > 20  # the sliding mode's entry is exercised
    for (t, y, modes), row in zip(states, rows[1:], strict=True):
        words = row.split()
        c = np.array([float(u) for u in words[:29]])
        out_py = model.outputs(t, y, modes)
        expected = np.array([*model.rhs(t, y, modes), *model.switching_functions(t, y, modes),
                             out_py.x, out_py.F_mesh, out_py.k_mesh, out_py.lambda_friction,
                             out_py.T_load, out_py.E_damping, out_py.E_friction,
                             out_py.W_excitation, out_py.P_in, out_py.P_out, out_py.W_in,
                             out_py.W_out, out_py.E_stored, out_py.P_excitation])
        # typical magnitudes: round-off relative to these is all that may differ (the energy
        # rates and powers: 1e6 W; the excitation power sums terms of 1e8 W that cancel)
        scale = np.array([1e2, 1e5, 1.0, 1e4, 1e2, 1e6, 1e6, 1e8, 1e6, 1e6,
                          1e-4, 1e-4, 10.0, 1e3, 1e3, 1e-4, 1e6, 1e9, 1.0, 1e3,
                          1e3, 1e3, 1e3, 1e6, 1e6, 1e3, 1e3, 1e3, 1e8])
        rel = np.full(len(c), 1e-12)
        if modes.friction == 0:  # 1 − |A/B|: A sums kinematic and force terms that cancel
            rel[12] = 1e-10
        bad = np.abs(c - expected) > rel * np.abs(expected) + 1e-13 * scale
        assert not bad.any(), \
            (t, y, modes, np.flatnonzero(bad), c[bad], expected[bad])
        expected_sign = model.expected_signs(modes)[2]
        assert tuple(int(u) for u in words[29:32]) == tuple(
            model.next_modes(t, y, modes, 2, -expected_sign))
        assert tuple(int(u) for u in words[32:35]) == tuple(model.next_modes(t, y, modes, 3, 1))


# ---- accuracy: the steady state of the paper's Eq. 16 ---------------------------------------
@pytest.mark.parametrize("step", [1e-5, 1e-3])
@pytest.mark.parametrize("name", list(STEADY_CASES))
def test_steady_state_matches_nondimensional_reference(make_slave, steady_references, name: str,
                                                       step: float) -> None:
    omega_bar, alpha, mu, _, tolerance, _ = STEADY_CASES[name]
    ref = steady_references[name]
    T_p, T_g = ref["torques"]
    slave = make_slave(name)
    initialise(slave, {"phase_source": 1, "omega_p0": ref["omega_p"], "alpha": alpha, "mu": mu,
                       "T_p": T_p, "T_g": T_g, "load_control": 0})  # the paper's free pair
    t_ref = ref["tau"] / P.omega_e
    settle = np.arange(0.0, t_ref[0] - 0.5 * step, step)
    rows = run(slave, np.concatenate([settle, t_ref]), record_from=len(settle))
    x_bar = rows[:, OUTPUTS.index("x")] / P.b
    error = np.max(np.abs(x_bar - ref["x_bar"]))
    assert error < tolerance, f"max |x/b - x̄_ref| = {error:.3g}"
    # the shafts keep their nominal speed: mean within 1e-4; the vibration (b ω_e ȳ'/r_p,
    # about 1.5 % in case 2) stays a vibration
    omega = rows[:, OUTPUTS.index("omega_p")]
    assert abs(omega.mean() / ref["omega_p"] - 1.0) < 1e-4
    assert np.max(np.abs(omega / ref["omega_p"] - 1.0)) < 5e-2
    if omega_bar == 0.7:  # case 2: contact loss and back-flank impacts in every mesh
        assert {-1, 0, 1} <= set(rows[:, -1].astype(int))


def test_results_do_not_depend_on_the_communication_step(make_slave) -> None:
    values = {"alpha": 1.0, "mu": 0.05}
    coarse, fine = make_slave("coarse"), make_slave("fine")
    initialise(coarse, values)
    initialise(fine, values)
    a = run(coarse, grid(0.2, 1e-3))
    b = run(fine, grid(0.2, 1e-5))[::100]
    scale = np.max(np.abs(a), axis=0) + 1e-300
    assert np.all(np.abs(a - b) <= 2e-6 * scale), np.max(np.abs(a - b) / scale, axis=0)
    # variable communication steps land on the same trajectory
    irregular = make_slave("irregular")
    initialise(irregular, values)
    rng = np.random.default_rng(1)
    points = np.unique(np.concatenate([grid(0.2, 1e-3), rng.uniform(0.0, 0.2, 300)]))
    c = run(irregular, points)
    keep = np.isin(points, grid(0.2, 1e-3))
    assert np.all(np.abs(c[keep] - a) <= 2e-6 * scale)


def test_experiment_tolerance_is_used_unless_rtol_is_set(make_slave) -> None:
    points = grid(0.02, 1e-3)

    def trajectory(name: str, tolerance: float | None, values: dict) -> np.ndarray:
        slave = make_slave(name)
        slave.fmu.setupExperiment(tolerance=tolerance, startTime=0.0)
        set_values(slave, values)
        slave.fmu.enterInitializationMode()
        slave.fmu.exitInitializationMode()
        return run(slave, points)

    by_parameter = trajectory("parameter", None, {"rtol": 1e-4})
    assert np.array_equal(trajectory("experiment", 1e-4, {}), by_parameter)
    assert np.array_equal(trajectory("both", 1e-4, {"rtol": 1e-8}),
                          trajectory("default", None, {}))
    assert not np.array_equal(by_parameter, trajectory("default2", None, {}))


# ---- instances, states, processes ------------------------------------------------------------
def test_two_instances_do_not_disturb_each_other(make_slave) -> None:
    settings = ({"alpha": 0.0, "mu": 0.05}, {"alpha": 1.0, "mu": 0.0, "T_p": 3000.0})
    points = grid(0.05, 1e-4)
    alone = []
    for i, values in enumerate(settings):
        s = make_slave(f"alone{i}")
        initialise(s, values)
        alone.append(run(s, points))
    a, b = make_slave("a"), make_slave("b")
    initialise(a, settings[0])
    initialise(b, settings[1])
    rows_a, rows_b = [outputs(a)], [outputs(b)]
    for i in range(len(points) - 1):
        a.fmu.doStep(points[i], points[i + 1] - points[i])
        b.fmu.doStep(points[i], points[i + 1] - points[i])
        rows_a.append(outputs(a))
        rows_b.append(outputs(b))
    assert np.array_equal(np.array(rows_a), alone[0])
    assert np.array_equal(np.array(rows_b), alone[1])
    assert not np.array_equal(alone[0], alone[1])


def test_reset_gives_a_fresh_instance(make_slave) -> None:
    fresh = make_slave("fresh")
    initialise(fresh, {"alpha": 1.0})
    expected = run(fresh, grid(0.01, 1e-4))
    used = make_slave("used")
    initialise(used, {"alpha": 0.3, "mu": 0.0, "rtol": 1e-6})
    run(used, grid(0.01, 1e-3))
    used.fmu.reset()
    initialise(used, {"alpha": 1.0})
    assert np.array_equal(run(used, grid(0.01, 1e-4)), expected)


def test_get_step_set_step_is_bit_identical(make_slave) -> None:
    slave = make_slave("snapshot")
    initialise(slave, {"alpha": 1.0})
    run(slave, grid(0.02, 1e-3))
    state = slave.fmu.getFMUstate()
    later = 0.02 + grid(0.01, 1e-4)
    first = run(slave, later)
    slave.fmu.setFMUstate(state)
    second = run(slave, later)
    assert np.array_equal(first, second)
    # the state also restores inputs set after it was taken
    slave.fmu.setFMUstate(state)
    slave.fmu.setReal([slave.vr["alpha"]], [0.0])
    slave.fmu.setFMUstate(state)
    assert slave.fmu.getReal([slave.vr["alpha"]]) == [1.0]
    slave.fmu.freeFMUstate(state)


SECOND_PROCESS = textwrap.dedent("""
    import sys
    import numpy as np
    from fmpy import read_model_description
    from fmpy.fmi2 import FMU2Slave
    unzip, state_file, out_file = sys.argv[1:4]
    md = read_model_description(unzip)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier="GearPair",
                    instanceName="second")
    fmu.instantiate()
    state = fmu.deSerializeFMUstate(open(state_file, "rb").read())
    fmu.setFMUstate(state)
    fmu.freeFMUstate(state)
    names = %r
    points = 0.02 + np.arange(101) * 1e-4
    rows = [fmu.getReal([vr[n] for n in names])]
    for i in range(100):
        fmu.doStep(points[i], points[i + 1] - points[i])
        rows.append(fmu.getReal([vr[n] for n in names]))
    np.save(out_file, np.array(rows))
    fmu.terminate()
    fmu.freeInstance()
""") % (OUTPUTS,)


def test_serialized_state_continues_identically_in_another_process(make_slave, native_dir: Path,
                                                                   tmp_path: Path) -> None:
    slave = make_slave("serial")
    initialise(slave, {"alpha": 1.0, "mu": 0.05})
    run(slave, grid(0.02, 1e-3))
    state = slave.fmu.getFMUstate()
    blob = slave.fmu.serializeFMUstate(state)
    slave.fmu.freeFMUstate(state)
    (tmp_path / "state.bin").write_bytes(bytes(blob))
    here = run(slave, 0.02 + grid(0.01, 1e-4))[:, :len(OUTPUTS)]
    subprocess.run([sys.executable, "-c", SECOND_PROCESS, str(native_dir),
                    str(tmp_path / "state.bin"), str(tmp_path / "there.npy")], check=True,
                   timeout=120)
    there = np.load(tmp_path / "there.npy")
    assert np.array_equal(here, there)
    # a corrupted or foreign byte string is refused with a message; the instance lives on
    bad = bytearray(blob)
    bad[20] ^= 0xFF  # inside the GUID: the checksum catches it (tests/robustness: crafted)
    expect_error(slave, slave.fmu.deSerializeFMUstate, bytes(bad), contains="checksum")
    expect_error(slave, slave.fmu.deSerializeFMUstate, bytes(blob)[:50])
    # numbers overwritten (NaN values) are refused as well
    nan = bytearray(blob)
    nan[-8 * (len(OUTPUTS) + 1):-4] = b"\xff" * (8 * (len(OUTPUTS) + 1) - 4)
    expect_error(slave, slave.fmu.deSerializeFMUstate, bytes(nan), contains="checksum")
    slave.fmu.doStep(0.03, 1e-3)


# ---- bad calls --------------------------------------------------------------------------------
@pytest.mark.parametrize(("name", "value", "phrase"), [
    ("alpha", 1.5, "alpha"), ("alpha", -0.1, "alpha"), ("mu", -0.01, "mu"),
    ("T_p", math.nan, "finite"), ("T_g", math.inf, "finite"), ("mu", -math.inf, "finite"),
])
def test_bad_inputs_are_rejected_and_the_instance_stays_usable(make_slave, name: str,
                                                               value: float, phrase: str) -> None:
    slave = make_slave("bad_input")
    initialise(slave)
    slave.fmu.doStep(0.0, 1e-3)
    before = slave.fmu.getReal([slave.vr[name]])
    message = expect_error(slave, slave.fmu.setReal, [slave.vr[name]], [value], contains=name)
    assert phrase in message
    assert slave.fmu.getReal([slave.vr[name]]) == before  # nothing was stored
    # a mixed call is rejected as a whole
    expect_error(slave, slave.fmu.setReal, [slave.vr["mu"], slave.vr[name]], [0.0, value])
    assert slave.fmu.getReal([slave.vr["mu"]]) == [0.05]
    slave.fmu.setReal([slave.vr["alpha"]], [0.5])
    slave.fmu.doStep(1e-3, 1e-3)
    assert math.isfinite(outputs(slave)[0])


def test_bad_values_are_rejected_before_initialisation(make_slave) -> None:
    slave = make_slave("bad_parameter")
    expect_error(slave, slave.fmu.setReal, [slave.vr["b"]], [-1e-4], contains="b")
    expect_error(slave, slave.fmu.setReal, [slave.vr["k_av"]], [0.0], contains="k_av")
    expect_error(slave, slave.fmu.setReal, [slave.vr["rtol"]], [1e-2], contains="rtol")
    expect_error(slave, slave.fmu.setInteger, [slave.vr["load_control"]], [2],
                 contains="load_control")
    expect_error(slave, slave.fmu.setReal, [slave.vr["dyno_bandwidth"]], [0.0],
                 contains="dyno_bandwidth")
    expect_error(slave, slave.fmu.setInteger, [slave.vr["n_max"]], [0], contains="n_max")
    expect_error(slave, slave.fmu.setReal, [999], [1.0], contains="unknown value reference")
    expect_error(slave, slave.fmu.setReal, [slave.vr["z_p"]], [6.0], contains="Real")
    expect_error(slave, slave.fmu.setReal, [slave.vr["x"]], [0.0], contains="output")
    # an inconsistent set of valid values is reported when initialisation ends
    slave.fmu.setupExperiment(startTime=0.0)
    slave.fmu.setReal([slave.vr["a"]], [0.1])
    slave.fmu.enterInitializationMode()
    expect_error(slave, slave.fmu.exitInitializationMode, contains="a = 0.1")
    slave.fmu.setReal([slave.vr["a"]], [P.a])
    slave.fmu.exitInitializationMode()
    slave.fmu.doStep(0.0, 1e-3)


def test_value_references_are_looked_up_exactly(make_slave) -> None:
    """The framework's lookup table (indexed by type and value reference): every variable of
    the table is found under its own type and reference, and a reference in a gap, above
    the largest, at the top of the range or of another type is refused."""
    slave = make_slave("lookup")
    initialise(slave)
    table = {v.name: v for v in GEARPAIR_TABLE.variables}
    reals = [v.vr for v in table.values() if v.type == "Real"]
    integers = [v.vr for v in table.values() if v.type == "Integer"]
    got = dict(zip(reals, slave.fmu.getReal(reals), strict=True))
    assert got[table["b"].vr] == table["b"].start
    assert slave.fmu.getInteger([table["z_p"].vr]) == [table["z_p"].start]
    assert len(slave.fmu.getInteger(integers)) == len(integers)
    used = {v.vr for v in table.values()}
    gap = next(vr for vr in range(1, max(used)) if vr not in used)
    for vr in (gap, max(used) + 1, 65535, 65536, 2**32 - 1):
        expect_error(slave, slave.fmu.getReal, [vr], contains="unknown value reference")
        expect_error(slave, slave.fmu.setReal, [vr], [0.0], contains="unknown value reference")
    expect_error(slave, slave.fmu.getReal, [table["contact"].vr], contains="unknown value")
    expect_error(slave, slave.fmu.getInteger, [table["x"].vr], contains="unknown value")


def test_a_table_keeps_its_value_references_small() -> None:
    from gearfmu.fmi.variables import MAX_VALUE_REFERENCE, Variable

    Variable(name="v", vr=MAX_VALUE_REFERENCE, type="Real", causality="output",
             variability="continuous", description="the largest allowed")
    with pytest.raises(ValueError, match=r"must lie in 0\.\.65535"):
        Variable(name="v", vr=MAX_VALUE_REFERENCE + 1, type="Real", causality="output",
                 variability="continuous", description="one too large")


def test_parameters_are_fixed_after_initialisation(make_slave) -> None:
    slave = make_slave("fixed")
    initialise(slave)
    for name, value in (("b", 2e-4), ("rtol", 1e-6), ("omega_p0", 100.0)):
        expect_error(slave, slave.fmu.setReal, [slave.vr[name]], [value], contains=name)
    expect_error(slave, slave.fmu.setInteger, [slave.vr["z_p"]], [7], contains="z_p")
    slave.fmu.doStep(0.0, 1e-3)


def test_bad_steps_are_rejected(make_slave) -> None:
    slave = make_slave("steps")
    initialise(slave)
    for step in (0.0, -1e-3, math.nan, math.inf):
        expect_error(slave, slave.fmu.doStep, 0.0, step, contains="communicationStepSize")
    expect_error(slave, slave.fmu.doStep, 0.5, 1e-3, contains="currentCommunicationPoint")
    slave.fmu.doStep(0.0, 1e-3)
    expect_error(slave, slave.fmu.doStep, 0.0, 1e-3, contains="currentCommunicationPoint")
    expect_error(slave, slave.fmu.doStep, math.nan, 1e-3, contains="currentCommunicationPoint")
    slave.fmu.doStep(1e-3, 1e-3)
    assert slave.fmu.getRealStatus(fmi2LastSuccessfulTime) == pytest.approx(2e-3, abs=1e-18)


def test_calls_out_of_sequence_are_rejected(make_slave) -> None:
    slave = make_slave("sequence")
    fmu = slave.fmu
    expect_error(slave, fmu.doStep, 0.0, 1e-3, contains="not allowed in state instantiated")
    expect_error(slave, fmu.getReal, [slave.vr["x"]], contains="not allowed")
    expect_error(slave, fmu.exitInitializationMode, contains="not allowed")
    expect_error(slave, fmu.terminate, contains="not allowed")
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    expect_error(slave, fmu.setupExperiment, None, 0.0, contains="not allowed")
    expect_error(slave, fmu.doStep, 0.0, 1e-3, contains="not allowed in state initializationMode")
    # getters work in initialization mode: x is the static deflection of docs/model.md §4a
    fmu.setReal([slave.vr["alpha"]], [1.0])
    x0 = P.b + P.T_p_nominal / (P.r_p * P.k_av * (1.0 - P.k_3 / P.z_p))
    assert fmu.getReal([slave.vr["x"]])[0] == pytest.approx(x0, rel=1e-13)
    assert fmu.getInteger([slave.vr["contact"]]) == [1]
    fmu.exitInitializationMode()
    expect_error(slave, fmu.enterInitializationMode, contains="not allowed")
    fmu.doStep(0.0, 1e-3)
    fmu.terminate()
    expect_error(slave, fmu.doStep, 1e-3, 1e-3, contains="not allowed in state terminated")
    assert math.isfinite(fmu.getReal([slave.vr["x"]])[0])  # getters stay allowed


def test_unsupported_functions_say_so(make_slave) -> None:
    slave = make_slave("optional")
    initialise(slave)
    fmu = slave.fmu
    # directional derivatives are provided (tests/modelexchange/test_directional_derivatives.py):
    # in CS the feed-through at the communication point, none into x
    assert fmu.getDirectionalDerivative([slave.vr["x"]], [slave.vr["T_p"]], [1.0]) == [0.0]
    # input derivatives are provided (canInterpolateInputs, tests/fmu/test_input_derivatives.py)
    fmu.setRealInputDerivatives([slave.vr["T_p"]], [1], [0.0])
    expect_error(slave, fmu.getRealOutputDerivatives, [slave.vr["x"]], [1],
                 contains="not supported")
    expect_error(slave, fmu.cancelStep, contains="not supported")
    expect_error(slave, fmu.getStatus, fmi2DoStepStatus, status=DISCARD)
    assert fmu.getBooleanStatus(fmi2Terminated) is False or \
        fmu.getBooleanStatus(fmi2Terminated) == 0
    fmu.doStep(0.0, 1e-3)


def test_instantiate_rejects_a_foreign_guid_and_free_null_is_harmless(native_dir: Path) -> None:
    from fmpy.fmi2 import FMU2Slave
    fmu = FMU2Slave(guid="{00000000-0000-0000-0000-000000000000}",
                    unzipDirectory=str(native_dir), modelIdentifier="GearPair")
    with pytest.raises(Exception, match="Failed to instantiate"):
        fmu.instantiate()
    fmu.freeLibrary()
    lib = CDLL(str(native_dir / "binaries" / "linux64" / "GearPair.so"))
    lib.fmi2FreeInstance.argtypes = [c_void_p]
    lib.fmi2FreeInstance(None)
    lib.fmi2DoStep.argtypes = [c_void_p, c_double, c_double, c_int]
    assert lib.fmi2DoStep(None, 0.0, 1e-3, 1) == ERROR
    size = c_size_t(0)
    lib.fmi2SerializedFMUstateSize.argtypes = [c_void_p, c_void_p, c_void_p]
    assert lib.fmi2SerializedFMUstateSize(None, None, byref(size)) == ERROR


def test_errors_are_logged_even_with_logging_off_and_events_when_asked(make_slave) -> None:
    quiet = make_slave("quiet", logging=False)
    initialise(quiet)
    quiet.fmu.doStep(0.0, 1e-2)
    assert quiet.log == []  # nothing but errors is ever logged unasked
    expect_error(quiet, quiet.fmu.setReal, [quiet.vr["alpha"]], [2.0])
    verbose = make_slave("verbose", logging=False)
    verbose.fmu.setDebugLogging(True, ["logEvents"])
    initialise(verbose, {"mu": 0.05})
    verbose.fmu.doStep(0.0, 1e-2)
    events = [m for _, c, m in verbose.log if c == "logEvents"]
    assert any("friction" in m for m in events) and any("tooth_next" in m for m in events)
    assert all(c == "logEvents" for _, c, _ in verbose.log)
    expect_error(verbose, verbose.fmu.setDebugLogging, True, ["noSuchCategory"],
                 contains="noSuchCategory")


# ---- the source FMU ------------------------------------------------------------------------------
def test_source_fmu_recompiles_with_fmpy_to_identical_results(native_dir: Path, make_slave,
                                                              tmp_path: Path) -> None:
    require(CMAKE)
    from fmpy.build import build_platform_binary
    copy = tmp_path / "recompiled"
    shutil.copytree(native_dir, copy)
    shutil.rmtree(copy / "binaries")
    (tmp_path / "cmake").mkdir()
    build_platform_binary(copy, build_dir=tmp_path / "cmake")
    assert (copy / "binaries" / "linux64" / "GearPair.so").is_file()
    points = grid(0.03, 1e-4)
    values = {"alpha": 1.0, "mu": 0.05, "omega_p0": P.omega_p_for(0.7)}
    original, recompiled = make_slave("original"), make_slave("recompiled", unzip_dir=copy)
    initialise(original, values)
    initialise(recompiled, values)
    assert read_model_description(str(copy)).guid == GEARPAIR_TABLE.guid
    np.testing.assert_array_equal(run(recompiled, points), run(original, points))


# ---- issue 8: an operating point that holds, and friction that sticks ------------------------
def _step_all(slave, t_end: float, step: float) -> tuple[int, np.ndarray]:
    """doStep to t_end; (number of fmi2OK, rows of (omega_p, theta_p, lambda_friction, T_load))
    (a non-OK status raises)."""
    names = ("omega_p", "theta_p", "lambda_friction", "T_load")
    vrs = [slave.vr[n] for n in names]
    n = round(t_end / step)
    rows = np.empty((n + 1, len(names)))
    rows[0] = slave.fmu.getReal(vrs)
    for i in range(n):
        slave.fmu.doStep(i * step, step)  # fmpy raises FMICallException unless fmi2OK
        rows[i + 1] = slave.fmu.getReal(vrs)
    return n, rows


def _mean_speed_over_last_revolutions(rows: np.ndarray, revolutions: int, step: float) -> float:
    theta = rows[:, 1]
    start = int(np.searchsorted(theta, theta[-1] - revolutions * 2 * math.pi))
    return (theta[-1] - theta[start]) / ((len(theta) - 1 - start) * step)


@pytest.mark.parametrize("alpha", [0.0, 1.0])
def test_embedded_defaults_hold_the_speed(make_slave, alpha: float) -> None:
    """Only alpha changed: the dynamometer (default load) holds the mean pinion speed of the
    last revolutions of a 10 s run within 0.1 % of omega_p0 (the free pair lost 44 %)."""
    slave = make_slave(f"hold_{alpha}")
    initialise(slave, {"alpha": alpha})
    _, rows = _step_all(slave, 10.0, 1e-3)
    omega_p0 = GEARPAIR_TABLE.variables[GEARPAIR_TABLE.index_of("omega_p0")].start
    mean = _mean_speed_over_last_revolutions(rows, 10, 1e-3)
    assert abs(mean / omega_p0 - 1.0) < 1e-3
    # the load supplies the friction loss: less than the balanced T_g on average
    assert rows[-1000:, 3].mean() < P.T_g_nominal


@pytest.mark.parametrize("alpha", [0.0, 1.0])
def test_default_experiment_starts_at_its_operating_point(make_slave, alpha: float) -> None:
    """The dynamometer's integral starts at the rigid-pair holding torque (model.md §8): over
    the default 0.5 s the mean speed of every revolution stays within 2e-4 of omega_p0 (with
    the integral at 0 the loop wound up and the speed sagged by ~0.5 %)."""
    slave = make_slave(f"start_{alpha}")
    initialise(slave, {"alpha": alpha})
    _, rows = _step_all(slave, 0.5, 1e-4)
    omega_p0 = GEARPAIR_TABLE.variables[GEARPAIR_TABLE.index_of("omega_p0")].start
    theta = rows[:, 1]
    per_rev = 2 * math.pi / omega_p0 / 1e-4  # samples per revolution
    for k in range(int(theta[-1] / (2 * math.pi))):
        i, j = int(k * per_rev), int((k + 1) * per_rev)
        mean = (theta[j] - theta[i]) / ((j - i) * 1e-4)
        assert abs(mean / omega_p0 - 1.0) < 2e-4, (k, mean)


@pytest.mark.parametrize("load_control", [1, 0])
def test_hundred_seconds_on_the_defaults_are_all_ok(make_slave, load_control: int) -> None:
    """100 000 steps of 1e-3 s, fmi2OK each. Under the free load (0) the pair decelerates
    through the low-speed region where friction used to chatter (Discard at t = 21.3 s,
    omega_p = 11.5 rad/s) and comes to rest held by friction (the sliding mode)."""
    slave = make_slave(f"hundred_{load_control}")
    initialise(slave, {"load_control": load_control})
    n_ok, rows = _step_all(slave, 100.0, 1e-3)
    assert n_ok == 100_000
    omega, lam = rows[:, 0], rows[:, 2]
    assert np.all(np.abs(lam) <= 1.0)
    if load_control == 0:
        assert omega[-1] < 1.0 and omega.max() > 180.0
        assert np.mean(np.abs(lam) < 1.0) > 0.5  # at rest friction holds v_s = 0
    else:
        assert abs(omega[-10_000:].mean() / omega[0] - 1.0) < 1e-3


def test_start_from_rest_runs_up(make_slave) -> None:
    """From rest at the pitch point, a rigid rotation keeps v_s = 0: with T_p 2 % above T_g
    friction first holds it there (sliding mode) until the contact's sweep term breaks it
    away, then the pair runs up; with 5 % the surface does not attract (slip at once). With
    0.2 % the net friction moment μλF(l_p − l_g) (up to about 33 N.m) exceeds the 4.9 N.m
    excess once the contact has left the pitch point: the pair stops, locked by friction."""
    inertia = P.I_p + P.I_g * (P.r_p / P.r_g) ** 2
    for excess, sticks, runs_up in ((1.02, True, True), (1.05, False, True),
                                    (1.002, True, False)):
        slave = make_slave(f"from_rest_{excess}")
        initialise(slave, {"omega_p0": 0.0, "T_p": excess * P.T_p_nominal, "load_control": 0})
        _, rows = _step_all(slave, 2.0, 1e-3)
        omega, lam = rows[:, 0], rows[:, 2]
        assert bool(abs(lam[0]) < 1.0) == sticks
        assert np.all(np.abs(lam) <= 1.0)
        if runs_up:  # at no more than the rigid-body rate (T_p − T_g)/J
            assert 0.0 < omega[1000] < omega[-1] < (excess - 1.0) * P.T_p_nominal / inertia * 2
        else:  # at rest, held by friction: λ_eq strictly inside (−1, 1)
            assert abs(omega[-1]) < 0.01 and abs(lam[-1]) < 1.0


def test_slow_roll_at_one_radian_per_second(make_slave) -> None:
    """At 1 rad/s a mesh lasts 1 s: friction reverses or sticks at every pitch point, and the
    0.5 Hz dynamometer cannot hold that ripple, but the run stays fmi2OK and near 1 rad/s."""
    slave = make_slave("slow_roll")
    initialise(slave, {"omega_p0": 1.0})
    n_ok, rows = _step_all(slave, 10.0, 1e-3)
    assert n_ok == 10_000
    mean = (rows[-1, 1] - rows[0, 1]) / 10.0
    assert 0.5 < mean < 1.5
    assert np.all(rows[:, 0] > 0.0)


def test_free_load_outputs_t_g_and_dynamometer_reacts(make_slave) -> None:
    free, dyno = make_slave("free"), make_slave("dyno")
    initialise(free, {"load_control": 0})
    initialise(dyno, {"dyno_bandwidth": 2.0})
    _, rows_free = _step_all(free, 0.5, 1e-3)
    _, rows_dyno = _step_all(dyno, 0.5, 1e-3)
    assert np.all(rows_free[:, 3] == P.T_g_nominal)
    # the friction loss slows the free pair; the dynamometer unloads the gear to hold it
    assert rows_free[-1, 0] < rows_dyno[-1, 0]
    assert rows_dyno[-200:, 3].mean() < P.T_g_nominal


def test_holding_torques_of_the_native_fmu_agree_with_the_scipy_oracle(native_fmu: Path) -> None:
    """The FMU's dynamometer mean load (gearfmu.simulate.holding_torques) against the fixed-point
    iteration of the free pair in scipy (gearfmu.reference.speed_holding_torques), at the
    oracle's T_p. Measured: friction loss T_p − T_g 16.44 (FMU) vs 16.36 N.m (oracle, which
    averages only 2 revolutions after 7): within 1 % of the loss."""
    from gearfmu.simulate import holding_torques

    omega_p = P.omega_p_for(0.3)
    oracle = speed_holding_torques(P, 0.2, 0.05, omega_p, settle_revolutions=7,
                                   average_revolutions=2, rtol=1e-9)
    held = holding_torques(native_fmu, alpha=0.2, mu=0.05, speed=omega_p, T_p=oracle.T_p,
                           parameters={"phase_source": 1})
    assert held.T_p == oracle.T_p
    loss = oracle.T_p - oracle.T_g
    assert abs((held.T_p - held.T_g) - loss) < 0.01 * loss
    # and a free run under these torques keeps its speed
    from fmpy import simulate_fmu

    free = simulate_fmu(str(native_fmu), stop_time=2.0, output_interval=1e-3,
                        start_values={"load_control": 0, "alpha": 0.2, "T_p": held.T_p,
                                      "T_g": held.T_g, "phase_source": 1},
                        output=["theta_p"])
    mean = (free["theta_p"][-1] - free["theta_p"][1000]) / 1.0
    assert abs(mean / omega_p - 1.0) < 1e-3


def test_hold_speed_and_free_options_set_the_load(tmp_path: Path) -> None:
    from gearfmu.cli import _parser as build_parser
    from gearfmu.simulate import Experiment, SimulationError, load_parameters

    assert load_parameters(Experiment(load="hold", speed=100.0)) == {"load_control": 1,
                                                                      "omega_p0": 100.0}
    assert load_parameters(Experiment(load="free", parameters={"mu": "0.1"})) == {
        "mu": "0.1", "load_control": 0}
    with pytest.raises(SimulationError, match="load"):
        load_parameters(Experiment(load="brake"))
    args = build_parser().parse_args(["simulate", "x.fmu", "--hold-speed", "--speed", "50"])
    assert (args.load, args.speed) == ("hold", 50.0)
    with pytest.raises(SystemExit):
        build_parser().parse_args(["simulate", "x.fmu", "--hold-speed", "--free"])


def test_sliding_mode_is_left_when_friction_is_switched_off(make_slave) -> None:
    """μ set to 0 at a communication point while friction holds v_s = 0: the surface no
    longer attracts (B = 0), the next step leaves the sliding mode at its start."""
    slave = make_slave("leave_sliding")
    initialise(slave, {"omega_p0": 0.0, "T_p": 1.002 * P.T_p_nominal, "load_control": 0})
    _, rows = _step_all(slave, 0.01, 1e-3)
    assert abs(rows[-1, 2]) < 1.0
    slave.fmu.setReal([slave.vr["mu"]], [0.0])
    slave.fmu.doStep(0.01, 1e-3)
    assert abs(slave.fmu.getReal([slave.vr["lambda_friction"]])[0]) == 1.0


def test_simulate_command_holds_or_frees_the_speed(native_fmu: Path, tmp_path: Path) -> None:
    """`gearfmu simulate --hold-speed --speed W` runs the dynamometer at W; `--free` the
    paper's free pair, which friction slows down."""
    import csv

    from gearfmu.cli import main

    finals = {}
    for option in ("--hold-speed", "--free"):
        out = tmp_path / option.strip("-")
        code = main(["simulate", str(native_fmu), option, "--speed", "150", "--stop-time", "1",
                     "--step", "1e-3", "--out", str(out)])
        assert code == 0
        with (out / "GearPair.csv").open() as f:
            rows = list(csv.DictReader(f))
        assert float(rows[0]["omega_p"]) == 150.0
        finals[option] = float(rows[-1]["omega_p"])
    assert finals["--free"] < 149.0 < finals["--hold-speed"] < 151.0


@pytest.mark.parametrize(("alpha", "mu", "speed"), [(0.0, 0.05, None), (1.0, 0.05, None),
                                                    (0.0, 0.2, 100.0), (0.0, 0.05, 40.0)])
def test_holding_torque_equals_the_rigid_body_friction_loss(native_fmu: Path, alpha: float,
                                                            mu: float, speed) -> None:
    """Independent oracle: with rigid kinematics λ = sgn s and the net friction moment on the
    pair is μF|l_p − (r_p/r_g) l_g| = μF|s|(1 + r_p/r_g); its mean over the sweep, |s| = s_max/2
    and F = T_p/r_p, referred to the gear, is μ T_p s_max (r_p + r_g)/(2 r_p²). While the teeth
    stay in contact (no contact loss at these speeds) the FMU's holding load matches it:
    measured within 0.2 % at μ = 0.05 and 1 % at μ = 0.2 (the vibration modulates F)."""
    from gearfmu.simulate import holding_torques

    held = holding_torques(native_fmu, alpha=alpha, mu=mu, speed=speed)
    loss = held.T_p * P.r_g / P.r_p - held.T_g
    rigid = mu * held.T_p * P.s_max * (P.r_p + P.r_g) / (2 * P.r_p**2)
    assert loss == pytest.approx(rigid, rel=0.003 if mu <= 0.05 else 0.015)
