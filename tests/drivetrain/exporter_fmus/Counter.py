"""Test FMU (pythonfmu, built by tests/drivetrain/test_exporters.py): counts its steps;
Integer n, Boolean even (n is even) and String tag (one of "a", "bb", "ccc" by n mod 3) as
outputs."""

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Integer, String


class Counter(Fmi2Slave):
    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.n = 0
        self.even = True
        self.tag = "a"
        self.register_variable(Integer("n", causality=Fmi2Causality.output))
        self.register_variable(Boolean("even", causality=Fmi2Causality.output))
        self.register_variable(String("tag", causality=Fmi2Causality.output))

    def do_step(self, current_time: float, step_size: float) -> bool:
        self.n += 1
        self.even = self.n % 2 == 0
        self.tag = ("a", "bb", "ccc")[self.n % 3]
        return True
