"""The coupling schemes' names (docs/cosimulation.md, "Schemes"): a module of its own so the
command line can offer them without importing the master, fmpy and numpy."""

SCHEMES = ("implicit", "jacobi", "gauss-seidel")
DEFAULT_SCHEME = "implicit"
