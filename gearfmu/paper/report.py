"""`reproduce`: run the paper's cases on one engine, analyse, check, draw, write the report."""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import asdict, dataclass, is_dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..physics.parameters import GearParameters
from ..reference import PAPER_CASES, mesh_period
from .analyse import RunAnalysis, analyse
from .checks import Check, checks
from .engines import NATIVE_START_TORQUES, SCIPY_STARTS, Record, run_jobs, transient_meshes_for
from .figures import Units, plot_response, plot_stiffness, stiffness_curves
from .settings import (
    ABSENT,
    ATOL,
    FIGURE_NAMES,
    METHOD,
    PAPER_NUMBER_NOTES,
    PAPER_NUMBERS,
    PRESENT,
    RATIO_ORDERS,
    RTOL,
    SAMPLES_PER_MESH,
    STEADY,
    STIFFNESS_FIGURE,
    WINDOW,
    label,
)


@dataclass(frozen=True)
class PaperNumber:
    """One of the paper's quoted numbers next to ours."""

    case: str
    quantity: str
    paper: float
    ours: float
    agrees_to_printed_digits: bool  # within half a unit of the paper's last printed digit
    note: str


@dataclass(frozen=True)
class PaperReport:
    """What `reproduce` found; `to_json()` is what report.json holds."""

    engine: str
    settings: dict[str, Any]
    paper_numbers: list[PaperNumber]
    runs: dict[str, RunAnalysis]  # keyed by label(case, alpha)
    checks: list[Check]
    figures: list[str]
    elapsed_s: float

    @property
    def all_passed(self) -> bool:
        return all(check.passed for check in self.checks)

    def to_json(self) -> dict:
        return _jsonable({**asdict(self), "all_passed": self.all_passed})


def _jsonable(value):
    if is_dataclass(value) and not isinstance(value, type):
        return _jsonable(asdict(value))
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.bool_ | bool):
        return bool(value)
    if isinstance(value, np.integer | int):
        return int(value)
    if isinstance(value, np.floating | float):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    return value


def paper_numbers(params: GearParameters, runs: dict[tuple[str, float], RunAnalysis]
                  ) -> list[PaperNumber]:
    rows = []
    for case in PAPER_CASES:
        run = runs[(case.name, case.alphas[0])]
        ours = {"f_mesh": run.f_mesh, "T_mesh": mesh_period(case.omega_bar),
                "T_rot": params.z_p * mesh_period(case.omega_bar), "f_rot": run.f_rot,
                "resolution": run.resolution}
        for key, text in PAPER_NUMBERS[case.name].items():
            decimals = len(text.split(".")[1]) if "." in text else 0
            half_unit = 0.5 * 10.0 ** (-decimals)
            rows.append(PaperNumber(case.name, key, float(text), ours[key],
                                    abs(ours[key] - float(text)) <= half_unit + 1e-12,
                                    PAPER_NUMBER_NOTES.get((case.name, key), "")))
    return rows


def _stiffness_check(out_dir: Path, curves: dict) -> Check:
    s = STIFFNESS_FIGURE
    per_rev = len(curves["t"]) // 2
    measured = {
        "mean_k_m": float(curves["k_m"][:per_rev].mean()),
        "mean_pulse": float(curves["pulse"][:per_rev].mean()),
        "mean_pulse_paper_constant": float(curves["pulse_paper"][:per_rev].mean()),
        "peak_to_peak_k_m": float(np.ptp(curves["k_m"])),
        "k_b": float(curves["k_b"]),
    }
    ok = (all((out_dir / FIGURE_NAMES[n]).is_file() for n in (5, 6, 7))
          and abs(measured["mean_k_m"] - s["k_av"]) <= 1e-9 * s["k_av"]
          and abs(measured["mean_pulse"] - measured["k_b"] / s["Z"]) <= 1e-9)
    return Check(
        "stiffness_figures", "figures 5–7 written (T = 20/1024 s, Z = 6, k_av = 20, k_a = 0.5, "
        "n_max = 10, k_b = k_a); over one revolution k_m averages k_av and the pulse its exact "
        "mean k_b/Z", measured,
        {"mean_k_m": s["k_av"], "mean_pulse": measured["k_b"] / s["Z"], "tolerance": 1e-9}, ok)


def _settings(engine: str, quick: bool, params: GearParameters) -> dict[str, Any]:
    if engine == "native":
        integrator = ("GearPair.fmu (torsional form, its own DOPRI5 with located mode switches),"
                      f" rtol {RTOL}, phase_source = 1 (nominal time), load_control = 0 "
                      "(torque inputs) where the FMU has it; μ > 0: speed-holding torques")
        starts = [f"static deflection under T_p = {f:g} × nominal" for f in NATIVE_START_TORQUES]
    else:
        integrator = f"scipy {METHOD} on Eq. 16, rtol {RTOL}, atol {ATOL}"
        starts = [f"(x̄0, x̄'0) = {s}" for s in SCIPY_STARTS]
    return {
        "engine": engine, "integrator": integrator, "quick": quick,
        "other_starts": starts[-1:] if quick else starts,
        "transient_meshes": {c.name: transient_meshes_for(params, c.omega_bar, quick)
                             for c in PAPER_CASES},
        "transient_meshes_other_initial_conditions": {
            c.name: transient_meshes_for(params, c.omega_bar, quick or engine == "scipy")
            for c in PAPER_CASES},
        "samples_per_mesh": SAMPLES_PER_MESH, "window": WINDOW,
        "present_threshold_relative_to_mesh": PRESENT,
        "absent_threshold_relative_to_mesh": ABSENT, "steady_threshold": STEADY,
        "sideband_ratio": f"root-sum-square of the sidebands j = ±1..±{RATIO_ORDERS} divided "
                          "by the line k f_m",
        "kurtosis": "Pearson (3 for a Gaussian), of the mean-removed signal",
        "contact_loss": "|x̄| ≤ 1 (inside the backlash); back flank: x̄ < −1",
        "stiffness_figures": "broken-tooth pulse height k_b = k_a (paper §3.1: the broken tooth "
                             "has the same peak-to-peak value as normal teeth)",
        "parameters": asdict(params),
    }


def reproduce(out_dir: str | os.PathLike, *, engine: str = "native", quick: bool = False,
              progress: bool = True, workers: int | None = None,
              fmu: str | os.PathLike | None = None) -> PaperReport:
    """Regenerate figures 5–12 (nondimensional and physical units) and every check of
    docs/paper.md into out_dir: the PNGs, records.npz and report.json; return the report.

    engine "native" runs GearPair.fmu (`fmu`, else dist/GearPair.fmu when fresh, else built),
    "scipy" the Eq. 16 reference. quick=True discards a shorter transient and compares one
    other start instead of three (for tests); the records keep their full length.
    """
    start = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    params = GearParameters()
    results = run_jobs(engine, params, quick, progress, workers, fmu)

    curves = stiffness_curves()
    figures = plot_stiffness(out, curves)
    runs: dict[tuple[str, float], RunAnalysis] = {}
    arrays: dict[str, np.ndarray] = {}
    for case in PAPER_CASES:
        for alpha in case.alphas:
            mine = {j: r for j, r in results.items() if j.case == case.name and j.alpha == alpha}
            main = next(r for j, r in mine.items() if j.start is None)
            others: list[Record] = [r for j, r in sorted(
                ((j, r) for j, r in mine.items() if j.start is not None),
                key=lambda item: item[0].start)]
            run, spec = analyse(case.name, case.omega_bar, case.mu, alpha, main, params, others)
            runs[(case.name, alpha)] = run
            for units in (Units.nondimensional(), Units.si(params)):
                figures.append(plot_response(out, main, spec, run, units, engine))
            key = f"{case.name}_alpha{alpha:g}"
            arrays[f"{key}_tau"] = main.tau
            arrays[f"{key}_x_bar"] = main.x_bar
            for i, other in enumerate(others):
                arrays[f"{key}_ic{i}_x_bar"] = other.x_bar
                arrays[f"{key}_ic{i}_initial"] = np.array(other.initial)
    np.savez_compressed(out / "records.npz", **arrays)

    all_checks = [*checks(runs, params), _stiffness_check(out, curves)]
    report = PaperReport(engine, _settings(engine, quick, params), paper_numbers(params, runs),
                         {label(c, a): r for (c, a), r in runs.items()}, all_checks, figures,
                         time.perf_counter() - start)
    (out / "report.json").write_text(
        json.dumps(report.to_json(), indent=1, ensure_ascii=False) + "\n", encoding="utf-8")
    return report
