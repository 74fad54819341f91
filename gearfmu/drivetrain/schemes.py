"""The coupling schemes' names (docs/cosimulation.md, "Schemes") and the variable types a
connection carries: a module of its own so the command line can offer them without importing
the master, fmpy and numpy, and so the SSD reader can check connections against them."""

SCHEMES = ("implicit", "jacobi", "gauss-seidel")
DEFAULT_SCHEME = "implicit"
#: How the implicit scheme gives an FMU its inputs over a communication step
#: (docs/cosimulation.md, "Input interpolation"): held at the step's mean ("constant"), or
#: as lines through it (fmi2SetRealInputDerivatives) where every stepped FMU can interpolate
#: inputs ("linear"; otherwise the run falls back to "constant").
INTERPOLATIONS = ("constant", "linear")
DEFAULT_INTERPOLATION = "linear"

#: FMI 3.0 types the master moves, by their FMI 2.0 name (the kernel's Real is Float64, its
#: Integer Int32); other FMI 3.0 types (an Enumeration is an Int64 there) keep a name of their
#: own and are neither connected nor recorded.
FMI2_NAMES = {"Float64": "Real", "Int32": "Integer", "Enumeration": "Enumeration (Int64)"}
#: Connections the master passes between steps (the kernel moves Reals).
DISCRETE_TYPES = ("Integer", "Enumeration", "Boolean", "String")


def connectable(source: str, target: str) -> bool:
    """Whether a connection of these (FMI 2.0-named) types is carried: equal types, or an
    Integer and an Enumeration either way round (both are fmi2Integer values, FMI 2.0 §2.2.7;
    the target FMU checks an Enumeration's items as it checks any value it is given)."""
    return source == target or {source, target} == {"Integer", "Enumeration"}

