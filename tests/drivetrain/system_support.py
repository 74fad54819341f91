"""Shared helpers of the system tests: the built FMUs, case folders written into a temporary
dist-relative layout, packed systems of any FMUs, and spectral lines over whole revolutions."""

from __future__ import annotations

import shutil
import zipfile
from pathlib import Path

import numpy as np

from gearfmu.build import ensure_built
from gearfmu.drivetrain import cases, ssp

ROOT = Path(__file__).resolve().parents[2]
DIST = ROOT / "dist"
FMUS = ("GearPair", "Motor", "Shaft", "Load")


def built_fmus() -> dict[str, Path]:
    return dict(zip(FMUS, ensure_built(FMUS, DIST), strict=True))


def case_folder(tmp: Path, name: str, rig: cases.Drivetrain, **kwargs) -> Path:
    """A case folder under tmp/system_examples/ whose ../../dist holds the built FMUs."""
    built_fmus()
    dist = tmp / "dist"
    if not dist.exists():
        dist.mkdir(parents=True)
        for fmu in FMUS:
            shutil.copy(DIST / f"{fmu}.fmu", dist)
    folder = tmp / "system_examples" / name
    cases.write_rig(folder, name, rig, **kwargs)
    return folder


#: The ssc connector element of each variable type.
_CONNECTOR = {"Real": "<ssc:Real/>", "Integer": "<ssc:Integer/>", "Boolean": "<ssc:Boolean/>",
              "String": "<ssc:String/>"}


def packed_system(folder: Path, fmus: dict[str, Path], connections: list[tuple[str, str, str]],
                  parameters: dict[str, dict[str, float]] | None = None,
                  transforms: dict[str, str] | None = None) -> Path:
    """A packed .ssp of components name -> FMU, connections (start, end, type), inline Real
    parameter values and, per connection end ("component.variable"), the XML of its ssc
    transformation; each FMU in resources/ (the layout libcosim reads)."""
    folder.mkdir(parents=True)
    ports: dict[str, list[tuple[str, str, str]]] = {name: [] for name in fmus}
    for start, end, kind in connections:
        for port, causality in ((start, "output"), (end, "input")):
            component, _, variable = port.partition(".")
            ports[component].append((variable, causality, kind))
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             f'<ssd:SystemStructureDescription xmlns:ssd="{ssp.NS["ssd"]}" '
             f'xmlns:ssc="{ssp.NS["ssc"]}" name="{folder.name}" version="1.0">',
             f'<ssd:System name="{folder.name}"><ssd:Elements>']
    for name, fmu in fmus.items():
        lines.append(f'<ssd:Component name="{name}" type="application/x-fmu-sharedlibrary" '
                     f'source="resources/{fmu.name}"><ssd:Connectors>')
        lines += [f'<ssd:Connector name="{v}" kind="{c}">{_CONNECTOR[k]}</ssd:Connector>'
                  for v, c, k in ports[name]]
        lines.append("</ssd:Connectors>")
        values = (parameters or {}).get(name, {})
        if values:
            lines.append(f'<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>'
                         f'<ssv:ParameterSet xmlns:ssv="{ssp.NS["ssv"]}" version="1.0" '
                         'name="values"><ssv:Parameters>')
            lines += [f'<ssv:Parameter name="{k}"><ssv:Real value="{v!r}"/></ssv:Parameter>'
                      for k, v in values.items()]
            lines.append("</ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues>"
                         "</ssd:ParameterBinding></ssd:ParameterBindings>")
        lines.append("</ssd:Component>")
    lines.append("</ssd:Elements><ssd:Connections>")
    for start, end, _ in connections:
        (sc, _, sv), (ec, _, ev) = start.partition("."), end.partition(".")
        transform = (transforms or {}).get(end)
        close = f">{transform}</ssd:Connection>" if transform else "/>"
        lines.append(f'<ssd:Connection startElement="{sc}" startConnector="{sv}" '
                     f'endElement="{ec}" endConnector="{ev}"{close}')
    lines += ["</ssd:Connections></ssd:System>", '<ssd:DefaultExperiment startTime="0"/>',
              "</ssd:SystemStructureDescription>"]
    packed = folder.with_suffix(".ssp")
    with zipfile.ZipFile(packed, "w") as archive:
        archive.writestr(ssp.SSD_NAME, "\n".join(lines))
        for fmu in set(fmus.values()):
            archive.write(fmu, f"resources/{fmu.name}")
    return packed


def line(t: np.ndarray, y: np.ndarray, f: float) -> float:
    """Amplitude of the line at f [Hz] (projection; exact for a window of whole periods)."""
    return float(2.0 * np.abs(np.mean((y - y.mean()) * np.exp(-2j * np.pi * f * t))))


def whole_revolutions(t: np.ndarray, omega: float, t_from: float) -> slice:
    """Samples from t_from spanning the largest whole number of revolutions at omega."""
    period = 2 * np.pi / omega
    n = int((t[-1] - t_from) / period)
    start = int(np.searchsorted(t, t_from))
    stop = int(np.searchsorted(t, t_from + n * period))
    return slice(start, stop)
