"""libcosim's ECCO algorithm on the SSP rigs (docs/cosimulation.md, "Engines compared").

    python benchmarks/benchmark_ecco.py               # tolerance sweep, soft and stiff rig
    python benchmarks/benchmark_ecco.py --stability   # loose tolerances and forced steps

Sweep: per abs_tolerance, ECCO's steps (count, range, median), wall time (building the
execution and a Python loop reading every input and output after each step included), the
error against the monolithic reference at ECCO's own points (max |y − y_ref| / ptp(y_ref) of x
and of the shaft torques' fluctuating parts), the components' energy audit (max |residual|) and
the energy ECCO's bonds let through (Σ|ΔE|); gearfmu's implicit master at 1e-4 s beside it.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from gearfmu.build import ensure_built  # noqa: E402
from gearfmu.drivetrain import cases, engines, reference, runner, ssp  # noqa: E402

SWEEP = {"case1_dyno_alpha1": (0.1, (1.0, 1e-1, 1e-2, 1e-3, 1e-4, 1e-5)),
         "stiff_rig": (0.02, (1e-1, 1e-2, 1e-3, 1e-4))}
NAMES = ("gear.x", "shaft_in.T", "shaft_out.T")


def _packed(tmp: Path, name: str) -> Path:
    """The case packed as an .ssp (its folder written next to a copy of dist/)."""
    if not (tmp / "dist").exists():
        shutil.copytree(ROOT / "dist", tmp / "dist", ignore=shutil.ignore_patterns("generated"))
    folder = tmp / "system_examples" / name
    cases.write_rig(folder, name, cases.CASES[name])
    return ssp.pack(folder, tmp / f"{name}.ssp")


def _reference(rig, t: np.ndarray) -> dict[str, np.ndarray]:
    ref = reference.simulate(rig, float(t[-1]), t)
    return {n: ref.signals[n.replace(".", "_", 1)] for n in NAMES}


def _errors(rig, t: np.ndarray, signals: dict[str, np.ndarray], stop: float) -> str:
    keep = t <= stop + 1e-12  # ECCO's last step may pass the stop time
    errors = engines.ripple_errors({n: signals[n][keep] for n in NAMES}, _reference(rig, t[keep]))
    return "  ".join(f"{e:.1e}" for e in errors.values())


def sweep(tmp: Path) -> None:
    print("error = max |y − y_ref| / ptp(y_ref) for x, T_in~, T_out~ at the engine's points")
    for name, (stop, tolerances) in SWEEP.items():
        rig = cases.CASES[name]
        packed = _packed(tmp, name)
        print(f"{name}, {stop} s")
        m = runner.run(packed, tmp / "master", step=1e-4, stop=stop, progress=False)
        print(f"  gearfmu implicit 1e-4 s: {len(m.time) - 1} steps, wall {m.wall_time:.2f} s, "
              f"error {_errors(rig, m.time, m.signals, stop)}")
        for tolerance in tolerances:
            run = engines.run_libcosim(packed, stop, ecco=engines.Ecco(abs_tolerance=tolerance))
            h = np.diff(run.time, prepend=run.start_time)
            balance = reference.energy_balance(
                {k.replace(".", "_", 1): v for k, v in run.signals.items()})
            audit = np.max(np.abs(balance.residual - balance.residual[0]))
            let_through = np.abs(run.bond_residuals()).sum()
            print(f"  ECCO {tolerance:g} J: {run.steps} steps of {h.min():.1e}–{h.max():.1e} s "
                  f"(median {np.median(h):.1e}), wall {run.wall_time:.2f} s, error "
                  f"{_errors(rig, run.time, run.signals, stop)}, audit {audit:.1e} J, "
                  f"Σ|ΔE| {let_through:.2g} J of {balance.supplied[-1]:.3g} J"
                  + (f"; {run.error}" if run.error else ""))


def stability(tmp: Path, stop: float = 0.2) -> None:
    """The stiff rig where ECCO is left loose or forced above lockstep's stability bound."""
    name = "stiff_rig"
    packed = _packed(tmp, name)
    print(f"{name}, {stop} s: shaft_in torque ripple (peak-to-peak) in the 2nd and 4th quarter")
    for settings in ({"abs_tolerance": 1.0}, {"abs_tolerance": 10.0},
                     {"abs_tolerance": 1.0, "min_step_size": 5e-6},
                     {"abs_tolerance": 1.0, "min_step_size": 1e-5}):
        run = engines.run_libcosim(packed, stop, ecco=engines.Ecco(**settings),
                                   record=("shaft_in.T",))
        h = np.diff(run.time, prepend=run.start_time)
        torque = run.signals["shaft_in.T"]
        n = len(torque) // 4
        print(f"  {settings}: {run.steps} steps, median {np.median(h):.2e} s, ripple "
              f"{np.ptp(torque[n:2 * n]):.3g} → {np.ptp(torque[3 * n:]):.3g} N m"
              + (f"; {run.error}" if run.error else ""))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--stability", action="store_true",
                        help="loose tolerances and forced steps on the stiff rig")
    args = parser.parse_args()
    ensure_built(["GearPair", "Motor", "Shaft", "Load"], ROOT / "dist")
    with tempfile.TemporaryDirectory() as tmp:
        (stability if args.stability else sweep)(Path(tmp))


if __name__ == "__main__":
    main()
