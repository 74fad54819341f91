"""Which outputs the master treats as direct feed-through. FMI 2.0 (ModelStructure): an output
whose Unknown lists no `dependencies` attribute may depend on every input, so the master must
take it as feed-through; one whose dependencies name no input is a state output. Every FMU of
this project declares its dependencies, so only an FMU without them (here: Shaft.fmu with the
attributes removed, as a third-party tool may write it) shows the first rule."""

from __future__ import annotations

import re
import zipfile
from pathlib import Path

import system_support

from gearfmu.drivetrain import master, ssp


def _without_dependencies(fmu: Path, out: Path) -> Path:
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(out, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "modelDescription.xml":
                data, n = re.subn(rb'\s+dependencies(Kind)?="[^"]*"', b"", data)
                assert n > 0
            dst.writestr(item, data)
    return out


def _feedthrough(tmp: Path, shaft: Path) -> set[str]:
    built = system_support.built_fmus()
    load = {"J": 1.0, "law": 0, "T_set": 0.0}
    ssd = ssp.write_ssd(
        tmp / "SystemStructure.ssd", "two_loads",
        {"load_a": str(built["Load"]), "shaft": str(shaft), "load_b": str(built["Load"])},
        [("load_a.theta", "shaft.theta_a"), ("load_a.omega", "shaft.omega_a"),
         ("load_b.theta", "shaft.theta_b"), ("load_b.omega", "shaft.omega_b"),
         ("shaft.T", "load_a.T_shaft"), ("shaft.T", "load_b.T_shaft")],
        {"load_a": load, "load_b": load, "shaft": {"k": 1e5}})
    m = master.Master(ssp.read_system(ssd.parent), 1e-4)
    try:
        return set(m.instances["shaft"].feedthrough)
    finally:
        m.close()


def test_declared_dependencies_separate_feedthrough_from_state_outputs(tmp_path: Path) -> None:
    shaft = system_support.built_fmus()["Shaft"]
    # T = k (θ_a − θ_b − θ_0) + c (ω_a − ω_b) reads the inputs; E_d = ∫ c Δω² dt is a state
    feed = _feedthrough(tmp_path / "declared", shaft)
    assert "T" in feed and "E_d" not in feed


def test_an_output_without_declared_dependencies_is_feedthrough(tmp_path: Path) -> None:
    (tmp_path / "stripped").mkdir()
    shaft = _without_dependencies(system_support.built_fmus()["Shaft"],
                                  tmp_path / "stripped" / "Shaft.fmu")
    assert _feedthrough(tmp_path / "stripped", shaft) == {"T", "E_d", "E_spring", "P_a", "P_b"}
