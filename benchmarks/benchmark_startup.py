"""Start-up time of the command line: `gearfmu --help` and each subcommand's `--help`.

    python benchmarks/benchmark_startup.py [--repeat N]

Each row is the best of N fresh interpreters running the console script's entry point with
`--help` (wall time of the whole process, interpreter start included), beside a bare
`python -c pass` measured in the same run so the ratio shows what gearfmu itself adds, and the
number of modules it imported (`python -X importtime` counts one line per module). The goal
of issue 17/22 is ≤ 0.3 s per command.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time

COMMANDS = [[], ["simulate"], ["paper"], ["build"], ["sweep"], ["system", "run"],
            ["system", "pack"]]
ENTRY = "import sys; from gearfmu.cli import main; sys.exit(main(sys.argv[1:]))"


def best_wall_time(argv: list[str], repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        start = time.perf_counter()
        subprocess.run(argv, capture_output=True, check=False)
        best = min(best, time.perf_counter() - start)
    return best


def imported_modules(args: list[str]) -> int:
    result = subprocess.run([sys.executable, "-X", "importtime", "-c", ENTRY, *args, "--help"],
                            capture_output=True, text=True, check=False)
    return sum(line.startswith("import time:") for line in result.stderr.splitlines()) - 1


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    repeat = parser.parse_args().repeat
    bare = best_wall_time([sys.executable, "-c", "pass"], repeat)
    print(f"{'command':<28} {'wall [s]':>9} {'vs bare python':>15} {'modules':>8}")
    print(f"{'python -c pass':<28} {bare:9.3f} {1.0:15.2f} {'':>8}")
    for args in COMMANDS:
        wall = best_wall_time([sys.executable, "-c", ENTRY, *args, "--help"], repeat)
        name = " ".join(["gearfmu", *args, "--help"])
        print(f"{name:<28} {wall:9.3f} {wall / bare:15.2f} {imported_modules(args):8d}")


if __name__ == "__main__":
    main()
