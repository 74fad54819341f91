"""`gearfmu simulate` end to end: files written, values applied, errors reported in one line.

Oracles: the FMU's own modelDescription (names, units), the stiffness law of docs/model.md §2 at the
nominal-time phase, and the angular-momentum balance of the torsional form (docs/model.md §4a): with
μ = 0 the mesh force cancels from I_p ω̇_p + (r_p/r_g) I_g ω̇_g = T_p − (r_p/r_g) T_g, so a
torque step must change that momentum by exactly ∫ΔT dt, and the mean speed by
ΔT/(I_p + (r_p/r_g)² I_g) per second.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description

from gearfmu.cli import main
from gearfmu.physics.excitations import MeshStiffness
from gearfmu.physics.parameters import GearParameters

P = GearParameters()


def read_csv(path: Path) -> dict[str, np.ndarray]:
    data = np.genfromtxt(path, delimiter=",", names=True)
    return {name: data[name] for name in data.dtype.names}


def snapshot(directory: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(directory.iterdir())}


@pytest.fixture(scope="module")
def short_run(native_fmu: Path, tmp_path_factory) -> Path:
    """A good run (0.2 s, step 1e-4 s) whose outputs the error tests must leave untouched."""
    out = tmp_path_factory.mktemp("simulate")
    code = main(["simulate", str(native_fmu), "--stop-time", "0.2", "--step", "1e-4",
                 "--settle", "0.1", "--out", str(out)])
    assert code == 0
    return out


def test_simulate_writes_csv_units_and_figure(native_fmu: Path, short_run: Path) -> None:
    md = read_model_description(str(native_fmu))
    outputs = [v for v in md.modelVariables if v.causality == "output"]
    data = read_csv(short_run / "GearPair.csv")
    assert list(data) == ["time", *(v.name for v in outputs)]
    assert data["time"][0] == 0.0
    assert data["time"][-1] == pytest.approx(0.2, abs=1e-12)
    assert np.allclose(np.diff(data["time"]), 1e-4, rtol=0, atol=1e-12)
    assert all(np.all(np.isfinite(column)) for column in data.values())
    meta = json.loads((short_run / "GearPair.json").read_text())
    assert meta["units"] == {"time": "s", **{v.name: v.unit or "" for v in outputs}}
    assert meta["units"]["x"] == "m"
    # The marked mesh frequency is z_p times the mean simulated speed over the record.
    spectrum = meta["spectrum"]
    record = (data["time"] >= spectrum["t_start"]) & (data["time"] <= spectrum["t_end"])
    assert spectrum["t_start"] >= 0.1
    assert spectrum["f_mesh"] == pytest.approx(
        P.z_p * data["omega_p"][record].mean() / (2 * math.pi), rel=1e-9)
    png = (short_run / "GearPair.png").read_bytes()
    assert png.startswith(b"\x89PNG\r\n\x1a\n")
    import matplotlib.image

    height, width, _ = matplotlib.image.imread(short_run / "GearPair.png").shape
    assert width > 600 and height > 600


def test_parameters_and_constant_inputs_reach_the_fmu(native_fmu: Path, tmp_path: Path) -> None:
    omega, alpha = 250.0, 0.2
    code = main(["simulate", str(native_fmu), "--stop-time", "0.06", "--step", "1e-4",
                 "--settle", "0.005", "--param", f"omega_p0={omega}", "--param",
                 "phase_source=1", "--input", f"alpha={alpha}", "--out", str(tmp_path)])
    assert code == 0
    data = read_csv(tmp_path / "GearPair.csv")
    assert data["omega_p"][0] == omega
    # Nominal-time phase: φ = z_p ω_p0 t exactly, so k_mesh follows docs/model.md §2 at α = 0.2.
    phi = P.z_p * omega * data["time"]
    expected = MeshStiffness(P).stiffness(phi, phi / P.z_p, alpha)
    assert np.allclose(data["k_mesh"], expected, rtol=1e-9, atol=0)
    # The healthy stiffness alone would differ by the fault pulse: the input was applied.
    healthy = MeshStiffness(P).stiffness(phi, phi / P.z_p, 0.0)
    assert np.max(np.abs(data["k_mesh"] - healthy)) > 1e-3 * P.k_av


def test_torque_step_from_csv_obeys_the_momentum_balance(native_fmu: Path,
                                                         tmp_path: Path) -> None:
    step, t_step, stop, delta = 1e-4, 0.05, 0.15, 200.0
    T_p, T_g = P.T_p_nominal, P.T_g_nominal
    csv = tmp_path / "torque_step.csv"
    csv.write_text(f"time,T_p,T_g\n0,{T_p},{T_g}\n{t_step},{T_p},{T_g}\n"
                   f"{t_step},{T_p + delta},{T_g}\n{stop},{T_p + delta},{T_g}\n")
    code = main(["simulate", str(native_fmu), "--stop-time", str(stop), "--step", str(step),
                 "--settle", "0.05", "--free", "--input", "mu=0", "--input-csv", str(csv),
                 "--out", str(tmp_path)])
    assert code == 0
    data = read_csv(tmp_path / "GearPair.csv")
    t, omega_p, omega_g = data["time"], data["omega_p"], data["omega_g"]
    ratio = P.r_p / P.r_g
    momentum = P.I_p * omega_p + ratio * P.I_g * omega_g
    # Each communication step holds the input it had at its start (a step at t_step acts
    # from the step starting there): ∫ΔT dt = ΔT · (t − t_step) after the step.
    expected = momentum[0] + delta * np.clip(t - t_step, 0.0, None)
    assert np.max(np.abs(momentum - expected)) < 1e-3 * delta * step
    # Mean acceleration after the step, from a straight-line fit: I_eff ω̇ = ΔT.
    after = t > t_step + 0.01
    slope = np.polyfit(t[after], omega_p[after], 1)[0]
    assert slope == pytest.approx(delta / (P.I_p + ratio**2 * P.I_g), rel=0.02)
    before = t < t_step
    assert abs(np.polyfit(t[before], omega_p[before], 1)[0]) < 0.02 * slope


BAD_ARGUMENTS = [
    pytest.param(["--param", "no_such=1"], "no_such", id="unknown-parameter"),
    pytest.param(["--input", "alpha=abc"], "alpha", id="not-a-number"),
    pytest.param(["--param", "z_p=6.5"], "z_p", id="integer-expected"),
    pytest.param(["--param", "alpha=0.1"], "alpha", id="input-given-as-parameter"),
    pytest.param(["--input", "alpha=2"], "alpha", id="fmu-rejects-range"),
    pytest.param(["--step=-1e-4"], "step", id="negative-step"),
    pytest.param(["--stop-time", "abc"], "--stop-time", id="option-not-a-number"),
    pytest.param(["--settle", "0.3"], "settle", id="settle-after-stop"),
    pytest.param(["--settle", "0.19"], "revolutions", id="record-too-short"),
    pytest.param(["--param", "b"], "NAME=VALUE", id="no-equals"),
]


@pytest.mark.parametrize(("extra", "mentioned"), BAD_ARGUMENTS)
def test_bad_input_exits_with_one_line_and_keeps_outputs(native_fmu: Path, short_run: Path,
                                                         extra: list[str], mentioned: str,
                                                         capsys) -> None:
    before = snapshot(short_run)
    code = main(["simulate", str(native_fmu), "--stop-time", "0.2", "--step", "1e-4",
                 "--out", str(short_run), *extra])
    err = capsys.readouterr().err
    assert code == 2
    assert len(err.strip().splitlines()) == 1, err
    assert mentioned in err
    assert snapshot(short_run) == before


@pytest.mark.parametrize(("content", "mentioned"), [
    pytest.param("time,T_p,bogus\n0,1,2\n", "bogus", id="unknown-column"),
    pytest.param("time,T_p\n0,1\n0.1,lots\n", "line 3", id="bad-number"),
    pytest.param("time,T_p\n0.1,1\n0,1\n", "decrease", id="time-decreases"),
    pytest.param("T_p,time\n0,1\n", "time", id="time-not-first"),
])
def test_bad_input_csv_is_rejected_in_one_line(native_fmu: Path, short_run: Path,
                                               tmp_path: Path, content: str, mentioned: str,
                                               capsys) -> None:
    before = snapshot(short_run)
    csv = tmp_path / "inputs.csv"
    csv.write_text(content)
    code = main(["simulate", str(native_fmu), "--input-csv", str(csv), "--out",
                 str(short_run)])
    err = capsys.readouterr().err
    assert code == 2
    assert len(err.strip().splitlines()) == 1, err
    assert mentioned in err
    assert snapshot(short_run) == before


def test_console_script_reports_errors_without_traceback(tmp_path: Path) -> None:
    script = Path(sys.executable).with_name("gearfmu")
    command = [str(script)] if script.exists() else [sys.executable, "-m", "gearfmu.cli"]
    missing = tmp_path / "missing.fmu"
    run = subprocess.run([*command, "simulate", str(missing), "--out", str(tmp_path / "o")],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 2
    assert run.stderr.strip().splitlines() == [run.stderr.strip()]
    assert "missing.fmu" in run.stderr and "Traceback" not in run.stderr
    assert not (tmp_path / "o").exists()
    bad_option = subprocess.run([*command, "simulate", "--bogus"], capture_output=True,
                                text=True, timeout=120)
    assert bad_option.returncode == 2
    assert len(bad_option.stderr.strip().splitlines()) == 1


def test_steady_state_spectrum_reads_mesh_line_and_sideband() -> None:
    """The figure's analysis on a synthetic record: known lines at f_m and f_m + f_r."""
    from gearfmu import simulate as sim
    from gearfmu.host import Interface, Variable

    variables = (Variable("z_p", 1, "Integer", "parameter", "fixed", "", 1, None, 6),
                 *(Variable(n, k, "Real", "output", "continuous", "m", None, None, None)
                   for k, n in enumerate(("x", "omega_p"), start=2)))
    interface = Interface(Path("GearPair.fmu"), "2.0", "GearPair", "", None, None, variables,
                          frozenset(), None, None, None, None)
    dt, omega = 1e-4, 185.0
    t = np.arange(5001) * dt
    f_r = omega / (2 * math.pi)
    x = 1e-6 * np.sin(2 * math.pi * 6 * f_r * t) + 2e-7 * np.cos(2 * math.pi * 7 * f_r * t + 0.3)
    result = sim.SimulationResult(interface, t, {"x": x, "omega_p": np.full_like(t, omega)},
                                  {}, 0.5, dt, dt)
    steady = sim.steady_state(result, settle=0.3)
    assert steady.t_start >= 0.3 and steady.revolutions == 5
    assert steady.f_mesh == pytest.approx(6 * f_r, rel=1e-12)
    assert steady.line(steady.f_mesh) == pytest.approx(1e-6, rel=1e-3)
    assert steady.line(steady.f_mesh + steady.f_rotation) == pytest.approx(2e-7, rel=1e-3)
    assert steady.line(steady.f_mesh - steady.f_rotation) < 1e-3 * 2e-7


def test_output_interval_decimates_without_changing_values(native_fmu: Path, short_run: Path,
                                                           tmp_path: Path) -> None:
    code = main(["simulate", str(native_fmu), "--stop-time", "0.2", "--step", "1e-4",
                 "--output-interval", "5e-4", "--settle", "0.1", "--out", str(tmp_path)])
    assert code == 0
    coarse, fine = read_csv(tmp_path / "GearPair.csv"), read_csv(short_run / "GearPair.csv")
    assert len(coarse["time"]) == 401
    for name, column in coarse.items():
        assert np.array_equal(column, fine[name][::5]), name


def test_paper_command_exit_code_follows_the_checks(monkeypatch, capsys, tmp_path: Path) -> None:
    import gearfmu.paper
    from gearfmu.paper import Check, PaperReport

    checks = [Check("mesh_lines", "d", 1, 2, True),
              Check("sidebands", "grow with alpha", 0.1, 0.5, False)]
    calls = []

    def fake_reproduce(out_dir, *, engine="native", quick=False, **_):
        calls.append((out_dir, engine, quick))
        return PaperReport(engine, {}, [], {}, list(checks), [], 0.0)

    monkeypatch.setattr(gearfmu.paper, "reproduce", fake_reproduce)
    assert main(["paper", "--quick", "--out", str(tmp_path)]) == 1
    assert calls == [(tmp_path, "native", True)]
    out = capsys.readouterr().out
    assert "PASS  mesh_lines" in out and "FAIL  sidebands" in out and "1 failed" in out
    checks[1] = Check("sidebands", "grow with alpha", 0.6, 0.5, True)
    assert main(["paper", "--engine", "scipy", "--out", str(tmp_path)]) == 0
    assert calls[-1] == (tmp_path, "scipy", False)


def test_build_command_rejects_an_unknown_fmu_in_one_line(capsys, tmp_path: Path) -> None:
    assert main(["build", "--only", "NoSuchModel", "--out", str(tmp_path)]) == 2  # usage error
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "NoSuchModel" in err
    assert not list(tmp_path.iterdir())


def test_build_command_builds_a_loadable_fmu(tmp_path: Path) -> None:
    assert main(["build", "--only", "GearPair", "--out", str(tmp_path)]) == 0
    md = read_model_description(str(tmp_path / "GearPair.fmu"))
    assert md.coSimulation.modelIdentifier == "GearPair"


def test_atomic_write_leaves_no_partial_files(tmp_path: Path, monkeypatch) -> None:
    """A failure while the files are being written leaves the old files and no temporaries."""
    import os

    from gearfmu import simulate as sim

    old = tmp_path / "GearPair.csv"
    old.write_text("old\n")

    def failing_replace(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", failing_replace)
    with pytest.raises(OSError, match="disk full"):
        sim.write_atomically({old: "new\n", tmp_path / "GearPair.png": b"png"})
    assert old.read_text() == "old\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["GearPair.csv"]


def test_nominal_time_phase_marks_the_excitation_and_reports_the_record(
        native_fmu: Path, tmp_path: Path, capsys) -> None:
    """phase_source = 1: the excitation runs at z_p omega_p0/2π while the free pair slows down
    (μ > 0); the lines, the x range and the indicators are those of the analysed record."""
    omega = P.omega_p_for(0.3)
    code = main(["simulate", str(native_fmu), "--stop-time", "0.5", "--step", "1e-4",
                 "--param", "phase_source=1", "--param", f"omega_p0={omega}",
                 "--input", "alpha=1", "--input", "mu=0.05", "--free", "--out", str(tmp_path)])
    assert code == 0
    printed = capsys.readouterr().out
    meta = json.loads((tmp_path / "GearPair.json").read_text())
    spectrum, ind = meta["spectrum"], meta["indicators"]
    assert spectrum["f_mesh"] == pytest.approx(P.z_p * omega / (2 * math.pi), rel=1e-12)
    assert spectrum["mean_omega_p"] < 0.995 * omega  # slowed down, yet the lines did not move
    assert f"mesh {spectrum['f_mesh']:.2f} Hz" in printed
    data = read_csv(tmp_path / "GearPair.csv")
    record = (data["time"] >= spectrum["t_start"]) & (data["time"] <= spectrum["t_end"])
    x = data["x"][record]
    assert spectrum["x_min"] == pytest.approx(x.min()) and spectrum["x_max"] == x.max()
    assert x.min() > data["x"].min()  # the start transient reaches lower: it is excluded
    assert f"x = {x.min() * 1e6:.3f}…{x.max() * 1e6:.3f} µm" in printed
    # Indicators against plain numpy on the CSV's record.
    centred = x - x.mean()
    assert ind["rms"] == pytest.approx(np.sqrt(np.mean(centred**2)), rel=1e-9)
    assert ind["peak_to_peak"] == pytest.approx(np.ptp(x), rel=1e-9)
    assert ind["crest_factor"] == pytest.approx(np.abs(centred).max() / ind["rms"], rel=1e-9)
    assert ind["kurtosis"] == pytest.approx(np.mean(centred**4) / np.mean(centred**2) ** 2,
                                            rel=1e-9)
    contact = data["contact"][record]
    assert ind["contact_loss_fraction"] == pytest.approx(np.mean(contact == 0))
    assert ind["back_flank_fraction"] == pytest.approx(np.mean(contact == -1))
    # A broken tooth: first-order sidebands of at least a few % of the mesh line, and
    # sideband energy well above numerical leakage (a healthy gear shows < 1e-5).
    assert ind["first_order_sideband_ratio"] > 0.02
    assert ind["sideband_energy_ratio"] > 1e-3


def test_reversed_rotation_gets_positive_lines_and_a_note(native_fmu: Path, tmp_path: Path,
                                                          capsys) -> None:
    code = main(["simulate", str(native_fmu), "--stop-time", "0.3", "--step", "1e-4",
                 "--param", "omega_p0=-185", "--out", str(tmp_path)])
    assert code == 0
    printed = capsys.readouterr().out
    meta = json.loads((tmp_path / "GearPair.json").read_text())["spectrum"]
    assert meta["reversed_rotation"] and meta["mean_omega_p"] < 0.0
    assert meta["f_mesh"] == pytest.approx(-P.z_p * meta["mean_omega_p"] / (2 * math.pi))
    assert "backwards" in printed and "mesh -" not in printed and "mesh −" not in printed
