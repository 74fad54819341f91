"""The two engines that produce the paper's steady-state records of x̄(τ).

- "native" (default): GearPair.fmu, the torsional form (docs/model.md §4a) integrated by the
  FMU's own DOPRI5, with the mesh phase from the nominal time (`phase_source = 1`). At
  μ = 0 this is Eq. 16 (docs/model.md §4b) in physical units; tested against the scipy
  engine. With μ > 0 nothing in Eq. 16 pays for the friction loss and the free pair slows
  down; the engine holds the speed with torques that keep the mean forcing of the x equation
  at Eq. 16's F_av (see `_speed_holding_correction`).
- "scipy": the nondimensional Eq. 16 itself, integrated by gearfmu.reference (DOP853, every
  mode switch located): the independent oracle, about 10× slower.

Both return a `Record` on the same grid: SAMPLES_PER_MESH samples per mesh period, whole
pinion revolutions, starting after a whole number of revolutions so that every record starts
at the same fault phase.
"""

from __future__ import annotations

import math
import multiprocessing
import os
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..fmi.gearpair_table import INTEGRATORS
from ..physics.nondimensional import NondimensionalModel
from ..physics.parameters import GearParameters
from ..reference import PAPER_CASES, mesh_period, steady_state_nondimensional
from .settings import (
    ATOL,
    METHOD,
    MIN_RECORD,
    NATIVE_RTOL,
    QUICK_TRANSIENT_TIME,
    RTOL,
    SAMPLES_PER_MESH,
    TRANSIENT_MESHES,
)

if TYPE_CHECKING:
    from ..host import Fmu

ENGINES = ("native", "scipy")

#: Other starts than the static deflection, compared with it (initial-condition check).
#: scipy: (x̄0, x̄'0) set directly. native: the FMU starts from the static deflection under
#: the drive torque it has at initialisation, so it is initialised under these multiples of
#: the nominal torque and set back to it before the first step.
SCIPY_STARTS: tuple[tuple[float, float], ...] = ((0.0, 0.0), (1.2, 0.5), (3.0, -1.0))
NATIVE_START_TORQUES: tuple[float, ...] = (0.0, 2.5, 5.0)
#: A native record counts as steady when its first and last revolutions differ by at most
#: this in x̄ (the records' own floor is ≤ 5e-10, the checks' bound STEADY = 1e-6); until
#: then the engine records on, up to MAX_TRANSIENT_MESHES in all (NativeEngine._run).
SETTLED = 1e-8
MAX_TRANSIENT_MESHES = 10 * TRANSIENT_MESHES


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


@dataclass(frozen=True)
class Job:
    """One run: a paper case at one fault factor, from the static deflection (start = None)
    or from the engine's alternative start number `start`."""

    case: str
    omega_bar: float
    mu: float
    alpha: float
    revolutions: int
    transient_meshes: int
    start: int | None = None


@dataclass(frozen=True)
class Record:
    """A steady-state record of x̄ over whole pinion revolutions."""

    tau: np.ndarray  # nondimensional sample times τ = ω_e t
    x_bar: np.ndarray  # x/b
    f_mesh: float  # nondimensional mesh frequency ω̄/2π
    f_rot: float  # nondimensional rotation frequency f_mesh/z_p
    initial: tuple[float, float]  # (x̄, x̄') at τ = 0
    elapsed_s: float
    events: dict[str, int] = field(default_factory=dict)  # located switches (scipy only)
    rhs_evaluations: int | None = None  # scipy only
    holding_torques: tuple[float, float] | None = None  # (T_p, T_g) [N.m], native only
    mean_omega_p: float | None = None  # over the record [rad/s], native only
    transient_meshes: int | None = None  # discarded before the record (native: as settled)


def jobs(params: GearParameters, quick: bool, starts: tuple[int, ...],
         short_other_starts: bool = True) -> list[Job]:
    """The paper's runs, and the runs from the engine's other `starts`.

    With `short_other_starts` these discard the quick transient whatever `quick` (their record
    then starts earlier, at the same fault phase, and must equal the main record): a shorter
    transient only makes the comparison stricter, and halves scipy's cost. The native engine
    does not need the saving and gives them the main run's transient: from x̄0 = 1.51 in
    case 2, α = 1 the transient still differs by 1.5e-5 after the quick 126 meshes (a slow
    decay with contact loss in every mesh), by 4e-11 after 198."""
    out = []
    for case in PAPER_CASES:
        revs = revolutions_for(params, case.omega_bar)
        transient = transient_meshes_for(params, case.omega_bar, quick)
        short = (transient_meshes_for(params, case.omega_bar, True) if short_other_starts
                 else transient)
        for alpha in case.alphas:
            out.append(Job(case.name, case.omega_bar, case.mu, alpha, revs, transient))
            out += [Job(case.name, case.omega_bar, case.mu, alpha, revs, short, i)
                    for i in starts]
    return out


# ---- scipy: Eq. 16 -----------------------------------------------------------------------
def scipy_record(job: Job, params: GearParameters | None = None) -> Record:
    start = time.perf_counter()
    params = params or GearParameters()
    y0 = None if job.start is None else [*SCIPY_STARTS[job.start], 0.0, 0.0]
    steady = steady_state_nondimensional(
        params, job.omega_bar, job.alpha, job.mu, revolutions=job.revolutions,
        transient_meshes=job.transient_meshes, samples_per_mesh=SAMPLES_PER_MESH,
        method=METHOD, rtol=RTOL, atol=ATOL, y0=y0)
    if y0 is None:
        y0 = NondimensionalModel(params, job.omega_bar, job.alpha, job.mu).initial_state()
    initial = (float(y0[0]), float(y0[1]))
    return Record(steady.tau, steady.x_bar, steady.f_mesh, steady.f_rot, initial,
                  time.perf_counter() - start, dict(steady.trajectory.events),
                  int(steady.trajectory.n_rhs))


def _scipy_worker(job: Job) -> tuple[Job, Record]:
    return job, scipy_record(job)


# ---- native: GearPair.fmu ------------------------------------------------------------------
class NativeEngine:
    """Runs jobs on GearPair.fmu, opened once through the host layer (gearfmu.host).

    Every parameter the paper fixes is set explicitly (the FMU's defaults may differ): the
    gear data of GearParameters, the nominal speed, `phase_source = 1` (nominal time),
    `rtol`, and — when the FMU has it — `load_control = 0` (torque inputs, the free pair: its
    x equation is exactly Eq. 16's; a controller acting on the speed would add its torque to
    the x forcing)."""

    def __init__(self, fmu: Fmu, params: GearParameters) -> None:
        self.fmu = fmu
        self.variables = fmu.interface.by_name
        self.params = params

    def _parameters(self, omega_bar: float) -> dict[str, float | int]:
        p = self.params
        values: dict[str, float | int] = {
            "omega_p0": p.omega_p_for(omega_bar), "rtol": NATIVE_RTOL, "fault_angle": 0.0,
            "phase_source": 1, "pulse_mean": ("exact", "paper").index(p.pulse_mean)}
        if "load_control" in self.variables:
            values["load_control"] = 0
        if "integrator" in self.variables:
            # DOPRI5, not auto's DOP853 at this rtol: the paper's records stay bit-identical
            # to those its checks were measured on (the transient of test_paper_transient's
            # start hangs on the last bits)
            values["integrator"] = INTEGRATORS.index("dopri5")
        for name in ("z_p", "z_g", "a", "b", "r_p", "r_g", "r_ag", "I_p", "I_g", "k_av", "k_1",
                     "k_3", "zeta_1", "F_e", "n_max"):
            if name in self.variables:
                values[name] = getattr(p, name)
        return values

    def _run(self, job: Job, torques: tuple[float, float], start_torque: float,
             samples: int, settle: bool = True
             ) -> tuple[np.ndarray, np.ndarray, tuple[float, float], int]:
        """(x [m], ω_p [rad/s]) at `samples` record points, (x, ẋ) at t = 0, and the mesh
        periods discarded before the record.

        The record starts after the job's transient if it is steady by then (its first and
        last revolutions within SETTLED) or if not `settle` (the speed-drift run of
        record(), which measures the drift its record has); else it is discarded as more
        transient, a record at a time (whole revolutions: the fault phase stays), until one
        is steady or MAX_TRANSIENT_MESHES are spent. Why: from some starts the impacting
        case 2 (α = 1) wanders for a while before it settles (transient chaos), and how long
        it wanders hangs on the last bits of the arithmetic: from the static deflection under
        2.5 times the drive torque, measured, it reached the steady motion (within 1e-7)
        after 199 to 419 meshes as the start torque moved by 1e-15 to 1e-12 of itself. A
        fixed transient would make the initial-condition check a matter of the platform's
        libm; the steady motion it settles on does not depend on it."""
        p = self.params
        inst = self.fmu.instantiate("CoSimulation", "paper")
        try:
            inst.enter_initialisation(0.0)
            values = self._parameters(job.omega_bar)
            values.update(T_p=start_torque, T_g=torques[1], alpha=job.alpha, mu=job.mu)
            inst.set(values)
            inst.exit_initialisation()
            x0, x_dot0 = inst.get(["x", "x_dot"])
            inst.set({"T_p": torques[0]})
            period = 2.0 * math.pi / (p.z_p * p.omega_p_for(job.omega_bar))  # [s]
            t0 = job.transient_meshes * period
            inst.do_step(0.0, t0)  # the FMU steps the transient internally
            dt = period / SAMPLES_PER_MESH
            out = np.empty((samples, 2))
            slave = inst.fmu  # the record loop on fmpy's list calls (no per-call checks)
            refs = [self.variables["x"].value_reference, self.variables["omega_p"].value_reference]
            per_revolution = SAMPLES_PER_MESH * p.z_p
            discarded, k = job.transient_meshes, 0
            while True:
                for i in range(samples):
                    out[i] = slave.getReal(refs)
                    slave.doStep(t0 + (k + i) * dt, dt)
                k += samples
                unsettled = np.max(np.abs(out[:per_revolution, 0] - out[-per_revolution:, 0]))
                if (not settle or unsettled <= SETTLED * p.b
                        or discarded + samples // SAMPLES_PER_MESH > MAX_TRANSIENT_MESHES):
                    break
                discarded += samples // SAMPLES_PER_MESH
            inst.terminate()
        finally:
            inst.free()
        return out[:, 0], out[:, 1], (x0, x_dot0), discarded

    def _speed_holding_correction(self, job: Job, omega_p: np.ndarray) -> tuple[float, float]:
        """Torque changes (ΔT_p, ΔT_g) that cancel the mean speed drift of a record.

        The x equation is forced by T_p/(r_p m_p) + T_g/(r_g m_g): keeping that at Eq. 16's
        value ties ΔT_g = −(r_g m_g)/(r_p m_p) ΔT_p. The drift of the angular momentum
        I_p ω_p + (r_p/r_g) I_g ω_g then changes by ΔT_p − (r_p/r_g) ΔT_g =
        ΔT_p (1 + m_g/m_p). At nominal-time phase x(t) does not depend on the torque level
        (the forcing is unchanged), so the friction loss is the same and one correction
        cancels the measured drift (what is left is second order, ~1e-5 rad/s²)."""
        p = self.params
        per_rev = SAMPLES_PER_MESH * p.z_p
        revolution = p.z_p * 2.0 * math.pi / (p.z_p * p.omega_p_for(job.omega_bar))
        drift = ((omega_p[-per_rev:].mean() - omega_p[:per_rev].mean())
                 / ((job.revolutions - 1) * revolution))
        inertia = p.I_p + (p.r_p / p.r_g) ** 2 * p.I_g  # referred to the pinion [kg.m2]
        d_T_p = -drift * inertia / (1.0 + p.m_g / p.m_p)
        return d_T_p, -(p.r_g * p.m_g) / (p.r_p * p.m_p) * d_T_p

    def record(self, job: Job, torques: tuple[float, float] | None = None) -> Record:
        """The job's record; with μ > 0 and no torques given, a first run measures the speed
        drift under the nominal torques and a second runs under the holding torques."""
        start = time.perf_counter()
        p = self.params
        n = job.revolutions * p.z_p * SAMPLES_PER_MESH
        nominal = (p.T_p_nominal, p.T_g_nominal)
        if torques is None:
            torques = nominal
            if job.mu > 0.0:
                _, omega, _, _ = self._run(job, nominal, nominal[0], n, settle=False)
                d_T_p, d_T_g = self._speed_holding_correction(job, omega)
                torques = (nominal[0] + d_T_p, nominal[1] + d_T_g)
        start_torque = (torques[0] if job.start is None
                        else NATIVE_START_TORQUES[job.start] * nominal[0])
        x, omega, (x0, x_dot0), discarded = self._run(job, torques, start_torque, n)
        period = mesh_period(job.omega_bar)
        tau = discarded * period + np.arange(n) * (period / SAMPLES_PER_MESH)
        f_mesh = job.omega_bar / (2.0 * math.pi)
        return Record(tau, x / p.b, f_mesh, f_mesh / p.z_p, (x0 / p.b, x_dot0 / (p.b * p.omega_e)),
                      time.perf_counter() - start,
                      holding_torques=torques if job.mu > 0.0 else None,
                      mean_omega_p=float(omega.mean()), transient_meshes=discarded)


@contextmanager
def native_engine(fmu: str | os.PathLike | None, params: GearParameters
                  ) -> Iterator[NativeEngine]:
    """A NativeEngine over the FMU, opened once (its extraction removed afterwards)."""
    from ..build import gearpair_fmu
    from ..host import open_fmu

    with (tempfile.TemporaryDirectory(prefix="gearfmu_paper_") as tmp,
          open_fmu(gearpair_fmu(fmu, Path(tmp) / "build")) as opened):
        yield NativeEngine(opened, params)


def run_jobs(engine: str, params: GearParameters, quick: bool, progress: bool,
             workers: int | None = None, fmu: str | os.PathLike | None = None
             ) -> dict[Job, Record]:
    """Every job of the paper on one engine. scipy runs on a process pool when more than one
    core is available; the native FMU is fast enough to run them one after the other."""
    from tqdm import tqdm

    if engine not in ENGINES:
        raise ValueError(f"engine = {engine!r}: allowed one of {ENGINES}")
    n_starts = (len(NATIVE_START_TORQUES) if engine == "native" else len(SCIPY_STARTS))
    # A quick run compares one other start (the last, farthest from the static deflection).
    todo = jobs(params, quick, (n_starts - 1,) if quick else tuple(range(n_starts)),
                short_other_starts=engine == "scipy")
    results: dict[Job, Record] = {}
    with tqdm(total=len(todo), desc=f"gearfmu paper ({engine})", unit="run",
              disable=not progress) as bar:
        if engine == "native":
            with native_engine(fmu, params) as native:
                held: dict[tuple[str, float], tuple[float, float] | None] = {}
                for job in todo:  # the main run of each case comes first: reuse its torques
                    record = native.record(job, held.get((job.case, job.alpha)))
                    held.setdefault((job.case, job.alpha), record.holding_torques)
                    results[job] = record
                    bar.update()
            return results
        # Longest first (cost ∝ integrated time), so that the pool's workers finish together.
        todo.sort(key=lambda j: -(j.transient_meshes + j.revolutions * params.z_p)
                  * mesh_period(j.omega_bar))
        workers = min(workers or os.cpu_count() or 1, len(todo))
        if workers <= 1:
            for job in todo:
                results[job] = scipy_record(job, params)
                bar.update()
        else:
            with multiprocessing.get_context("spawn").Pool(workers) as pool:
                for job, record in pool.imap_unordered(_scipy_worker, todo):
                    results[job] = record
                    bar.update()
    return results
