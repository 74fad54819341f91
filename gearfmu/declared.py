"""What an FMU's modelDescription.xml declares about a variable's values, as a host checks
them before it sets anything (`gearfmu simulate`, `gearfmu system run`): a value ctypes
would wrap (an Integer beyond 32 bits) or the FMU would refuse mid-run is refused first.
Host side, so not in gearfmu/fmi (whose files are inputs of the FMU build)."""

from __future__ import annotations

#: The range of an FMI 2.0 Integer (fmi2Integer is a C int): ctypes wraps anything beyond.
INT32 = (-(2**31), 2**31 - 1)


def declared_range(variable) -> tuple[float | None, float | None]:
    """(min, max) of an fmpy ModelVariable: its own, else its declared type's; None where
    nothing (or nothing numeric) is declared."""
    def bound(name: str) -> float | None:
        text = getattr(variable, name, None)
        declared = getattr(variable, "declaredType", None)
        if text is None and declared is not None:
            text = getattr(declared, name, None)
        try:
            return None if text is None else float(text)
        except ValueError:
            return None

    return bound("min"), bound("max")
