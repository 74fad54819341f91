"""The hybrid-system protocol the integrators need (the Python twin of fmu_model.h).

A hybrid system has n_states continuous states y, n_modes integer modes frozen between
events, and n_switches switching functions g(t, y, modes). Within a segment the modes are
frozen and rhs() is smooth; an integrator locates the earliest zero of any g that left its
expected sign, calls next_modes() there and continues. Nothing here knows of gears.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

#: Discrete modes: a tuple of integers (a NamedTuple of the model's own).
ModeTuple = tuple[int, ...]


class HybridSystem(Protocol):
    """What an event-locating integrator needs of a model."""

    n_states: int
    n_modes: int
    n_switches: int
    switch_names: tuple[str, ...]  # one per switching function (for counts and logs)

    def initial_modes(self, t: float, y: Sequence[float]) -> ModeTuple:
        """Modes consistent with a state."""
        ...

    def rhs(self, t: float, y: Sequence[float], modes: ModeTuple) -> list[float]:
        """dy/dt for frozen modes; smooth in (t, y)."""
        ...

    def switching_functions(self, t: float, y: Sequence[float], modes: ModeTuple) -> list[float]:
        """g[0..n_switches-1]."""
        ...

    def expected_signs(self, modes: ModeTuple) -> tuple[int, ...]:
        """Sign (+1/−1) each switching function has while `modes` are consistent."""
        ...

    def next_modes(self, t: float, y: Sequence[float], modes: ModeTuple, index: int,
                   direction: int) -> ModeTuple:
        """Modes after switching function `index` crossed zero in `direction` (±1)."""
        ...


class BoundedHybridSystem(HybridSystem, Protocol):
    """A hybrid system with a physical range (fmu_model.h's check_bounds): the integrators
    stop with SolverError when an accepted step leaves it."""

    def check_bounds(self, t: float, y: Sequence[float]) -> str | None:
        """None inside the range, else a message naming the variable, its value and the bound."""
        ...
