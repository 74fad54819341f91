"""FMI side of gearfmu: variable tables, their renderings, and the FMU build."""

from .variables import Capabilities, DefaultExperiment, ModelTable, Variable

__all__ = ["Capabilities", "DefaultExperiment", "ModelTable", "Variable"]
