"""Test FMU (pythonfmu, built by tests/drivetrain/test_exporters.py): like FMUs of some
exporters (20-sim's in libcosim's crane demo), it resets its parameter p to its start value on
entering initialisation mode; a host must set p (again) in initialisation mode. y = p."""

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real

START = 1.0


class Resetter(Fmi2Slave):
    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.p = START
        self.register_variable(Real("p", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))
        self.register_variable(Real("y", causality=Fmi2Causality.output,
                                    getter=lambda: self.p))

    def enter_initialization_mode(self) -> None:
        self.p = START

    def do_step(self, current_time: float, step_size: float) -> bool:
        return True
