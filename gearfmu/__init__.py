"""gearfmu: a nonlinear gear-pair vibration model as FMI 2.0 Co-Simulation FMUs."""

__version__ = "0.1.0"
