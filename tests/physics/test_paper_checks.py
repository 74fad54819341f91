"""docs/paper.md: the checks the paper's results must pass, on the quick run of
`gearfmu.paper.reproduce` (shorter transient, full-length records) with the native engine
(GearPair.fmu). The report's own verdicts are asserted, and the main ones are recomputed here
from the saved records with plain numpy (not gearfmu.analysis). The scipy engine (Eq. 16,
DOP853) runs the same checks and is the cross-check of the native records.
"""

import json
import math

import numpy as np
import pytest

from gearfmu.paper import reproduce
from gearfmu.physics import GearParameters

P = GearParameters()
SAMPLES_PER_MESH = 64
OMEGA_BAR = {"case1": 0.3, "case2": 0.7}  # docs/model.md §1
ALPHAS = {"case1": (0.0, 0.2, 1.0), "case2": (0.0, 1.0)}


def _reproduce(tmp_path_factory, engine: str):
    out = tmp_path_factory.mktemp(f"paper_{engine}")
    report = reproduce(out, engine=engine, quick=True, progress=False).to_json()
    with np.load(out / "records.npz") as data:
        records = dict(data)
    return out, report, records


@pytest.fixture(scope="module")
def paper(tmp_path_factory):
    """The native engine: dist/GearPair.fmu when up to date, else built on the fly."""
    return _reproduce(tmp_path_factory, "native")


@pytest.fixture(scope="module")
def paper_scipy(tmp_path_factory):
    return _reproduce(tmp_path_factory, "scipy")


def _record(records, case, alpha):
    return records[f"{case}_alpha{alpha:g}_tau"], records[f"{case}_alpha{alpha:g}_x_bar"]


def _spectrum(x):
    """Single-sided amplitude of a record of whole periods (rectangular window)."""
    amp = 2.0 * np.abs(np.fft.rfft(x - x.mean())) / x.size
    return amp


def _bins(tau, omega_bar):
    """(mesh bin, rotation bin): record length × frequency."""
    record = tau.size * (tau[1] - tau[0])
    f_m = omega_bar / (2 * math.pi)
    return round(record * f_m), round(record * f_m / P.z_p)


def test_run_writes_every_figure_and_a_json_report(paper):
    out, report, _ = paper
    pngs = sorted(p.name for p in out.glob("*.png"))
    for number in range(5, 13):
        named = [n for n in pngs if n.startswith(f"fig{number:02d}_")]
        # Responses (8–12) in nondimensional units and, beside them, in Hz and µm.
        physical = [n for n in named if n.endswith("_physical.png")]
        assert (len(named), len(physical)) == ((1, 0) if number < 8 else (2, 1)), (number, pngs)
        for name in named:
            data = (out / name).read_bytes()
            assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    assert json.loads((out / "report.json").read_text(encoding="utf-8")) == report


def _check_names():
    names = ["stiffness_figures", "case1.sidebands_grow_with_alpha",
             "case1/alpha=1.shock_once_per_revolution"]
    for case, alphas in ALPHAS.items():
        names += [f"{case}.record", f"{case}.frequencies"]
        for alpha in alphas:
            tag = f"{case}/alpha={alpha:g}"
            names += [f"{tag}.mesh_harmonics", f"{tag}.periodic", f"{tag}.initial_condition",
                      f"{tag}.no_sidebands" if alpha == 0 else f"{tag}.sidebands"]
            if case == "case2":
                names += [f"{tag}.contact_loss_every_mesh", f"{tag}.back_flank_every_mesh"]
    return names


@pytest.mark.parametrize("engine", ["paper", "paper_scipy"])
def test_every_check_is_reported_and_passes(request, engine):
    _, report, _ = request.getfixturevalue(engine)
    checks = {c["name"]: c for c in report["checks"]}
    assert set(_check_names()) <= set(checks)
    for check in report["checks"]:
        assert set(check) == {"name", "description", "measured", "threshold", "passed"}
        assert check["description"]
        assert check["passed"], check
    assert report["all_passed"]


@pytest.mark.parametrize("case", ["case1", "case2"])
def test_records_span_whole_revolutions_of_at_least_526(paper, case):
    _, _, records = paper
    tau, _ = _record(records, case, 0.0)
    record = tau.size * (tau[1] - tau[0])
    revolution = 2 * math.pi * P.z_p / OMEGA_BAR[case]
    assert record >= 526.0
    assert record / revolution == pytest.approx(round(record / revolution), abs=1e-9)


@pytest.mark.parametrize("case", ["case1", "case2"])
def test_healthy_spectrum_has_mesh_harmonics_only(paper, case):
    _, _, records = paper
    tau, x = _record(records, case, 0.0)
    amp = _spectrum(x)
    mesh_bin, _ = _bins(tau, OMEGA_BAR[case])
    mesh = amp[mesh_bin]
    harmonic = np.arange(amp.size) % mesh_bin == 0
    assert amp[~harmonic].max() < 1e-6 * mesh  # nothing at f_r spacing, no sub-harmonic
    assert amp[2 * mesh_bin] > 1e-3 * mesh and amp[3 * mesh_bin] > 1e-3 * mesh


def test_case2_frequencies_match_the_expected_values(paper):
    _, _, records = paper
    tau, x = _record(records, "case2", 1.0)
    amp = _spectrum(x)
    record = tau.size * (tau[1] - tau[0])
    assert np.argmax(amp[1:]) + 1 == _bins(tau, 0.7)[0]  # the mesh line dominates
    assert (np.argmax(amp[1:]) + 1) / record == pytest.approx(0.1114, abs=5e-5)
    assert _bins(tau, 0.7)[1] / record == pytest.approx(0.0186, abs=5e-5)


def _sideband_rss(tau, x, omega_bar):
    amp = _spectrum(x)
    mesh_bin, rot_bin = _bins(tau, omega_bar)
    sides = [amp[mesh_bin + j * rot_bin] for j in (-2, -1, 1, 2)]
    return math.sqrt(sum(s * s for s in sides)) / amp[mesh_bin], min(sides[1:3]) / amp[mesh_bin]


def test_case1_sidebands_at_rotation_spacing_grow_with_alpha(paper):
    _, _, records = paper
    ratios = []
    for alpha in ALPHAS["case1"]:
        tau, x = _record(records, "case1", alpha)
        rss, first = _sideband_rss(tau, x, 0.3)
        ratios.append(rss)
        if alpha > 0:
            assert first > 1e-3
    assert ratios[0] < 1e-6 < ratios[1] < ratios[2]


def test_case2_broken_tooth_has_sidebands(paper):
    _, _, records = paper
    tau, x = _record(records, "case2", 1.0)
    assert _sideband_rss(tau, x, 0.7)[1] > 1e-3


def test_case1_broken_tooth_shock_once_per_revolution(paper):
    _, _, records = paper
    tau, x = _record(records, "case1", 1.0)
    per_rev = SAMPLES_PER_MESH * P.z_p
    revs = x.reshape(-1, per_rev)
    where = revs.argmax(axis=1)
    assert np.all(where == where[0])
    times = tau[::per_rev] + where * (tau[1] - tau[0])
    assert np.diff(times) == pytest.approx(2 * math.pi * P.z_p / 0.3, abs=1e-9)
    # A shock: the largest per-mesh peak stands out from the other meshes' peaks.
    mesh_peaks = np.sort(x.reshape(-1, P.z_p, SAMPLES_PER_MESH).max(axis=2), axis=1)
    assert np.all(mesh_peaks[:, -1] - x.mean() > 1.05 * (mesh_peaks[:, -2] - x.mean()))


@pytest.mark.parametrize("alpha", ALPHAS["case2"])
def test_case2_contact_loss_and_back_flank_in_every_mesh(paper, alpha):
    _, report, records = paper
    _, x = _record(records, "case2", alpha)
    cycles = x.reshape(-1, SAMPLES_PER_MESH)
    assert np.all((np.abs(cycles) <= 1.0).any(axis=1))
    assert np.all((cycles < -1.0).any(axis=1))
    run_ = report["runs"][f"case2/alpha={alpha:g}"]
    assert run_["contact_loss_fraction"] == pytest.approx(np.mean(np.abs(x) <= 1.0))
    assert run_["back_flank_fraction"] == pytest.approx(np.mean(x < -1.0))


@pytest.mark.parametrize(("case", "alpha"), [(c, a) for c, al in ALPHAS.items() for a in al])
def test_steady_state_is_periodic_and_forgets_the_initial_condition(paper, case, alpha):
    _, _, records = paper
    _, x = _record(records, case, alpha)
    period = SAMPLES_PER_MESH * (1 if alpha == 0 else P.z_p)
    assert np.abs(x[period:] - x[:-period]).max() < 1e-6
    others = [k for k in records if k.startswith(f"{case}_alpha{alpha:g}_ic")
              and k.endswith("_x_bar")]
    assert others
    for key in others:
        initial = records[key.replace("_x_bar", "_initial")]
        assert abs(initial[0] - x[0]) > 0.1 or abs(initial[1]) > 0.1  # a different start
        assert np.abs(records[key] - x).max() < 1e-6


def test_reported_lines_match_an_independent_fft(paper):
    _, report, records = paper
    for case, alphas in ALPHAS.items():
        for alpha in alphas:
            tau, x = _record(records, case, alpha)
            amp = _spectrum(x)
            mesh_bin, rot_bin = _bins(tau, OMEGA_BAR[case])
            run_ = report["runs"][f"{case}/alpha={alpha:g}"]
            for row in run_["mesh_harmonics"]:
                assert row["amplitude"] == pytest.approx(amp[row["k"] * mesh_bin], rel=1e-9,
                                                         abs=1e-15)
            for row in run_["sidebands"]:
                b = row["k"] * mesh_bin + row["j"] * rot_bin
                assert row["amplitude"] == pytest.approx(amp[b], rel=1e-9, abs=1e-15)


def test_paper_numbers_are_reported_next_to_ours(paper):
    _, report, _ = paper
    rows = {(r["case"], r["quantity"]): r for r in report["paper_numbers"]}
    assert rows[("case1", "f_mesh")]["paper"] == 0.048
    assert rows[("case1", "f_mesh")]["ours"] == pytest.approx(0.3 / (2 * math.pi))
    assert rows[("case2", "T_rot")]["ours"] == pytest.approx(2 * math.pi * 6 / 0.7)
    assert rows[("case2", "resolution")]["ours"] == pytest.approx(0.7 / (2 * math.pi * 60))


def test_native_records_agree_with_the_scipy_reference(paper, paper_scipy):
    """The native engine (GearPair.fmu at nominal-time phase) against Eq. 16 (scipy): the same
    x̄ within 1e-6 at μ = 0 (case 2: the torsional form is Eq. 16 there), and within 1e-3 with
    friction (case 1: λ follows the actual sliding velocity, docs/model.md §4b). A line's
    amplitude cannot move by more than twice the largest difference of the records."""
    _, native, native_records = paper
    _, scipy, scipy_records = paper_scipy
    for case, alphas in ALPHAS.items():
        bound = 1e-3 if case == "case1" else 1e-6
        for alpha in alphas:
            tau_n, x_n = _record(native_records, case, alpha)
            tau_s, x_s = _record(scipy_records, case, alpha)
            assert np.allclose(tau_n, tau_s, rtol=1e-12, atol=1e-9)
            difference = np.abs(x_n - x_s).max()
            assert difference < bound, (case, alpha, difference)
            amp_n, amp_s = _spectrum(x_n), _spectrum(x_s)
            assert np.abs(amp_n - amp_s).max() <= 2.0 * difference + 1e-12
    # The fault verdicts agree too: the sideband ratios grow with α on both engines.
    for report in (native, scipy):
        verdict = {c["name"]: c["passed"] for c in report["checks"]}
        assert verdict["case1.sidebands_grow_with_alpha"]
    assert native["engine"] == "native" and scipy["engine"] == "scipy"


def test_full_native_run_passes_every_check(tmp_path):
    """The README's main job: the full (not quick) run on the native FMU, ~5 s. The quick run
    above did not see that rtol 1e-10 let case 2's impacts grow a 2e-6 initial-condition
    difference once the gear had ten states (hence NATIVE_RTOL)."""
    report = reproduce(tmp_path, engine="native", quick=False, progress=False).to_json()
    failed = [c for c in report["checks"] if not c["passed"]]
    assert report["all_passed"] and not failed, failed
