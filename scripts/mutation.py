"""Mutation testing of the modules that carry gearfmu's numbers and data: writes docs/mutation.md.

Each mutant of :data:`MUTANTS` is a small plausible bug written as an explicit source edit
(file, original snippet, mutated snippet; a mutant may edit several files, e.g. the same bug in
the C model and in its Python twin) with the test subset that should notice it. For each mutant
the script

1. applies the edit to a temporary COPY of the repository (the tracked and the new, not ignored
   files, plus dist/ with its time stamps; never the working tree), so that the package, the
   FMU sources (gearfmu.fmu_src) and the built FMUs the tests import are the copy's;
2. runs the subset there (`python -m pytest -x -q`) with a timeout; a mutated C file or variable
   table makes the test fixtures rebuild the FMUs that use it (gearfmu.build.ensure_built: an
   input newer than the FMU), linux64 only (the cross compilers are switched off: the tests
   run the host binary);
3. restores the files, their time stamps and dist/, and records the mutant as killed (the
   subset failed or timed out) or survived (it passed).

Every distinct subset is first run on the unmutated copy: a subset that fails there makes its
mutants' verdicts meaningless, so the run stops. The score is killed / (mutants - known
equivalent ones); an equivalent mutant carries the reason why no test can tell it from the
original.

    nice python scripts/mutation.py [--only NAME ...] [--timeout S] [--out docs/mutation.md]
                                    [--list] [--check] [--keep] > mutation.log
    nice python scripts/mutation.py --only NAME ... --update mutation.log > more.log
    python scripts/mutation.py --merge mutation.log more.log   # the documents from the logs

The results go to docs/mutation.md (generated: rerun the script rather than editing it) and,
as a short section, into docs/robustness.md between the markers MUTATION_BEGIN/MUTATION_END
(scripts/robustness_report.py keeps that section when it regenerates the file).
"""

from __future__ import annotations

import argparse
import os
import platform
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, replace
from datetime import datetime, timezone
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MUTATION_BEGIN = "<!-- MUTATION_BEGIN (written by scripts/mutation.py) -->"
MUTATION_END = "<!-- MUTATION_END -->"


@dataclass(frozen=True)
class Edit:
    path: str  # relative to the repository root
    original: str  # must occur exactly once in the file
    mutated: str


@dataclass(frozen=True)
class Mutant:
    name: str
    module: str  # the group the score is given for
    what: str  # the plausible bug, in words
    edits: tuple[Edit, ...]
    tests: tuple[str, ...]  # pytest paths / node ids, relative to the root
    equivalent: str = ""  # why no test can tell it from the original (then not scored)


@dataclass
class Outcome:
    mutant: Mutant
    status: str  # killed, survived, timeout, stale (snippet not found), error
    seconds: float
    detail: str = ""  # the first failing test, or why stale/error


def m(name: str, module: str, what: str, path: str, original: str, mutated: str,
      tests: tuple[str, ...], equivalent: str = "") -> Mutant:
    """A one-edit mutant."""
    return Mutant(name, module, what, (Edit(path, original, mutated),), tests, equivalent)


# ---- the test subsets (small: each runs in seconds to a minute) -----------------------------
PHYSICS = ("tests/physics/test_excitations.py", "tests/physics/test_parameters.py",
           "tests/physics/test_limits.py", "tests/physics/test_sliding_mode.py",
           "tests/physics/test_excitation_slopes.py")
ANALYSIS = ("tests/physics/test_analysis.py", "tests/physics/test_analysis_oracles.py")
SSP = ("tests/drivetrain/test_ssp.py", "tests/drivetrain/test_ssp_values.py")
#: the C gear model: its parity with the Python physics and its analytic limits on the FMU
GEAR_C = ("tests/fmu/test_native_fmu.py::test_c_right_hand_side_equals_python",
          "tests/physics/test_native_limits.py")
GEAR_FMU = ("tests/fmu/test_native_fmu.py::test_bad_values_are_rejected_before_initialisation",
            "tests/fmu/test_native_fmu.py::test_bad_inputs_are_rejected_and_the_instance_stays_"
            "usable", "tests/fmu/test_native_fmu.py::test_bad_steps_are_rejected",
            "tests/fmu/test_native_fmu.py::test_calls_out_of_sequence_are_rejected",
            "tests/fmu/test_native_fmu.py::test_get_step_set_step_is_bit_identical",
            "tests/fmu/test_native_fmu.py::test_value_references_are_looked_up_exactly",
            "tests/fmu/test_native_fmu.py::test_start_values_are_table_1",
            "tests/fmu/test_native_fmu.py::test_results_do_not_depend_on_the_communication_step",
            "tests/physics/test_native_limits.py")
COMPONENTS = ("tests/drivetrain/test_components.py", "tests/drivetrain/test_components_probe.py",
              "tests/drivetrain/test_component_oracles.py",
              "tests/drivetrain/test_component_docs.py")
KERNEL = ("tests/drivetrain/test_kernel.py",
          "tests/drivetrain/test_master.py::test_case6_halving_the_step_converges_at_the_"
          "designed_second_order", "tests/drivetrain/test_master.py::test_single_fmu_system_"
          "equals_fmpy", "tests/drivetrain/test_ssp_values.py::test_a_start_time_other_than_"
          "zero_is_read_and_applied", "tests/drivetrain/test_master_feedthrough.py",
          "tests/drivetrain/test_kernel_jacobi.py")
MASTER = (*KERNEL, "tests/drivetrain/test_master.py::test_stiff_rig_within_one_percent_of_the_"
          "reference_over_half_a_second")
STORE = ("tests/sweep/test_sweep_rows.py",
         "tests/sweep/test_resume_and_failures.py::test_resume_refuses_another_config_a_"
         "concurrent_writer_and_an_old_folder",
         "tests/sweep/test_resume_and_failures.py::test_a_folder_grows_along_its_design_only")

GEAR = "fmu_src/models/gearpair/model.c"
FW = "fmu_src/framework"
KERNEL_C = "gearfmu/drivetrain/kernel/step_kernel.c"

MUTANTS: tuple[Mutant, ...] = (
    # ---- physics ----------------------------------------------------------------------------
    m("physics-damping-1zeta", "physics", "mesh damping c_m = ζ m_e ω_e (1·ζ, not 2·ζ)",
      "gearfmu/physics/parameters.py", "return 2.0 * self.zeta_1 * self.m_e * self.omega_e",
      "return self.zeta_1 * self.m_e * self.omega_e", (*PHYSICS, GEAR_C[0])),
    m("physics-omega-e-pinion-mass", "physics", "ω_e from the pinion's mass, not m_e",
      "gearfmu/physics/parameters.py", "return math.sqrt(self.k_av / self.m_e)",
      "return math.sqrt(self.k_av / self.m_p)", PHYSICS),
    m("physics-square-wave-half", "physics", "square-wave coefficients 1/(πn) not 2/(πn)",
      "gearfmu/physics/excitations.py", "2.0 * k_1 / (math.pi * n) if n % 2 else 0.0",
      "k_1 / (math.pi * n) if n % 2 else 0.0", PHYSICS),
    m("physics-fourier-slope-no-n", "physics", "d/dθ of the Fourier sum without the factor n",
      "gearfmu/physics/excitations.py", "total = total + n * (b_n * cn - a_n * sn)",
      "total = total + (b_n * cn - a_n * sn)", PHYSICS),
    m("physics-contact-position", "physics", "contact position s_max w/(2π) not s_max w/π",
      "gearfmu/physics/excitations.py", "return s_max * (phi - TWO_PI * tooth) / math.pi",
      "return s_max * (phi - TWO_PI * tooth) / TWO_PI", PHYSICS),
    m("physics-pulse-mean", "physics", "the fault pulse's mean 2 k_3/z_p also for 'exact'",
      "gearfmu/physics/excitations.py",
      'constant = k_3 / z_p * (2.0 if pulse_mean == "paper" else 1.0)',
      'constant = k_3 / z_p * 2.0', PHYSICS),
    m("physics-excitation-power-sign", "physics", "P_exc = ½ k̇ f² + F ė (sign of the static "
      "error's work)", "gearfmu/physics/torsional.py",
      "return 0.5 * acc.k_dot * acc.f * acc.f - acc.force * acc.e_dot",
      "return 0.5 * acc.k_dot * acc.f * acc.f + acc.force * acc.e_dot", (*PHYSICS, GEAR_C[0])),
    m("physics-dyno-integral-gain", "physics", "the gear's dynamometer K_i = J ω_c (not J ω_c²)",
      "gearfmu/physics/torsional.py", "self.K_i = inertia * omega_c**2",
      "self.K_i = inertia * omega_c", (*PHYSICS, GEAR_C[0])),
    m("physics-friction-moment-sign", "physics", "the pinion's friction moment with the "
      "wrong sign", "gearfmu/physics/torsional.py", "-mu_force * l_p / self._I_p",
      "mu_force * l_p / self._I_p", (*PHYSICS, GEAR_C[0])),
    m("physics-sliding-lambda-unclipped", "physics", "λ_eq of the sliding mode not limited to "
      "[−1, 1]", "gearfmu/physics/hybrid.py",
      "return min(1.0, max(-1.0, -field.a / field.b))", "return -field.a / field.b",
      (*PHYSICS, GEAR_C[0])),
    # ---- analysis ---------------------------------------------------------------------------
    m("analysis-shared-sideband-twice", "analysis",
      "a sideband shared by two mesh harmonics counted twice in the energy ratio",
      "gearfmu/analysis.py", "side_bins = {line.bin for line in sides.values()} - set(mains)",
      "side_bins = [line.bin for line in sides.values() if line.bin not in mains]", ANALYSIS),
    m("analysis-sideband-on-main", "analysis",
      "a sideband falling on a mesh harmonic counted as sideband energy",
      "gearfmu/analysis.py", "side_bins = {line.bin for line in sides.values()} - set(mains)",
      "side_bins = {line.bin for line in sides.values()}", ANALYSIS),
    m("analysis-upper-sidebands-only", "analysis", "only the upper sidebands k f_m + j f_s",
      "gearfmu/analysis.py", "signed = sorted({s * j for j in orders for s in (-1, 1)})",
      "signed = sorted(set(orders))", ANALYSIS),
    m("analysis-rss-as-sum", "analysis", "the sideband ratio sums amplitudes, not root-sum-square",
      "gearfmu/analysis.py",
      "return float(math.sqrt(sum(line.amplitude**2 for line in sides.values())) / main)",
      "return float(sum(line.amplitude for line in sides.values()) / main)", ANALYSIS),
    m("analysis-nyquist", "analysis", "the Nyquist bin halved for odd record lengths",
      "gearfmu/analysis.py", "    if n % 2 == 0:\n        amplitude[-1] /= 2.0",
      "    if n % 2 == 1:\n        amplitude[-1] /= 2.0", ANALYSIS),
    m("analysis-crest-signed-peak", "analysis", "crest factor from max(x), not max |x|",
      "gearfmu/analysis.py", "return float(np.max(np.abs(x)) / value)",
      "return float(np.max(x) / value)", ANALYSIS),
    m("analysis-kurtosis-excess", "analysis", "Fisher's excess kurtosis instead of Pearson's",
      "gearfmu/analysis.py", "fisher=False, bias=True", "fisher=True, bias=True", ANALYSIS),
    m("analysis-noise-floor-mean", "analysis", "noise floor as the mean, not the median",
      "gearfmu/analysis.py", "return float(np.median(spectrum.amplitude[mask]))",
      "return float(np.mean(spectrum.amplitude[mask]))", ANALYSIS),
    m("analysis-line-spacing-min", "analysis", "line spacing as the lowest line, not the gcd",
      "gearfmu/analysis.py", "return float(np.gcd.reduce(bins) * spectrum.resolution)",
      "return float(np.min(bins) * spectrum.resolution)", ANALYSIS),
    # ---- FMI variable tables ----------------------------------------------------------------
    m("table-alpha-range", "fmi tables", "alpha's maximum 10 instead of 1",
      "gearfmu/fmi/gearpair_table.py",
      '"1", 0.0,\n              minimum=0.0, maximum=1.0)',
      '"1", 0.0,\n              minimum=0.0, maximum=10.0)', GEAR_FMU),
    m("table-motor-omega-unit", "fmi tables", "the motor's speed declared in rpm",
      "gearfmu/fmi/motor_table.py", 'output("omega", 201, "rotor speed", "rad/s"',
      'output("omega", 201, "rotor speed", "rpm"', SSP),
    m("table-load-law-start", "fmi tables", "the load's law start value 1 (quadratic) not 0",
      "gearfmu/fmi/load_table.py", 'integer_parameter("law", 2, "load law", _P.law, LOAD_LAWS)',
      'integer_parameter("law", 2, "load law", 1, LOAD_LAWS)', COMPONENTS),
    m("table-shaft-c-vr", "fmi tables", "the shaft damping's value reference 3 (theta_offset's)",
      "gearfmu/fmi/shaft_table.py", 'parameter("c", 2, "torsional damping"',
      'parameter("c", 3, "torsional damping"', COMPONENTS),
    # ---- SSP reader -------------------------------------------------------------------------
    m("ssp-units-inputs-only", "ssp", "connector units checked on inputs only",
      "gearfmu/drivetrain/ssp.py",
      "    if unit and var.unit and unit != var.unit:\n",
      '    if unit and var.unit and unit != var.unit and var.causality == "input":\n', SSP),
    m("ssp-start-time-ignored", "ssp", "DefaultExperiment startTime ignored",
      "gearfmu/drivetrain/ssp.py",
      'settings.start_time = _time(path, where, "startTime", experiment.get("startTime")) or 0.0',
      "settings.start_time = 0.0", SSP),
    m("ssp-last-binding-skipped", "ssp", "the last parameter binding of each component skipped",
      "gearfmu/drivetrain/ssp.py",
      'for parameter in parameter_set.findall("ssv:Parameters/ssv:Parameter", NS):',
      'for parameter in parameter_set.findall("ssv:Parameters/ssv:Parameter", NS)[:-1]:', SSP),
    m("ssp-integer-as-real", "ssp", "ssv:Integer values read as floats",
      "gearfmu/drivetrain/ssp.py", 'value, source_kind = int(text), "integer"',
      'value, source_kind = float(text), "integer"', SSP,
      equivalent="the value goes on through gearfmu.host's Variable.check, which takes an "
      "integral float for an integer variable: only an integer beyond 2**53 reads otherwise, "
      "and every integer type of an FMI 2.0 FMU (and every one the project's FMUs declare) "
      "ends at 2**31"),
    m("ssp-no-causality-clash", "ssp", "two connections driving one input accepted",
      "gearfmu/drivetrain/ssp.py", "    if target in reader.drivers:\n",
      "    if False:\n", SSP),
    m("ssp-no-connection-units", "ssp", "connection unit mismatch not checked",
      "gearfmu/drivetrain/ssp.py",
      "        raise reader.fail(where, f\"unit mismatch: {a!r} -> {b!r} ({exc})\") from None",
      "        return None", SSP),
    # ---- master -----------------------------------------------------------------------------
    m("master-time-from-zero", "master", "the master's time counted from 0, not the start time",
      "gearfmu/drivetrain/master.py",
      "self.time = self.start_time + self.steps * self.step_size",
      "self.time = self.steps * self.step_size", KERNEL),
    m("master-setup-at-zero", "master", "FMUs set up at t = 0 whatever the start time",
      "gearfmu/drivetrain/master.py", "inst.host.enter_initialisation(self.time)",
      "inst.host.enter_initialisation(0.0)", KERNEL),
    m("master-no-hermite", "master", "no Hermite correction of the step's mean angle",
      "gearfmu/drivetrain/master.py", "HERMITE = 1.0 / 6.0", "HERMITE = 0.0", MASTER),
    m("master-no-derivative-pairs", "master", "angle/speed pairs not found (unit not matched)",
      "gearfmu/drivetrain/master.py", 'q_unit == f"{unit}/s"', "q_unit == unit", MASTER),
    m("master-feedthrough-inverted", "master",
      "an output with no declared dependencies taken as not feed-through",
      "gearfmu/host/interface.py",
      'if deps is None or any(d.causality == "input" for d in deps):',
      'if deps is not None and any(d.causality == "input" for d in deps):', MASTER),
    # ---- step kernel (C) --------------------------------------------------------------------
    m("kernel-time-from-zero", "kernel", "doStep at steps·h, ignoring the start time",
      KERNEL_C, "return s->start_time + (double)s->steps * s->step;",
      "return (double)s->steps * s->step;", KERNEL),
    m("kernel-mean-is-end", "kernel", "inputs held at the end value, not the step's mean",
      KERNEL_C, "s->mean[k] = 0.5 * (s->previous[k] + guess[k]);",
      "s->mean[k] = guess[k];", MASTER),
    m("kernel-hermite-sign", "kernel", "the Hermite correction with the wrong sign",
      KERNEL_C, "s->hermite * s->step * (s->previous[j] - guess[j]);",
      "s->hermite * s->step * (guess[j] - s->previous[j]);", MASTER),
    m("kernel-converged-at-once", "kernel", "every interface pass taken as converged",
      KERNEL_C, "converged &= fabs(s->residual[k]) <= s->tolerance[k];",
      "converged &= 1;", MASTER),
    m("kernel-jacobi-not-frozen", "kernel", "lockstep reads outputs of this step (not frozen)",
      KERNEL_C, "int rc = set_inputs(s, f, NULL, s->frozen);",
      "int rc = set_inputs(s, f, NULL, s->out_values);", KERNEL),
    m("kernel-runaway-bound", "kernel", "the runaway bound ten times too large",
      KERNEL_C, "fabs(v) > s->runaway", "fabs(v) > 10.0 * s->runaway", KERNEL),
    m("kernel-first-guess", "kernel", "first guess the previous value, not the extrapolation",
      KERNEL_C, "s->guess[k] = 2.0 * s->previous[k] - s->older[k];",
      "s->guess[k] = s->previous[k];", MASTER,
      equivalent="the first guess only changes how many passes the Newton iteration needs: "
                 "it converges to the same tolerance from either start, so the results "
                 "agree to that tolerance (the pass count is not specified anywhere)"),
    # ---- sweep store ------------------------------------------------------------------------
    m("store-failed-counts-as-finished", "sweep store",
      "a failed row counted as finished (--resume never retries it)",
      "gearfmu/sweep/store.py",
      'return {i for i, s in zip(ids, status, strict=True) if s == "ok"}',
      "return set(ids)", STORE),
    m("store-design-order-lost", "sweep store", "results not ordered as the design",
      "gearfmu/sweep/store.py", 'frame.sort_values(["_order", "point_id"])',
      'frame.sort_values(["point_id"])', STORE),
    m("store-revolutions-float", "sweep store", "revolutions stored as float64, not int64",
      "gearfmu/sweep/store.py",
      'pa.int64() if name == "revolutions" else pa.float64()', "pa.float64()", STORE),
    m("store-config-not-compared", "sweep store",
      "a resumed folder's changed [run]/[signals] not refused (only a design may grow)",
      "gearfmu/sweep/store.py", 'if rest_old != rest_new or "lhs" in config.document:',
      "if False:", STORE),
    m("sweep-next-point-id", "sweep store", "each point's row written under the next point's id",
      "gearfmu/sweep/execute.py",
      "running[pool.submit(run_point, str(fmu), point.point_id, point.values,",
      "running[pool.submit(run_point, str(fmu), point.point_id[::-1], point.values,", STORE),
    # ---- gear-pair C model ------------------------------------------------------------------
    m("gear-c-damping-1zeta", "gear model (C)", "C mesh damping ζ m_e ω_e (1·ζ)", GEAR,
      "w->c_m = 2.0 * v[IX_zeta_1] * m_e * w->omega_e;",
      "w->c_m = v[IX_zeta_1] * m_e * w->omega_e;", GEAR_C),
    Mutant("gear-both-damping-1zeta", "gear model (C)",
           "1·ζ damping in the C model AND in the Python physics (parity cannot see it)",
           (Edit(GEAR, "w->c_m = 2.0 * v[IX_zeta_1] * m_e * w->omega_e;",
                 "w->c_m = v[IX_zeta_1] * m_e * w->omega_e;"),
            Edit("gearfmu/physics/parameters.py",
                 "return 2.0 * self.zeta_1 * self.m_e * self.omega_e",
                 "return self.zeta_1 * self.m_e * self.omega_e")),
           (GEAR_C[0], "tests/physics/test_native_limits.py")),
    m("gear-c-back-flank", "gear model (C)", "back-flank deflection x − b, not x + b", GEAR,
      "if (contact < 0) return x + b;", "if (contact < 0) return x - b;", GEAR_C),
    m("gear-c-fault-sign", "gear model (C)", "the fault adds stiffness instead of removing it",
      GEAR, "return w->k_av * (1.0 + sum - w->alpha * (w->pulse_constant + pulse));",
      "return w->k_av * (1.0 + sum + w->alpha * (w->pulse_constant + pulse));", GEAR_C),
    m("gear-c-static-deflection", "gear model (C)", "initial deflection T_p/(r_g k) not r_p",
      GEAR, "w->T_p / (w->r_p * k_mean);", "w->T_p / (w->r_g * k_mean);", GEAR_FMU),
    m("gear-c-friction-arm", "gear model (C)", "the friction arm moves the wrong way", GEAR,
      "return w->arm0 + w->s_max * tooth_phase(phi, tooth) / PI;",
      "return w->arm0 - w->s_max * tooth_phase(phi, tooth) / PI;", GEAR_C),
    m("gear-c-dyno-gain", "gear model (C)", "dynamometer K_p = J ω_c (not 2 J ω_c)", GEAR,
      "w->K_p = 2.0 * inertia * omega_c;", "w->K_p = inertia * omega_c;", GEAR_C),
    m("gear-c-gear-speed-radius", "gear model (C)", "ω_g = (r_p ω_p − q̇)/r_p (the pinion's "
      "radius)", GEAR, "return (w->r_p * y[S_OMEGA_P] - y[S_Q_DOT]) / w->r_g;",
      "return (w->r_p * y[S_OMEGA_P] - y[S_Q_DOT]) / w->r_p;", GEAR_C),
    m("gear-c-gear-inertia", "gear model (C)", "the gear's acceleration over I_p, not I_g",
      GEAR, "d->a_g = (w->r_g * d->force - d->T_load) / w->I_g;",
      "d->a_g = (w->r_g * d->force - d->T_load) / w->I_p;", GEAR_C),
    # ---- component C models -----------------------------------------------------------------
    m("shaft-c-damping-double", "components (C)", "shaft damping torque 2 c Δω",
      "fmu_src/models/shaft/model.c",
      "const double torque = w->k * twist + w->c * (w->omega_a - w->omega_b);",
      "const double torque = w->k * twist + 2.0 * w->c * (w->omega_a - w->omega_b);",
      COMPONENTS),
    m("motor-c-back-emf", "components (C)", "back-emf 2 k_t ω", "fmu_src/models/motor/model.c",
      "dy[S_I] = (u - w->R * i - w->k_t * omega) / w->L;",
      "dy[S_I] = (u - w->R * i - 2.0 * w->k_t * omega) / w->L;", COMPONENTS),
    m("load-c-dyno-sign", "components (C)", "the dynamometer's P term with the wrong sign",
      "fmu_src/models/load/model.c", "w->K_p * (omega - w->omega_set)",
      "w->K_p * (w->omega_set - omega)", COMPONENTS),
    Mutant("load-both-dyno-half-gain", "components (C)",
           "the dynamometer's K_p halved in the C load AND in its Python twin",
           (Edit("fmu_src/models/load/model.c", "w->K_p * (omega - w->omega_set)",
                 "0.5 * w->K_p * (omega - w->omega_set)"),
            Edit("gearfmu/physics/components.py", "p.K_p * (omega - omega_set)",
                 "0.5 * p.K_p * (omega - omega_set)")), COMPONENTS),
    Mutant("motor-both-viscous-double", "components (C)",
           "the motor's viscous loss 2 c_v ω in C AND Python (torque and loss integral)",
           (Edit("fmu_src/models/motor/model.c",
                 "dy[S_OMEGA] = (torque - w->c_v * omega - w->T_shaft) / w->J;",
                 "dy[S_OMEGA] = (torque - 2.0 * w->c_v * omega - w->T_shaft) / w->J;"),
            Edit("fmu_src/models/motor/model.c", "dy[S_E_VISC] = w->c_v * omega * omega;",
                 "dy[S_E_VISC] = 2.0 * w->c_v * omega * omega;"),
            Edit("gearfmu/physics/components.py",
                 "(p.k_t * i + motor_ripple(p, y[0])[0] - p.c_v * omega - T_shaft) / p.J",
                 "(p.k_t * i + motor_ripple(p, y[0])[0] - 2 * p.c_v * omega - T_shaft) / p.J"),
            Edit("gearfmu/physics/components.py", "p.c_v * omega * omega, T_shaft * omega]",
                 "2 * p.c_v * omega * omega, T_shaft * omega]")), COMPONENTS),
    # ---- C framework ------------------------------------------------------------------------
    m("framework-no-max-check", "framework (C)", "a value above its maximum accepted",
      f"{FW}/fmu_calls.c", "(var->has_max && value > var->max)",
      "(var->has_max && value > 2.0 * var->max + 1.0)", GEAR_FMU),
    m("framework-no-time-check", "framework (C)", "doStep at a wrong communication point accepted",
      f"{FW}/fmu_fmi2.c", "fabs(currentCommunicationPoint - c->t) > tol)",
      "fabs(currentCommunicationPoint - c->t) > 1e300)", GEAR_FMU),
    m("framework-dopri-weight", "framework (C)", "a DOPRI5 weight 35/385 instead of 35/384",
      f"{FW}/fmu_integrator.c", "#define A71 (35.0 / 384.0)", "#define A71 (35.0 / 385.0)",
      COMPONENTS),
    m("framework-crc-no-final-xor", "framework (C)",
      "the state CRC-32 without its final xor (self-consistent, not zlib's)",
      f"{FW}/fmu_crc32.h", "return crc ^ 0xFFFFFFFFu;", "return crc;",
      ("tests/robustness/test_state_integrity.py",)),
)


# ---- the temporary copy -------------------------------------------------------------------------
def repository_files(root: Path) -> list[str]:
    """The tracked files and the new ones git does not ignore (uncommitted tests included)."""
    out = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
                         cwd=root, capture_output=True, check=True).stdout
    return [p for p in out.decode().split("\0") if p and (root / p).is_file()]


def make_copy(root: Path, work: Path) -> Path:
    """A copy of the repository under work/repo (time stamps kept), with dist/, and
    gearfmu/fmu_src linked to fmu_src/ so that gearfmu.fmu_src is the copy's (the editable
    install would otherwise map it to the working tree)."""
    copy = work / "repo"
    for rel in repository_files(root):
        target = copy / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(root / rel, target)
    if (root / "dist").is_dir():
        shutil.copytree(root / "dist", copy / "dist", copy_function=shutil.copy2)
    link = copy / "gearfmu" / "fmu_src"
    if not link.exists():
        link.symlink_to(Path("..") / "fmu_src", target_is_directory=True)
    return copy


def environment(copy: Path, work: Path) -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(copy), *filter(None, [env.get("PYTHONPATH")])])
    env["GEARFMU_CACHE"] = str(work / "kernel-cache")
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    # linux64 only: the tests run the host binary; cross builds would only cost time
    env["CC_WIN64"] = env["CC_AARCH64"] = str(work / "no-cross-compiler")
    return env


def snapshot(folder: Path) -> dict[str, tuple[int, int]]:
    if not folder.is_dir():
        return {}
    return {str(p.relative_to(folder)): (p.stat().st_mtime_ns, p.stat().st_size)
            for p in folder.rglob("*") if p.is_file()}


def restore_dist(copy: Path, pristine: Path) -> None:
    if snapshot(copy / "dist") != snapshot(pristine):
        shutil.rmtree(copy / "dist", ignore_errors=True)
        shutil.copytree(pristine, copy / "dist", copy_function=shutil.copy2)


def stale_snippets(root: Path = ROOT, mutants: tuple[Mutant, ...] = MUTANTS) -> list[str]:
    """The edits whose original snippet does not occur exactly once in root (or that change
    nothing): each is a mutant to update after the code moved on."""
    problems = []
    for mutant in mutants:
        for edit in mutant.edits:
            path = root / edit.path
            count = path.read_text(encoding="utf-8").count(edit.original) if path.is_file() else 0
            if count != 1 or edit.original == edit.mutated:
                problems.append(f"{mutant.name}: {edit.path}: the original occurs {count} times"
                                if count != 1 else f"{mutant.name}: the edit changes nothing")
    return problems


def run_tests(copy: Path, env: dict[str, str], tests: tuple[str, ...], timeout: float
              ) -> tuple[str, str]:
    """(status, detail): passed, failed (with the first failing test), timeout or error."""
    command = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider",
               "-o", "addopts=", *tests]
    # a session of its own: a timeout ends pytest and whatever it started (pool workers)
    process = subprocess.Popen(command, cwd=copy, env=env, stdout=subprocess.PIPE,
                               stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        text, _ = process.communicate(timeout=timeout)
    except BaseException as exc:  # the timeout, or this run stopped (Ctrl-C, SIGTERM)
        os.killpg(process.pid, signal.SIGKILL)
        process.communicate()
        if isinstance(exc, subprocess.TimeoutExpired):
            return "timeout", f"no result within {timeout:.0f} s"
        raise
    done = subprocess.CompletedProcess(command, process.returncode, text, "")
    if done.returncode == 0:
        return "passed", ""
    if done.returncode == 1:
        first = re.search(r"^(?:FAILED|ERROR) (.+?)(?: - .*)?$", text, re.MULTILINE)
        return "failed", first.group(1) if first else text.strip().splitlines()[-1][:200]
    tail = text.strip().splitlines()[-3:] if text.strip() else ["(no output)"]
    return "error", f"pytest exit code {done.returncode}: {' / '.join(tail)[:300]}"


def apply(copy: Path, mutant: Mutant) -> dict[Path, tuple[str, os.stat_result]]:
    """Write the mutant's edits; returns what to restore. KeyError: a snippet is not found
    exactly once (the code changed since the mutant was written: a stale mutant)."""
    saved: dict[Path, tuple[str, os.stat_result]] = {}
    texts: dict[Path, str] = {}
    for edit in mutant.edits:
        path = copy / edit.path
        if path not in texts:
            texts[path] = path.read_text(encoding="utf-8")
            saved[path] = (texts[path], path.stat())
        count = texts[path].count(edit.original)
        if count != 1:
            raise KeyError(f"{edit.path}: the original snippet occurs {count} times")
        texts[path] = texts[path].replace(edit.original, edit.mutated)
    now = time.time()
    for path, text in texts.items():
        path.write_text(text, encoding="utf-8")
        os.utime(path, (now, now))  # newer than every built FMU: a C edit is rebuilt
    return saved


def restore(saved: dict[Path, tuple[str, os.stat_result]]) -> None:
    for path, (text, stat) in saved.items():
        path.write_text(text, encoding="utf-8")
        os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns))


def run_mutants(mutants: list[Mutant], timeout: float, root: Path = ROOT, keep: bool = False,
                baseline: bool = True, log=print) -> list[Outcome]:
    work = Path(tempfile.mkdtemp(prefix="gearfmu-mutation-"))
    try:
        copy = make_copy(root, work)
        env = environment(copy, work)
        if baseline:
            for tests in dict.fromkeys(mu.tests for mu in mutants):
                started = time.perf_counter()
                status, detail = run_tests(copy, env, tests, 4 * timeout)
                log(f"baseline {' '.join(tests)[:90]}: {status} "
                    f"({time.perf_counter() - started:.0f} s)")
                if status != "passed":
                    raise RuntimeError(f"the unmutated copy fails {' '.join(tests)}: {detail}")
        pristine = work / "dist.pristine"
        if (copy / "dist").is_dir():
            shutil.copytree(copy / "dist", pristine, copy_function=shutil.copy2)
        outcomes = []
        for k, mutant in enumerate(mutants, 1):
            started = time.perf_counter()
            try:
                saved = apply(copy, mutant)
            except KeyError as exc:
                outcomes.append(Outcome(mutant, "stale", 0.0, str(exc)))
                log(f"[{k}/{len(mutants)}] {mutant.name}: STALE ({exc})")
                continue
            try:
                status, detail = run_tests(copy, env, mutant.tests, timeout)
            finally:
                restore(saved)
                if pristine.is_dir():
                    restore_dist(copy, pristine)
            verdict = {"failed": "killed", "passed": "survived"}.get(status, status)
            outcomes.append(Outcome(mutant, verdict, time.perf_counter() - started, detail))
            log(f"[{k}/{len(mutants)}] {mutant.name}: {verdict.upper()} "
                f"({outcomes[-1].seconds:.0f} s) {detail}")
        return outcomes
    finally:
        if keep:
            log(f"kept {work}")
        else:
            shutil.rmtree(work, ignore_errors=True)


# ---- the score and the report -------------------------------------------------------------------
def is_killed(o: Outcome) -> bool:
    return o.status in ("killed", "timeout")


def score(outcomes: list[Outcome]) -> tuple[int, int]:
    """(killed, scored): equivalent mutants, stale ones and errors are not scored."""
    scored = [o for o in outcomes if not o.mutant.equivalent and o.status not in ("stale",
                                                                                   "error")]
    return sum(is_killed(o) for o in scored), len(scored)


def render(outcomes: list[Outcome], elapsed: float, command: str,
           revived: list[tuple[Outcome, Outcome]] = ()) -> str:
    """The report; `revived`: (earlier, now) of the mutants that survived an earlier run and
    were killed when rerun (after a test was added for them)."""
    killed, scored = score(outcomes)
    lines = [
        "# Mutation testing", "",
        f"Generated by `{command}` (do not edit; rerun it). "
        f"{datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC, {platform.machine()}, "
        f"{sum(o.seconds for o in outcomes) / 60:.0f} min of mutant runs"
        + (f", {elapsed / 60:.0f} min in all." if elapsed else "."), "",
        "Each mutant is a small plausible bug, written as an explicit edit in "
        "`scripts/mutation.py` (file, original snippet, mutated snippet, the related test "
        "subset), applied to a temporary copy of the repository; the FMUs are rebuilt where a "
        "C file or a variable table changed. *Killed*: the subset failed (or hung past the "
        "timeout); *survived*: it passed. Equivalent mutants (no test can tell them from the "
        "original; the reason is given) are not scored.", "",
        "As a habit: a new module that carries numbers or data gets its mutants in the table "
        "(with the tests meant to notice them); `--check` says which snippets the code no "
        "longer holds (after a refactoring; `GEARFMU_MUTATION_CHECK=1` makes "
        "tests/physics/test_mutation_script.py check it too); a survivor gets a test that "
        "fails on it (`--only NAME --tests NEW_TEST` shows that test alone killing it), or "
        "the reason it is equivalent; `--only NAME ... --update LOG` reruns some mutants and "
        "merges them into an earlier run's log (this script's output), `--merge LOG ...` "
        "writes these documents from several runs' logs.", "",
        "Parity is not an oracle: a bug made both in a C model and in its Python twin passes "
        "the tests that compare the two (`tests/fmu/test_native_fmu.py::test_c_right_hand_"
        "side_equals_python`, `tests/drivetrain/test_components_probe.py`, the co-simulation "
        "against the monolithic reference of the same equations). The `*-both-*` mutants "
        "plant such bugs; beside each parity test stands a closed form the FMU itself must "
        "meet: `tests/physics/test_native_limits.py` (the forced linear mesh, the static "
        "deflection), `tests/drivetrain/test_component_oracles.py` (the critically damped "
        "dynamometer, the RL armature with back-emf) and the analytic limits and energy "
        "balances of `tests/drivetrain/test_components.py`.", "",
        f"**Score: {killed} of {scored} killed ({100 * killed / max(scored, 1):.0f} %).**", "",
        "| module | mutants | killed | survived | equivalent |", "|---|---:|---:|---:|---:|",
    ]
    for module in dict.fromkeys(o.mutant.module for o in outcomes):
        group = [o for o in outcomes if o.mutant.module == module]
        eq = [o for o in group if o.mutant.equivalent]
        live = [o for o in group if not o.mutant.equivalent]
        lines.append(f"| {module} | {len(group)} | {sum(is_killed(o) for o in live)} | "
                     f"{sum(o.status == 'survived' for o in live)} | {len(eq)} |")
    survivors = [o for o in outcomes if o.status == "survived" and not o.mutant.equivalent]
    lines += ["", "## Survivors", ""]
    lines += [f"- `{o.mutant.name}` ({o.mutant.edits[0].path}): {o.mutant.what}"
              for o in survivors] or ["None."]
    others = [o for o in outcomes if o.status in ("stale", "error")]
    if others:
        lines += ["", "Not scored (a snippet no longer in the code, or the subset could not "
                  "run):", ""]
        lines += [f"- `{o.mutant.name}`: {o.status}: {o.detail}" for o in others]
    if revived:
        lines += ["", "## Survivors of an earlier run, killed since", "",
                  "Each survived the earlier run; the test written for it (or, for a C "
                  "mutant that the 1:1 paper pair hid, the test run on a 2:1 pair) kills it:",
                  ""]
        lines += [f"- `{new.mutant.name}`: {new.mutant.what}: killed by {new.detail}"
                  for _, new in revived]
    lines += ["", "## Equivalent mutants", ""]
    lines += [f"- `{o.mutant.name}` ({o.status}): {o.mutant.equivalent}"
              for o in outcomes if o.mutant.equivalent] or ["None."]
    lines += ["", "## Every mutant", "",
              "| mutant | file(s) | bug | verdict | first failing test | s |",
              "|---|---|---|---|---|---:|"]
    for o in outcomes:
        files = ", ".join(dict.fromkeys(f"`{e.path}`" for e in o.mutant.edits))
        detail = o.detail.replace("|", "\\|")
        lines.append(f"| `{o.mutant.name}` | {files} | {o.mutant.what} | {o.status} | "
                     f"{detail} | {o.seconds:.0f} |")
    lines.append("")
    return "\n".join(lines)


def summary_section(outcomes: list[Outcome], report: str) -> str:
    """The short section for docs/robustness.md (between the markers)."""
    killed, scored = score(outcomes)
    survivors = [o.mutant.name for o in outcomes
                 if o.status == "survived" and not o.mutant.equivalent]
    equivalent = [o.mutant.name for o in outcomes if o.mutant.equivalent]
    return "\n".join([
        MUTATION_BEGIN, "## Mutation testing", "",
        f"`scripts/mutation.py` plants {len(outcomes)} explicit mutants in the physics, the "
        "analysis, the FMI tables, the SSP reader, the master, the step kernel, the sweep "
        "store and the C models and framework, each in a temporary copy of the repository, "
        f"and runs the related tests: **{killed} of {scored} killed "
        f"({100 * killed / max(scored, 1):.0f} %)**; survivors: "
        f"{', '.join(f'`{s}`' for s in survivors) or 'none'}; equivalent (not scored): "
        f"{', '.join(f'`{s}`' for s in equivalent) or 'none'}. Every mutant, its verdict and "
        f"the test that killed it: [{report}]({report}).", MUTATION_END])


def kept_section(old_text: str, new_text: str) -> str:
    """new_text with the mutation section of old_text appended (scripts/robustness_report.py
    regenerates docs/robustness.md and keeps this script's section so)."""
    pattern = re.compile(re.escape(MUTATION_BEGIN) + ".*?" + re.escape(MUTATION_END), re.S)
    found = pattern.search(old_text)
    if found is None or pattern.search(new_text):
        return new_text
    return new_text.rstrip("\n") + "\n\n" + found.group(0) + "\n"


def write_robustness_section(path: Path, section: str) -> None:
    """Replace the marked section of docs/robustness.md, or append it."""
    text = path.read_text(encoding="utf-8") if path.is_file() else ""
    pattern = re.compile(re.escape(MUTATION_BEGIN) + ".*?" + re.escape(MUTATION_END), re.S)
    if pattern.search(text):
        text = pattern.sub(lambda _: section, text)
    else:
        text = text.rstrip("\n") + "\n\n" + section + "\n"
    path.write_text(text, encoding="utf-8")


LOG_LINE = re.compile(r"^\[\d+/\d+\] (\S+): (KILLED|SURVIVED|TIMEOUT|ERROR|STALE) "
                      r"(?:\((\d+) s\) ?(.*)|\((.*)\))$")


def outcomes_of_log(path: Path) -> dict[str, Outcome]:
    """The verdicts a run printed (its log, one line per mutant), by mutant name; mutants no
    longer in the table are dropped."""
    known = {mu.name: mu for mu in MUTANTS}
    found: dict[str, Outcome] = {}
    for line in path.read_text(encoding="utf-8").splitlines():
        hit = LOG_LINE.match(line)
        if hit and hit.group(1) in known:
            seconds, detail = float(hit.group(3) or 0), hit.group(4) or hit.group(5) or ""
            found[hit.group(1)] = Outcome(known[hit.group(1)], hit.group(2).lower(), seconds,
                                          detail)
    return found


def merged(logs: list[Path]) -> tuple[list[Outcome], list[tuple[Outcome, Outcome]]]:
    """The verdicts of several runs' logs, later ones overriding, in table order; and the
    (earlier, later) pairs of the mutants a later log killed after an earlier one let them
    survive. SystemExit if a mutant of the table is in none of the logs."""
    verdicts: dict[str, Outcome] = {}
    revived: dict[str, tuple[Outcome, Outcome]] = {}
    for log in logs:
        for name, outcome in outcomes_of_log(log).items():
            before = verdicts.get(name)
            if before is not None and before.status == "survived" and is_killed(outcome):
                revived[name] = (before, outcome)
            verdicts[name] = outcome
    missing = [mu.name for mu in MUTANTS if mu.name not in verdicts]
    if missing:
        raise SystemExit(f"mutation: no verdict in the logs for {', '.join(missing)}")
    return [verdicts[mu.name] for mu in MUTANTS], [revived[n] for n in revived]


def write_documents(args, outcomes: list[Outcome], revived: list[tuple[Outcome, Outcome]],
                    elapsed: float, command: str) -> int:
    killed, scored = score(outcomes)
    print(f"score: {killed} of {scored} killed ({100 * killed / max(scored, 1):.1f} %)")
    args.out.write_text(render(outcomes, elapsed, command, revived), encoding="utf-8")
    report = os.path.relpath(args.out, args.robustness.parent)
    write_robustness_section(args.robustness, summary_section(outcomes, report))
    print(f"wrote {args.out} and the mutation section of {args.robustness}")
    return 0 if killed == scored else 1


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--only", nargs="+", metavar="NAME", help="run only these mutants")
    parser.add_argument("--timeout", type=float, default=240.0,
                        help="seconds per mutant's test subset (default 240)")
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "mutation.md")
    parser.add_argument("--robustness", type=Path, default=ROOT / "docs" / "robustness.md",
                        help="the file whose mutation section is updated")
    parser.add_argument("--tests", nargs="+", metavar="TEST",
                        help="run these tests instead of each mutant's subset (with --only: "
                             "e.g. to see that one new test alone kills a mutant)")
    parser.add_argument("--list", action="store_true", help="list the mutants and exit")
    parser.add_argument("--check", action="store_true",
                        help="only check that every original snippet occurs once, and exit")
    parser.add_argument("--keep", action="store_true", help="keep the temporary copy")
    parser.add_argument("--update", type=Path, metavar="LOG",
                        help="with --only: merge the new verdicts into those of an earlier "
                             "run's log (this script's output) and rewrite the documents")
    parser.add_argument("--merge", nargs="+", type=Path, metavar="LOG",
                        help="run nothing: merge the verdicts of these logs (later ones "
                             "override earlier ones) and rewrite the documents")
    parser.add_argument("--no-baseline", action="store_true",
                        help="skip the runs of the subsets on the unmutated copy")
    args = parser.parse_args(argv)
    mutants = list(MUTANTS)
    if args.only:
        unknown = set(args.only) - {mu.name for mu in MUTANTS}
        if unknown:
            print(f"unknown mutant(s): {', '.join(sorted(unknown))}", file=sys.stderr)
            return 2
        mutants = [mu for mu in MUTANTS if mu.name in args.only]
    if args.tests:
        if not args.only:
            print("--tests needs --only", file=sys.stderr)
            return 2
        mutants = [replace(mu, tests=tuple(args.tests)) for mu in mutants]
    if args.check:
        problems = stale_snippets(ROOT, tuple(mutants))
        for problem in problems:
            print(problem)
        print(f"{len(mutants)} mutants, {len(problems)} stale")
        return 1 if problems else 0
    if args.list:
        for mu in mutants:
            print(f"{mu.name:34s} {mu.module:16s} {mu.what}")
        return 0
    if args.merge:
        return write_documents(args, *merged(args.merge), elapsed=0.0,
                               command="nice python scripts/mutation.py > LOG` (a full run), "
                                       "`--only` the survivors and the new mutants, and "
                                       "`--merge LOG ...")
    # a SIGTERM (e.g. a kill of this run) unwinds like Ctrl-C: the temporary copy is removed
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    started = time.perf_counter()
    try:
        outcomes = run_mutants(mutants, args.timeout, keep=args.keep,
                               baseline=not args.no_baseline,
                               log=lambda s: print(s, flush=True))
    except RuntimeError as exc:
        print(f"mutation: {exc}", file=sys.stderr)
        return 2
    killed, scored = score(outcomes)
    print(f"score: {killed} of {scored} killed ({100 * killed / max(scored, 1):.1f} %)")
    for o in outcomes:
        if o.status == "survived" and not o.mutant.equivalent:
            print(f"survived: {o.mutant.name}: {o.mutant.what}")
    command = "nice python scripts/mutation.py"
    revived: list[tuple[Outcome, Outcome]] = []
    if args.update:
        earlier = outcomes_of_log(args.update)
        fresh = {o.mutant.name: o for o in outcomes}
        missing = [mu.name for mu in MUTANTS if mu.name not in fresh and mu.name not in earlier]
        if missing:
            print(f"not in {args.update} and not run now: {', '.join(missing)}",
                  file=sys.stderr)
            return 2
        revived = [(earlier[n], o) for n, o in fresh.items()
                   if n in earlier and earlier[n].status == "survived" and is_killed(o)]
        outcomes = [fresh.get(mu.name) or earlier[mu.name] for mu in MUTANTS]
        command += ", then --only the survivors and the new mutants --update LOG"
    elif args.only:  # a partial run does not rewrite the documents
        return 0 if killed == scored else 1
    return write_documents(args, outcomes, revived, time.perf_counter() - started, command)

if __name__ == "__main__":
    sys.exit(main())
