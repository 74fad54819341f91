"""The fixed choices of the paper reproduction: records, thresholds, the paper's numbers.

Why these values
- Window: rectangular. Every record spans whole pinion revolutions and the steady state is
  periodic with (a divisor of) one revolution, so every line falls on a bin: the rectangular
  window then leaks nothing and reads each amplitude exactly, while Hann would spread each
  line over three bins.
- A line is "present" when its amplitude exceeds PRESENT (1e-3) of the mesh line, "absent"
  when below ABSENT (1e-6) of it. 1e-6 is the numerical-noise bound: with rtol 1e-10 the
  integration error of x̄ (of order 1) is ~1e-10 – 1e-9, i.e. at most ~1e-7 of the smallest
  mesh line (0.017 in case 1); the bound leaves a margin of ten, and is four orders of
  magnitude below the weakest sideband of the faulty cases (~1e-2 of the mesh line at α = 0.2).
- Steady state and initial-condition independence: max |Δx̄| ≤ STEADY (1e-6, i.e. 1e-6 b).
- Figures 5–7: the broken tooth's pulse height is k_b = k_a ("the broken tooth has the same
  peak-to-peak value as normal teeth", paper §3.1); the pulse's constant term is the exact
  mean k_b/Z (docs/model.md §2), the paper's printed 2k_b/Z drawn dashed for comparison.
"""

from __future__ import annotations

#: The record spans at least this many nondimensional time units (Δf ≈ 0.0019, the paper's
#: resolution, docs/model.md §8).
MIN_RECORD = 526.0
#: Mesh periods discarded as transient in the full run (a multiple of z_p = 6, so that every
#: record starts at the same fault phase).
TRANSIENT_MESHES = 300
#: Quick run: whole revolutions spanning at least this nondimensional time. The slowest decay
#: of the transient is about e^{−ζ_1 τ} (e^{−22} ≈ 3e-10 after 1100), far below STEADY.
QUICK_TRANSIENT_TIME = 1100.0
SAMPLES_PER_MESH = 64
#: Tolerances of both engines: scipy's DOP853 (rtol, atol on x̄ of order 1) and the native
#: FMU's own DOPRI5 (its `rtol` parameter; its absolute tolerances scale with the deflection).
METHOD, RTOL, ATOL = "DOP853", 1e-10, 1e-12
#: The native FMU's rtol: tighter than scipy's, since its error norm averages over all ten
#: states (the five energy integrals included), and case 2's impacts amplify what x gets.
NATIVE_RTOL = 1e-11
WINDOW = "rectangular"
#: Relative to the mesh line: a line is present above PRESENT, absent (numerical noise) below.
PRESENT = 1e-3
ABSENT = 1e-6
#: Bound on max |Δx̄| for "periodic" and "independent of the initial condition".
STEADY = 1e-6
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
                         "(docs/model.md §8 uses 0.1114)",
    ("case2", "resolution"): "10 whole revolutions (538.6)",
}
#: The expected values of docs/model.md §8 (rounded to their printed digits).
EXPECTED_NUMBERS = {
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


def label(case: str, alpha: float) -> str:
    """The key of one run in the report, e.g. 'case1/alpha=0.2'."""
    return f"{case}/alpha={alpha:g}"


def response_figure_name(case: str, alpha: float, physical: bool = False) -> str:
    """File name of a response figure; `physical`: the companion in Hz and µm."""
    suffix = "_physical" if physical else ""
    return f"fig{RESPONSE_FIGURES[(case, alpha)]:02d}_{case}_alpha{alpha:g}{suffix}.png"
