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


def _simulate(args: argparse.Namespace) -> int:
    from . import simulate as sim

    experiment = sim.Experiment(
        stop_time=args.stop_time, step=args.step, output_interval=args.output_interval,
        parameters=sim.assignments(args.param), inputs=sim.assignments(args.input),
        input_csv=args.input_csv,
    )
    out = sim.run(args.fmu, experiment, out_dir=args.out, settle=args.settle)
    r, s = out.result, out.spectrum
    print(f"wrote {out.csv} ({len(r.time)} samples of {len(r.outputs)} outputs, "
          f"t = 0…{r.stop_time:g} s, step {r.step:g} s)")
    print(f"wrote {out.metadata} (units, settings)")
    print(f"wrote {out.figure}")
    x, line = r.outputs["x"], s.line(s.f_mesh)
    at_mesh = "above Nyquist" if line is None else f"{line * 1e6:.4f} µm"
    print(f"steady state {s.t_start:.4g}…{s.t_end:.4g} s ({s.revolutions} revolutions): "
          f"mean omega_p = {s.mean_omega_p:.2f} rad/s, mesh {s.f_mesh:.2f} Hz, "
          f"x = {x.min() * 1e6:.3f}…{x.max() * 1e6:.3f} µm, |X(f_mesh)| = {at_mesh}")
    return EXIT_OK


def _short(value: object, limit: int = 160) -> str:
    text = " ".join(str(value).split())
    return text if len(text) <= limit else text[: limit - 1] + "…"


def _paper(args: argparse.Namespace) -> int:
    from . import paper  # heavy: imported only for this command

    out = Path(args.out)
    report = paper.run(out, quick=args.quick)
    checks = report["checks"]
    for check in checks:
        print(f"{'PASS' if check['passed'] else 'FAIL'}  {check['name']}")
        if not check["passed"]:
            print(f"      {_short(check['description'])}")
            print(f"      measured {_short(check['measured'])}; "
                  f"threshold {_short(check['threshold'])}")
    failed = sum(not check["passed"] for check in checks)
    print(f"{len(checks) - failed} passed, {failed} failed; figures and report.json in {out}")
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
    p.add_argument("--out", default="out", metavar="DIR", help="output directory (default: out)")
    p.set_defaults(handler=_simulate)

    p = commands.add_parser("paper", help="reproduce the paper's figures and checks",
                            description="Reproduce the paper's figures and run its checks; "
                            "exit code 1 if any check fails.")
    p.add_argument("--out", default="out/paper", metavar="DIR",
                   help="output directory (default: out/paper)")
    p.add_argument("--quick", action="store_true", help="shorter records, for a smoke test")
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
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the `gearfmu` console script; returns the exit code."""
    from .simulate import SimulationError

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
