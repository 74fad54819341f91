"""Test FMU (pythonfmu, built by tests/drivetrain/test_exporters.py): x' = u by explicit
Euler in each step, x(0) = x0. pythonfmu declares no output dependencies (x counts as
feed-through, FMI 2.0 §3.2.2) and no FMU state."""

from pythonfmu import Fmi2Causality, Fmi2Slave, Real


class Integrator(Fmi2Slave):
    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.u = 0.0
        self.x = 1.0
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("x", causality=Fmi2Causality.output))

    def do_step(self, current_time: float, step_size: float) -> bool:
        self.x += step_size * self.u
        return True
