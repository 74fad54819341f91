"""Robustness report of every native FMU: writes docs/robustness.md.

Runs, for each native FMU (the same discovery as tests/robustness: gearfmu.build's registry
and any other native dist/*.fmu), with the robustness harness of scripts/robustness/
(which tests/robustness imports too):

- the hypothesis state machine of call_sequences.py with many more random sequences than the
  test suite (``--sequences``, default 2000, not derandomised);
- valgrind memcheck of the C host and of an fmpy run (memcheck.py);
- every single-bit flip of a serialised state and the crafted bad states, on the FMU's
  sources built with AddressSanitizer/UBSan (sanitized_states.py);
- the rejection cases of fmu_runs.py (bad values, with the FMU's logged messages);
- the generic hostile host (hostile_host.py, c_host/hostile_host.c) on every native FMU in FMI
  2.0 and FMI 3.0, Co-Simulation and Model Exchange, on the FMU's sources built with
  AddressSanitizer/UBSan, with many more sequences and crafted states than the tests;

and writes the numbers into docs/robustness.md (a generated file: rerun this script rather
than editing it), keeping the mutation-testing section scripts/mutation.py writes there.

    python scripts/robustness_report.py [--sequences N] [--steps N] [--out docs/robustness.md]
        [--hostile-sequences N] [--hostile-states N] [--only-hostile]

--only-hostile runs the hostile host alone and replaces its section ("## Hostile host", the
last one) of the existing report, keeping the rest as it was generated.
"""

from __future__ import annotations

import argparse
import platform
import re
import shutil
import sys
import tempfile
import time
from datetime import datetime, timezone
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
HERE = Path(__file__).resolve().parent
# the robustness harness (scripts/robustness/, shared with tests/robustness) and mutation.py
sys.path[:0] = [str(ROOT), str(HERE / "robustness"), str(HERE)]

import call_sequences as seq  # noqa: E402
import fmu_runs as runs  # noqa: E402
import hostile_host as hostile  # noqa: E402
import memcheck as mem  # noqa: E402
import robustness_support as conf  # noqa: E402
import sanitized_states as states  # noqa: E402


def sequences_section(fmu, n: int, steps: int) -> dict:
    started = time.perf_counter()
    failure = ""
    try:
        seq.run_machine(fmu, conf.VALIDITY_ORACLES.get(fmu.model_identifier), n, steps,
                        derandomize=False)
    except Exception as e:  # a found failure: reported, not raised
        failure = f"{type(e).__name__}: {e}"
    stats = seq.STATS  # the counters of this run (run_machine resets them)
    return {"sequences": stats.sequences, "calls": stats.calls, "by_call": dict(stats.by_call),
            "rejected": dict(stats.rejected), "failure": failure,
            "crashes": int("WorkerDiedError" in failure or "died" in failure),
            "seconds": time.perf_counter() - started}


def memory_section(fmu, work: Path) -> dict:
    if mem.VALGRIND is None:
        return {"skipped": "valgrind is not installed"}
    host = conf.compile_host(work, ("-O0",))
    reports = mem.run_c_host_memcheck(fmu, conf, host, work / "c_host")
    fmpy_dir = work / "fmpy"
    fmpy_dir.mkdir()
    # the fmpy payload also leaves one FMU state to fmi2FreeInstance
    reports["fmpy (Python, PYTHONMALLOC=malloc)"] = mem.run_fmpy_memcheck(fmu, fmpy_dir)
    return {"reports": reports}


def states_section(fmu, work: Path) -> dict:
    """Bit flips and crafted states of GearPair on the sanitized build."""
    if fmu.model_identifier != "GearPair":
        return {}
    built = states.build_sanitized(fmu, work)
    valid = states.dump_state(built, work / "valid.bin")
    counts = states.flip_counts(built, work / "valid.bin")
    files = []
    for k, (_, changes) in enumerate(states.BAD_STATES):
        files.append(work / f"bad{k}.bin")
        files[-1].write_bytes(states.crafted(valid, **changes))
    crafted = [(name, r) for (name, _), r in zip(states.BAD_STATES,
                                                  states.load_states(built, files), strict=True)]
    return {"bytes": len(valid), "flips": counts, "crafted": crafted}


def rejection_section(fmu) -> list:
    if fmu.model_identifier != "GearPair":
        return []
    return [runs.rejection_of(fmu, name, value) for name, value, _ in runs.BAD_VALUES]


HOSTILE_TITLE = "## Hostile host"


def hostile_section(path: Path, work: Path, args) -> dict:
    """The hostile host on one FMU variant (its sources built with the sanitizers)."""
    started = time.perf_counter()
    fmu = conf.unzip_fmu(str(hostile.current_variant(path)))
    host = hostile.compile_host(work, sanitized=True)
    library = states.build_sanitized_library(fmu, work / f"{fmu.model_identifier}_asan.so")
    model = hostile.write_model(fmu, library, work / "model.txt")
    listing = hostile.crafted_states(host, model, fmu, work, seed=2021, n=args.hostile_states)
    run = hostile.run_host(host, model, "--sequences", str(args.hostile_sequences), "--steps",
                           "50", "--threads", "4", "--seed", "2021", "--states", str(listing),
                           timeout=3600)
    distinct: dict[str, int] = {}
    for line in run.findings:
        head, _, text = line.partition(": ")
        words = head.split()
        if not words:
            continue
        kind = next((w[5:] for w in words if w.startswith("kind=")), "?")
        text = re.sub(r"\(seed \d+\)|sequence \d+", "", text).replace("-nan", "nan")
        key = f"{words[0]} ({kind}): {text}"
        distinct[key] = distinct.get(key, 0) + 1
    return {"counts": run.counts, "distinct": distinct, "sanitizer": run.sanitizer,
            "returncode": run.returncode, "seconds": time.perf_counter() - started}


def render_hostile(results: dict, args) -> list[str]:
    lines = [HOSTILE_TITLE, "",
             "`scripts/robustness/c_host/hostile_host.c` (driven by `scripts/robustness/"
             "hostile_host.py`; `tests/robustness/test_hostile_host.py` runs it with few "
             "sequences under ASan/UBSan and once per FMU under valgrind) loads each FMU's "
             "`sources/` built with `-fsanitize=address,undefined -fno-sanitize-recover=all` "
             f"and runs, per FMU and FMI version: {args.hostile_sequences} seeded random "
             "call sequences (the table adds the 8 of the thread comparison, run alone) "
             "of up to 50 operations (Co-Simulation and Model Exchange "
             "alternating: legal and illegal call orders, every settable variable set to "
             "NaN, ±inf, ±DBL_MAX, denormals, huge and negative integers and values just "
             "outside the declared range; ME: Euler steps with the event iteration, state "
             "jumps to huge finite values and by big angles followed by the event iteration, "
             "bounded at 100 updates); a sweep of every hostile value of every settable "
             f"variable on a fresh instance; {args.hostile_states} crafted states per "
             "interface type (one or two fields of a serialised state replaced by a hostile "
             "value, the CRC-32 recomputed by `sanitized_states.hostile_variants`), "
             "de-serialised, restored and stepped; and 4 sequences per interface type run "
             "in 4 threads at once and then alone (digests of every status and value read "
             "must be bit-identical). After every call that returned OK or Warning, every "
             "Real output, local variable and calculated parameter, and in ME every "
             "derivative and event indicator, is read: a non-finite value read "
             "with status OK is a violation. Every Discard, Error or Fatal must come with a "
             "logged message; an illegal call (non-finite or out-of-range value, bad step, "
             "a function of the other interface type) must be refused. Each job runs in a "
             "child process: a crash or a sanitizer report (which ends the child) and a job "
             "that does not end within 60 s are counted.", "",
             "| FMU | FMI | sequences | swept values | FMI calls | crafted states (accepted) | "
             "thread runs | "
             "violations | refusals without a message | illegal calls accepted | crashes | "
             "hangs | thread mismatches | sanitizer reports | seconds |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for name, r in results.items():
        c = r["counts"]
        fmu, _, version = name.rpartition("-fmi")
        lines.append(f"| {fmu} | {version[0]}.0 | {c.get('sequences')} | {c.get('swept')} | "
                     f"{c.get('calls')} | "
                     f"{c.get('states')} ({c.get('states_accepted')}) | "
                     f"{c.get('thread_runs')} | {c.get('violations')} | "
                     f"{c.get('missing_messages')} | {c.get('accepted_illegal')} | "
                     f"{c.get('crashes')} | {c.get('hangs')} | {c.get('thread_mismatches')} | "
                     f"{len(r['sanitizer'])} | {r['seconds']:.0f} |")
    found = [(name, key, n) for name, r in results.items() for key, n in r["distinct"].items()]
    lines.append("")
    if not found:
        lines += ["No finding: every value read after a successful call was finite, every "
                  "refusal came with a message, every illegal call was refused, no crash, "
                  "no hang, threads and sequential runs agreed.", ""]
        return lines
    lines += [f"### Findings ({len(found)} distinct; how often each occurred)", "",
              "| FMU | finding | times |", "|---|---|---:|"]
    for name, key, n in sorted(found, key=lambda x: (x[0], -x[2], x[1]))[:400]:
        lines.append(f"| {name} | {key.replace('|', chr(92) + '|')} | {n} |")
    if len(found) > 400:
        lines.append(f"| | ({len(found) - 400} more) | |")
    lines.append("")
    return lines


def run_hostile(args) -> dict:
    results = {}
    for path in hostile.variants():
        name = hostile.variant_id(path)
        print(f"{name}: hostile host ...", flush=True)
        work = Path(tempfile.mkdtemp(prefix="robustness_hostile_"))
        try:
            results[name] = hostile_section(path, work, args)
        finally:
            shutil.rmtree(work, ignore_errors=True)
        print(f"  {results[name]['counts']}", flush=True)
    return results


def hostile_failed(results: dict) -> bool:
    return any(r["sanitizer"] or r["returncode"] or any(
        r["counts"].get(k, 1) for k in hostile.FAILURES) for r in results.values())


def render(results: dict, args, elapsed: float, hostile_results: dict) -> str:
    lines = [
        "# Robustness of the native FMUs",
        "",
        "Generated by `scripts/robustness_report.py` (do not edit; rerun it). "
        f"{datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC, {platform.machine()}, "
        f"{elapsed:.0f} s.",
        "",
        "What is checked (the tests in `tests/robustness/` run the same checks with fewer "
        "sequences):",
        "",
        "- **call sequences**: a hypothesis state machine makes random legal and illegal FMI "
        "2.0 calls through fmpy's low-level `FMU2Slave` in a worker process (a crash kills "
        "the worker, not the run) and compares every returned status with the FMI 2.0 "
        "Co-Simulation state machine (which call is allowed in which state, bad values, "
        "non-positive steps, a wrong current time, NULL instance, corrupted serialised "
        "states); outputs must stay finite, every fmi2Error must come with a logged message, "
        "a restored FMU state must give back the same values and the same next step;",
        "- **memory**: valgrind memcheck of the C host (`scripts/robustness/c_host/fmu_host.c`, "
        "no Python in the process: a run exercising the FMU-state functions before every "
        "step and fmi2Reset, and runs with a refused start value) and of an fmpy run "
        "(legal and illegal calls); only errors with a stack frame in the FMU's library "
        "count (the interpreter's own reports are not the FMU's);",
        "- **state integrity**: the FMU's `sources/` built with `-fsanitize=address,undefined "
        "-fno-sanitize-recover=all` and driven by `scripts/robustness/c_host/state_driver.c`: "
        "every single-bit flip of a serialised state (one process, all flips), and crafted "
        "states with a valid CRC-32 (recomputed with Python's zlib) holding each value the "
        "setters refuse, invalid modes, times and sizes; each is de-serialised, and if "
        "accepted restored and stepped;",
        "- **rejections**: bad values set before initialisation; the call that refused each "
        "and the FMU's logged message;",
        "- **hostile host**: a generic C host for FMI 2.0 and 3.0, Co-Simulation and Model "
        "Exchange, under the sanitizers (the last section, with its own summary).",
        "",
        "## Summary",
        "",
        "| FMU | sequences tried | FMI calls made | status mismatches | crashes | definite "
        "leaks | invalid accesses | valgrind runs |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for name, r in results.items():
        s, m = r["sequences"], r["memory"]
        if "reports" in m:
            reps = m["reports"].values()
            leaks = sum(len(x.definitely_lost) for x in reps)
            invalid = sum(len(x.invalid) for x in reps)
            runs = len(m["reports"])
        else:
            leaks = invalid = "n/a"
            runs = f"skipped: {m['skipped']}"
        mismatches = int(bool(s["failure"])) - s["crashes"]
        lines.append(f"| {name} | {s['sequences']} | {s['calls']} | {mismatches} | "
                     f"{s['crashes']} | {leaks} | {invalid} | {runs} |")
    for name, r in results.items():
        s, m = r["sequences"], r["memory"]
        lines += ["", f"## {name}", "",
                  f"### Call sequences ({s['sequences']} sequences of up to {args.steps} "
                  f"rules, {s['seconds']:.0f} s)", ""]
        if s["failure"]:
            lines += ["**Failure found** (minimal sequence after shrinking):", "", "```",
                      s["failure"][:6000], "```", ""]
        else:
            lines += ["No status differed from the FMI 2.0 state machine; no crash, no hang, "
                      "no non-finite output.", ""]
        lines += ["| FMI call | calls | accepted | refused (fmi2Error, or NULL instance) |",
                  "|---|---:|---:|---:|"]
        for op in sorted(s["by_call"]):
            base, _, null = op.partition("(")
            label = seq.OP_FUNCTIONS.get(base, base) + (" with c = NULL" if null else "")
            n, refused = s["by_call"][op], s["rejected"].get(op, 0)
            lines.append(f"| {label} | {n} | {n - refused} | {refused} |")
        lines += ["", "### valgrind memcheck", ""]
        if "reports" in m:
            lines += ["| run | exit code | invalid accesses in the FMU | definitely lost "
                      "(blocks, bytes) from the FMU | valgrind errors in all code |",
                      "|---|---:|---:|---:|---:|"]
            for label, x in m["reports"].items():
                lines.append(f"| {label} | {x.returncode} | {len(x.invalid)} | "
                             f"{len(x.definitely_lost)}, {x.lost_bytes} | {x.total_errors} |")
                for text in x.invalid + x.definitely_lost:
                    lines.append(f"|  | | `{text[:200]}` | | |")
        else:
            lines.append(f"Skipped: {m['skipped']}.")
        if r["states"]:
            st, flips = r["states"], r["states"]["flips"]
            lines += ["", "### State integrity (sanitized build)", "",
                      f"Every single-bit flip of a {st['bytes']}-byte serialised state: "
                      f"{flips['bits']} flips, {flips['refused']} refused with fmi2Error "
                      f"({flips['refused_by_checksum']} by the CRC-32, the other "
                      f"{flips['refused'] - flips['refused_by_checksum']} in magic, version "
                      f"and byte-order mark, which are read first), {flips['accepted']} "
                      "accepted; sanitizer reports: 0 (a report aborts the driver, which "
                      "would fail this run).", "",
                      "| crafted state (valid checksum) | fmi2DeSerializeFMUstate | logged "
                      "message |", "|---|---|---|"]
            for name, x in st["crafted"]:
                status = {"0": "OK", "3": "**Error**"}.get(x["deserialize"], x["deserialize"])
                message = x["message"].strip('"').replace("|", "\\|")
                lines.append(f"| {name} | {status} | {message} |")
        if r["rejections"]:
            lines += ["", "### Rejected bad values (set before initialisation)", "",
                      "| variable | value | refused by | logged message |", "|---|---|---|---|"]
            for x in r["rejections"]:
                message = x.message.replace("|", "\\|") or "(none)"
                lines.append(f"| {x.name} | {x.value!r} | {x.where or '**accepted**'} | "
                             f"{message} |")
    lines.append("")
    return "\n".join(lines + render_hostile(hostile_results, args))


def splice_hostile(text: str, hostile_results: dict, args) -> str:
    """The existing report with its hostile-host section replaced (or appended)."""
    head = text.split("\n" + HOSTILE_TITLE + "\n")[0].rstrip("\n")
    stamp = (f"{datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC: the hostile-host section "
             "alone was regenerated (`--only-hostile`); the other sections are from the run "
             "dated above.")
    return "\n".join([head, "", *render_hostile(hostile_results, args)[:2], stamp, "",
                      *render_hostile(hostile_results, args)[2:]])


def _keep_mutation_section(out: Path, text: str) -> str:
    """text with the section scripts/mutation.py writes into the existing report kept (at the
    end; docs/mutation.md)."""
    if not out.is_file():
        return text
    from mutation import kept_section

    return kept_section(out.read_text(encoding="utf-8"), text)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sequences", type=int, default=2000)
    parser.add_argument("--steps", type=int, default=50)
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "robustness.md")
    parser.add_argument("--hostile-sequences", type=int, default=200)
    parser.add_argument("--hostile-states", type=int, default=100)
    parser.add_argument("--only-hostile", action="store_true",
                        help="run the hostile host only; replace its section of --out")
    args = parser.parse_args(argv)
    if args.only_hostile:
        hostile_results = run_hostile(args)
        old = args.out.read_text(encoding="utf-8") if args.out.exists() else ""
        text = _keep_mutation_section(args.out, splice_hostile(old, hostile_results, args))
        args.out.write_text(text, encoding="utf-8")
        print(f"wrote {args.out}")
        return 1 if hostile_failed(hostile_results) else 0

    started = time.perf_counter()
    results = {}
    for path in conf.native_fmu_paths():
        fmu = conf.unzip_fmu(str(conf.current_fmu(path)))
        print(f"{fmu.name}: {args.sequences} call sequences ...", flush=True)
        sequences = sequences_section(fmu, args.sequences, args.steps)
        print(f"  {sequences['sequences']} sequences, {sequences['calls']} calls, "
              f"{'FAILURE' if sequences['failure'] else 'ok'}", flush=True)
        print(f"{fmu.name}: valgrind ...", flush=True)
        work = Path(tempfile.mkdtemp(prefix="robustness_report_"))
        try:
            memory = memory_section(fmu, work)
            print(f"{fmu.name}: state integrity (sanitizers) ...", flush=True)
            state_results = states_section(fmu, work)
        finally:
            shutil.rmtree(work, ignore_errors=True)
        print(f"{fmu.name}: rejection cases ...", flush=True)
        results[fmu.name] = {"sequences": sequences, "memory": memory, "states": state_results,
                             "rejections": rejection_section(fmu)}
    if not results:
        print("no native FMU found (build them first: python build_fmu.py)", file=sys.stderr)
        return 1
    hostile_results = run_hostile(args)
    text = render(results, args, time.perf_counter() - started, hostile_results)
    text = _keep_mutation_section(args.out, text)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text, encoding="utf-8")
    print(f"wrote {args.out}")
    bad = any(r["sequences"]["failure"] or any(
        not x.clean for x in r["memory"].get("reports", {}).values()) for r in results.values())
    return 1 if bad or hostile_failed(hostile_results) else 0


if __name__ == "__main__":
    sys.exit(main())


