"""The outputs GearPair.fmu keeps between calls (computed once per step, reused by every get
until an input, a parameter or the state changes) are never stale: after a set of an input and
after fmi2SetFMUstate, every Real output equals what a fresh instance computes from the same
values and state (its cache empty: a serialised state restored into a new instance)."""

from __future__ import annotations

import numpy as np
import pytest

#: Every Real output (the energies and powers included: P_in and T_load depend on the inputs
#: directly, k_mesh and F_mesh through alpha).
REAL_OUTPUTS = ("x", "x_dot", "F_mesh", "theta_p", "omega_p", "theta_g", "omega_g", "k_mesh",
                "lambda_friction", "T_load", "E_damping", "E_friction", "W_excitation", "P_in",
                "P_out", "W_in", "W_out", "E_stored", "P_excitation")


def initialise(slave, values: dict) -> None:
    slave.fmu.setupExperiment(startTime=0.0)
    for name, value in values.items():
        if name == "load_control":
            slave.fmu.setInteger([slave.vr[name]], [int(value)])
        else:
            slave.fmu.setReal([slave.vr[name]], [value])
    slave.fmu.enterInitializationMode()
    slave.fmu.exitInitializationMode()


def steps(slave, t_start: float, n: int, h: float = 1e-3) -> None:
    for i in range(n):
        slave.fmu.doStep(t_start + i * h, h)


def real_outputs(slave) -> np.ndarray:
    return np.array(slave.fmu.getReal([slave.vr[n] for n in REAL_OUTPUTS]))


def fresh_outputs(make_slave, name: str, state_bytes: bytes) -> np.ndarray:
    """The outputs of a new instance into which a serialised state is restored."""
    fresh = make_slave(name)
    state = fresh.fmu.deSerializeFMUstate(state_bytes)
    fresh.fmu.setFMUstate(state)
    fresh.fmu.freeFMUstate(state)
    return real_outputs(fresh)


def serialized(slave) -> bytes:
    state = slave.fmu.getFMUstate()
    data = bytes(slave.fmu.serializeFMUstate(state))
    slave.fmu.freeFMUstate(state)
    return data


@pytest.mark.parametrize("load_control", [0, 1])
def test_outputs_after_setting_inputs_equal_a_fresh_instances(make_slave,
                                                              load_control: int) -> None:
    slave = make_slave(f"inputs{load_control}")
    initialise(slave, {"alpha": 1.0, "mu": 0.05, "load_control": load_control})
    steps(slave, 0.0, 5)
    before = real_outputs(slave)  # fills the cache
    new_inputs = {"T_p": 2000.0, "T_g": 1500.0, "alpha": 0.25, "mu": 0.1}
    slave.fmu.setReal([slave.vr[n] for n in new_inputs], list(new_inputs.values()))
    after = real_outputs(slave)
    assert np.array_equal(after, fresh_outputs(make_slave, f"fresh{load_control}",
                                               serialized(slave)))
    # the inputs moved the outputs that depend on them directly (so the check has teeth)
    changed = {n for n, a, b in zip(REAL_OUTPUTS, before, after, strict=True) if a != b}
    assert {"P_in", "k_mesh", "F_mesh", "T_load"} <= changed


def test_outputs_after_set_state_equal_a_fresh_instances(make_slave) -> None:
    slave = make_slave("states")
    initialise(slave, {"alpha": 1.0})
    steps(slave, 0.0, 5)
    at_first = real_outputs(slave)
    state = slave.fmu.getFMUstate()
    first_bytes = bytes(slave.fmu.serializeFMUstate(state))
    steps(slave, 0.005, 3)
    later = real_outputs(slave)  # the cache now holds the later point's outputs
    assert not np.array_equal(later, at_first)
    slave.fmu.setFMUstate(state)
    slave.fmu.freeFMUstate(state)
    restored = real_outputs(slave)
    assert np.array_equal(restored, at_first)
    assert np.array_equal(restored, fresh_outputs(make_slave, "fresh_state", first_bytes))
    # a state taken right after an input was set, before any get: the values it holds for the
    # outputs are those of the old input, so a restore must recompute them
    slave.fmu.setReal([slave.vr["alpha"]], [0.5])
    state = slave.fmu.getFMUstate()
    set_bytes = bytes(slave.fmu.serializeFMUstate(state))
    steps(slave, 0.005, 1)
    real_outputs(slave)
    slave.fmu.setFMUstate(state)
    slave.fmu.freeFMUstate(state)
    restored = real_outputs(slave)
    assert np.array_equal(restored, fresh_outputs(make_slave, "fresh_set", set_bytes))
    assert restored[REAL_OUTPUTS.index("k_mesh")] != at_first[REAL_OUTPUTS.index("k_mesh")]


def _outputs_from_init_mode(slave) -> np.ndarray:
    """Leave initialization mode, take 5 steps of 1 ms: the outputs then."""
    slave.fmu.exitInitializationMode()
    steps(slave, 0.0, 5)
    return real_outputs(slave)


def test_restored_parameters_rebuild_the_work_area(make_slave) -> None:
    """fmi2SetFMUstate keeps the model's work area (prepared from the parameters) only when
    the restored parameters are the instance's. Restoring must undo a parameter set after the
    state was taken, one set after a restore to an older state (whose identity must not be
    mistaken for a later state's), and those of another instance. Oracle: fresh instances
    with each stiffness set once."""
    stiffness = (2.164e9, 1.5e9, 3.0e9)
    reference = []
    for j, k_av in enumerate(stiffness):
        fresh = make_slave(f"k{j}")
        fresh.fmu.setupExperiment(startTime=0.0)
        fresh.fmu.setReal([fresh.vr["k_av"], fresh.vr["alpha"]], [k_av, 1.0])
        fresh.fmu.enterInitializationMode()
        reference.append(_outputs_from_init_mode(fresh))
    assert not np.array_equal(reference[1], reference[2])  # the stiffness shows in 5 steps

    slave = make_slave("rollback")
    slave.fmu.setupExperiment(startTime=0.0)
    slave.fmu.setReal([slave.vr["k_av"], slave.vr["alpha"]], [stiffness[0], 1.0])
    slave.fmu.enterInitializationMode()
    real_outputs(slave)  # the initial state and the work area of stiffness[0]
    first = slave.fmu.getFMUstate()
    slave.fmu.setReal([slave.vr["k_av"]], [stiffness[1]])
    real_outputs(slave)  # the work area of stiffness[1]
    second = slave.fmu.getFMUstate()
    # a parameter set after the state was taken: restoring brings back the state's
    slave.fmu.setFMUstate(first)
    assert np.array_equal(_outputs_from_init_mode(slave), reference[0])
    # back to the first state, another stiffness, then forward to the second state
    slave.fmu.setFMUstate(first)
    slave.fmu.setReal([slave.vr["k_av"]], [stiffness[2]])
    real_outputs(slave)  # the work area of stiffness[2]
    slave.fmu.setFMUstate(second)
    assert np.array_equal(_outputs_from_init_mode(slave), reference[1])
    # and a plain rollback (the work area kept) replays bit for bit
    slave.fmu.setFMUstate(second)
    assert np.array_equal(_outputs_from_init_mode(slave), reference[1])
    # into another instance whose parameters changed as often (its identities are numbered
    # alike, but they are its own): the parameters are compared
    other = make_slave("other")
    other.fmu.setupExperiment(startTime=0.0)
    other.fmu.setReal([other.vr["k_av"], other.vr["alpha"]], [stiffness[2], 1.0])
    other.fmu.enterInitializationMode()
    real_outputs(other)  # the work area of stiffness[2]
    other.fmu.setFMUstate(first)
    assert np.array_equal(_outputs_from_init_mode(other), reference[0])
    slave.fmu.freeFMUstate(first)
    slave.fmu.freeFMUstate(second)
