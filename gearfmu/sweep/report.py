"""The summary of a results folder: each indicator against alpha, one curve per speed (and per
combination of the other varied parameters), drawn from the stored rows alone."""

from __future__ import annotations

import math
import os
from pathlib import Path

from .. import indicators as registry
from ..writers import atomic_write
from .config import SIGNAL_UNITS, SPEED
from .store import SUMMARY, load_results, read_manifest

ALPHA = "alpha"
#: The indicators shown: every one of the registry (gearfmu.indicators), in its order.
INDICATORS = tuple(i.name for i in registry.REGISTRY)
LOG_SCALE = tuple(i.name for i in registry.REGISTRY if i.log_scale)


def axis_labels(signal: str = "x") -> dict[str, tuple[str, float]]:
    """Axis label (with the display unit) and display scale of each indicator, for the
    signal the indicators were computed on."""
    unit = SIGNAL_UNITS.get(signal, "m")
    out = {}
    for name in INDICATORS:
        label, shown, scale = registry.display(name, unit)
        on = f" of {signal}" if registry.BY_NAME[name].unit != "1" else ""
        out[name] = (f"{label}{on} [{shown}]", scale)
    return out


#: Axis label and display scale of each indicator (of x).
LABELS = axis_labels("x")
#: More curves than this become a scatter coloured by speed (e.g. a Latin hypercube).
MAX_CURVES = 12


def _groups(frame, varied: list[str]) -> list[str]:
    """The columns that make one curve: the speed first, then the other varied ones."""
    others = [n for n in varied if n not in (ALPHA, SPEED)]
    return ([SPEED] if SPEED in frame.columns else []) + others


def _label(keys: tuple, names: list[str]) -> str:
    parts = []
    for name, value in zip(names, keys, strict=True):
        parts.append(f"ω_p0 = {value:.4g} rad/s" if name == SPEED else f"{name} = {value:.4g}")
    return ", ".join(parts) or "all points"


def draw_summary(out: str | os.PathLike) -> Path | None:
    """Redraw DIR/summary.png from the stored rows; None if no point has succeeded yet."""
    from matplotlib.figure import Figure

    out = Path(out)
    manifest = read_manifest(out)
    frame = load_results(out)
    ok = frame[frame["status"] == "ok"]
    if ok.empty:
        return None
    names = _groups(ok, manifest["varied"])
    grouped = list(ok.groupby(names, sort=True)) if names else [((), ok)]
    scatter = len(grouped) > MAX_CURVES
    columns = 5
    rows = math.ceil(len(INDICATORS) / columns)
    shown = axis_labels(manifest.get("signal", "x"))
    fig = Figure(figsize=(4.2 * columns, 3.4 * rows + 0.8), layout="constrained")
    axes = fig.subplots(rows, columns, squeeze=False).ravel()
    x_name = ALPHA if ALPHA in ok.columns else names[0] if names else "point"
    for ax, indicator in zip(axes, INDICATORS, strict=False):
        label, scale = shown[indicator]
        if scatter:
            paths = ax.scatter(ok[x_name], ok[indicator] * scale, s=10,
                               c=ok[SPEED] if SPEED in ok.columns else None, cmap="viridis")
        else:
            for keys, group in grouped:
                keys = keys if isinstance(keys, tuple) else (keys,)
                group = group.sort_values(x_name)
                ax.plot(group[x_name], group[indicator] * scale, marker="o", ms=3,
                        label=_label(keys, names))
        if indicator in LOG_SCALE and (ok[indicator] > 0).any():
            ax.set_yscale("log")
        ax.set(xlabel=x_name if x_name != ALPHA else "fault factor α [1]", ylabel=label)
        ax.grid(True, lw=0.3)
    for ax in axes[len(INDICATORS):]:
        ax.set_visible(False)
    failed = int((frame["status"] != "ok").sum())
    fig.suptitle(f"{manifest['fmu']['model_name']} sweep: {len(ok)} points"
                 + (f" ({failed} failed, not shown)" if failed else "")
                 + f", FMU {manifest['fmu']['guid']}", fontsize="medium")
    if scatter and SPEED in ok.columns:
        fig.colorbar(paths, ax=list(axes), label="ω_p0 [rad/s]", shrink=0.6)
    elif len(grouped) > 1:
        handles, labels = axes[0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="outside lower center", ncol=min(len(labels), 4),
                   fontsize="small")
    target = out / SUMMARY
    atomic_write(target, lambda p: fig.savefig(p, format="png", dpi=110))
    return target


def indicator_table(out: str | os.PathLike, indicators: tuple[str, ...] = INDICATORS) -> str:
    """A Markdown table of the successful rows: the varied parameters, then the indicators
    (RMS and peak-to-peak of x in µm)."""
    manifest = read_manifest(out)
    unit = SIGNAL_UNITS.get(manifest.get("signal", "x"), "m")
    frame = load_results(out)
    ok = frame[frame["status"] == "ok"]
    keys = [n for n in (SPEED, ALPHA) if n in manifest["varied"]]
    keys += [n for n in manifest["varied"] if n not in keys]
    ok = ok.sort_values(keys) if keys else ok
    shown = {k: registry.display(k, unit) for k in indicators}
    scales = {k: shown[k][2] for k in indicators}
    header = [*keys, *(k if shown[k][1] == "1" else f"{k} [{shown[k][1]}]" for k in indicators)]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for _, row in ok.iterrows():
        cells = [f"{row[k]:.5g}" for k in keys]
        cells += ["n/a" if row[k] is None or row[k] != row[k] else f"{row[k] * scales[k]:.4g}"
                  for k in indicators]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)
