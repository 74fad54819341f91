"""Large start times, the speed bound, the cost bound of a step, and declared == accepted ranges
of GearPair.fmu (driven through fmpy's low-level FMU2Slave)."""

from __future__ import annotations

import math
from ctypes import byref
from fractions import Fraction

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    calloc,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    free,
)
from fmpy.logging import addLoggerProxy

from gearfmu.fmi.gearpair_table import GEARPAIR_TABLE, OMEGA_MAX_DEFAULT

DISCARD, ERROR = 2, 3
#: pi to 50 digits (a constant, not from the code under test), for the exact phase reduction
PI = Fraction("3.14159265358979323846264338327950288419716939937510")
EPOCH = 1.7e9  # [s] a Unix-epoch time stamp (2023), as some hosts use for startTime
STEP = 2.0**-10  # [s] exact: every t0 + n STEP is a double, for t0 = EPOCH and for small t0


#: Every callback structure given to fmpy's logger proxy, kept for the process: the proxy
#: forwards to the logger registered last, which must never be freed.
_PROXIED: list = []


def instantiated(fmu, messages: list[str], name: str) -> FMU2Slave:
    """An instance whose log messages go to `messages` (own callbacks: fmpy's shared default
    callbacks are not relied on; fmpy's logger proxy formats the printf arguments)."""
    slave = FMU2Slave(guid=fmu.md.guid, unzipDirectory=str(fmu.directory),
                      modelIdentifier=fmu.model_identifier, instanceName=name)
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(
        lambda _env, _name, _status, _category, message: messages.append(message.decode()))
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    addLoggerProxy(byref(callbacks))
    _PROXIED.append(callbacks)  # fmpy's proxy keeps one global logger: never free it
    slave.instantiate(callbacks=callbacks)  # fmpy keeps callbacks alive with the slave
    return slave


class Slave:
    """An initialised instance that keeps the FMU's log messages."""

    def __init__(self, fmu, t0: float = 0.0, reals: dict | None = None,
                 integers: dict | None = None) -> None:
        self.messages: list[str] = []
        self.vr = {v.name: v.valueReference for v in fmu.md.modelVariables}
        self.fmu = instantiated(fmu, self.messages, "bounds")
        self.fmu.setupExperiment(startTime=t0)
        self.fmu.enterInitializationMode()
        for name, value in (reals or {}).items():
            self.fmu.setReal([self.vr[name]], [value])
        for name, value in (integers or {}).items():
            self.fmu.setInteger([self.vr[name]], [value])
        self.fmu.exitInitializationMode()
        self.t = t0

    def run(self, n: int, names=("x", "omega_p")) -> np.ndarray:
        rows = []
        for _ in range(n):
            t_next = self.t + STEP
            self.fmu.doStep(self.t, t_next - self.t)
            self.t = t_next
            rows.append(self.fmu.getReal([self.vr[m] for m in names]))
        return np.array(rows)

    def free(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()


def equivalent_start(t0: float, omega: float) -> float:
    """The start time in [0, 2 pi/omega) with the same nominal pinion angle omega t0 modulo
    2 pi (so the same mesh phase and fault-pulse phase), by exact rational arithmetic."""
    angle = Fraction(omega) * Fraction(t0)
    turns = math.floor(angle / (2 * PI))
    return float((angle - turns * 2 * PI) / Fraction(omega))


def test_epoch_start_in_nominal_time_equals_the_equivalent_start_near_zero(gearpair) -> None:
    """phase_source = nominal time at startTime 1.7e9 s: z_p omega_p0 t0 = 1.9e12 rad. The run
    must step with fmi2OK and give the x of a run started at the equivalent t0' (same phase
    modulo 2 pi, computed here exactly). The FMU reduces the start phase exactly and integrates
    in time since the start, so the only differences are the rounding of t0' (1e-18 s) and of
    the reduction (1e-15 rad): far below the integrator's own error. The tolerance, 1e-10 m
    (1e-6 of the backlash b), is the integrator's: rtol 1e-8 of x ~ 1e-4 m, accumulated over
    a few hundred steps."""
    omega = GEARPAIR_TABLE.variable("omega_p0").start
    near = equivalent_start(EPOCH, omega)
    assert 0.0 <= near < 2 * math.pi / omega
    epoch, zero = (Slave(gearpair, t0, integers={"phase_source": 1}) for t0 in (EPOCH, near))
    a, b = epoch.run(200), zero.run(200)
    epoch.free()
    zero.free()
    assert np.all(np.isfinite(a))
    np.testing.assert_allclose(a[:, 0], b[:, 0], rtol=0, atol=1e-10)
    assert np.ptp(a[:, 0]) > 1e-6  # the mesh excitation is there


def test_epoch_start_in_angle_mode_equals_a_start_at_zero(gearpair) -> None:
    """phase_source = pinion angle: nothing depends on the absolute time, so the trajectory
    sampled at the same times since the start is the same, bit for bit."""
    epoch, zero = Slave(gearpair, EPOCH), Slave(gearpair, 0.0)
    np.testing.assert_array_equal(epoch.run(100), zero.run(100))
    epoch.free()
    zero.free()


@pytest.mark.parametrize(("t0", "omega"), [(1e15, 1e5), (-1e15, -1e5), (1e300, 1.0),
                                           (EPOCH, 1e6)])
def test_extreme_start_times_and_speeds_step_or_discard_cleanly(gearpair, t0, omega) -> None:
    """Any finite start time and speed in range: no overflow (the tooth index lives modulo 2^30
    and is recovered from the phase); the step is OK or Discard (never a crash)."""
    slave = Slave(gearpair, t0, reals={"omega_p0": omega, "omega_max": 1e6},
                  integers={"phase_source": 1})
    try:
        slave.fmu.doStep(t0, max(1e-4, 8 * math.ulp(t0)))  # a step the time can resolve
    except FMICallException as e:
        assert e.status == DISCARD
    slave.fmu.freeInstance()


@pytest.mark.parametrize("fmu_fixture", ["gearpair", "gearpair_py"])
def test_speed_bound_discards_with_a_message_and_a_state_restores(request, fmu_fixture) -> None:
    """T_p = 1e12 N m: the speed leaves the bound within nanoseconds; the step is discarded
    with the variable, its value and the bound named; the state taken before restores the
    instance, and normal steps continue. Both FMUs (C check_bounds, Python check_bounds)."""
    slave = Slave(request.getfixturevalue(fmu_fixture))
    before = slave.fmu.getFMUstate()
    t_p = slave.fmu.getReal([slave.vr["T_p"]])[0]
    slave.fmu.setReal([slave.vr["T_p"]], [1e12])
    with pytest.raises(FMICallException) as info:
        slave.fmu.doStep(0.0, 1.0)
    assert info.value.status == DISCARD
    message = " ".join(slave.messages)
    assert "exceeds the speed bound omega_max" in message and f"{OMEGA_MAX_DEFAULT:g}" in message
    assert "omega_p =" in message or "omega_g =" in message
    slave.fmu.setFMUstate(before)
    assert slave.fmu.getReal([slave.vr["T_p"]])[0] == t_p  # the input is part of the state
    slave.fmu.setReal([slave.vr["T_p"]], [t_p])
    rows = slave.run(10)
    assert np.all(np.abs(rows[:, 1]) < OMEGA_MAX_DEFAULT)
    slave.fmu.freeFMUstate(before)
    slave.free()


def test_a_step_of_unbounded_cost_is_discarded(gearpair) -> None:
    """A host asking for 1e6 s in one doStep gets Discard (the evaluation budget), not a hang."""
    slave = Slave(gearpair, reals={"mu": 0.0, "alpha": 1.0})
    with pytest.raises(FMICallException) as info:
        slave.fmu.doStep(0.0, 1e6)
    assert info.value.status == DISCARD
    assert any("model evaluations in one step" in m for m in slave.messages), slave.messages
    slave.fmu.freeInstance()


# ---- declared ranges == accepted ranges ----------------------------------------------------
def _bounded():
    for v in GEARPAIR_TABLE.variables:
        if v.causality in ("parameter", "input") and v.type in ("Real", "Integer"):
            for side, bound in (("min", v.minimum), ("max", v.maximum)):
                if bound is not None:
                    yield pytest.param(v, side, bound, id=f"{v.name}-{side}")


@pytest.mark.parametrize(("var", "side", "bound"), list(_bounded()))
def test_declared_bounds_are_accepted_and_beyond_refused(gearpair, var, side, bound) -> None:
    """The bound itself is accepted by the set call, the next representable value outside it
    refused (fmi2Error). Parameters are set before initialisation (cross checks come later)."""
    md_var = next(v for v in gearpair.md.modelVariables if v.name == var.name)
    declared = getattr(md_var, side)
    assert declared is not None and float(declared) == float(bound), "XML differs from table"
    messages: list[str] = []
    slave = instantiated(gearpair, messages, "ranges")
    vr = [md_var.valueReference]
    if var.type == "Real":
        outside = math.nextafter(float(bound), -math.inf if side == "min" else math.inf)
        setter = slave.setReal
    else:
        outside = int(bound) + (-1 if side == "min" else 1)
        setter = slave.setInteger
    setter(vr, [bound])
    with pytest.raises(FMICallException) as info:
        setter(vr, [outside])
    assert info.value.status == ERROR
    assert any(var.name in m and "out of range" in m for m in messages), messages
    slave.freeInstance()


def test_the_physics_accepts_exactly_the_declared_ranges() -> None:
    """GearParameters' per-field ranges are the table's, inclusive at both ends."""
    from dataclasses import fields

    from gearfmu.physics.parameters import GearParameters, check_range, parameter_info

    for f in fields(GearParameters):
        info = parameter_info(f.name)
        for bound, away in ((info.minimum, -math.inf), (info.maximum, math.inf)):
            if bound is None:
                continue
            check_range(f.name, bound)
            outside = math.nextafter(float(bound), away) if f.type in ("float", float) \
                else int(bound) + (1 if away > 0 else -1)
            with pytest.raises(ValueError, match=f.name):
                check_range(f.name, outside)


def test_no_declared_minimum_is_refused() -> None:
    """No min="0.0" where 0 is refused: every declared minimum is in range itself."""
    for v in GEARPAIR_TABLE.variables:
        if v.minimum is not None:
            assert v.in_range(v.minimum), v.name


def test_shared_names_and_constants_are_declared_once() -> None:
    """The C sources name no log category by a string and repeat no constant of the Python
    physics (both come from the generated header), and fmu_state.c calls nothing defined in
    fmu_fmi2.c (the shared pieces live in fmu_calls.c: no circle)."""
    import re
    from pathlib import Path

    src = Path(__file__).resolve().parents[2] / "fmu_src"
    c_files = [*sorted((src / "framework").glob("*.[ch]")), src / "models/gearpair/model.c"]
    for path in c_files:
        code = re.sub(r"/\*.*?\*/", "", path.read_text(), flags=re.S)
        assert not re.search(r'"log[A-Z]', code), f"{path.name} names a log category"
        assert path.name != "model.c" or not re.search(r"\b(0\.59|1\.18|200)\b", code), \
            f"{path.name} repeats a constant of gearfmu/physics/parameters.py"
    fmi2 = (src / "framework" / "fmu_fmi2.c").read_text()
    for shared in ("fmu_log", "fmu_allowed", "fmu_check_value", "fmu_state_name"):
        assert not re.search(rf"^\w[\w \*]*\b{shared}\(", fmi2, flags=re.M), \
            f"{shared} is defined in fmu_fmi2.c, which fmu_state.c would then call"
    assert '#include "fmu_calls.h"' in (src / "framework" / "fmu_state.c").read_text()
