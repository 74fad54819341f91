"""Test FMU (pythonfmu, built by tests/drivetrain/test_exporters.py): a proportional
controller y = -k (x - r), computed when y is read (a true feed-through output). The gain k is
read from resources/gain.txt at instantiation: the FMU runs only if its host passes the right
fmuResourceLocation."""

from pathlib import Path

from pythonfmu import Fmi2Causality, Fmi2Slave, Real


class Controller(Fmi2Slave):
    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.k = float((Path(self.resources) / "gain.txt").read_text())
        self.r = 0.25
        self.x = 0.0
        self.register_variable(Real("x", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output,
                                    getter=lambda: -self.k * (self.x - self.r)))

    def do_step(self, current_time: float, step_size: float) -> bool:
        return True
