"""The user-facing error of every command: a module of its own (no numpy, no fmpy) so that the
command line can catch it without importing the libraries that raise it."""


class SimulationError(Exception):
    """A user-facing failure of a run (bad input, bad FMU, FMU error): one readable line."""
