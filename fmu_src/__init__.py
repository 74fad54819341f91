"""The FMU sources (C framework and models, the pythonfmu slave and shim), installed as the
package data ``gearfmu.fmu_src`` so that ``gearfmu build`` works from an installed wheel; this
file only makes the folder importable for importlib.resources (see setup.py)."""
