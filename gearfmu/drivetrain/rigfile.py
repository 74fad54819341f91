"""`gearfmu system new DIR` and `gearfmu system init SYSTEM`: a user's own rig folder, and its
static equilibrium written into its SSD as start values.

`init` applies the computation the shipped cases use (gearfmu.drivetrain.cases.start_values
over gearfmu.drivetrain.equilibrium.static_equilibrium) to any SSD made of the project's
components connected as the rig (motor → shaft → gear pair → shaft → load, the connections of
cases.RIG_CONNECTIONS; the components may have other names): the rig's parameters are read
from the SSD's bindings (a value the SSD does not bind: the component's default, which is the
FMU's), the start values are written into one inline parameter set per component, after any
other binding, so they take precedence (SSP 1.0: a later binding wins). Anything else is
refused in one line.
"""

from __future__ import annotations

import shutil
import xml.etree.ElementTree as ET
from dataclasses import fields, replace
from pathlib import Path

from .ssp import NS, PARAMETER_SET, RUN_NS, SSD_NAME, SystemError_, read_system, write_ssd

#: Rig role -> the modelName of its FMU.
ROLES = {"motor": "Motor", "shaft_in": "Shaft", "gear": "GearPair", "shaft_out": "Shaft",
         "load": "Load"}


def new_rig(folder: Path | str) -> Path:
    """A minimal editable rig in `folder`: its FMUs in resources/ and a SystemStructure.ssd
    of the soft case-1 rig started at its static equilibrium (run it with `gearfmu system
    run DIR`). An existing SSD is never overwritten."""
    from . import cases

    folder = Path(folder)
    ssd = folder / SSD_NAME
    if ssd.exists():
        raise SystemError_(f"{ssd} exists: `gearfmu system new` writes a new folder only")
    built = _fmus(folder / "resources", ("Motor", "Shaft", "GearPair", "Load"))
    drivetrain = cases.rig(shaft_k=cases.CASE1_SHAFT_K)
    components = {role: f"resources/{Path(built[model]).name}" for role, model in ROLES.items()}
    write_ssd(ssd, folder.resolve().name or "rig", components, cases.RIG_CONNECTIONS,
              cases.start_values(drivetrain, {end for _, end in cases.RIG_CONNECTIONS}),
              cases.RIG_UNITS, stop_time=0.5, step=1e-4, scheme="implicit", plot=cases.PLOT)
    return ssd


def _fmus(resources: Path, models: tuple[str, ...]) -> dict[str, Path]:
    """The project's FMUs in `resources`: copied from ./dist or the checkout's dist/ when
    fresh there (as `gearfmu build` left them), else built."""
    from ..build.registry import DEFAULT_OUT, ensure_built, is_fresh

    resources.mkdir(parents=True, exist_ok=True)
    checkout = Path(__file__).resolve().parents[2] / "dist"
    found = {}
    for model in models:
        fresh = [d / f"{model}.fmu" for d in (DEFAULT_OUT, checkout)
                 if is_fresh(model, d / f"{model}.fmu")]
        if fresh:
            found[model] = Path(shutil.copy(fresh[0], resources / f"{model}.fmu"))
        else:
            found[model] = ensure_built([model], resources)[0]
    return found


def _roles(system) -> dict[str, str]:
    """Rig role -> component name, or SystemError_ if the system is not the rig."""
    from .cases import RIG_CONNECTIONS

    models = {name: c.interface.model_name for name, c in system.components.items()
              if c.interface is not None}
    refused = SystemError_(f"{system.path}: not a rig of the project's components (Motor -> "
                           "Shaft -> GearPair -> Shaft -> Load connected as "
                           "gearfmu.drivetrain.cases.RIG_CONNECTIONS): `gearfmu system init` "
                           "computes that rig's static equilibrium only")
    by_model: dict[str, list[str]] = {}
    for name, model in models.items():
        by_model.setdefault(model, []).append(name)
    if (len(models) != 5 or [len(by_model.get(m, [])) for m in ("Motor", "GearPair", "Load")]
            != [1, 1, 1] or len(by_model.get("Shaft", [])) != 2):
        raise refused
    roles = {"motor": by_model["Motor"][0], "gear": by_model["GearPair"][0],
             "load": by_model["Load"][0]}
    drives = {(c.source.component, c.target.component) for c in system.connections}
    first = [s for s in by_model["Shaft"] if (roles["motor"], s) in drives]
    if len(first) != 1:
        raise refused
    roles["shaft_in"] = first[0]
    roles["shaft_out"] = next(s for s in by_model["Shaft"] if s != first[0])
    wanted = set()
    for start, end in RIG_CONNECTIONS:
        (a, _, x), (b, _, y) = start.partition("."), end.partition(".")
        wanted.add((roles[a], x, roles[b], y))
    have = {(c.source.component, c.source.variable, c.target.component, c.target.variable)
            for c in system.connections}
    if have != wanted or any(c.transform is not None for c in system.connections):
        raise refused
    return roles


def _drivetrain(system, roles: dict[str, str]):
    """The Drivetrain the SSD's bound values describe (defaults where it binds none)."""
    from ..physics.components import LoadParameters, MotorParameters, ShaftParameters
    from ..physics.parameters import GearParameters
    from .rig import Drivetrain

    def part(cls, role: str):
        values = system.components[roles[role]].start_values
        return replace(cls(), **{f.name: values[f.name] for f in fields(cls)
                                 if f.name in values})

    gear_values = system.components[roles["gear"]].start_values
    motor_values = system.components[roles["motor"]].start_values
    load_values = system.components[roles["load"]].start_values
    defaults = Drivetrain()
    try:
        drivetrain = Drivetrain(
            gear=part(GearParameters, "gear"), motor=part(MotorParameters, "motor"),
            shaft_in=part(ShaftParameters, "shaft_in"),
            shaft_out=part(ShaftParameters, "shaft_out"), load=part(LoadParameters, "load"),
            alpha=gear_values.get("alpha", defaults.alpha), mu=gear_values.get("mu", defaults.mu),
            omega_set=motor_values.get("omega_set", defaults.omega_set),
            T_set=load_values.get("T_set", defaults.T_set),
            load_omega_set=load_values.get("omega_set"))
    except (TypeError, ValueError) as exc:
        raise SystemError_(f"{system.path}: the rig's parameters: {exc}") from None
    return drivetrain


def initialise(path: Path | str) -> Path:
    """Write the static equilibrium of the rig in `path` (a folder or its .ssd) into its SSD
    as start values; returns the SSD written."""
    from . import cases

    path = Path(path)
    ssd = path / SSD_NAME if path.is_dir() else path
    if not ssd.is_file() or ssd.suffix != ".ssd":
        raise SystemError_(f"{path}: `gearfmu system init` takes a folder holding "
                           f"{SSD_NAME} or an .ssd file (not a packed .ssp)")
    with read_system(path) as system:
        roles = _roles(system)
        drivetrain = _drivetrain(system, roles)
        connected = {f"{role}.{c.target.variable}" for role, name in roles.items()
                     for c in system.connections if c.target.component == name}
        try:
            values = cases.start_values(drivetrain, connected)
        except ValueError as exc:
            raise SystemError_(f"{system.path}: no static equilibrium: {exc}") from None
    tree = ET.parse(ssd)
    for prefix, uri in (*NS.items(), ("gearfmu", RUN_NS)):
        ET.register_namespace(prefix, uri)
    for element in tree.getroot().iter(f"{{{NS['ssd']}}}Component"):
        role = next((r for r, n in roles.items() if n == element.get("name")), None)
        if role is not None:
            _set_values(element, values[role])
    text = ET.tostring(tree.getroot(), encoding="unicode", xml_declaration=True)
    partial = ssd.with_suffix(".ssd.part")
    partial.write_text(text + "\n")
    partial.replace(ssd)
    read_system(path).close()  # what was written reads back
    return ssd


def _set_values(component: ET.Element, values: dict[str, float]) -> None:
    """The values in the component's last inline parameter set (one is appended after its
    bindings if its last binding is not inline)."""
    ssd, ssv = NS["ssd"], NS["ssv"]
    bindings = component.find(f"{{{ssd}}}ParameterBindings")
    if bindings is None:
        bindings = ET.Element(f"{{{ssd}}}ParameterBindings")
        annotations = component.find(f"{{{ssd}}}Annotations")
        index = list(component).index(annotations) if annotations is not None else len(component)
        component.insert(index, bindings)
    last = list(bindings)[-1] if len(bindings) else None
    parameters = None
    if last is not None and last.get("source") is None and last.find(
            f"{{{ssd}}}ParameterMapping") is None:
        parameters = last.find(f"{{{ssd}}}ParameterValues/{{{ssv}}}ParameterSet/"
                               f"{{{ssv}}}Parameters")
    if parameters is None:
        binding = ET.SubElement(bindings, f"{{{ssd}}}ParameterBinding")
        holder = ET.SubElement(binding, f"{{{ssd}}}ParameterValues")
        pset = ET.SubElement(holder, f"{{{ssv}}}ParameterSet", version="1.0", name=PARAMETER_SET)
        parameters = ET.SubElement(pset, f"{{{ssv}}}Parameters")
    existing = {p.get("name"): p for p in parameters.findall(f"{{{ssv}}}Parameter")}
    for name, value in values.items():
        parameter = existing.get(name)
        if parameter is None:
            parameter = ET.SubElement(parameters, f"{{{ssv}}}Parameter", name=name)
        for child in list(parameter):
            parameter.remove(child)
        kind = "Integer" if isinstance(value, int | bool) else "Real"
        ET.SubElement(parameter, f"{{{ssv}}}{kind}",
                      value=str(int(value)) if kind == "Integer" else repr(float(value)))
