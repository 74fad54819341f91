"""Directional and adjoint derivatives of the native FMUs (GearPair, Motor, Shaft, Load), FMI 2.0
and 3.0, Model Exchange and Co-Simulation, against an independent oracle: central finite
differences (Richardson-extrapolated, fourth order) of the FMU's own derivatives and outputs,
at random states in every mode — contact on the drive flank, separated, on the back flank;
friction sliding (lambda = +-1) and sticking (the Filippov sliding mode, lambda_eq inside
(-1, 1)); the motor inside and beyond its voltage limit; every load law. The ModelStructure's
dependencies and dependenciesKind are checked against the derivatives (a known not declared has
a zero derivative; a "constant" one the same value everywhere, a "fixed" one the same value for
the same parameters), and the modelDescriptions against the FMI schemas fmpy ships.

Model Exchange: unknowns der_<state> and the Real outputs, knowns the states and the inputs,
the modes frozen (what a host's implicit integrator sees between events). Co-Simulation:
outputs by inputs at the communication point (docs/fmu.md, "Directional derivatives")."""

from __future__ import annotations

import ctypes
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Model, FMU2Slave
from fmpy.fmi3 import FMU3Model, FMU3Slave

from gearfmu.build.native import fmi3_path
from gearfmu.physics.parameters import GearParameters

NAMES = ("GearPair", "Motor", "Shaft", "Load")
#: agreement with the finite differences, relative to the row's largest scaled entry
RTOL = 1e-6
SAMPLES = 3  # random states per scenario and interface

_G = GearParameters()
T_NOM, OMEGA0, B = _G.T_p_nominal, _G.omega_p_for(0.3), _G.b
X_STATIC = T_NOM / (_G.r_p * _G.k_av)


@dataclass
class Scenario:
    """Start values and how to draw a state of the mode (ME); `check` accepts a sample by its
    outputs (None: every sample whose event indicators are all positive)."""

    name: str
    start: dict[str, float]
    states: dict[str, tuple[float, float]]  # state variable -> uniform range
    inputs: dict[str, tuple[float, float]] = field(default_factory=dict)
    check: Callable[[dict[str, float], dict], bool] | None = None
    #: the states' ranges are deviations from their initial values
    relative: bool = False
    #: finite-difference scales of knowns (default: known_scales) where the mode's region is
    #: narrow (the sliding mode: the differences must not leave |lambda_eq| < 1)
    fd: dict[str, float] = field(default_factory=dict)


def _lambda_inside(out: dict[str, float], start: dict) -> bool:
    return abs(out["lambda_friction"]) < 0.98


def _contact(expected: int):
    return lambda out, start: round(out["contact"]) == expected


def _both(*checks):
    return lambda out, start: all(c(out, start) for c in checks)


def _inside_limit(inside: bool):
    def check(out: dict[str, float], start: dict) -> bool:
        u_max = 800.0
        return abs(out["u"]) < 0.97 * u_max if inside else abs(out["u_cmd"]) > 1.05 * u_max
    return check


_GEAR_DYNAMIC = {"omega_p": (0.9 * OMEGA0, 1.1 * OMEGA0), "q_dot": (-0.05, 0.05),
                 "speed_error_int": (-2.0, 2.0), "E_damping": (0.0, 50.0),
                 "E_friction": (0.0, 50.0), "W_excitation": (-5.0, 5.0), "W_in": (0.0, 1e3),
                 "W_out": (0.0, 1e3), "theta_p": (-0.45, 0.45)}

SCENARIOS: dict[str, list[Scenario]] = {
    "GearPair": [
        Scenario("drive flank, sliding", {"alpha": 0.6},
                 {**_GEAR_DYNAMIC, "x": (B + 0.1 * X_STATIC, B + 3 * X_STATIC)},
                 check=_contact(1)),
        Scenario("separated", {"T_p": 0.0, "T_g": 0.0, "alpha": 0.3, "omega_p0": 300.0},
                 {**_GEAR_DYNAMIC, "omega_p": (280.0, 320.0), "x": (-0.9 * B, 0.9 * B)},
                 check=_contact(0)),
        Scenario("back flank", {"T_p": -T_NOM, "T_g": -T_NOM, "alpha": 0.9},
                 {**_GEAR_DYNAMIC, "x": (-B - 3 * X_STATIC, -B - 0.1 * X_STATIC)},
                 check=_contact(-1)),
        # friction holds v_s = 0: from rest with T_p 0.1 % above T_g (docs/fmu.md: 0.2 %
        # sticks too, at lambda_eq = 0.89); the state near the rest, where |lambda_eq| < 1
        # (a deflection change of 1 nm changes the friction balance by a few %)
        Scenario("drive flank, sticking", {"omega_p0": 0.0, "load_control": 0,
                                           "T_p": 1.001 * T_NOM, "T_g": T_NOM, "alpha": 0.5},
                 {"theta_p": (-0.005, 0.005), "omega_p": (-0.01, 0.01), "q": (-1e-10, 1e-10),
                  "q_dot": (-1e-7, 1e-7), "speed_error_int": (-1.0, 1.0),
                  "E_damping": (0.0, 1.0)}, relative=True,
                 fd={"theta_p": 1e-3, "q": 1e-9, "q_dot": 1e-5, "T_p": 1.0, "T_g": 1.0},
                 check=_both(_contact(1), _lambda_inside)),
        Scenario("nominal-time phase, torque load", {"phase_source": 1, "load_control": 0,
                                                     "alpha": 0.5, "mu": 0.1},
                 {**_GEAR_DYNAMIC, "x": (B + 0.1 * X_STATIC, B + 3 * X_STATIC)},
                 check=_contact(1)),
    ],
    "Motor": [
        Scenario("inside the voltage limit", {"omega_set": 185.0, "T_shaft": 1500.0,
                                              "omega_start": 185.0, "i_start": 500.0,
                                              "integrator_start": 5.8,
                                              "ripple_amplitude": 20.0, "ripple_order": 6.0,
                                              "ripple_phase": 0.3},
                 {"theta": (-3.0, 3.0), "omega": (150.0, 200.0), "i": (0.0, 900.0),
                  "z": (0.0, 6.0), "E_el": (0.0, 1e3), "W_shaft": (0.0, 1e3)},
                 inputs={"omega_set": (180.0, 190.0), "T_shaft": (1000.0, 2000.0)},
                 check=_inside_limit(True)),
        Scenario("beyond the voltage limit", {"omega_set": 185.0, "T_shaft": 1500.0,
                                              "ripple_amplitude": 20.0, "ripple_order": 6.0},
                 {"theta": (-3.0, 3.0), "omega": (0.0, 100.0), "i": (0.0, 900.0),
                  "z": (0.0, 10.0)},
                 inputs={"omega_set": (150.0, 200.0)}, check=_inside_limit(False)),
    ],
    "Shaft": [
        Scenario("twisted", {"omega_a": 10.0, "omega_b": 9.0},
                 {"E_d": (0.0, 100.0)},
                 inputs={"theta_a": (-1.0, 1.0), "omega_a": (-20.0, 20.0),
                         "theta_b": (-1.0, 1.0), "omega_b": (-20.0, 20.0)}),
    ],
    "Load": [
        Scenario(f"law {law}", {"law": law, "omega_start": 50.0},
                 {"theta": (-3.0, 3.0), "omega": (20.0, 80.0), "z": (-1.0, 1.0),
                  "E_load": (0.0, 1e3)},
                 inputs={"T_shaft": (-200.0, 200.0), "T_set": (0.0, 500.0),
                         "omega_set": (20.0, 80.0)})
        for law in (0, 1, 2)
    ],
}


@pytest.fixture(scope="module")
def fmus(built) -> dict[str, Path]:
    return built(*NAMES)


def fmu_path(fmus: dict[str, Path], name: str, version: str) -> Path:
    return fmus[name] if version == "2" else fmi3_path(fmus[name].parent, name)


def _doubles(values) -> np.ndarray:
    return np.ascontiguousarray(values, dtype=np.float64)


def _ptr(a: np.ndarray):
    return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))


class Probe:
    """One instance in continuous-time mode (ME) or step mode (CS) with what the tests need:
    the values of the unknowns, the knowns to set, and the FMU's derivatives."""

    def __init__(self, path: Path, version: str, kind: str, start: dict[str, float],
                 tmp: Path) -> None:
        self.version, self.kind = version, kind
        md = self.md = read_model_description(str(path))
        self.var = {v.name: v for v in md.modelVariables}
        unzip = extract(str(path), unzipdir=str(tmp))
        cls = {("2", "ME"): FMU2Model, ("2", "CS"): FMU2Slave, ("3", "ME"): FMU3Model,
               ("3", "CS"): FMU3Slave}[(version, kind)]
        iface = md.modelExchange if kind == "ME" else md.coSimulation
        guid = md.guid if version == "2" else md.instantiationToken
        self.fmu = cls(guid=guid, unzipDirectory=unzip,
                       modelIdentifier=iface.modelIdentifier, instanceName="probe")
        self.fmu.instantiate()
        if version == "2":
            self.fmu.setupExperiment(startTime=0.0)
        self._set(start)
        if version == "2":
            self.fmu.enterInitializationMode()
        else:
            self.fmu.enterInitializationMode(startTime=0.0)
        self.fmu.exitInitializationMode()
        if kind == "ME":
            (self.fmu.newDiscreteStates() if version == "2"
             else self.fmu.updateDiscreteStates())
            self.fmu.enterContinuousTimeMode()
        self.inputs = [v for v in md.modelVariables
                       if v.causality == "input" and v.type in ("Real", "Float64")]
        self.outputs = [v for v in md.modelVariables
                        if v.causality == "output" and v.type in ("Real", "Float64")]
        self.derivatives = [d.variable for d in md.derivatives] if kind == "ME" else []
        self.states = [d.derivative for d in self.derivatives]
        self.nx = len(self.states)
        self.knowns = self.states + self.inputs
        self.unknowns = self.derivatives + self.outputs

    def _set(self, values: dict[str, float]) -> None:
        for name, value in values.items():
            v = self.var[name]
            if v.type in ("Real", "Float64"):
                (self.fmu.setReal if self.version == "2" else self.fmu.setFloat64)(
                    [v.valueReference], [float(value)])
            else:
                (self.fmu.setInteger if self.version == "2" else self.fmu.setInt32)(
                    [v.valueReference], [int(value)])

    def get(self, variables) -> np.ndarray:
        vrs = [v.valueReference for v in variables]
        return np.array(self.fmu.getReal(vrs) if self.version == "2"
                        else self.fmu.getFloat64(vrs))

    def output_values(self) -> dict[str, float]:
        values = dict(zip((v.name for v in self.outputs), self.get(self.outputs), strict=True))
        contact = self.var.get("contact")
        if contact is not None:
            values["contact"] = float((self.fmu.getInteger if self.version == "2"
                                       else self.fmu.getInt32)([contact.valueReference])[0])
        return values

    # ---- states (ME) ----
    def get_states(self) -> np.ndarray:
        x = np.zeros(self.nx)
        self.fmu.getContinuousStates(_ptr(x), self.nx)
        return x

    def set_states(self, x: np.ndarray) -> None:
        x = _doubles(x)
        self.fmu.setContinuousStates(_ptr(x), self.nx)

    def indicators(self) -> np.ndarray:
        n = self.md.numberOfEventIndicators or 0
        z = np.zeros(max(n, 1))
        if n:
            self.fmu.getEventIndicators(_ptr(z), n)
        return z[:n]

    # ---- the unknowns as functions of the knowns ----
    def values(self) -> np.ndarray:
        parts = []
        if self.kind == "ME":
            dx = np.zeros(self.nx)
            (self.fmu.getDerivatives if self.version == "2"
             else self.fmu.getContinuousStateDerivatives)(_ptr(dx), self.nx)
            parts.append(dx)
        parts.append(self.get(self.outputs))
        return np.concatenate(parts)

    def known_values(self) -> np.ndarray:
        return np.concatenate([self.get_states() if self.kind == "ME" else [],
                               self.get(self.inputs)])

    def set_known(self, j: int, value: float, base: np.ndarray) -> None:
        if j < self.nx:
            x = base[:self.nx].copy()
            x[j] = value
            self.set_states(x)
        else:
            v = self.inputs[j - self.nx]
            (self.fmu.setReal if self.version == "2" else self.fmu.setFloat64)(
                [v.valueReference], [value])

    def directional(self, seed: np.ndarray) -> np.ndarray:
        unknowns = [v.valueReference for v in self.unknowns]
        knowns = [v.valueReference for v in self.knowns]
        return np.array(self.fmu.getDirectionalDerivative(unknowns, knowns, list(seed)))

    def adjoint(self, seed: np.ndarray) -> np.ndarray:
        unknowns = [v.valueReference for v in self.unknowns]
        knowns = [v.valueReference for v in self.knowns]
        # fmpy 0.3's default nSensitivity is the number of unknowns; the adjoint's is the knowns'
        return np.array(self.fmu.getAdjointDerivative(unknowns, knowns, list(seed),
                                                      nSensitivity=len(knowns)))

    def jacobian(self) -> np.ndarray:
        n = len(self.knowns)
        return np.column_stack([self.directional(np.eye(n)[j]) for j in range(n)])

    def finite_differences(self, scales: np.ndarray) -> np.ndarray:
        """Central differences at steps h and 2h, Richardson-extrapolated (error O(h^4))."""
        base = self.known_values()
        columns = []
        for j, scale in enumerate(scales):
            h = 1e-3 * scale
            f = {}
            for k in (-2, -1, 1, 2):
                self.set_known(j, base[j] + k * h, base)
                f[k] = self.values()
            self.set_known(j, base[j], base)
            columns.append((8.0 * (f[1] - f[-1]) - (f[2] - f[-2])) / (12.0 * h))
        return np.column_stack(columns)

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()


def known_scales(probe: Probe, name: str, scenario: Scenario) -> np.ndarray:
    """The finite-difference step per known, over 1e-3: the scale on which it changes what it
    enters (the gear's angle: the highest stiffness harmonic, n_max z_p per radian)."""
    scales = []
    x = probe.known_values()
    if probe.kind == "ME":
        nominal = np.zeros(probe.nx)
        probe.fmu.getNominalsOfContinuousStates(_ptr(nominal), probe.nx)
        for v, value, nom in zip(probe.states, x, nominal, strict=False):
            if name == "GearPair" and v.name == "theta_p":
                scales.append(0.01)
            elif name == "GearPair" and v.name == "q":
                scales.append(_G.b)
            elif name == "Motor" and v.name == "theta":
                scales.append(0.05)
            else:
                scales.append(max(abs(value), nom))
    for v, value in zip(probe.inputs, x[probe.nx:], strict=True):
        scales.append({"alpha": 0.05, "mu": 0.01}.get(v.name, max(abs(value), 1.0)))
    return np.array([scenario.fd.get(v.name, scale)
                     for v, scale in zip(probe.knowns, scales, strict=True)])


def assert_close(analytic: np.ndarray, numeric: np.ndarray, scales: np.ndarray,
                 values: np.ndarray, probe: Probe, label: str) -> None:
    """Row by row in scaled units: |A - F|_ij s_j <= RTOL max_k |F_ik| s_k, or the round-off
    floor of the differences (steps 1e-3 s_j: about 1e4 eps |f_i|, e.g. the gear's E_stored of
    34 kJ against the 0.4 J its alpha changes)."""
    a, f = analytic * scales, numeric * scales
    for i, unknown in enumerate(probe.unknowns):
        bound = max(RTOL * np.max(np.abs(f[i])), 1e4 * np.finfo(float).eps * abs(values[i]),
                    1e-300)
        worst = int(np.argmax(np.abs(a[i] - f[i])))
        assert abs(a[i, worst] - f[i, worst]) <= bound, (
            f"{label}: d {unknown.name} / d {probe.knowns[worst].name}: analytic "
            f"{analytic[i, worst]:.10g}, finite differences {numeric[i, worst]:.10g}")


def motor_command(probe: Probe, out: dict[str, float]) -> float:
    """The motor's voltage command before the limit, K_p (omega_set - omega) + K_i z."""
    p = {v.name: float(v.start) for v in probe.md.modelVariables if v.causality == "parameter"}
    omega_set, z = probe.get([probe.var["omega_set"], probe.var["z"]])
    return p["K_p"] * (omega_set - out["omega"]) + p["K_i"] * z


def in_mode(probe: Probe, scenario: Scenario) -> bool:
    """Whether the instance is in the scenario's mode: every event indicator positive (ME),
    and the scenario's check of the outputs."""
    if probe.kind == "ME" and np.any(probe.indicators() <= 0.0):
        return False
    out = probe.output_values()
    if probe.md.modelName == "Motor":
        out["u_cmd"] = motor_command(probe, out)
    return scenario.check is None or scenario.check(out, scenario.start)


def draw_state(probe: Probe, scenario: Scenario, rng: np.random.Generator) -> None:
    """ME: a random state and random inputs of the scenario."""
    base = probe.get_states()
    x = base.copy()
    names = [v.name for v in probe.states]
    for name, (low, high) in scenario.states.items():
        if name != "x":
            k = names.index(name)
            x[k] = (base[k] if scenario.relative else 0.0) + rng.uniform(low, high)
    if "x" in scenario.states:  # the gear's deflection, as q = x + e(phi) at the drawn angle
        e = 0.0 if scenario.start.get("phase_source") else \
            _G.F_e * _G.b * np.sin(_G.z_p * x[names.index("theta_p")])
        x[names.index("q")] = rng.uniform(*scenario.states["x"]) + e
    probe.set_states(x)
    for name, (low, high) in scenario.inputs.items():
        probe._set({name: rng.uniform(low, high)})


def advance(probe: Probe, scenario: Scenario, rng: np.random.Generator, t: float) -> float:
    """CS: random inputs of the scenario, then a few steps along the run; the new time."""
    for name, (low, high) in scenario.inputs.items():
        probe._set({name: rng.uniform(low, high)})
    for _ in range(int(rng.integers(1, 6))):
        probe.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=1e-4)
        t += 1e-4
    return t


def sample_jacobians(fmus, name: str, version: str, kind: str, tmp_path, seed: int = 1,
                     numeric: bool = True, samples_per_scenario: int = SAMPLES
                     ) -> dict[str, list[tuple]]:
    """Per scenario: SAMPLES of (analytic Jacobian, finite differences, scales, the unknowns'
    values, probe) at random states of its mode."""
    rng = np.random.default_rng(seed)
    results = {}
    for s, scenario in enumerate(SCENARIOS[name]):
        probe = Probe(fmu_path(fmus, name, version), version, kind, scenario.start,
                      tmp_path / f"{kind}{version}_{s}")
        samples, t = [], 0.0
        try:
            for _ in range(samples_per_scenario):
                for _attempt in range(400):
                    if kind == "ME":
                        draw_state(probe, scenario, rng)
                    else:
                        t = advance(probe, scenario, rng, t)
                    if in_mode(probe, scenario):
                        break
                else:
                    pytest.fail(f"{name} {kind} {scenario.name}: no state of the mode reached")
                scales = known_scales(probe, name, scenario)
                samples.append((probe.jacobian(),
                                probe.finite_differences(scales) if numeric else None, scales,
                                probe.values(), probe))
        finally:
            probe.close()
        results[scenario.name] = samples
    return results


@pytest.mark.parametrize("kind", ["ME", "CS"])
@pytest.mark.parametrize("version", ["2", "3"])
@pytest.mark.parametrize("name", NAMES)
def test_directional_derivatives_match_finite_differences(fmus, tmp_path, name: str,
                                                          version: str, kind: str) -> None:
    results = sample_jacobians(fmus, name, version, kind, tmp_path)
    for scenario, samples in results.items():
        for k, (analytic, numeric, scales, values, probe) in enumerate(samples):
            assert_close(analytic, numeric, scales, values, probe,
                         f"{name} FMI {version} {kind}, {scenario}, sample {k}")


@pytest.mark.parametrize("version", ["2", "3"])
@pytest.mark.parametrize("name", NAMES)
def test_model_structure_declares_the_jacobian(fmus, tmp_path, name: str, version: str) -> None:
    """Every output and state derivative declares its knowns with a kind, and the derivatives
    obey them: zero for an undeclared known, one value everywhere for "constant", one value
    per parameter set (scenario) for "fixed"."""
    results = sample_jacobians(fmus, name, version, "ME", tmp_path, seed=2, numeric=False,
                               samples_per_scenario=4)
    probe = next(iter(results.values()))[0][-1]
    md = probe.md
    structure = {u.variable.name: u for u in (*md.outputs, *md.derivatives)}
    constant: dict[tuple[int, int], float] = {}
    for i, unknown in enumerate(probe.unknowns):
        u = structure[unknown.name]
        assert u.dependencies is not None and u.dependenciesKind is not None, unknown.name
        declared = dict(zip((d.name for d in u.dependencies), u.dependenciesKind, strict=True))
        if version == "3":
            assert set(declared) - {v.name for v in probe.knowns} <= {"time"}, unknown.name
        for j, known in enumerate(probe.knowns):
            kind = declared.get(known.name)
            for scenario, samples in results.items():
                values = [jac[i, j] for jac, *_ in samples]
                label = f"{name} FMI {version}: d {unknown.name} / d {known.name} ({scenario})"
                if kind is None:
                    assert all(v == 0.0 for v in values), f"{label} is undeclared: {values}"
                elif kind in ("constant", "fixed"):
                    assert np.allclose(values, values[0], rtol=1e-12, atol=0.0), \
                        f"{label} is {kind}: {values}"
                    if kind == "constant":
                        first = constant.setdefault((i, j), values[0])
                        assert np.isclose(values[0], first, rtol=1e-12, atol=0.0), \
                            f"{label} is constant: {values[0]} elsewhere {first}"


@pytest.mark.parametrize("kind", ["ME", "CS"])
@pytest.mark.parametrize("name", NAMES)
def test_adjoint_is_the_transpose(fmus, tmp_path, name: str, kind: str) -> None:
    """FMI 3.0: fmi3GetAdjointDerivative(w) = J^T w with J from fmi3GetDirectionalDerivative,
    at a random state of every scenario."""
    rng = np.random.default_rng(3)
    nonzero = False
    for s, scenario in enumerate(SCENARIOS[name]):
        probe = Probe(fmu_path(fmus, name, "3"), "3", kind, scenario.start, tmp_path / f"a{s}")
        try:
            if kind == "ME":
                draw_state(probe, scenario, rng)
            jac = probe.jacobian()
            nonzero |= bool(np.any(jac != 0.0))
            n = len(probe.unknowns)
            for i in range(n):
                np.testing.assert_array_equal(probe.adjoint(np.eye(n)[i]), jac[i])
            w = rng.normal(size=n)
            np.testing.assert_allclose(probe.adjoint(w), jac.T @ w, rtol=1e-12,
                                       atol=1e-12 * np.max(np.abs(jac.T) @ np.abs(w)))
        finally:
            probe.close()
    assert nonzero  # (the motor beyond its voltage limit has no feed-through in CS)


@pytest.mark.parametrize("version", ["2", "3"])
def test_model_descriptions_validate(fmus, version: str) -> None:
    """fmpy's validation (schema, ModelStructure, dependencies/dependenciesKind pairs) and the
    FMI XML schema fmpy ships, directly; the capability flags."""
    import zipfile

    import fmpy
    from fmpy.validation import validate_fmu
    from lxml import etree

    schema_file = Path(fmpy.__file__).parent / "schema" / f"fmi{version}" / \
        f"fmi{version}ModelDescription.xsd"
    schema = etree.XMLSchema(etree.parse(str(schema_file)))
    for name in NAMES:
        path = fmu_path(fmus, name, version)
        assert validate_fmu(str(path)) == [], name
        with zipfile.ZipFile(path) as z:
            document = etree.fromstring(z.read("modelDescription.xml"))
        assert schema.validate(document), (name, schema.error_log)
        flags = (("providesDirectionalDerivative",) if version == "2"
                 else ("providesDirectionalDerivatives", "providesAdjointDerivatives"))
        for iface in ("ModelExchange", "CoSimulation"):
            for flag in flags:
                assert document.find(iface).get(flag) == "true", (name, iface, flag)


@pytest.mark.parametrize("version", ["2", "3"])
def test_refusals(fmus, tmp_path, version: str) -> None:
    """What is not a known or an unknown, and calls before initialisation, are fmi*Error."""
    path = fmu_path(fmus, "GearPair", version)
    me = Probe(path, version, "ME", {}, tmp_path / "me")
    cs = Probe(path, version, "CS", {}, tmp_path / "cs")
    try:
        var = me.var
        x, t_p, mu = (var[n].valueReference for n in ("x", "T_p", "mu"))
        q, k_av = var["q"].valueReference, var["k_av"].valueReference
        der_q, q_dot = var["der_q"].valueReference, var["q_dot"].valueReference
        assert me.fmu.getDirectionalDerivative([der_q], [q_dot], [1.0]) == [1.0]
        for probe, unknown, known in ((cs, x, q),          # CS: a state is not a known
                                      (cs, der_q, t_p),    # CS: a derivative is no unknown
                                      (me, x, k_av),       # a parameter is not a known
                                      (me, t_p, mu)):      # an input is not an unknown
            with pytest.raises(FMICallException):
                probe.fmu.getDirectionalDerivative([unknown], [known], [1.0])
        if version == "3":
            with pytest.raises(FMICallException):  # nSensitivity must be the number of knowns
                me.fmu.getAdjointDerivative([x, der_q], [t_p], [1.0, 1.0], nSensitivity=2)
            with pytest.raises(FMICallException):  # time is no known of the derivatives
                me.fmu.getDirectionalDerivative([x], [2**31], [1.0])
    finally:
        me.close()
        cs.close()
    fresh = FMU2Slave if version == "2" else FMU3Slave
    md = read_model_description(str(path))
    fmu = fresh(guid=md.guid if version == "2" else md.instantiationToken,
                unzipDirectory=extract(str(path), unzipdir=str(tmp_path / "fresh")),
                modelIdentifier=md.coSimulation.modelIdentifier, instanceName="fresh")
    fmu.instantiate()
    with pytest.raises(FMICallException):  # not before initialisation mode
        fmu.getDirectionalDerivative([var["x"].valueReference], [var["T_p"].valueReference],
                                     [1.0])
    fmu.freeInstance()


class _WithoutHook:
    """The Motor's registry entry with its model's directional_derivative hook removed: the
    framework's documented fallback (central differences, fmu_jacobian.c) answers instead."""

    def __init__(self, entry, tmp: Path) -> None:
        self.entry, self.tmp = entry, tmp

    def build(self) -> Path:
        import dataclasses
        import shutil

        from gearfmu.build import toolchain

        model = self.tmp / "model.c"
        text = (self.entry.source_files()[-1]).read_text()
        assert text.count("    directional_derivative,\n};") == 1
        model.write_text(text.replace("    directional_derivative,\n};", "    NULL,\n};")
                         .replace("static void directional_derivative(",
                                  "__attribute__((unused)) static void directional_derivative("))
        entry = dataclasses.replace(self.entry)
        files = [f for f in self.entry.source_files(fmi3=False) if f.name != "model.c"]
        object.__setattr__(entry, "source_files", lambda fmi3=True: [*files, model])
        root = self.tmp / "fmu"
        entry.stage(root, fmi3=False)
        entry.compile(root, toolchain.HOST)
        return Path(shutil.make_archive(str(self.tmp / "Motor"), "zip", root))


def test_fallback_without_the_hook_is_central_differences(fmus, tmp_path) -> None:
    """A model without the hook: the framework's central differences agree with the Motor's
    analytic Jacobian (ME, at random states inside its voltage limit) to 1e-6 of each row."""
    from gearfmu.build.registry import REGISTRY

    variant = _WithoutHook(REGISTRY["Motor"], tmp_path).build()
    scenario = SCENARIOS["Motor"][0]
    analytic = Probe(fmus["Motor"], "2", "ME", scenario.start, tmp_path / "analytic")
    fallback = Probe(variant, "2", "ME", scenario.start, tmp_path / "fallback")
    rng = np.random.default_rng(5)
    try:
        for _ in range(SAMPLES):
            while True:
                draw_state(analytic, scenario, rng)
                if in_mode(analytic, scenario):
                    break
            fallback.set_states(analytic.get_states())
            fallback._set({v.name: x for v, x in zip(analytic.inputs,
                                                     analytic.get(analytic.inputs),
                                                     strict=True)})
            exact, approximate = analytic.jacobian(), fallback.jacobian()
            assert not np.array_equal(exact, approximate)  # it is not the hook
            scales = known_scales(analytic, "Motor", scenario)
            assert_close(approximate, exact, scales, analytic.values(), analytic,
                         "Motor without the hook")
    finally:
        analytic.close()
        fallback.close()
