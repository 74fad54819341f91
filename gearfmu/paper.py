"""Reproduction of the paper's results: the stiffness curves of figures 5–7, the steady-state
responses of figures 8–12, and every check of spec §5 on them.

`run(out_dir)` writes the figures (PNG), the analysed records (records.npz) and report.json,
and returns the report. The responses are the nondimensional reference (spec §4b, Eq. 16)
integrated by gearfmu.reference (DOP853, rtol 1e-10, every mode switch located); the spectra
come from gearfmu.analysis.

Choices (stated in the report as well)
- Window: rectangular. Every record spans whole pinion revolutions and the steady state is
  periodic with (a divisor of) one revolution, so every line falls on a bin: the rectangular
  window then leaks nothing and reads each amplitude exactly, while Hann would spread each
  line over three bins.
- A line is "present" when its amplitude exceeds PRESENT (1e-3) of the mesh line, "absent"
  when below ABSENT (1e-6) of it. 1e-6 is the numerical-noise bound: with rtol 1e-10 and
  atol 1e-12 the integration error of x̄ (of order 1) is ~1e-10 – 1e-9, i.e. at most ~1e-7
  of the smallest mesh line (0.017 in case 1); the bound leaves a margin of ten, and is four
  orders of magnitude below the weakest sideband of the faulty cases (~1e-2 of the mesh line
  at α = 0.2).
- Steady state and initial-condition independence: max |Δx̄| ≤ STEADY (1e-6, i.e. 1e-6 b).
- Figures 5–7: the broken tooth's pulse height is k_b = k_a ("the broken tooth has the same
  peak-to-peak value as normal teeth", paper §3.1); the pulse's constant term is the exact
  mean k_b/Z (spec §2 fix), the paper's printed 2k_b/Z drawn dashed for comparison.
"""

from __future__ import annotations

import json
import math
import multiprocessing
import os
import pathlib
import time
from dataclasses import asdict, dataclass

import numpy as np

from . import analysis as an
from .physics.excitations import fault_pulse_series, square_wave_series
from .physics.parameters import GearParameters
from .reference import PAPER_CASES, mesh_period, steady_state_nondimensional

#: Spec §5: the record spans at least this many nondimensional time units (Δf ≈ 0.0019).
MIN_RECORD = 526.0
#: Mesh periods discarded as transient in the full run (a multiple of z_p = 6, so that every
#: record starts at the same fault phase).
TRANSIENT_MESHES = 300
#: Quick run: whole revolutions spanning at least this nondimensional time. The slowest decay
#: of the transient is about e^{−ζ_1 τ} (e^{−22} ≈ 3e-10 after 1100), far below STEADY.
QUICK_TRANSIENT_TIME = 1100.0
SAMPLES_PER_MESH = 64
METHOD, RTOL, ATOL = "DOP853", 1e-10, 1e-12
WINDOW = "rectangular"
#: Relative to the mesh line: a line is present above PRESENT, absent (numerical noise) below.
PRESENT = 1e-3
ABSENT = 1e-6
#: Bound on max |Δx̄| for "periodic" and "independent of the initial condition".
STEADY = 1e-6
#: Initial conditions (x̄0, x̄'0) compared with the default static deflection.
INITIAL_CONDITIONS = ((0.0, 0.0), (1.2, 0.5), (3.0, -1.0))
QUICK_INITIAL_CONDITIONS = ((3.0, -1.0),)
HARMONICS = range(1, 9)  # mesh harmonics reported
SIDEBAND_HARMONICS = range(1, 5)  # k of the sidebands k f_m ± j f_r reported
SIDEBAND_ORDERS = range(1, 4)  # j reported (j = ±3 of k and of k+1 coincide when z_p = 6)
RATIO_ORDERS = 2  # sideband ratio: root-sum-square of j = ±1, ±2 over the line k f_m
#: Paper's quoted numbers (section 4), as printed (the digits tell the rounding).
PAPER_NUMBERS = {
    "case1": {"f_mesh": "0.048", "T_mesh": "20.9", "T_rot": "125", "f_rot": "0.008",
              "resolution": "0.0019"},
    "case2": {"f_mesh": "0.1115", "T_mesh": "9.0", "T_rot": "54", "f_rot": "0.019",
              "resolution": "0.0019"},
}
PAPER_NUMBER_NOTES = {
    ("case1", "T_rot"): "2π z_p/ω̄ = 125.66; the paper truncates ('shock period about 125')",
    ("case1", "resolution"): "our record is 5 whole revolutions (628.3), so Δf = 0.00159 is "
                             "finer than the paper's 0.0019; a record of 526 would hold 4.19 "
                             "revolutions and put the sidebands off the bins",
    ("case2", "f_mesh"): "0.7/2π = 0.11141: the paper's 0.1115 is off by one in the last digit "
                         "(spec §5 uses 0.1114)",
    ("case2", "resolution"): "10 whole revolutions (538.6)",
}
#: Spec §5's values (rounded to their printed digits).
SPEC_NUMBERS = {
    "case1": {"f_mesh": 0.0477, "f_rot": 0.0080, "T_rot": 125.7},
    "case2": {"f_mesh": 0.1114, "f_rot": 0.0186},
}
#: Figures 5–7 (paper §3.1).
STIFFNESS_FIGURE = {"T": 20.0 / 1024.0, "Z": 6, "k_av": 20.0, "k_a": 0.5, "n_max": 10}

FIGURE_NAMES = {
    5: "fig05_mesh_stiffness_normal.png",
    6: "fig06_mesh_stiffness_broken_tooth_pulse.png",
    7: "fig07_mesh_stiffness_broken_tooth_gear.png",
}
RESPONSE_FIGURES = {("case1", 0.0): 8, ("case1", 0.2): 9, ("case1", 1.0): 10,
                    ("case2", 0.0): 11, ("case2", 1.0): 12}


def _label(case: str, alpha: float) -> str:
    return f"{case}/alpha={alpha:g}"


def response_figure_name(case: str, alpha: float) -> str:
    return f"fig{RESPONSE_FIGURES[(case, alpha)]:02d}_{case}_alpha{alpha:g}.png"


def _revolutions_spanning(params: GearParameters, omega_bar: float, time_span: float) -> int:
    return math.ceil(time_span / (params.z_p * mesh_period(omega_bar)) - 1e-12)


def revolutions_for(params: GearParameters, omega_bar: float) -> int:
    """Fewest whole pinion revolutions spanning at least MIN_RECORD (5 for case 1, 10 for
    case 2)."""
    return _revolutions_spanning(params, omega_bar, MIN_RECORD)


def transient_meshes_for(params: GearParameters, omega_bar: float, quick: bool) -> int:
    """Mesh periods discarded before the record: TRANSIENT_MESHES, or in a quick run the whole
    revolutions spanning QUICK_TRANSIENT_TIME (54 meshes in case 1, 126 in case 2)."""
    if not quick:
        return TRANSIENT_MESHES
    return params.z_p * _revolutions_spanning(params, omega_bar, QUICK_TRANSIENT_TIME)


# ---- simulations -------------------------------------------------------------------------
@dataclass(frozen=True)
class Job:
    case: str
    omega_bar: float
    mu: float
    alpha: float
    revolutions: int
    transient_meshes: int
    initial: tuple[float, float] | None  # (x̄0, x̄'0); None: the model's static deflection


def _simulate(job: Job) -> tuple[Job, dict]:
    start = time.perf_counter()
    y0 = None if job.initial is None else [job.initial[0], job.initial[1], 0.0, 0.0]
    steady = steady_state_nondimensional(
        GearParameters(), job.omega_bar, job.alpha, job.mu, revolutions=job.revolutions,
        transient_meshes=job.transient_meshes, samples_per_mesh=SAMPLES_PER_MESH,
        method=METHOD, rtol=RTOL, atol=ATOL, y0=y0)
    return job, {"tau": steady.tau, "x_bar": steady.x_bar, "f_mesh": steady.f_mesh,
                 "f_rot": steady.f_rot, "events": dict(steady.trajectory.events),
                 "n_rhs": int(steady.trajectory.n_rhs),
                 "elapsed": time.perf_counter() - start}


def jobs(params: GearParameters, quick: bool) -> list[Job]:
    """The paper's runs, and the runs from other initial conditions. These discard the quick
    transient whatever `quick` (their record then starts earlier, at the same fault phase,
    and must equal the main record): a shorter transient only makes the comparison stricter,
    and halves the full run's cost."""
    initials = QUICK_INITIAL_CONDITIONS if quick else INITIAL_CONDITIONS
    out = []
    for case in PAPER_CASES:
        revs = revolutions_for(params, case.omega_bar)
        transient = transient_meshes_for(params, case.omega_bar, quick)
        short = transient_meshes_for(params, case.omega_bar, True)
        for alpha in case.alphas:
            out.append(Job(case.name, case.omega_bar, case.mu, alpha, revs, transient, None))
            out += [Job(case.name, case.omega_bar, case.mu, alpha, revs, short, initial)
                    for initial in initials]
    return out


def simulate(params: GearParameters, quick: bool, progress: bool,
             workers: int | None = None) -> dict[Job, dict]:
    """Run every job, on a process pool when more than one core is available."""
    from tqdm import tqdm

    # Longest first (cost ∝ integrated time), so that the pool's workers finish together.
    todo = sorted(jobs(params, quick), key=lambda j: -(j.transient_meshes + j.revolutions
                                                       * params.z_p) * mesh_period(j.omega_bar))
    workers = min(workers or os.cpu_count() or 1, len(todo))
    results: dict[Job, dict] = {}
    with tqdm(total=len(todo), desc="gearfmu paper", unit="run", disable=not progress) as bar:
        if workers <= 1:
            for job in todo:
                results[job] = _simulate(job)[1]
                bar.update()
        else:
            ctx = multiprocessing.get_context("spawn")
            with ctx.Pool(workers) as pool:
                for job, result in pool.imap_unordered(_simulate, todo):
                    results[job] = result
                    bar.update()
    return results


# ---- analysis of one response ------------------------------------------------------------
def _line_row(key, line: an.Line, mesh: float) -> dict:
    row = {"frequency": line.frequency, "amplitude": line.amplitude,
           "relative_to_mesh": line.amplitude / mesh}
    if isinstance(key, tuple):
        row.update(k=key[0], j=key[1])
    else:
        row["k"] = key
    return row


def analyse(record: dict, params: GearParameters, alpha: float,
            initial_records: dict | None = None) -> tuple[dict, an.Spectrum]:
    """Spectral lines, indicators, contact and periodicity of one steady-state record."""
    x, tau = record["x_bar"], record["tau"]
    dt = float(tau[1] - tau[0])
    f_m, f_r = record["f_mesh"], record["f_rot"]
    spec = an.amplitude_spectrum(x, dt, window=WINDOW)
    n_mesh_bins = spec.bin_of(f_m)
    rot_bins = spec.bin_of(f_r)
    harmonics = an.harmonic_lines(spec, f_m, HARMONICS, search_bins=0)
    mesh = harmonics[1].amplitude
    sidebands = an.sideband_lines(spec, f_m, f_r, SIDEBAND_HARMONICS, SIDEBAND_ORDERS,
                                  search_bins=0)
    ratios = {k: an.sideband_ratio(spec, f_m, f_r, k, RATIO_ORDERS, search_bins=0)
              for k in SIDEBAND_HARMONICS}
    index = np.arange(spec.amplitude.size)
    off_harmonic = (index % n_mesh_bins != 0)
    off_harmonic_max = float(spec.amplitude[off_harmonic].max())
    rotation_multiple = off_harmonic & (index % rot_bins == 0)
    z = params.z_p
    peaks = an.cycle_peaks(x - x.mean(), SAMPLES_PER_MESH, z, dt, float(tau[0]))
    loss = np.abs(x) <= 1.0
    back = x < -1.0
    period_samples = SAMPLES_PER_MESH * (1 if alpha == 0.0 else z)
    out = {
        "alpha": alpha,
        "f_mesh": f_m, "f_rot": f_r,
        "record_start": float(tau[0]), "record_length": spec.record_length,
        "resolution": spec.resolution, "samples": int(x.size), "sample_spacing": dt,
        "lines_on_bins": spec.on_bin(f_m) and spec.on_bin(f_r),
        "mesh_harmonics": [_line_row(k, v, mesh) for k, v in harmonics.items()],
        "sidebands": [_line_row(k, v, mesh) for k, v in sidebands.items()],
        "sideband_ratio": {str(k): v for k, v in ratios.items()},
        "largest_off_harmonic_relative": off_harmonic_max / mesh,
        "largest_rotation_line_relative": float(spec.amplitude[rotation_multiple].max()) / mesh,
        "line_fundamental": an.fundamental_of_lines(spec, PRESENT * mesh),
        "numerical_line_fundamental": an.fundamental_of_lines(spec, ABSENT * mesh),
        "noise_floor": an.noise_floor(spec, np.arange(1, index.size // rot_bins + 1) * f_r,
                                      guard_bins=0),
        "indicators": asdict(an.indicators(x)),
        "contact_loss_fraction": float(np.mean(loss)),
        "back_flank_fraction": float(np.mean(back)),
        "contact_loss_mesh_cycles": an.cycle_fraction(loss, SAMPLES_PER_MESH),
        "back_flank_mesh_cycles": an.cycle_fraction(back, SAMPLES_PER_MESH),
        "cycle_peaks": {
            "largest_mesh_in_revolution": [int(i) for i in peaks.largest],
            "peak_times": [float(t) for t in peaks.peak_times],
            "same_mesh_every_revolution": peaks.same_cycle,
            "recurrence": peaks.recurrence,
            "repeatability": peaks.repeatability,
            "prominence": peaks.prominence,
        },
        "periodicity": {
            "mesh": an.periodicity_error(x, SAMPLES_PER_MESH),
            "revolution": an.periodicity_error(x, SAMPLES_PER_MESH * z),
            "expected_period": "mesh" if alpha == 0.0 else "revolution",
            "error": an.periodicity_error(x, period_samples),
        },
        "events": record["events"], "rhs_evaluations": record["n_rhs"],
        "elapsed_s": record["elapsed"],
    }
    out["initial_conditions"] = [
        {"x_bar0": ic[0], "x_bar_dot0": ic[1],
         "max_difference": float(np.max(np.abs(other["x_bar"] - x)))}
        for ic, other in (initial_records or {}).items()]
    return out, spec


# ---- checks ------------------------------------------------------------------------------
def _check(name: str, description: str, measured, threshold, passed: bool) -> dict:
    return {"name": name, "description": description, "measured": measured,
            "threshold": threshold, "passed": bool(passed)}


def _line_present(run: dict, k: int, j: int | None = None) -> float:
    rows = run["mesh_harmonics"] if j is None else run["sidebands"]
    for row in rows:
        if row["k"] == k and (j is None or row["j"] == j):
            return row["relative_to_mesh"]
    raise KeyError((k, j))


def checks(runs: dict[tuple[str, float], dict], params: GearParameters) -> list[dict]:
    """Every check of spec §5 on the analysed runs."""
    out: list[dict] = []
    z = params.z_p
    for case in PAPER_CASES:
        c = case.name
        first = runs[(c, case.alphas[0])]
        f_m, f_r = first["f_mesh"], first["f_rot"]
        out.append(_check(
            f"{c}.record", "record spans whole revolutions of at least 526 time units, so "
            "that f_m and f_r fall on bins", {"record_length": first["record_length"],
                                              "lines_on_bins": first["lines_on_bins"]},
            f"record_length ≥ {MIN_RECORD}, lines on bins",
            all(r["record_length"] >= MIN_RECORD and r["lines_on_bins"]
                for (cc, _), r in runs.items() if cc == c)))
        healthy = runs[(c, 0.0)]
        faulty = runs[(c, max(case.alphas))]
        measured = {"f_mesh": healthy["line_fundamental"], "f_rot": faulty["line_fundamental"]}
        spec_values = SPEC_NUMBERS[c]
        ok = (abs(measured["f_mesh"] - f_m) <= 0.5 * healthy["resolution"]
              and abs(measured["f_rot"] - f_r) <= 0.5 * faulty["resolution"]
              and abs(f_m - spec_values["f_mesh"]) <= 5e-5
              and abs(f_r - spec_values["f_rot"]) <= 5e-5)
        out.append(_check(
            f"{c}.frequencies", "mesh frequency = spacing of the healthy spectrum's lines, "
            "rotation frequency = spacing of the broken-tooth spectrum's lines; equal to "
            "ω̄/2π and ω̄/(2π z_p) within Δf/2 and to spec §5's values within their rounding",
            {**measured, "omega_bar_over_2pi": f_m, "f_mesh_over_z_p": f_r},
            {"spec": spec_values, "tolerance_spec": 5e-5, "tolerance_measured": "Δf/2"}, ok))
        for alpha in case.alphas:
            run = runs[(c, alpha)]
            tag = _label(c, alpha)
            wanted = (1, 2, 3, 4, 5) if c == "case1" else (1, 2, 3)
            rel = {k: _line_present(run, k) for k in wanted}
            out.append(_check(
                f"{tag}.mesh_harmonics",
                "lines at the mesh frequency and its harmonics "
                + ("k = 1..5" if c == "case1" else "(super-harmonics k = 2, 3)"),
                {str(k): v for k, v in rel.items()}, f"each > {PRESENT} of the mesh line",
                all(v > PRESENT for v in rel.values())))
            out.append(_check(
                f"{tag}.periodic", "steady state repeats with the "
                + ("mesh period" if alpha == 0.0 else "pinion revolution")
                + ": max |x̄(τ+T) − x̄(τ)| over the record",
                run["periodicity"]["error"], f"≤ {STEADY}",
                run["periodicity"]["error"] <= STEADY))
            diffs = [ic["max_difference"] for ic in run["initial_conditions"]]
            out.append(_check(
                f"{tag}.initial_condition", "the steady record does not depend on the initial "
                "condition: max |Δx̄| against the static-deflection start, for (x̄0, x̄'0) in "
                + str([(ic["x_bar0"], ic["x_bar_dot0"]) for ic in run["initial_conditions"]]),
                max(diffs) if diffs else None, f"≤ {STEADY}",
                bool(diffs) and max(diffs) <= STEADY))
            if alpha == 0.0:
                out.append(_check(
                    f"{tag}.no_sidebands", "no line at f_r spacing (nor anywhere off the mesh "
                    "harmonics) above numerical noise: largest off-harmonic bin over the "
                    "mesh line", {"off_harmonic": run["largest_off_harmonic_relative"],
                                  "at_f_r_multiples": run["largest_rotation_line_relative"],
                                  "line_spacing": run["numerical_line_fundamental"]},
                    f"< {ABSENT}", run["largest_off_harmonic_relative"] < ABSENT))
            else:
                first_order = {f"{k},{j}": _line_present(run, k, j)
                               for k in (1, 2) for j in (-1, 1)}
                ok = (min(first_order.values()) > PRESENT
                      and abs(run["line_fundamental"] - f_r) <= 0.5 * run["resolution"])
                out.append(_check(
                    f"{tag}.sidebands", "sidebands at k f_m ± j f_r: first-order sidebands "
                    "around f_m and 2 f_m present, and the lines' spacing is f_r",
                    {"first_order_relative": first_order,
                     "line_spacing": run["line_fundamental"]},
                    f"each > {PRESENT} of the mesh line; spacing = f_r ± Δf/2", ok))
            if c == "case2":
                for key, what in (("contact_loss_mesh_cycles", "contact loss |x̄| ≤ 1"),
                                  ("back_flank_mesh_cycles", "back-flank contact x̄ < −1")):
                    out.append(_check(
                        f"{tag}.{key.removesuffix('_mesh_cycles')}_every_mesh",
                        f"{what} occurs in every mesh cycle (fraction of mesh cycles)",
                        run[key], "= 1", run[key] == 1.0))
        if c == "case1":
            series = [(a, runs[(c, a)]["sideband_ratio"]) for a in case.alphas]
            grows = all(all(series[i][1][str(k)] < series[i + 1][1][str(k)] for k in (1, 2))
                        for i in range(len(series) - 1))
            out.append(_check(
                f"{c}.sidebands_grow_with_alpha", "sideband-to-mesh ratio (root-sum-square of "
                "j = ±1, ±2 over the line k f_m) grows with α, for k = 1 and 2",
                {f"alpha={a:g}": {k: r[str(k)] for k in ("1", "2")} for a, r in series},
                "strictly increasing in α", grows))
            run = runs[(c, 1.0)]
            peaks = run["cycle_peaks"]
            period = z * mesh_period(case.omega_bar)
            ok = (peaks["same_mesh_every_revolution"]
                  and peaks["prominence"] > 1.0 + PRESENT
                  and abs(peaks["recurrence"] - period) <= run["sample_spacing"]
                  and abs(period - SPEC_NUMBERS[c]["T_rot"]) <= 0.05)
            out.append(_check(
                f"{_label(c, 1.0)}.shock_once_per_revolution",
                "the largest per-mesh peak of x̄ − mean falls in the same mesh of every "
                "revolution, exceeds the second-largest (prominence = their ratio) and recurs "
                "with the revolution period 2π z_p/ω̄",
                {"largest_mesh_in_revolution": peaks["largest_mesh_in_revolution"],
                 "recurrence": peaks["recurrence"], "revolution_period": period,
                 "prominence": peaks["prominence"]},
                {"recurrence_tolerance": run["sample_spacing"], "spec_period": 125.7,
                 "prominence": f"> {1.0 + PRESENT}"},
                ok))
    return out


# ---- figures -----------------------------------------------------------------------------
def stiffness_curves(n: int = 4096, revolutions: int = 2) -> dict[str, np.ndarray]:
    """Figures 5–7: k_m(t) (Eq. 10), the broken-tooth pulse k(t) (Eq. 11) with its exact and
    printed constants, k_mf = k_m − k (Eq. 12), and the ideal curves they approximate."""
    s = STIFFNESS_FIGURE
    z, k_av, k_a, n_max = s["Z"], s["k_av"], s["k_a"], s["n_max"]
    k_b = k_a  # paper §3.1: the broken tooth has the same peak-to-peak value as normal teeth
    t = np.arange(n) * (revolutions * z * s["T"] / n)
    phi = 2.0 * math.pi * t / s["T"]
    psi = phi / z
    k_m = k_av + square_wave_series(phi, k_a, n_max)
    pulse = fault_pulse_series(psi, k_b, z, n_max, "exact")
    pulse_paper = fault_pulse_series(psi, k_b, z, n_max, "paper")
    ideal_m = k_av + 0.5 * k_a * np.sign(np.sin(phi))
    ideal_pulse = k_b * (np.mod(psi, 2.0 * math.pi) < 2.0 * math.pi / z)
    return {"t": t, "k_m": k_m, "pulse": pulse, "pulse_paper": pulse_paper,
            "k_mf": k_m - pulse, "k_mf_paper": k_m - pulse_paper,
            "ideal_m": ideal_m, "ideal_pulse": ideal_pulse, "ideal_mf": ideal_m - ideal_pulse,
            "k_b": np.float64(k_b)}


def _plot_stiffness(out_dir: pathlib.Path, curves: dict) -> list[str]:
    import matplotlib.pyplot as plt

    s = STIFFNESS_FIGURE
    t_ms = curves["t"] * 1e3
    note = (f"T = 20/1024 s, Z = {s['Z']}, k_av = {s['k_av']:g}, k_a = {s['k_a']:g}, "
            f"n_max = {s['n_max']}; broken tooth k_b = k_a")
    panels = {
        5: ("Time-varying meshing stiffness of a normal gear (Eq. 10)",
            [("k_m(t)", curves["k_m"], "-"), ("ideal square wave", curves["ideal_m"], ":")]),
        6: ("Meshing stiffness lost to a broken tooth (Eq. 11)",
            [("k(t), exact constant k_b/Z", curves["pulse"], "-"),
             ("k(t), paper's printed constant 2k_b/Z", curves["pulse_paper"], "--"),
             ("ideal pulse", curves["ideal_pulse"], ":")]),
        7: ("Meshing stiffness of a gear with a broken tooth (Eq. 12)",
            [("k_mf(t) = k_m − k, exact constant", curves["k_mf"], "-"),
             ("k_mf(t), paper's printed constant", curves["k_mf_paper"], "--"),
             ("ideal (Fig. 3)", curves["ideal_mf"], ":")]),
    }
    names = []
    for number, (title, series) in panels.items():
        fig, ax = plt.subplots(figsize=(8, 4.4))
        for label, values, style in series:
            ax.plot(t_ms, values, style, lw=1.0 if style == "-" else 0.9, label=label)
        ax.set_xlabel("t [ms]")
        ax.set_ylabel("stiffness")
        ax.set_title(f"Fig. {number}. {title}\n{note}", fontsize=9)
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=3)
        ax.grid(alpha=0.3)
        fig.tight_layout()
        fig.savefig(out_dir / FIGURE_NAMES[number], dpi=120)
        plt.close(fig)
        names.append(FIGURE_NAMES[number])
    return names


def _plot_response(out_dir: pathlib.Path, case: str, alpha: float, record: dict,
                   spec: an.Spectrum, run: dict) -> str:
    import matplotlib.pyplot as plt

    number = RESPONSE_FIGURES[(case, alpha)]
    f_m, f_r = run["f_mesh"], run["f_rot"]
    f_max = min(8.0 * f_m if case == "case1" else 5.0 * f_m, spec.frequency[-1])
    shown = spec.frequency <= f_max
    fig, axes = plt.subplots(3, 1, figsize=(9, 9))
    x = record["x_bar"]
    axes[0].plot(record["tau"], x, lw=0.7)
    for bound in (1.0, -1.0):  # the backlash boundaries, where they are reached
        if x.min() <= bound:
            axes[0].axhline(bound, color="grey", lw=0.6, ls=":")
    if alpha > 0.0:
        times = np.asarray(run["cycle_peaks"]["peak_times"])
        index = np.searchsorted(record["tau"], times - 0.5 * run["sample_spacing"])
        axes[0].plot(times, x[index], "v", color="tab:red", ms=5,
                     label="largest mesh peak of each revolution")
        axes[0].legend(fontsize=7, loc="lower right")
    axes[0].set_xlabel("nondimensional time τ")
    axes[0].set_ylabel("x̄")
    axes[0].set_title(f"Fig. {number}. {case}, α = {alpha:g}: steady-state response "
                      f"(record {run['record_length']:.1f}, Δf = {run['resolution']:.5f})",
                      fontsize=10)
    for ax, log in ((axes[1], False), (axes[2], True)):
        freq, amp = spec.frequency[shown], spec.amplitude[shown]
        if log:
            ax.semilogy(freq, np.maximum(amp, 1e-16), lw=0.7)
            ax.set_ylim(1e-15, None)
        else:
            ax.vlines(freq, 0.0, amp, lw=1.0)
        k_max = int(f_max / f_m)
        for k in range(1, k_max + 1):
            ax.axvline(k * f_m, color="tab:red", lw=0.6, ls="--",
                       label="k f_m" if k == 1 else None)
        if alpha > 0.0:
            sides = [row for row in run["sidebands"] if row["frequency"] <= f_max]
            ax.plot([row["frequency"] for row in sides],
                    [max(row["amplitude"], 1e-16) for row in sides], "o", ms=3,
                    mfc="none", color="tab:green", label="k f_m ± j f_r")
        ax.set_xlabel("nondimensional frequency")
        ax.set_ylabel("amplitude of x̄" + (" (log)" if log else ""))
        ax.set_xlim(0.0, f_max)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper right")
    axes[1].set_title(f"amplitude spectrum ({WINDOW} window, mean removed; f_m = {f_m:.4f}, "
                      f"f_r = {f_r:.4f})", fontsize=9)
    fig.tight_layout()
    name = response_figure_name(case, alpha)
    fig.savefig(out_dir / name, dpi=110)
    plt.close(fig)
    return name


# ---- report ------------------------------------------------------------------------------
def _jsonable(value):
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


def paper_numbers(params: GearParameters, runs: dict) -> list[dict]:
    """The paper's quoted numbers next to ours; 'agrees' means within half a unit of the
    paper's last printed digit."""
    rows = []
    for case in PAPER_CASES:
        run = runs[(case.name, case.alphas[0])]
        ours = {"f_mesh": run["f_mesh"], "T_mesh": mesh_period(case.omega_bar),
                "T_rot": params.z_p * mesh_period(case.omega_bar), "f_rot": run["f_rot"],
                "resolution": run["resolution"]}
        for key, text in PAPER_NUMBERS[case.name].items():
            quoted = float(text)
            decimals = len(text.split(".")[1]) if "." in text else 0
            half_unit = 0.5 * 10.0 ** (-decimals)
            rows.append({"case": case.name, "quantity": key, "paper": quoted,
                         "ours": ours[key], "agrees_to_printed_digits":
                         abs(ours[key] - quoted) <= half_unit + 1e-12,
                         "note": PAPER_NUMBER_NOTES.get((case.name, key), "")})
    return rows


def run(out_dir: pathlib.Path, *, quick: bool = False, progress: bool = True,
        workers: int | None = None) -> dict:
    """Regenerate figures 5–12 and the checks of spec §5 into out_dir; return the report.

    quick=True discards a shorter transient and compares one initial condition instead of
    three (for tests); the records keep their full length.
    """
    import matplotlib

    matplotlib.use("Agg")
    start = time.perf_counter()
    out_dir = pathlib.Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    params = GearParameters()
    results = simulate(params, quick, progress, workers)

    figures: list[str] = []
    curves = stiffness_curves()
    figures += _plot_stiffness(out_dir, curves)
    per_rev = len(curves["t"]) // 2
    stiffness_measured = {
        "mean_k_m": float(curves["k_m"][:per_rev].mean()),
        "mean_pulse": float(curves["pulse"][:per_rev].mean()),
        "mean_pulse_paper_constant": float(curves["pulse_paper"][:per_rev].mean()),
        "peak_to_peak_k_m": float(np.ptp(curves["k_m"])),
        "k_b": float(curves["k_b"]),
    }

    runs: dict[tuple[str, float], dict] = {}
    arrays: dict[str, np.ndarray] = {}
    for case in PAPER_CASES:
        for alpha in case.alphas:
            main = next(r for j, r in results.items()
                        if j.case == case.name and j.alpha == alpha and j.initial is None)
            others = {j.initial: r for j, r in results.items()
                      if j.case == case.name and j.alpha == alpha and j.initial is not None}
            analysed, spec = analyse(main, params, alpha, others)
            analysed.update(case=case.name, omega_bar=case.omega_bar, mu=case.mu)
            runs[(case.name, alpha)] = analysed
            figures.append(_plot_response(out_dir, case.name, alpha, main, spec, analysed))
            key = f"{case.name}_alpha{alpha:g}"
            arrays[f"{key}_tau"] = main["tau"]
            arrays[f"{key}_x_bar"] = main["x_bar"]
            for i, (ic, other) in enumerate(others.items()):
                arrays[f"{key}_ic{i}_x_bar"] = other["x_bar"]
                arrays[f"{key}_ic{i}_initial"] = np.array(ic)
    np.savez_compressed(out_dir / "records.npz", **arrays)

    all_checks = checks(runs, params)
    s = STIFFNESS_FIGURE
    stiffness_ok = (all((out_dir / FIGURE_NAMES[n]).is_file() for n in (5, 6, 7))
                    and abs(stiffness_measured["mean_k_m"] - s["k_av"]) <= 1e-9 * s["k_av"]
                    and abs(stiffness_measured["mean_pulse"] - stiffness_measured["k_b"] / s["Z"])
                    <= 1e-9)
    all_checks.append(_check(
        "stiffness_figures", "figures 5–7 written (T = 20/1024 s, Z = 6, k_av = 20, k_a = 0.5, "
        "n_max = 10, k_b = k_a); over one revolution k_m averages k_av and the pulse its "
        "exact mean k_b/Z", stiffness_measured,
        {"mean_k_m": s["k_av"], "mean_pulse": stiffness_measured["k_b"] / s["Z"],
         "tolerance": 1e-9},
        stiffness_ok))

    report = {
        "settings": {
            "quick": quick, "method": METHOD, "rtol": RTOL, "atol": ATOL,
            "transient_meshes": {c.name: transient_meshes_for(params, c.omega_bar, quick)
                                 for c in PAPER_CASES},
            "transient_meshes_other_initial_conditions": {
                c.name: transient_meshes_for(params, c.omega_bar, True) for c in PAPER_CASES},
            "samples_per_mesh": SAMPLES_PER_MESH, "window": WINDOW,
            "present_threshold_relative_to_mesh": PRESENT,
            "absent_threshold_relative_to_mesh": ABSENT, "steady_threshold": STEADY,
            "sideband_ratio": f"root-sum-square of the sidebands j = ±1..±{RATIO_ORDERS} "
                              "divided by the line k f_m",
            "kurtosis": "Pearson (3 for a Gaussian), of the mean-removed signal",
            "contact_loss": "|x̄| ≤ 1 (inside the backlash); back flank: x̄ < −1",
            "stiffness_figures": "broken-tooth pulse height k_b = k_a (paper §3.1: the broken "
                                 "tooth has the same peak-to-peak value as normal teeth)",
            "parameters": asdict(params),
        },
        "paper_numbers": paper_numbers(params, runs),
        "runs": {_label(c, a): r for (c, a), r in runs.items()},
        "checks": all_checks,
        "all_passed": all(ch["passed"] for ch in all_checks),
        "figures": figures,
        "elapsed_s": time.perf_counter() - start,
    }
    report = _jsonable(report)
    (out_dir / "report.json").write_text(json.dumps(report, indent=1, ensure_ascii=False) + "\n",
                                         encoding="utf-8")
    return report
