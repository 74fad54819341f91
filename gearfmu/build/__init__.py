"""Building the FMUs: the one place that generates, compiles and packs them.

- :mod:`.registry`: the FMUs (:data:`REGISTRY`), :func:`build`, :func:`ensure_built`;
- :mod:`.native`: C models on the framework, for every platform (linux64, win64);
- :mod:`.pythonfmu`: the pythonfmu slave GearPairPy.fmu;
- :mod:`.toolchain`: platforms, compilers, flags, FMI headers, the packaged C sources;
- :mod:`.archive`: deterministic zip archives.

The command is `gearfmu build [--only NAME] [--out DIR]` (``build_fmu.py`` in a checkout).
"""

from .native import GENERATED_DIR, GENERATED_HEADER, NativeFmu
from .registry import (
    DEFAULT_OUT,
    REGISTRY,
    build,
    ensure_built,
    gearpair_fmu,
    is_fresh,
    native_names,
)
from .toolchain import PLATFORMS, BuildError, Platform, fmi_include_dir, fmu_sources

__all__ = ["DEFAULT_OUT", "GENERATED_DIR", "GENERATED_HEADER", "PLATFORMS", "REGISTRY",
           "BuildError", "NativeFmu", "Platform", "build", "ensure_built", "fmi_include_dir",
           "fmu_sources", "gearpair_fmu", "is_fresh", "native_names"]
