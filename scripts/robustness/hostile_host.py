"""The generic hostile host (c_host/hostile_host.c) from Python: every native FMU in both FMI
versions, its model file (value references, types, causalities, declared ranges, numbers of
states and event indicators, from the modelDescription), the host built plain or with the
sanitizers, the crafted states (sanitized_states.py knows their layout and the CRC-32), and
the summary line of counts. A library of test_hostile_host.py and of
scripts/robustness_report.py."""

from __future__ import annotations

import re
import shutil
import subprocess
from dataclasses import dataclass, field
from pathlib import Path

from robustness_support import (
    DIST,
    NativeFmu,
    current_fmu,
    fmi_headers,
    native_fmu_paths,
    registry_identifiers,
)
from sanitized_states import SANITIZE, SANITIZER_MARKS, hostile_variants

HOST_SOURCE = Path(__file__).with_name("c_host") / "hostile_host.c"
COUNTS = ("sequences", "swept", "calls", "violations", "missing_messages", "accepted_illegal",
          "crashes", "hangs", "states", "states_accepted", "thread_runs", "thread_mismatches")
#: Counts that must be zero.
FAILURES = ("violations", "missing_messages", "accepted_illegal", "crashes", "hangs",
            "thread_mismatches")
TYPES = {"Real": "R", "Float64": "R", "Integer": "I", "Int32": "I", "Boolean": "B"}


def variants() -> list[Path]:
    """Every native FMU in FMI 2.0 (dist/<name>.fmu) and FMI 3.0 (dist/fmi3/<name>.fmu: the
    build makes one for every registered native FMU)."""
    from gearfmu.build.native import fmi3_path

    registered = set(registry_identifiers() or [])
    out = []
    for path in native_fmu_paths():
        out.append(path)
        if path.stem in registered or fmi3_path(DIST, path.stem).exists():
            out.append(fmi3_path(DIST, path.stem))
    return out


def variant_id(path: Path) -> str:
    return f"{path.stem}-fmi{3 if path.parent.name == 'fmi3' else 2}"


def current_variant(path: Path) -> Path:
    """The FMU built if stale (the FMI 3.0 variant is built with the FMI 2.0 one)."""
    fmi2 = current_fmu(path.parents[1] / path.name if path.parent.name == "fmi3" else path)
    return path if path.parent.name == "fmi3" else fmi2


def binary(fmu: NativeFmu) -> Path:
    """The FMU's own library for this machine (x86_64 Linux)."""
    folder = "x86_64-linux" if fmu.md.fmiVersion.startswith("3") else "linux64"
    return fmu.directory / "binaries" / folder / f"{fmu.model_identifier}.so"


def write_model(fmu: NativeFmu, library: Path, out: Path) -> Path:
    """The model file of hostile_host.c (see its header) for fmu, loading `library`."""
    md = fmu.md
    kinds = [k for k, d in (("cs", md.coSimulation), ("me", md.modelExchange)) if d]
    lines = [f"fmi {md.fmiVersion[0]}", f"library {library}", f"token {md.guid}",
             f"kinds {' '.join(kinds)}", f"states {len(md.derivatives)}",
             f"indicators {md.numberOfEventIndicators or 0}"]
    for v in md.modelVariables:
        if v.type == "Float64" and v.causality == "independent":
            lines.append(f"timevr {v.valueReference}")
        if v.type not in TYPES or v.causality == "independent":
            continue
        start = v.start if v.start is not None else "-"
        if v.type == "Boolean" and start != "-":
            start = "1" if str(start).lower() in ("true", "1") else "0"
        lines.append(f"var {v.valueReference} {TYPES[v.type]} {v.causality} {v.variability} "
                     f"{v.min or '-'} {v.max or '-'} {start} {v.name}")
    out.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return out


def compile_host(out_dir: Path, sanitized: bool) -> Path:
    """hostile_host.c with -Wall -Wextra -Werror; with ASan + UBSan (needed in the executable
    to load a sanitized FMU library) or plain -O0 (for valgrind)."""
    gcc = shutil.which("gcc") or shutil.which("cc")
    if gcc is None:
        raise RuntimeError("no C compiler (gcc) on PATH")
    exe = out_dir / ("hostile_host_asan" if sanitized else "hostile_host")
    flags = ["-O1", *SANITIZE] if sanitized else ["-O0"]
    subprocess.run([gcc, "-std=c99", "-g", *flags, "-Wall", "-Wextra", "-Werror",
                    f"-I{fmi_headers()}", str(HOST_SOURCE), "-o", str(exe), "-ldl", "-lm",
                    "-pthread"], check=True, capture_output=True, text=True)
    return exe


@dataclass
class HostRun:
    counts: dict[str, int]
    findings: list[str] = field(repr=False)
    sanitizer: list[str]
    returncode: int
    stderr: str = field(repr=False)

    @property
    def failures(self) -> dict[str, int]:
        return {k: self.counts.get(k, -1) for k in FAILURES if self.counts.get(k, -1) != 0}


def run_host(host: Path, model: Path, *args: str, prefix: tuple[str, ...] = (),
             timeout: float = 600) -> HostRun:
    proc = subprocess.run([*prefix, str(host), str(model), *args], capture_output=True,
                          text=True, timeout=timeout)
    summary = [line for line in proc.stdout.splitlines() if line.startswith("SUMMARY ")]
    counts = {k: int(v) for k, v in re.findall(r"(\w+)=(\d+)", summary[-1])} if summary else {}
    findings = [line for line in proc.stdout.splitlines() if not line.startswith("SUMMARY ")]
    sanitizer = [m for m in SANITIZER_MARKS if m in proc.stderr + proc.stdout]
    return HostRun(counts, findings, sanitizer, proc.returncode, proc.stderr[-6000:])


def crafted_states(host: Path, model: Path, fmu: NativeFmu, work: Path, seed: int,
                   n: int) -> Path:
    """A list file of n crafted states per interface type (the base states dumped by the
    host after a short run; the variants made by sanitized_states.hostile_variants)."""
    md = fmu.md
    lines = []
    for kind, description in (("cs", md.coSimulation), ("me", md.modelExchange)):
        if not description:
            continue
        base = work / f"{kind}.state"
        proc = subprocess.run([str(host), str(model), "--dump-state", kind, str(base)],
                              capture_output=True, text=True, timeout=120)
        if proc.returncode != 0:
            raise RuntimeError(f"dumping a {kind} state failed: {proc.stderr[-2000:]}")
        for k, data in enumerate(hostile_variants(base.read_bytes(), seed, n)):
            path = work / f"{kind}{k}.state"
            path.write_bytes(data)
            lines.append(f"{kind} {path}")
    listing = work / "states.txt"
    listing.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return listing
