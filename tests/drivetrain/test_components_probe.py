"""The C component models equal their Python equations (gearfmu.physics.components) at
random states and inputs, to round-off: a probe compiled from each FMU's own sources calls
the model's rhs and outputs directly (as tests/fmu/test_native_fmu.py does for the gear)."""

from __future__ import annotations

import shutil
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest

from gearfmu.build import toolchain as fmu_build
from gearfmu.fmi.load_table import LOAD_TABLE
from gearfmu.fmi.motor_table import MOTOR_TABLE
from gearfmu.fmi.shaft_table import SHAFT_TABLE
from gearfmu.physics.components import (
    LoadParameters,
    MotorParameters,
    ShaftParameters,
    load_outputs,
    load_rhs,
    motor_outputs,
    motor_rhs,
    shaft_outputs,
    shaft_rhs,
)

PROBE_C = r"""
#include <stdio.h>
#include <stdlib.h>
#include "fmu_model.h"
#include "model_variables.h"
/* Reads "ix value" lines until "end", then rows of n_states values; per row prints rhs and
 * every variable value after outputs(). */
static const fmuVariable vars[] = FMU_VARIABLE_TABLE;
int main(void) {
    double v[FMU_N_VARIABLES], y[64], dy[64];
    static double work[1 << 12];
    int i, ix, modes[1] = {0};
    char msg[512], word[64];
    for (i = 0; i < FMU_N_VARIABLES; i++) v[i] = vars[i].start;
    while (scanf("%63s", word) == 1 && word[0] != 'e') {
        ix = atoi(word);
        if (scanf("%lf", &v[ix]) != 1) return 2;
    }
    if (fmu_model.work_size > sizeof(work) || fmu_model.n_states > 64) return 3;
    if (fmu_model.check_parameters(v, msg, sizeof msg)) { printf("invalid %s\n", msg); return 4; }
    fmu_model.prepare(work, v);
    fmu_model.set_inputs(work, v, msg, sizeof msg);
    for (;;) {
        for (i = 0; i < fmu_model.n_states; i++)
            if (scanf("%lf", &y[i]) != 1) return 0;
        fmu_model.rhs(work, 0.0, y, modes, dy);
        fmu_model.outputs(work, 0.0, y, modes, v);
        for (i = 0; i < fmu_model.n_states; i++) printf("%.17g ", dy[i]);
        for (i = 0; i < FMU_N_VARIABLES; i++) printf("%.17g ", v[i]);
        printf("\n");
    }
}
"""


def _probe(built, name: str, tmp: Path) -> Path:
    if shutil.which("gcc") is None:
        pytest.skip("gcc is needed to compile the probe")
    fmu = built(name)[name]
    src = tmp / "sources"
    with zipfile.ZipFile(fmu) as z:
        for member in z.namelist():
            if member.startswith("sources/"):
                z.extract(member, tmp)
    (tmp / "probe.c").write_text(PROBE_C)
    exe = tmp / "probe"
    subprocess.run(["gcc", "-std=c99", "-O2", "-Wall", "-Werror", f"-I{src}",
                    f"-I{fmu_build.fmi_include_dir()}", str(tmp / "probe.c"),
                    str(src / "model.c"), "-o", str(exe), "-lm"], check=True)
    return exe


def _run_probe(exe: Path, table, values: dict, states: list[list[float]]) -> list[np.ndarray]:
    lines = [f"{table.index_of(k)} {float(v)!r}" for k, v in values.items()]
    rows = [" ".join(repr(float(u)) for u in y) for y in states]
    out = subprocess.run([str(exe)], input="\n".join([*lines, "end", *rows]) + "\n",
                         capture_output=True, text=True, check=True).stdout
    return [np.array([float(u) for u in row.split()]) for row in out.strip().split("\n")]


def _compare(c: np.ndarray, expected: dict[str, float], table, n: int, rhs: list[float]) -> None:
    np.testing.assert_allclose(c[:n], rhs, rtol=1e-14, atol=1e-300)
    for name, value in expected.items():
        assert c[n + table.index_of(name)] == pytest.approx(value, rel=1e-14, abs=1e-300), name


def test_motor_c_equals_python(built, tmp_path: Path) -> None:
    rng = np.random.default_rng(7)
    exe = _probe(built, "Motor", tmp_path)
    for trial in range(3):
        p = MotorParameters(R=rng.uniform(0.01, 1.0), L=rng.uniform(1e-4, 1e-2),
                            k_t=rng.uniform(0.5, 5.0), J=rng.uniform(0.1, 3.0),
                            c_v=rng.uniform(0.0, 1.0), K_p=rng.uniform(0.0, 50.0),
                            K_i=rng.uniform(1.0, 500.0), U_max=rng.uniform(100.0, 1000.0),
                            T_t=rng.uniform(1e-3, 0.1),
                            ripple_amplitude=rng.uniform(0.0, 500.0),
                            # order 0 (a constant torque: the potential's limit) and two others
                            ripple_order=(0.0, *rng.uniform(0.5, 8.0, 2))[trial],
                            ripple_phase=rng.uniform(-np.pi, np.pi))
        omega_set, torque = rng.uniform(-300, 300), rng.uniform(-3000, 3000)
        values = {**vars(p), "omega_set": omega_set, "T_shaft": torque}
        # commands K_p e + K_i z up to ±4 U_max: both sides of the voltage limit
        states = [[rng.uniform(-10, 10),
                   omega_set + rng.uniform(-1, 1) * p.U_max / (p.K_p + 1e-9),
                   rng.uniform(-2000, 2000),
                   rng.uniform(-3, 3) * p.U_max / p.K_i, *rng.uniform(-1e5, 1e5, 4)]
                  for _ in range(200)]
        rows = _run_probe(exe, MOTOR_TABLE, values, states)
        limited = 0
        for y, c in zip(states, rows, strict=True):
            out = motor_outputs(p, y, omega_set)
            limited += abs(out["u"]) == p.U_max
            _compare(c, out, MOTOR_TABLE, 8, motor_rhs(p, y, omega_set, torque))
        assert 20 < limited < 180, (trial, limited)  # both regimes exercised


def test_shaft_c_equals_python(built, tmp_path: Path) -> None:
    rng = np.random.default_rng(8)
    exe = _probe(built, "Shaft", tmp_path)
    p = ShaftParameters(k=3.7e6, c=55.0, theta_offset=-2e-4)
    for _ in range(20):
        inputs = dict(zip(("theta_a", "omega_a", "theta_b", "omega_b"),
                          rng.uniform(-100, 100, 4), strict=True))
        states = [[rng.uniform(0, 1e4)] for _ in range(5)]
        rows = _run_probe(exe, SHAFT_TABLE, {**vars(p), **inputs}, states)
        for y, c in zip(states, rows, strict=True):
            _compare(c, shaft_outputs(p, y, *inputs.values()), SHAFT_TABLE, 1,
                     shaft_rhs(p, inputs["omega_a"], inputs["omega_b"]))


@pytest.mark.parametrize("law", [0, 1, 2])
def test_load_c_equals_python(built, tmp_path: Path, law: int) -> None:
    rng = np.random.default_rng(9 + law)
    exe = _probe(built, "Load", tmp_path)
    p = LoadParameters(J=2.5, law=law, c_q=0.3, K_p=40.0, K_i=300.0)
    T_shaft, T_set, omega_set = 1234.0, 987.0, -55.0
    values = {**vars(p), "T_shaft": T_shaft, "T_set": T_set, "omega_set": omega_set}
    states = [[*rng.uniform(-300, 300, 3), *rng.uniform(-1e5, 1e5, 2)] for _ in range(100)]
    for y, c in zip(states, _run_probe(exe, LOAD_TABLE, values, states), strict=True):
        _compare(c, load_outputs(p, y, T_set, omega_set), LOAD_TABLE, 5,
                 load_rhs(p, y, T_shaft, T_set, omega_set))
