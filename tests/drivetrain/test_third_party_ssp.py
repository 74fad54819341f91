"""Other tools' SSP files and FMUs through `gearfmu system run` (docs/cosimulation.md, "Third-party
SSP content"): OMSimulator's test suite and the Modelica Reference-FMUs. The files cannot be
in this repository, so each part runs only where an environment variable points at them:

- GEARFMU_OMS_TESTSUITE: OMSimulator's testsuite/tests/resources folder
  (`git clone https://github.com/OpenModelica/OMSimulator`; the OpenModelica-exported FMUs
  there carry linux64 binaries where noted below).
- GEARFMU_REFERENCE_FMUS: a folder with 2.0/ and 3.0/ subfolders of built Reference-FMUs (the
  layout of the release archive Reference-FMUs-<version>.zip of
  https://github.com/modelica/Reference-FMUs, or `cmake -DFMI_VERSION=2|3` builds' fmus/
  folders), with GEARFMU_FMUSIM (or fmusim on PATH) as the oracle.

Oracles: OMSimulator's own printed results, hard-coded below with the test script each comes
from (OMSimulator's git history: the Python tests of testsuite/tests/ and, before their removal
in 3420839f, the Lua tests of testsuite/simulation/), and fmusim's run of the same FMU."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from gearfmu.cli import main
from gearfmu.drivetrain import runner, ssp

OMS = os.environ.get("GEARFMU_OMS_TESTSUITE")
REF = os.environ.get("GEARFMU_REFERENCE_FMUS")
FMUSIM = os.environ.get("GEARFMU_FMUSIM") or shutil.which("fmusim")

oms = pytest.mark.skipif(
    not OMS or not Path(OMS).is_dir(),
    reason="set GEARFMU_OMS_TESTSUITE to OMSimulator's testsuite/tests/resources folder (git "
           "clone https://github.com/OpenModelica/OMSimulator)")
reference = pytest.mark.skipif(
    not REF or not Path(REF).is_dir() or not FMUSIM,
    reason="set GEARFMU_REFERENCE_FMUS to a folder with 2.0/ and 3.0/ Reference-FMUs "
           "(https://github.com/modelica/Reference-FMUs releases) and GEARFMU_FMUSIM to fmusim")


def _oms(name: str) -> Path:
    return Path(OMS) / name


def _run(system: Path, out: Path, **kwargs) -> runner.RunResult:
    return runner.run(system, out, progress=False, **kwargs)


# ---- OMSimulator ---------------------------------------------------------------------------
@oms
def test_oms_linear_transformation(tmp_path) -> None:
    """LinearTransformation: Gain1.y (0, its input unconnected) -> Add1.u1 through factor 2,
    offset 3. OMSimulator (testsuite/tests/simulation/LinearTransformation1.py, ## Result:):
    Gain1.y 0.0, Add1.u1 3.0; Add1.y = k1 u1 + k2 u2 with k1 = 1 (the FMU's start)."""
    result = _run(_oms("LinearTransformation"), tmp_path, scheme="gauss-seidel")
    assert result.signals["Gain1.y"][-1] == 0.0
    assert result.signals["Add1.y"][-1] == 3.0


@oms
@pytest.mark.parametrize("mode", ["cs", "me"])
def test_oms_linear_transformation_in_a_mapping(tmp_path, mode) -> None:
    """LinearTransformation3: an .ssm maps mapped_Gain_u = 2 and mapped_Gain_k = 2 through
    2 x + 10 and 4 x + 5. OMSimulator (LinearTransformation3.py): Gain1.k 13.0, Gain1.u 14.0,
    Gain1.y 182.0, Add1.u1 182.0."""
    with ssp.read_system(_oms("LinearTransformation3")) as system:
        assert system.components["Gain1"].start_values == {"k": 13.0, "u": 14.0}
    result = _run(_oms("LinearTransformation3"), tmp_path, mode=mode,
                  **({"scheme": "gauss-seidel"} if mode == "cs" else {}))
    assert result.signals["Gain1.y"][-1] == 182.0
    assert result.signals["Add1.y"][-1] == 182.0  # Add1.u1 = 182 (k1 = 1, u2 = 0)


@oms
@pytest.mark.parametrize("name", ["import_export_parameters1", "import_export_parameters2",
                                  "import_export_parameters3"])
@pytest.mark.parametrize("mode", ["cs", "me"])
def test_oms_system_parameters_reach_the_components(tmp_path, name, mode) -> None:
    """System connectors of kind parameter (k_cref = 30, T_cref = 20) and a system input with
    a value (Input_cref = -20) connected to addP.k1, addI.k2, addP.u1: inline, in one .ssv and
    in several. OMSimulator after initialisation (testsuite/simulation/import_export_
    parameters1..3.lua, removed in 3420839f, `-- Result:`): addP.k1 30.0, addP.k2 -1.0,
    addI.k2 20.0 (its own binding 2 overridden by the connection), addP.y = k1 * Input_cref
    (-111.0 with the script's Input_cref = -3.7; here the file's -20)."""
    with ssp.read_system(_oms(name)) as system:
        values = {n: c.start_values for n, c in system.components.items()}
    assert values["addP"] == {"k1": 30.0, "k2": -1.0, "u1": -20.0}
    assert values["addI"] == {"k2": 20.0}
    result = _run(_oms(name), tmp_path, stop=0.01, mode=mode,
                  **({"scheme": "jacobi"} if mode == "cs" else {}))
    assert result.signals["addP.y"][-1] == 30.0 * -20.0


@oms
@pytest.mark.parametrize("name, k2", [("toplevelparameter1", -300.0),
                                      ("toplevelparameter2", -400.0)])
def test_oms_top_level_parameters(name, k2) -> None:
    """A root .ssv (or inline set) with hierarchical names and a value for the root's input
    connector Input_cref (connected to nothing: no effect). OMSimulator
    (testsuite/simulation/toplevelparameter1.lua, 2.lua): addP.k1 -200.0, addP.k2 -300.0 / -400.0
    (the root's binding over addP's own), Input_cref -20.0."""
    with ssp.read_system(_oms(name)) as system:
        assert system.components["addP"].start_values == {"k1": -200.0, "k2": k2}


@oms
def test_oms_dcmotor_model_exchange_against_the_fmus_own_solvers(tmp_path) -> None:
    """dcmotor (OpenModelica FMUs in a nested system, implementation="ModelExchange"):
    --mode me against the same FMUs' Co-Simulation interfaces (their own integrators) in
    --mode cs, the file copied with implementation="any". OMSimulator prints no values for it
    (testsuite/tests/dcmotor/dcmotor.py); measured 3.2e-4 of each signal's range at 1e-4 s."""
    me = _run(_oms("dcmotor"), tmp_path / "me", mode="me", stop=0.5)
    copy = tmp_path / "dcmotor"
    shutil.copytree(_oms("dcmotor"), copy)
    ssd = copy / ssp.SSD_NAME
    ssd.write_text(ssd.read_text().replace('implementation="ModelExchange"',
                                           'implementation="any"'))
    cs = _run(copy, tmp_path / "cs", step=1e-4, stop=0.5)
    for name, values in me.signals.items():
        other = np.interp(me.time, cs.time, cs.signals[name])
        span = np.ptp(values) or 1.0
        assert np.max(np.abs(values - other)) <= 2e-3 * span, name


@oms
@pytest.mark.parametrize("name, mode, message", [
    ("ParkerSimPack", "cs", r"FMU_16_interface.fmu has no shared library for this platform "
     r"\(binaries/linux64/FMU_16_interface.so; it has win64\)"),
    ("pwmtest", "me", r"0004_circuit.fmu has no shared library .* it has win64 and sources"),
    ("replaceSubmodel4", "cs", r"Component 'B', Parameter 'u1': input is also driven by "
     r"A.dummy"),
    ("importParameterMapping", "cs", r"no components: a system without FMUs"),
    ("embrace", "cs", r"ssv:Real unit '\[m\]': unit mismatch: '\[m\]' -> 'm' \(unit '\[m\]' is "
     r"not defined"),
    ("LinearTransformation", "cs", r"cannot get and set their state \(canGetAndSetFMUstate = "
     r"false\): run it with --scheme jacobi or --scheme gauss-seidel"),
    ("invalidSSD", "cs", r"ssd:Connector 'C1': unsupported attribute 'type'"),
    ("LOC", "cs", r"LOC_SYSTEM_linux.fmu not found$"),
])
def test_oms_refusals_are_one_line(tmp_path, capsys, name, mode, message) -> None:
    """What gearfmu cannot run, refused in one line before anything runs: Windows-only FMUs,
    a system with no FMUs (OMSimulator's API tests of parameter storage), an undefined unit
    in an .ssv (OMSimulator warns that this .ssv does not conform to the schema and takes the
    number as it is), FMUs without state for the default implicit scheme, an invalid SSD."""
    import re

    code = main(["system", "run", str(_oms(name)), "--mode", mode, "--out",
                 str(tmp_path / "out"), "--quiet"])
    err = [line for line in capsys.readouterr().err.splitlines() if "warning" not in line]
    assert code == 2 and len(err) == 1 and re.search(message, err[0]), err


# ---- Reference-FMUs against fmusim ---------------------------------------------------------
MODELS = {"BouncingBall": 1.5, "Dahlquist": 2.0, "VanDerPol": 3.0, "Feedthrough": 1.0,
          "Resource": 0.5, "Stair": 5.0}  # stop times [s]: before Stair terminates at 9 s
STEP = 1e-3


def _single(tmp: Path, fmu: Path, stop: float) -> Path:
    folder = tmp / fmu.stem
    folder.mkdir()
    shutil.copy(fmu, folder / fmu.name)
    (folder / ssp.SSD_NAME).write_text(
        f'<?xml version="1.0"?>\n<ssd:SystemStructureDescription xmlns:ssd="{ssp.NS["ssd"]}" '
        f'name="{fmu.stem}" version="1.0"><ssd:System name="root"><ssd:Elements>'
        f'<ssd:Component name="m" source="{fmu.name}"/></ssd:Elements></ssd:System>'
        f'<ssd:DefaultExperiment startTime="0" stopTime="{stop}"/>'
        "</ssd:SystemStructureDescription>\n")
    return folder


def _fmusim(fmu: Path, kind: str, stop: float, out: Path) -> dict[str, np.ndarray]:
    command = [FMUSIM, "--interface-type", kind, "--stop-time", str(stop), "--output-interval",
               str(STEP), "--output-file", str(out), str(fmu)]
    if kind == "me":
        command[1:1] = ["--solver", "cvode", "--tolerance", "1e-10"]
    subprocess.run(command, check=True, capture_output=True, timeout=120)
    data = np.genfromtxt(out, delimiter=",", names=True, dtype=float)
    return {name: data[name] for name in data.dtype.names}


@reference
@pytest.mark.parametrize("version", ["2.0", "3.0"])
@pytest.mark.parametrize("model", sorted(MODELS))
@pytest.mark.parametrize("mode", ["cs", "me"])
def test_reference_fmus_against_fmusim(tmp_path, version, model, mode) -> None:
    """Each Reference-FMU alone in an SSD through --mode cs (the FMU's own fixed-step solver,
    as fmusim drives it: the same numbers to 1e-12 of the range) and --mode me (gearfmu's
    integrator against fmusim's CVODE at rtol 1e-10: 1e-5 of the range away from events;
    at an event both sides give the value before and after, so the samples within two output
    steps of one of fmusim's event times are left out)."""
    fmu = Path(REF) / version / f"{model}.fmu"
    if not fmu.exists():
        pytest.skip(f"{fmu} not built")
    stop = MODELS[model]
    result = _run(_single(tmp_path, fmu, stop), tmp_path / "out", mode=mode,
                  **({"step": STEP} if mode == "cs" else {"output_interval": STEP, "rtol": 1e-10,
                                                          "atol": 1e-10}))
    ref = _fmusim(fmu, mode, stop, tmp_path / "fmusim.csv")
    t = ref.pop("time")
    events = t[1:][np.diff(t) == 0]
    keep = np.all(np.abs(t[:, None] - events[None, :]) > 2 * STEP, axis=1) if len(events) \
        else np.ones(len(t), bool)
    compared = 0
    for name, values in ref.items():
        column = f"m.{name}"
        if column not in result.signals:
            continue  # an output gearfmu does not record (FMI 3.0's Float32, ...)
        ours = np.interp(t, result.time, np.asarray(result.signals[column], float))
        span = np.ptp(values) or 1.0
        bound = 1e-12 if mode == "cs" else 1e-5
        assert np.max(np.abs(ours - values)[keep]) <= bound * span, (column, mode)
        compared += 1
    assert compared, "no output compared"


@reference
@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_reference_fmus_connected(tmp_path, version) -> None:
    """VanDerPol's x0 into Feedthrough's Float64_continuous_input: its output is x0 itself (a
    feed-through identity) in the same step with Gauss-Seidel, x0 one step late with Jacobi;
    with the implicit scheme the mean of x0 over the step (Feedthrough cannot interpolate
    inputs, so it is given the line's mean: within half of x0's change over the step)."""
    folder = tmp_path / "chain"
    folder.mkdir()
    for model in ("VanDerPol", "Feedthrough"):
        shutil.copy(Path(REF) / version / f"{model}.fmu", folder / f"{model}.fmu")
    (folder / ssp.SSD_NAME).write_text(
        f'<?xml version="1.0"?>\n<ssd:SystemStructureDescription xmlns:ssd="{ssp.NS["ssd"]}" '
        'name="chain" version="1.0"><ssd:System name="root"><ssd:Elements>'
        '<ssd:Component name="v" source="VanDerPol.fmu"/>'
        '<ssd:Component name="f" source="Feedthrough.fmu"/></ssd:Elements><ssd:Connections>'
        '<ssd:Connection startElement="v" startConnector="x0" endElement="f" '
        'endConnector="Float64_continuous_input"/></ssd:Connections></ssd:System>'
        '<ssd:DefaultExperiment startTime="0" stopTime="1"/></ssd:SystemStructureDescription>')
    runs = {scheme: _run(folder, tmp_path / scheme, step=STEP, scheme=scheme)
            for scheme in ("gauss-seidel", "jacobi", "implicit")}
    x0 = {k: np.asarray(r.signals["v.x0"]) for k, r in runs.items()}
    y = {k: np.asarray(r.signals["f.Float64_continuous_output"]) for k, r in runs.items()}
    assert np.array_equal(y["gauss-seidel"], x0["gauss-seidel"])
    assert np.array_equal(y["jacobi"][1:], x0["jacobi"][:-1])
    mean = (x0["implicit"][1:] + x0["implicit"][:-1]) / 2
    assert np.max(np.abs(y["implicit"][1:] - mean)) <= 1e-12 * np.ptp(x0["implicit"])


@reference
def test_reference_feedthrough_takes_bound_values_of_every_type(tmp_path) -> None:
    """Feedthrough 3.0 with an SSP 2.0 .ssv value for inputs of every FMI 3.0 type (Float64,
    Int8, UInt64, Int32, Boolean, String, Enumeration): the recorded outputs are the bound
    values (Feedthrough's outputs are its inputs). Before: AttributeError 'FMU3Slave' object
    has no attribute 'setInteger' (the Enumeration)."""
    folder = tmp_path / "ft"
    folder.mkdir()
    shutil.copy(Path(REF) / "3.0" / "Feedthrough.fmu", folder / "Feedthrough.fmu")
    values = {"Float64_continuous_input": '<ssv:Float64 value="1.5"/>',
              "Int8_input": '<ssv:Int8 value="-7"/>', "UInt64_input": '<ssv:UInt64 value="123"/>',
              "Int32_input": '<ssv:Int32 value="42"/>',
              "Boolean_input": '<ssv:Boolean value="true"/>',
              "String_input": '<ssv:String value="hello"/>',
              "Enumeration_input": '<ssv:Enumeration value="Option 2"/>'}
    body = "".join(f'<ssv:Parameter name="{n}">{v}</ssv:Parameter>' for n, v in values.items())
    (folder / ssp.SSD_NAME).write_text(
        f'<?xml version="1.0"?>\n<ssd:SystemStructureDescription xmlns:ssd="{ssp.NS["ssd"]}" '
        f'xmlns:ssv="{ssp.NS["ssv"]}" name="ft" version="2.0"><ssd:System name="root">'
        '<ssd:Elements><ssd:Component name="f" source="Feedthrough.fmu"><ssd:ParameterBindings>'
        '<ssd:ParameterBinding><ssd:ParameterValues><ssv:ParameterSet version="2.0" name="p">'
        f"<ssv:Parameters>{body}</ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues>"
        "</ssd:ParameterBinding></ssd:ParameterBindings></ssd:Component></ssd:Elements>"
        '</ssd:System><ssd:DefaultExperiment startTime="0" stopTime="0.01"/>'
        "</ssd:SystemStructureDescription>")
    for mode in ("cs", "me"):
        result = _run(folder, tmp_path / mode, mode=mode, step=STEP if mode == "cs" else None,
                      output_interval=None if mode == "cs" else STEP)
        assert result.signals["f.Float64_continuous_output"][-1] == 1.5
        assert result.signals["f.Int32_output"][-1] == 42
        assert bool(result.signals["f.Boolean_output"][-1]) is True


@reference
@pytest.mark.parametrize("version", ["2.0", "3.0"])
@pytest.mark.parametrize("mode", ["cs", "me"])
def test_stair_ends_the_run_where_it_asks(tmp_path, version, mode) -> None:
    """Stair counts 1, 2, ... at every second and asks to end the simulation when it reaches
    10, at t = 9 s: the run ends there (exit 0 for the command line), with Co-Simulation at
    the start of the 0.5 s step it asked in, 8.5 s."""
    fmu = Path(REF) / version / "Stair.fmu"
    if not fmu.exists():
        pytest.skip(f"{fmu} not built")
    result = _run(_single(tmp_path, fmu, 12.0), tmp_path / "out", mode=mode,
                  **({"step": 0.5} if mode == "cs" else {"output_interval": 0.5}))
    summary = json.loads(result.summary.read_text())
    assert summary["error"] is None and "asked to end the simulation" in summary["terminated"]
    last = 8.5 if mode == "cs" else 9.0
    assert result.time[-1] == pytest.approx(last)
    counter = np.asarray(result.signals["m.counter"], float)
    assert counter[result.time < 8.99].max() == 9
