"""The `gearfmu` command: parses arguments, calls the library, prints, sets the exit code.

Exit codes: 0 success; 1 a run or check failed (or an unexpected internal error); 2 a user
error (bad arguments, missing file, unknown variable, value the FMU rejects). Errors are
reported as one line on stderr; `gearfmu --traceback ...` shows the full traceback instead.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import NoReturn

EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error message instead of usage + message."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _positive_int(text: str) -> int:
    """argparse type of a count: a whole number ≥ 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text!r} must be at least 1")
    return value


def _simulate_command(args: argparse.Namespace) -> int:
    from . import simulate as sim

    experiment = sim.Experiment(
        stop_time=args.stop_time, step=args.step, output_interval=args.output_interval,
        parameters=sim.assignments(args.param), inputs=sim.assignments(args.input),
        input_csv=args.input_csv, load=args.load, speed=args.speed,
    )
    out = sim.simulate_to_files(args.fmu, experiment, out_dir=args.out, settle=args.settle)
    r = out.result
    print(f"wrote {out.csv} ({len(r.time)} samples of {len(r.outputs)} outputs, "
          f"t = 0…{r.stop_time:g} s, step {r.step:g} s)")
    print(f"wrote {out.metadata} (units, settings)")
    print(f"wrote {out.figure}")
    for line in _steady_state_summary(out):
        print(line)
    return EXIT_OK


def _steady_state_summary(out) -> list[str]:
    """The analysed record in a few lines: span, speed, excitation frequency, x range and
    indicators (all of the record, not of the start transient)."""
    s = out.spectrum
    line = s.line(s.f_mesh)
    at_mesh = "above Nyquist" if line is None else f"{line * 1e6:.4f} µm"
    source = "z_p omega_p0/2pi, nominal-time phase" if s.nominal_time_phase else "z_p |omega_p|/2pi"
    lines = [f"steady state {s.t_start:.4g}…{s.t_end:.4g} s ({s.revolutions} revolutions): "
             f"mean omega_p = {s.mean_omega_p:.2f} rad/s, mesh {s.f_mesh:.2f} Hz ({source}), "
             f"x = {s.x.min() * 1e6:.3f}…{s.x.max() * 1e6:.3f} µm, |X(f_mesh)| = {at_mesh}"]
    if s.reversed:
        lines.append("note: the pinion turns backwards (mean omega_p < 0); the lines are at "
                     "the frequencies of |omega_p|")
    from dataclasses import asdict

    from .indicators import printout
    from .simulate import record_indicators

    ind = record_indicators(out.result, s)
    lines.append(f"indicators: {printout(asdict(ind))}")
    return lines


def _short(value: object, limit: int = 160) -> str:
    text = " ".join(str(value).split())
    return text if len(text) <= limit else text[: limit - 1] + "…"


def _paper(args: argparse.Namespace) -> int:
    from . import paper  # heavy: imported only for this command

    out = Path(args.out)
    report = paper.reproduce(out, engine=args.engine, quick=args.quick, fmu=args.fmu)
    for check in report.checks:
        print(f"{'PASS' if check.passed else 'FAIL'}  {check.name}")
        if not check.passed:
            print(f"      {_short(check.description)}")
            print(f"      measured {_short(check.measured)}; threshold {_short(check.threshold)}")
    failed = sum(not check.passed for check in report.checks)
    print(f"{len(report.checks) - failed} passed, {failed} failed ({report.engine} engine, "
          f"{report.elapsed_s:.1f} s); figures and report.json in {out}")
    return EXIT_FAILED if failed else EXIT_OK


def _build(args: argparse.Namespace) -> int:
    from . import build  # needs the C toolchain: imported only for this command

    unknown = [name for name in args.only or () if name not in build.REGISTRY]
    if unknown:
        print(f"gearfmu build: error: unknown FMU {', '.join(unknown)} (registered: "
              f"{', '.join(build.REGISTRY)})", file=sys.stderr)
        return EXIT_USAGE
    try:
        build.build(args.only, args.out)  # prints what it built, and each platform it skipped
    except build.BuildError as exc:  # compiler output included: several lines on purpose
        print(f"gearfmu build: error: {exc}", file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK


def _sweep(args: argparse.Namespace) -> int:
    from . import sweep  # pandas, pyarrow, dask: imported only for this command

    if args.config == "report":  # gearfmu sweep report DIR
        if args.folder is None:
            raise ValueError("gearfmu sweep report needs the results folder: "
                             "gearfmu sweep report DIR")
        figure = sweep.draw_summary(args.folder)
        print(sweep.indicator_table(args.folder))
        print(f"wrote {figure}" if figure else f"no finished point in {args.folder} yet")
        return EXIT_OK
    if args.folder is not None:
        raise ValueError(f"unexpected argument {args.folder!r} (the output folder is --out)")
    config = sweep.load_config(args.config)  # every config error before anything runs
    import warnings

    def one_line(message, *_args, **_kwargs) -> None:  # a repaired part: one line
        print(f"gearfmu sweep: warning: {message}", file=sys.stderr)

    try:
        with warnings.catch_warnings():
            warnings.showwarning = one_line
            summary = sweep.run_sweep(config, args.out, workers=args.workers,
                                      scheduler=args.scheduler, resume=args.resume)
    except sweep.SweepError as exc:  # stopped (a dead worker, a lost scheduler): rows kept
        print(f"gearfmu sweep: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return EXIT_FAILED
    print(f"{summary.computed} points computed ({summary.failed} failed), {summary.skipped} "
          f"already done, of {summary.total}; {summary.elapsed_s:.1f} s on {summary.executor}")
    print(f"results in {summary.out} (load with gearfmu.sweep.load_results)"
          + (f"; summary figure {summary.figure}" if summary.figure else ""))
    return EXIT_FAILED if summary.failed else EXIT_OK


def _system(args: argparse.Namespace) -> int:
    import json

    from .build import BuildError
    from .drivetrain import events, runner, ssp

    if args.action == "pack":
        print(f"wrote {ssp.pack(args.system, args.out)}")
        return EXIT_OK
    if args.action in ("init", "new"):
        from .drivetrain import rigfile

        if args.action == "new":
            print(f"wrote {rigfile.new_rig(args.folder)}")
        else:
            print(f"wrote {rigfile.initialise(args.system)}")
        return EXIT_OK
    if args.action in ("examples", "reference"):
        from .drivetrain import cases

        if args.action == "examples":
            for ssd in cases.write_examples(args.out):
                print(f"wrote {ssd.parent}")
            return EXIT_OK
        if args.case not in cases.CASES:
            print(f"gearfmu system reference: error: unknown case {args.case!r} (one of "
                  f"{', '.join(cases.CASES)})", file=sys.stderr)
            return EXIT_USAGE
        print(f"wrote {cases.plot_reference(args.case, args.out, args.stop)}")
        return EXIT_OK
    try:
        result = runner.run(args.system, args.out, step=args.step, stop=args.stop,
                            scheme=args.scheme, plot=tuple(args.plot or ()),
                            progress=not args.quiet, output_interval=args.output_interval,
                            max_steps=args.max_steps, engine=args.engine, strict=args.strict,
                            tolerance=args.tolerance, min_step=args.min_step,
                            max_step=args.max_step, format=args.format,
                            mode=args.mode, rtol=args.rtol, atol=args.atol,
                            interpolation=args.interpolation, method=args.method)
    except runner.DivergenceError as exc:
        print(f"gearfmu system run: diverged: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except BuildError as exc:  # the master's step kernel could not be compiled
        print(f"gearfmu system run: error: {exc}", file=sys.stderr)
        return EXIT_FAILED
    if args.mode == "me":  # iterations: the right-hand side evaluations
        print(f"wrote {result.results} ({len(result.time)} rows; {result.steps} integrator "
              f"steps, {result.iterations} evaluations, {result.wall_time:.2f} s wall, "
              f"{result.real_time_factor or 0:.3g}x real time)")
    else:
        print(f"wrote {result.results} ({len(result.time)} rows of {result.steps} steps, "
              f"{result.wall_time:.2f} s wall, {result.real_time_factor or 0:.3g}x real time, "
              f"{result.dostep_time / result.wall_time:.0%} of it in the FMUs' doStep)")
    print(f"wrote {result.summary}" + (f" and {result.figure}" if result.figure else ""))
    for name, stats in json.loads(result.summary.read_text())["discrete"].items():
        print(events.summary_line(name, stats))
    return EXIT_OK


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="gearfmu", description="Nonlinear gear-pair vibration FMUs.")
    parser.add_argument("--traceback", action="store_true",
                        help="show the full traceback of an error")
    commands = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = commands.add_parser("simulate", help="run an FMU; write CSV, units sidecar and figure",
                            description="Run a gear-pair FMU with fmpy. Writes <FMU>.csv "
                            "(time and every output), <FMU>.json (units, settings) and <FMU>.png "
                            "(x, F_mesh and the steady-state spectrum of x with the mesh "
                            "frequency and its sidebands) to --out.")
    p.add_argument("fmu", metavar="FMU", help="path of the FMU, e.g. dist/GearPair.fmu")
    p.add_argument("--stop-time", type=float, metavar="S",
                   help="end of the run [s] (default: the FMU's DefaultExperiment)")
    p.add_argument("--step", type=float, metavar="S",
                   help="communication step [s] (default: the FMU's DefaultExperiment)")
    p.add_argument("--output-interval", type=float, metavar="S",
                   help="sample spacing of the results, a multiple of the step (default: step)")
    p.add_argument("--settle", type=float, metavar="S",
                   help="transient discarded before the spectrum [s] (default: 0.6 x stop time)")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="parameter start value, e.g. --param phase_source=1 (repeatable)")
    p.add_argument("--input", action="append", default=[], metavar="NAME=VALUE",
                   help="constant input, e.g. --input alpha=0.2 (repeatable)")
    p.add_argument("--input-csv", metavar="FILE",
                   help="time-varying inputs: CSV with columns time,<input>,...")
    p.add_argument("--speed", type=float, metavar="RAD/S",
                   help="pinion speed omega_p0 [rad/s]; with --hold-speed the held speed")
    load = p.add_mutually_exclusive_group()
    load.add_argument("--hold-speed", dest="load", action="store_const", const="hold",
                      help="hold the speed with the dynamometer load (load_control=1, the "
                      "default of GearPair.fmu) at --speed or omega_p0, for any alpha and mu")
    load.add_argument("--free", dest="load", action="store_const", const="free",
                      help="the paper's free pair: T_g as given (load_control=0)")
    p.add_argument("--out", default="out", metavar="DIR", help="output directory (default: out)")
    p.set_defaults(handler=_simulate_command)

    p = commands.add_parser("paper", help="reproduce the paper's figures and checks",
                            description="Reproduce the paper's figures and run its checks; "
                            "exit code 1 if any check fails.")
    p.add_argument("--out", default="out/paper", metavar="DIR",
                   help="output directory (default: out/paper)")
    p.add_argument("--quick", action="store_true", help="shorter records, for a smoke test")
    p.add_argument("--engine", choices=("native", "scipy"), default="native",
                   help="native: run the cases through GearPair.fmu (default); scipy: the "
                   "nondimensional reference (Eq. 16, DOP853), about 20x slower (README, "
                   "Performance)")
    p.add_argument("--fmu", metavar="FMU", help="GearPair.fmu to use with the native engine "
                   "(default: dist/GearPair.fmu when up to date, else built on the fly)")
    p.set_defaults(handler=_paper)

    p = commands.add_parser("build", help="build the FMUs", description="Generate, compile "
                            "and package the FMUs: every native FMU with binaries for linux64 "
                            "and win64 (a platform whose compiler is missing is skipped, with a "
                            "line saying so) and its sources; the generated C headers are also "
                            "written to DIR/generated/<model>/.")
    p.add_argument("--only", action="append", metavar="NAME",
                   help="build only this FMU (model identifier, repeatable; default: all)")
    p.add_argument("--out", default="dist", metavar="DIR",
                   help="output directory (default: dist)")
    p.set_defaults(handler=_build)

    p = commands.add_parser("sweep", help="run a parameter sweep, or redraw its summary",
                            description="gearfmu sweep CONFIG: run the points of a TOML sweep "
                            "config (docs/sweep.md) on GearPair.fmu, one row per point in "
                            "DIR/points (Parquet); exit code 1 if a point failed. "
                            "gearfmu sweep report DIR: redraw DIR/summary.png and print the "
                            "indicator table.")
    p.add_argument("config", metavar="CONFIG", help="sweep config (TOML), or 'report'")
    p.add_argument("folder", nargs="?", metavar="DIR", help="results folder (with 'report')")
    p.add_argument("--out", default="out/sweep", metavar="DIR",
                   help="results folder (default: out/sweep)")
    runner = p.add_mutually_exclusive_group()
    runner.add_argument("--workers", type=int, metavar="N",
                        help="local worker processes (default: the number of CPUs)")
    runner.add_argument("--scheduler", metavar="ADDRESS",
                        help="run on this Dask cluster, e.g. tcp://127.0.0.1:8786")
    p.add_argument("--resume", action="store_true",
                   help="complete the sweep in --out: compute only the missing points")
    p.set_defaults(handler=_sweep)


    from .drivetrain.schemes import INTERPOLATIONS, SCHEMES  # light: names only
    from .drivetrain.ssp import DEFAULT_MAX_STEPS

    p = commands.add_parser("system", help="run, pack, create or initialise an SSP system",
                            description="Co-simulate an SSP system (docs/cosimulation.md).")
    actions = p.add_subparsers(dest="action", required=True, parser_class=_Parser)
    r = actions.add_parser("run", help="co-simulate FILE (.ssp, .ssd or a folder holding "
                           "SystemStructure.ssd); writes Parquet (or CSV), JSON summary and a "
                           "plot to --out")
    r.add_argument("system", metavar="FILE")
    r.add_argument("--step", type=float, metavar="S", help="communication step [s] (default: "
                   "the SSD's org.gearfmu.run annotation, else 1e-4)")
    r.add_argument("--stop", type=float, metavar="S", help="stop time [s] (default: the SSD's "
                   "DefaultExperiment, else 0.5)")
    r.add_argument("--scheme", choices=SCHEMES, help="coupling scheme (default: the SSD's, "
                   "else implicit)")
    r.add_argument("--interpolation", choices=INTERPOLATIONS,
                   help="implicit scheme: the FMUs' inputs over a step held at its mean "
                   "(constant) or as lines through it, fmi2SetRealInputDerivatives, where every "
                   "stepped FMU can interpolate inputs (linear, the default; "
                   "docs/cosimulation.md, \"Input interpolation\")")
    r.add_argument("--output-interval", type=float, metavar="S",
                   help="sample spacing of the results and plot, a multiple of the step (default: "
                   "the SSD's, else the step); the JSON's discrete statistics use every step")
    r.add_argument("--plot", action="append", metavar="COMPONENT.VARIABLE",
                   help="signal to plot (repeatable; default: the SSD's list)")
    r.add_argument("--max-steps", type=_positive_int, default=DEFAULT_MAX_STEPS, metavar="N",
                   help="refuse a run of more communication steps than this (default: "
                   f"{DEFAULT_MAX_STEPS})")
    r.add_argument("--engine", choices=("gearfmu", "libcosim", "ecos"), default="gearfmu",
                   help="co-simulation engine: gearfmu's master (default), or libcosim's or "
                   "ecos' fixed-step lockstep (gearfmu.drivetrain.engines)")
    r.add_argument("--strict", action="store_true",
                   help="an input that nothing drives or sets, or an annotation type gearfmu "
                   "does not read, is an error (default: a warning)")
    r.add_argument("--tolerance", type=float, metavar="TOL",
                   help="error-controlled communication step: local coupling error per step "
                   "relative to each connected signal's range, with rollback and event "
                   "bracketing (docs/cosimulation.md, \"Error control\")")
    r.add_argument("--min-step", type=float, metavar="S",
                   help="smallest step of --tolerance (default: 1e-4 of --step)")
    r.add_argument("--max-step", type=float, metavar="S",
                   help="largest step of --tolerance (default: 10 times --step)")
    r.add_argument("--format", choices=("parquet", "csv"), default="parquet",
                   help="result file: <system>.parquet (default; units in its field "
                   "metadata) or <system>.csv (gearfmu.drivetrain.observers.read_results "
                   "reads either)")
    r.add_argument("--mode", choices=("cs", "me"), default="cs",
                   help="cs: co-simulation of the FMUs' Co-Simulation interfaces (default); me: "
                   "strong coupling of their Model Exchange interfaces in one ODE")
    r.add_argument("--rtol", type=float, metavar="TOL",
                   help="--mode me: relative tolerance of the integrator (default 1e-10)")
    r.add_argument("--atol", type=float, metavar="TOL",
                   help="--mode me: absolute tolerance per unit of each state's nominal "
                   "(default 1e-10)")
    r.add_argument("--method", choices=("auto", "dopri5", "dop853"), metavar="METHOD",
                   help="--mode me: the integrator, dopri5 (Dormand-Prince 5(4)), dop853 "
                   "(Dormand-Prince 8(5,3)) or auto (default: dop853 when --rtol < 1e-7, "
                   "else dopri5)")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.add_argument("--out", default="out/system", metavar="DIR")
    i = actions.add_parser("init", help="write the static equilibrium of a rig of the "
                           "project's components into its SSD as start values")
    i.add_argument("system", metavar="SYSTEM", help="a folder holding SystemStructure.ssd, or "
                   "the .ssd")
    n = actions.add_parser("new", help="write a minimal editable rig (SSD and FMUs) to DIR")
    n.add_argument("folder", metavar="DIR")
    k = actions.add_parser("pack", help="pack a system folder and its FMUs into one .ssp")
    k.add_argument("system", metavar="FOLDER")
    k.add_argument("--out", required=True, metavar="FILE.ssp")
    e = actions.add_parser("examples", help="write the case folders of system_examples/")
    e.add_argument("--out", default="system_examples", metavar="DIR")
    f = actions.add_parser("reference", help="plot a case's monolithic reference result")
    f.add_argument("case", metavar="CASE", help="a case folder name, e.g. case1_dyno_alpha1")
    f.add_argument("--stop", type=float, default=0.5, metavar="S")
    f.add_argument("--out", default="out/system", metavar="DIR")
    p.set_defaults(handler=_system)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the `gearfmu` console script; returns the exit code."""
    from .errors import SimulationError

    parser = _parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, or a usage error already reported in one line
        return int(exc.code or 0)
    try:
        return args.handler(args)
    except KeyboardInterrupt:
        print("gearfmu: interrupted", file=sys.stderr)
        return 130
    except (SimulationError, ValueError, OSError) as exc:
        if args.traceback:
            raise
        print(f"gearfmu {args.command}: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return EXIT_USAGE
    except Exception as exc:  # an internal failure: still one line unless --traceback
        if args.traceback:
            raise
        message = " ".join(str(exc).split())
        print(f"gearfmu {args.command}: failed: {type(exc).__name__}: {message}",
              file=sys.stderr)
        return EXIT_FAILED


if __name__ == "__main__":
    sys.exit(main())
