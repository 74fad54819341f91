"""Test FMU (pythonfmu, built by tests/drivetrain/test_exporters.py): takes an Integer, a
Boolean and a String input and puts out the Real y = n + 1000 [even] + 100 len(tag), computed
when read; also passes the Boolean through as an output."""

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Integer, Real, String


class Display(Fmi2Slave):
    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.n = 0
        self.even = False
        self.tag = ""
        self.register_variable(Integer("n", causality=Fmi2Causality.input))
        self.register_variable(Boolean("even", causality=Fmi2Causality.input))
        self.register_variable(String("tag", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output, getter=lambda: (
            self.n + 1000.0 * self.even + 100.0 * len(self.tag))))
        self.register_variable(Boolean("seen_even", causality=Fmi2Causality.output,
                                       getter=lambda: self.even))

    def do_step(self, current_time: float, step_size: float) -> bool:
        return True
