"""Run-up analysis (issue 10, case 2): the vibration amplitude of the gear against its
instantaneous speed, and the peaks of that curve.

The amplitude is the RMS of x about its mean over windows of whole mesh periods (the mesh
phase z_p θ_p advancing by 2π per period, so a window holds whole periods whatever the speed):
for a periodic response that is exact however the samples fall (unlike the peak-to-peak,
which samples at 14 points per mesh period at ω̄ = 1.2 would clip), and for an impacting,
non-periodic response it is a stable statistic. Each window is given the speed ω̄ = z_p ω_p/ω_e
of its mean pinion speed.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..physics.parameters import GearParameters


@dataclass(frozen=True)
class AmplitudeCurve:
    omega_bar: np.ndarray  # the window's mean speed, z_p ω_p/ω_e [1]
    rms: np.ndarray  # RMS of x about the window's mean [m]


def amplitude_against_speed(theta_p: np.ndarray, omega_p: np.ndarray, x: np.ndarray,
                            periods: int, gear: GearParameters | None = None
                            ) -> AmplitudeCurve:
    """Windows of `periods` whole mesh periods (from the pinion angle theta_p [rad]), sliding
    by one mesh period: their mean ω̄ and the RMS of x [m] about each window's mean."""
    gear = gear or GearParameters()
    meshes = np.floor(gear.z_p * (theta_p - theta_p[0]) / (2.0 * np.pi))
    edges = np.flatnonzero(np.diff(meshes)) + 1  # the first sample of each mesh period
    omega_bar, rms = [], []
    for a, b in zip(edges[:-periods], edges[periods:], strict=True):
        omega_bar.append(gear.omega_bar(float(np.mean(omega_p[a:b]))))
        rms.append(float(np.std(x[a:b])))
    return AmplitudeCurve(np.array(omega_bar), np.array(rms))


def peaks(curve: AmplitudeCurve, half_width: float, prominence: float) -> list[int]:
    """Indices of the windows whose RMS is the largest within ± half_width of their ω̄ and
    at least `prominence` times the smallest there (a resonance, not a ripple or a slope)."""
    found = []
    for k, (w, a) in enumerate(zip(curve.omega_bar, curve.rms, strict=True)):
        near = curve.rms[np.abs(curve.omega_bar - w) <= half_width]
        if a >= np.max(near) and a >= prominence * np.min(near):
            found.append(k)
    return found


def curve_of_csv(path: Path | str, periods: int | None = None) -> AmplitudeCurve:
    """The amplitude curve of a `gearfmu system run` result file, Parquet or CSV
    (gear.theta_p, gear.omega_p, gear.x), windows of one revolution by default."""
    from .observers import read_results

    gear = GearParameters()
    data = read_results(path)
    return amplitude_against_speed(data["gear.theta_p"].to_numpy(),
                                   data["gear.omega_p"].to_numpy(), data["gear.x"].to_numpy(),
                                   periods or gear.z_p, gear)


def plot_curve(curve: AmplitudeCurve, path: Path | str) -> Path:
    """RMS of x [µm] against ω̄, the peaks marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4))
    ax.semilogy(curve.omega_bar, curve.rms * 1e6, lw=0.8)
    found = peaks(curve, 0.03, 1.5)
    ax.plot(curve.omega_bar[found], curve.rms[found] * 1e6, "v", ms=5)
    ax.set_xlabel("ω̄ = z_p ω_p / ω_e")
    ax.set_ylabel("RMS of x over one revolution [µm]")
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return Path(path)


if __name__ == "__main__":  # python -m gearfmu.drivetrain.runup RUN.parquet OUT.png
    import sys

    if len(sys.argv) != 3:
        sys.exit("usage: python -m gearfmu.drivetrain.runup RUN.parquet OUT.png")
    print(f"wrote {plot_curve(curve_of_csv(sys.argv[1]), sys.argv[2])}")
