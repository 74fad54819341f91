"""Package layout (the rest of the configuration is in pyproject.toml): every gearfmu* package,
and the top-level fmu_src/ folder installed as gearfmu.fmu_src (read by gearfmu.build)."""

from setuptools import find_packages, setup

setup(packages=[*find_packages(include=["gearfmu", "gearfmu.*"]), "gearfmu.fmu_src"],
      package_dir={"gearfmu.fmu_src": "fmu_src"})
