"""Wall time until GearPair.fmu gives up a step it cannot or must not finish.

    python benchmarks/benchmark_step_bounds.py [--fmu dist/GearPair.fmu] [--repeat N]

Rows (the median of --repeat runs, each from a fresh instance):
- T_p = 1e12 N m, one 1 s doStep: the speed leaves omega_max (fmi2Discard);
- μ = 0, α = 1, one 1000 s doStep: the evaluation budget of one doStep (fmi2Discard);
- the same with n_max = 200 (each evaluation dearer, the budget weighted accordingly).
The FMU's contract (docs/fmu.md): a host is blocked for less than 1 s by any of them.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = {
    "T_p = 1e12 N m, doStep 1 s (speed bound)": ({"T_p": 1e12}, {}, 1.0),
    "mu = 0, alpha = 1, doStep 1000 s (evaluation budget)": ({"mu": 0.0, "alpha": 1.0}, {},
                                                             1000.0),
    "same, n_max = 200": ({"mu": 0.0, "alpha": 1.0}, {"n_max": 200}, 1000.0),
}


def seconds_until_refused(directory: str, md, reals: dict, integers: dict, span: float) -> tuple:
    vr = {v.name: v.valueReference for v in md.modelVariables}
    slave = FMU2Slave(guid=md.guid, unzipDirectory=directory,
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="bench")
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    for name, value in reals.items():
        slave.setReal([vr[name]], [value])
    for name, value in integers.items():
        slave.setInteger([vr[name]], [value])
    slave.exitInitializationMode()
    started = time.perf_counter()
    status = 0
    try:
        slave.doStep(0.0, span)
    except FMICallException as e:
        status = e.status
    elapsed = time.perf_counter() - started
    slave.freeInstance()
    return elapsed, status


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--fmu", type=Path, default=ROOT / "dist" / "GearPair.fmu")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args(argv)
    if not args.fmu.exists():
        print(f"{args.fmu} not found (build it: gearfmu build)", file=sys.stderr)
        return 1
    directory = extract(str(args.fmu))
    md = read_model_description(directory)
    print(f"{'scenario':58s} {'wall [s]':>9s}  status")
    for label, (reals, integers, span) in SCENARIOS.items():
        runs = [seconds_until_refused(directory, md, reals, integers, span)
                for _ in range(args.repeat)]
        status = {2: "Discard"}.get(runs[0][1], str(runs[0][1]))
        print(f"{label:58s} {statistics.median(r[0] for r in runs):9.4f}  {status}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
