"""Interpolated inputs (fmi2SetRealInputDerivatives, canInterpolateInputs = true; docs/fmu.md,
"Interpolated inputs"): within a doStep an input with a derivative follows its line from the
communication point.

Oracles: the closed form of the Load under a linearly rising shaft torque (law 0: J ω' =
T_shaft − T_set), and, for the gear pair, the same step cut into many substeps each holding
the line's value at its midpoint (the midpoint rule's error falls as 1/n², so two values of n
bound the line's answer). The refusals are checked against the standard's rules."""

from __future__ import annotations

import math
import zipfile
from pathlib import Path

import pytest


@pytest.fixture(scope="module")
def load_dir(built, tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("Load_unzipped")
    with zipfile.ZipFile(built("Load")["Load"]) as zf:
        zf.extractall(root)
    return root


def start(slave, values: dict[str, float]) -> None:
    fmu = slave.fmu
    fmu.setupExperiment(startTime=0.0)
    fmu.setReal([slave.vr[n] for n in values], list(values.values()))
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()


J, OMEGA0, T0, SLOPE, T_SET, H = 2.0, 10.0, 100.0, 5e4, 40.0, 1e-2


def load_closed_form(t: float) -> tuple[float, float]:
    """(θ, ω) of the load at t under T_shaft = T0 + SLOPE t, T_L = T_SET, from θ = 0."""
    accel = (T0 - T_SET) / J
    return (OMEGA0 * t + accel * t**2 / 2 + SLOPE * t**3 / (6 * J),
            OMEGA0 + accel * t + SLOPE * t**2 / (2 * J))


def test_a_line_input_gives_the_closed_form_over_two_steps(make_slave, load_dir) -> None:
    """Two steps with one derivative set before the first: the input continues along its
    line in the second step (the value advanced at the step's end, the slope kept)."""
    slave = make_slave("load", unzip_dir=load_dir)
    start(slave, {"J": J, "omega_start": OMEGA0, "theta_start": 0.0, "rtol": 1e-12})
    fmu, vr = slave.fmu, slave.vr
    fmu.setReal([vr["T_shaft"], vr["T_set"]], [T0, T_SET])
    fmu.setRealInputDerivatives([vr["T_shaft"]], [1], [SLOPE])
    for k in (1, 2):
        fmu.doStep((k - 1) * H, H)
        theta, omega, torque = fmu.getReal([vr["theta"], vr["omega"], vr["T_shaft"]])
        theta_ref, omega_ref = load_closed_form(k * H)
        assert abs(omega - omega_ref) <= 1e-10 * omega_ref
        assert abs(theta - theta_ref) <= 1e-10 * theta_ref
        assert torque == pytest.approx(T0 + SLOPE * k * H, rel=1e-15)
    # set again: the new value starts the line (and a zero derivative holds it)
    fmu.setReal([vr["T_shaft"]], [T_SET])
    fmu.setRealInputDerivatives([vr["T_shaft"]], [1], [0.0])
    before = fmu.getReal([vr["omega"]])[0]
    fmu.doStep(2 * H, H)
    assert fmu.getReal([vr["omega"]])[0] == pytest.approx(before, abs=1e-9)


def test_the_gear_follows_the_line_of_its_torque(make_slave) -> None:
    """One doStep of the gear pair with a rising pinion torque equals the same step in n
    substeps holding the line's midpoint values, to the midpoint rule's O(1/n²)."""
    h, slope, t_p, t_g = 1e-4, 3e7, 2000.0, 2440.0
    names = ("x", "omega_p", "theta_p", "omega_g")
    line = make_slave("line")
    start(line, {})
    line.fmu.setReal([line.vr["T_p"], line.vr["T_g"]], [t_p, t_g])
    line.fmu.setRealInputDerivatives([line.vr["T_p"]], [1], [slope])
    line.fmu.doStep(0.0, h)
    got = line.fmu.getReal([line.vr[n] for n in names])
    gaps = []
    for n in (50, 100):
        held = make_slave(f"held{n}")
        start(held, {})
        for i in range(n):
            held.fmu.setReal([held.vr["T_p"], held.vr["T_g"]],
                             [t_p + slope * (i + 0.5) * h / n, t_g])
            held.fmu.doStep(i * h / n, h / n)
        ref = held.fmu.getReal([held.vr[n] for n in names])
        gaps.append([abs(a - b) for a, b in zip(got, ref, strict=True)])
    held_once = make_slave("held_once")
    start(held_once, {})
    held_once.fmu.setReal([held_once.vr["T_p"], held_once.vr["T_g"]], [t_p, t_g])
    held_once.fmu.doStep(0.0, h)
    once = held_once.fmu.getReal([held_once.vr[n] for n in names])
    for j, name in enumerate(names):
        effect = abs(once[j] - got[j])  # what the line changes against a held torque
        assert effect > 0, name
        # the gap to the midpoint substeps falls as 1/n² (to a round-off floor)
        assert gaps[1][j] <= 0.3 * gaps[0][j] + 1e-6 * effect, (name, gaps)
        assert gaps[1][j] <= 1e-3 * effect, (name, gaps)


def test_a_state_holds_the_derivatives(make_slave) -> None:
    """A state taken with a derivative set, restored after the derivative changed (and into
    another instance through serialisation), gives the same step bit for bit."""
    slave = make_slave("a")
    start(slave, {})
    fmu, vr = slave.fmu, slave.vr
    fmu.setReal([vr["T_p"]], [2000.0])
    fmu.setRealInputDerivatives([vr["T_p"]], [1], [2e7])
    state = fmu.getFMUstate()
    data = fmu.serializeFMUstate(state)
    fmu.doStep(0.0, 1e-4)
    first = fmu.getReal([vr["x"], vr["omega_p"], vr["T_p"]])
    fmu.setFMUstate(state)
    fmu.setRealInputDerivatives([vr["T_p"]], [1], [0.0])
    fmu.setFMUstate(state)
    fmu.doStep(0.0, 1e-4)
    assert fmu.getReal([vr["x"], vr["omega_p"], vr["T_p"]]) == first
    fmu.freeFMUstate(state)
    other = make_slave("b")
    restored = other.fmu.deSerializeFMUstate(data)
    other.fmu.setFMUstate(restored)
    other.fmu.freeFMUstate(restored)
    other.fmu.doStep(0.0, 1e-4)
    assert other.fmu.getReal([other.vr[n] for n in ("x", "omega_p", "T_p")]) == first


@pytest.mark.parametrize("variable, order, value, message", [
    ("T_p", 2, 1.0, "only the first derivative (order 1)"),
    ("T_p", 0, 1.0, "only the first derivative (order 1)"),
    ("T_p", 1, math.nan, "must be finite"),
    ("T_p", 1, math.inf, "must be finite"),
    ("x", 1, 1.0, "x (output) cannot be set"),
    ("k_av", 1, 1.0, "k_av (fixed parameter) cannot be set"),
])
def test_a_bad_derivative_is_refused_and_changes_nothing(make_slave, variable: str, order: int,
                                                          value: float, message: str) -> None:
    slave = make_slave("bad")
    start(slave, {})
    fmu, vr = slave.fmu, slave.vr
    fmu.setReal([vr["T_p"]], [2000.0])
    with pytest.raises(Exception, match="status 3"):
        fmu.setRealInputDerivatives([vr[variable]], [order], [value])
    assert message in slave.messages()[-1]
    fmu.doStep(0.0, 1e-4)  # held: T_p unchanged at the step's end
    assert fmu.getReal([vr["T_p"]]) == [2000.0]


def test_a_line_that_leaves_the_input_range_is_refused_before_the_step(make_slave) -> None:
    """alpha must stay in [0, 1]: a derivative that takes it out within the step is refused
    by doStep, which leaves time and state as they were."""
    slave = make_slave("range")
    start(slave, {})
    fmu, vr = slave.fmu, slave.vr
    fmu.setReal([vr["alpha"]], [0.5])
    fmu.setRealInputDerivatives([vr["alpha"]], [1], [1e4])  # 0.5 + 1e4 · 1e-4 = 1.5
    before = fmu.getReal([vr["x"], vr["omega_p"]])
    with pytest.raises(Exception, match="status 3"):
        fmu.doStep(0.0, 1e-4)
    assert "alpha along its derivative" in " ".join(slave.messages())
    fmu.setRealInputDerivatives([vr["alpha"]], [1], [1e3])  # reaches 0.6: accepted
    fmu.doStep(0.0, 1e-4)
    assert fmu.getReal([vr["alpha"]])[0] == pytest.approx(0.6, rel=1e-14)
    assert fmu.getReal([vr["x"], vr["omega_p"]]) != before


def test_model_exchange_refuses_input_derivatives(native_dir: Path, native_md) -> None:
    from ctypes import POINTER, c_double, c_int, c_size_t, c_uint, c_void_p

    from fmpy.fmi2 import FMU2Model

    fmu = FMU2Model(guid=native_md.guid, unzipDirectory=str(native_dir),
                    modelIdentifier=native_md.modelExchange.modelIdentifier, instanceName="me")
    fmu.instantiate()
    try:
        vr = {v.name: v.valueReference for v in native_md.modelVariables}
        function = fmu.dll.fmi2SetRealInputDerivatives
        function.argtypes = [c_void_p, POINTER(c_uint), c_size_t, POINTER(c_int),
                             POINTER(c_double)]
        function.restype = c_int
        status = function(fmu.component, (c_uint * 1)(vr["T_p"]), 1, (c_int * 1)(1),
                          (c_double * 1)(1.0))
        assert status == 3  # fmi2Error: a Model Exchange host sets the inputs themselves
    finally:
        fmu.freeInstance()
