"""The parameter tables of docs/drivetrain.md ("Components": name, value reference, unit,
default) against what the built Motor, Shaft and Load FMUs declare: the documentation is the
oracle of the variable tables (gearfmu/fmi/*_table.py), whose defaults nothing else checks
(issue 24: a Load.fmu whose law started at 1 instead of 0 passed every component test)."""

from __future__ import annotations

import re
from decimal import Decimal
from pathlib import Path

import pytest
from fmpy import read_model_description

from gearfmu.build import ensure_built

ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "drivetrain.md"


def documented(model: str) -> dict[str, tuple[int, str, str]]:
    """name → (vr, unit, default text) from the parameter table under '### <model>.fmu'."""
    text = DOC.read_text(encoding="utf-8")
    section = text.split(f"### {model}.fmu", 1)[1].split("\n### ", 1)[0]
    rows: dict[str, tuple[int, str, str]] = {}
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) != 5 or not re.fullmatch(r"[\d–, ]+", cells[1]):
            continue
        names = [n.strip() for n in cells[0].split(",")]
        if "–" in cells[1]:
            first, last = (int(v) for v in cells[1].split("–"))
            vrs = list(range(first, last + 1))
        else:
            vrs = [int(v) for v in cells[1].split(",")]
        units = [u.strip() for u in cells[2].split(",")]
        defaults = [d.strip() for d in cells[3].split(",")]
        assert len(vrs) == len(names), line
        for k, name in enumerate(names):
            rows[name] = (vrs[k], units[min(k, len(units) - 1)],
                          defaults[min(k, len(defaults) - 1)])
    return rows


def _number(text: str) -> float:
    return float(text.split(" (")[0].split()[0])


@pytest.mark.parametrize("model", ["Motor", "Shaft", "Load"])
def test_declared_parameters_are_the_documented_ones(model: str) -> None:
    rows = documented(model)
    assert len(rows) >= 4, rows
    (fmu,) = ensure_built([model], ROOT / "dist")
    declared = {v.name: v for v in read_model_description(str(fmu)).modelVariables}
    for name, (vr, unit, default) in rows.items():
        var = declared[name]
        assert var.valueReference == vr, name
        assert var.causality == "parameter", name
        doc_unit = unit.split(" (")[0]
        assert (var.unit or "–") == doc_unit or (var.unit is None and doc_unit == "1"), name
        # as many digits as the table shows: within half a unit of the last one
        last_place = 10.0 ** Decimal(default.split(" (")[0].split()[0]).as_tuple().exponent
        assert abs(float(var.start) - _number(default)) <= 0.5 * last_place, name
