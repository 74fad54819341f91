"""The mode/switching description shared by both forms of the gear-pair model.

The right-hand sides are smooth except where the backlash dead zone is entered or left
(|x| = b), where friction reverses or sticks (v_s = 0) and where the contact hands over to the
next tooth pair (the contact point jumps back along the line of action). Integrators therefore
see the model as a *hybrid* system (protocol of gearfmu.solvers.hybrid_system): a smooth
right-hand side for frozen discrete modes, plus switching functions whose zeros are the mode
boundaries. The integrator locates each zero, updates the modes there and restarts: error
control then only ever sees smooth functions.

Friction at v_s = 0 is a Filippov sliding mode (docs/model.md): where the fields on both sides
of v_s = 0 point at it, λ takes the value λ_eq ∈ [−1, 1] that keeps v_s at zero, and the mode
is left when λ_eq reaches ±1.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from .excitations import sign

#: Indices of the switching functions, identical for every form of the model.
SWITCH_DRIVE_FLANK = 0  # x − b: drive-flank contact begins (up) or ends (down)
SWITCH_BACK_FLANK = 1  # x + b: back-flank contact ends (up) or begins (down)
# friction: the sliding velocity v_s (friction reverses or sticks), or in the sliding mode
# 1 − |λ_eq| (the friction needed to hold v_s = 0 reaches its bound μ|F|)
SWITCH_FRICTION = 2
SWITCH_TOOTH_NEXT = 3  # mesh phase reaches the end of the current tooth pair's sweep
SWITCH_TOOTH_PREVIOUS = 4  # mesh phase falls below its start (reverse rotation)
SWITCH_NAMES = ("drive_flank", "back_flank", "friction", "tooth_next", "tooth_previous")
N_SWITCHES = len(SWITCH_NAMES)

#: Friction mode of the Filippov sliding mode on v_s = 0 (λ = λ_eq ∈ [−1, 1]).
FRICTION_SLIDING = 0


class Modes(NamedTuple):
    """Discrete state frozen between events."""

    contact: int  # +1 drive flank, 0 separated (inside the backlash), −1 back flank
    friction: int  # λ = ±1 sliding in that direction, 0 sliding mode on v_s = 0 (λ = λ_eq)
    tooth: int  # index n of the tooth pair in contact: φ ∈ [2πn − π, 2πn + π)


def expected_signs(modes: Modes) -> tuple[int, int, int, int, int]:
    """Sign of each switching function while `modes` are consistent with the state."""
    return (
        1 if modes.contact > 0 else -1,
        1 if modes.contact >= 0 else -1,
        1 if modes.friction >= 0 else -1,  # sliding mode: 1 − |λ_eq| > 0
        -1,
        1,
    )


class GearHybridSystem:
    """The discrete part shared by both forms: 3 modes (contact, friction, tooth) and the 5
    switching functions above (the protocol of gearfmu.solvers.hybrid_system)."""

    n_modes = len(Modes._fields)
    n_switches = N_SWITCHES
    switch_names = SWITCH_NAMES

    @staticmethod
    def expected_signs(modes: Modes) -> tuple[int, int, int, int, int]:
        return expected_signs(modes)


class FrictionField(NamedTuple):
    """The sliding velocity and its rate split by the friction direction λ:
    dv_s/dt = a + λ b. `a` includes the surface stabilisation v_s/τ, so that in the sliding
    mode λ_eq = −a/b gives dv_s/dt = −v_s/τ (no drift off v_s = 0)."""

    v_s: float  # sliding velocity [m/s] (or a nondimensional proxy)
    a: float  # λ-free part of dv_s/dt, plus v_s/τ [m/s²]
    b: float  # coefficient of λ in dv_s/dt: −μF(l_p²/I_p + l_g²/I_g) [m/s²]


def attracts(field: FrictionField) -> bool:
    """Both sides' fields point at v_s = 0: b < 0 and |λ_eq| = |a/b| < 1 (Filippov)."""
    return field.b < 0.0 and abs(field.a) < -field.b


def sliding_lambda(field: FrictionField) -> float:
    """λ in the sliding mode: λ_eq = −a/b limited to [−1, 1] (Filippov's convex hull); where
    the surface does not attract (b ≥ 0, left at once) the direction the field pushes."""
    if field.b < 0.0:
        return min(1.0, max(-1.0, -field.a / field.b))
    return float(sign(field.a))


def friction_switching(field: FrictionField, friction: int) -> float:
    """Friction switching function: v_s while sliding, 1 − |λ_eq| in the sliding mode
    (negative at once if the surface no longer attracts)."""
    if friction != FRICTION_SLIDING:
        return field.v_s
    if field.b < 0.0:
        return 1.0 - abs(field.a / field.b)
    return -1.0


def friction_mode(field: FrictionField, sweep: int) -> int:
    """Friction mode of a state: the sign of v_s; on v_s = 0 exactly the sliding mode if it
    attracts, else the direction the field pushes (or the contact's sweep, if a = 0)."""
    if field.v_s != 0.0:
        return sign(field.v_s)
    if attracts(field):
        return FRICTION_SLIDING
    return sign(field.a) or sweep


def contact_mode(x: float, x_dot: float, b: float) -> int:
    """Contact of deflection x [m or 1] with half backlash b; on a boundary the velocity decides."""
    if x > b or (x == b and x_dot > 0.0):
        return 1
    if x < -b or (x == -b and x_dot < 0.0):
        return -1
    return 0


def dead_zone(x: float, b: float, contact: int) -> float:
    """Backlash function f(x) for a frozen contact mode, continued smoothly past the boundary:
    x − b on the drive flank, 0 when separated, x + b on the back flank."""
    if contact > 0:
        return x - b
    if contact < 0:
        return x + b
    return 0.0


def backlash(x, b: float):
    """Backlash dead zone f(x) (docs/model.md §4a), for floats or numpy arrays."""
    if isinstance(x, float | int):
        return dead_zone(x, b, contact_mode(x, 0.0, b))
    x = np.asarray(x, dtype=float)
    return np.where(x > b, x - b, np.where(x < -b, x + b, 0.0))


def next_contact(contact: int, index: int, direction: int) -> int:
    """Contact mode after a zero of a backlash switching function crossed in `direction`."""
    if index == SWITCH_DRIVE_FLANK:
        return 1 if direction > 0 else 0
    if index == SWITCH_BACK_FLANK:
        return 0 if direction > 0 else -1
    return contact


def next_modes(modes: Modes, index: int, direction: int,
               field_on_tooth: Callable[[int], FrictionField], sweep: int) -> Modes:
    """Modes after switching function `index` crossed zero in `direction` (±1).

    Friction: a zero of v_s enters the sliding mode if it attracts, else λ = direction; leaving
    the sliding mode (|λ_eq| reached 1) goes to λ = sgn λ_eq. At a tooth handover the contact
    point jumps, so the friction mode is re-read on the new tooth pair (`field_on_tooth(n)`).
    `sweep` (±1) is the direction the contact point moves, for the undecided case a = 0.
    """
    contact = next_contact(modes.contact, index, direction)
    friction, tooth = modes.friction, modes.tooth
    if index == SWITCH_FRICTION:
        field = field_on_tooth(tooth)
        if friction == FRICTION_SLIDING:
            friction = sign(field.a) or sweep  # sgn λ_eq = sgn a for b < 0
        else:
            friction = FRICTION_SLIDING if attracts(field) else direction
    elif index in (SWITCH_TOOTH_NEXT, SWITCH_TOOTH_PREVIOUS):
        tooth += 1 if index == SWITCH_TOOTH_NEXT else -1
        friction = friction_mode(field_on_tooth(tooth), sweep)
    return Modes(contact, friction, tooth)


def tooth_switching(phi: float, tooth: int) -> tuple[float, float]:
    """Switching functions of the tooth handover: zero at φ = 2πn ± π."""
    centre = phi - 2.0 * math.pi * tooth
    return centre - math.pi, centre + math.pi
