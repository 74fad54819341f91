"""The coupling schemes' names (docs/cosimulation.md, "Schemes"): a module of its own so the
command line can offer them without importing the master, fmpy and numpy."""

SCHEMES = ("implicit", "jacobi", "gauss-seidel")
DEFAULT_SCHEME = "implicit"
#: How the implicit scheme gives an FMU its inputs over a communication step
#: (docs/cosimulation.md, "Input interpolation"): held at the step's mean ("constant"), or
#: as lines through it (fmi2SetRealInputDerivatives) where every stepped FMU can interpolate
#: inputs ("linear"; otherwise the run falls back to "constant").
INTERPOLATIONS = ("constant", "linear")
DEFAULT_INTERPOLATION = "linear"
