"""Shared helpers of the system tests: the built FMUs, case folders written into a temporary
dist-relative layout, and spectral lines over whole revolutions."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

from gearfmu.build import ensure_built
from gearfmu.drivetrain import cases

ROOT = Path(__file__).resolve().parents[2]
DIST = ROOT / "dist"
FMUS = ("GearPair", "Motor", "Shaft", "Load")


def built_fmus() -> dict[str, Path]:
    return dict(zip(FMUS, ensure_built(FMUS, DIST), strict=True))


def case_folder(tmp: Path, name: str, rig: cases.Drivetrain, **kwargs) -> Path:
    """A case folder under tmp/system_examples/ whose ../../dist holds the built FMUs."""
    built_fmus()
    dist = tmp / "dist"
    if not dist.exists():
        dist.mkdir(parents=True)
        for fmu in FMUS:
            shutil.copy(DIST / f"{fmu}.fmu", dist)
    folder = tmp / "system_examples" / name
    cases.write_rig(folder, name, rig, **kwargs)
    return folder


def line(t: np.ndarray, y: np.ndarray, f: float) -> float:
    """Amplitude of the line at f [Hz] (projection; exact for a window of whole periods)."""
    return float(2.0 * np.abs(np.mean((y - y.mean()) * np.exp(-2j * np.pi * f * t))))


def whole_revolutions(t: np.ndarray, omega: float, t_from: float) -> slice:
    """Samples from t_from spanning the largest whole number of revolutions at omega."""
    period = 2 * np.pi / omega
    n = int((t[-1] - t_from) / period)
    start = int(np.searchsorted(t, t_from))
    stop = int(np.searchsorted(t, t_from + n * period))
    return slice(start, stop)
