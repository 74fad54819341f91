"""The mode/switching description shared by both forms of the gear-pair model.

The right-hand sides are smooth except where the backlash dead zone is entered or left
(|x| = b), where friction reverses (v_s = 0) and where the contact hands over to the next tooth
pair (the contact point jumps back along the line of action). Integrators therefore see the
model as a *hybrid* system: a smooth right-hand side for frozen discrete modes, plus switching
functions whose zeros are the mode boundaries. The integrator locates each zero, updates the
modes there and restarts: error control then only ever sees smooth functions.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple, Protocol

import numpy as np

#: Indices of the switching functions, identical for every form of the model.
SWITCH_DRIVE_FLANK = 0  # x − b: drive-flank contact begins (up) or ends (down)
SWITCH_BACK_FLANK = 1  # x + b: back-flank contact ends (up) or begins (down)
SWITCH_FRICTION = 2  # sliding velocity (or its nominal proxy): friction reverses
SWITCH_TOOTH_NEXT = 3  # mesh phase reaches the end of the current tooth pair's sweep
SWITCH_TOOTH_PREVIOUS = 4  # mesh phase falls below its start (reverse rotation)
SWITCH_NAMES = ("drive_flank", "back_flank", "friction", "tooth_next", "tooth_previous")
N_SWITCHES = len(SWITCH_NAMES)


class Modes(NamedTuple):
    """Discrete state frozen between events."""

    contact: int  # +1 drive flank, 0 separated (inside the backlash), −1 back flank
    friction: int  # λ = ±1, direction of the sliding friction (0 only if no sliding at all)
    tooth: int  # index n of the tooth pair in contact: φ ∈ [2πn − π, 2πn + π)


class HybridSystem(Protocol):
    """What an event-locating integrator needs of a model."""

    n_states: int

    def initial_modes(self, t: float, y) -> Modes: ...

    def rhs(self, t: float, y, modes: Modes) -> list[float]: ...

    def switching_functions(self, t: float, y, modes: Modes) -> list[float]: ...

    def next_modes(self, t: float, y, modes: Modes, index: int, direction: int) -> Modes: ...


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
               sliding_on_tooth: Callable[[int], float]) -> Modes:
    """Modes after switching function `index` crossed zero in `direction` (±1).

    At a tooth handover the contact point jumps, so the friction direction is re-read from the
    sliding velocity on the new tooth pair (`sliding_on_tooth(n)`); if that is exactly zero the
    old direction is kept.
    """
    contact = next_contact(modes.contact, index, direction)
    friction, tooth = modes.friction, modes.tooth
    if index == SWITCH_FRICTION:
        friction = direction
    elif index in (SWITCH_TOOTH_NEXT, SWITCH_TOOTH_PREVIOUS):
        tooth += 1 if index == SWITCH_TOOTH_NEXT else -1
        v = sliding_on_tooth(tooth)
        friction = 1 if v > 0.0 else (-1 if v < 0.0 else friction)
    return Modes(contact, friction, tooth)


def expected_signs(modes: Modes) -> tuple[int, int, int, int, int]:
    """Sign of each switching function while `modes` are consistent with the state."""
    return (
        1 if modes.contact > 0 else -1,
        1 if modes.contact >= 0 else -1,
        1 if modes.friction >= 0 else -1,
        -1,
        1,
    )


def tooth_switching(phi: float, tooth: int) -> tuple[float, float]:
    """Switching functions of the tooth handover: zero at φ = 2πn ± π."""
    centre = phi - 2.0 * math.pi * tooth
    return centre - math.pi, centre + math.pi
