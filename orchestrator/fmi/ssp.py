"""Export the smooth-rail train–bridge system as an SSP 1.0 archive for other FMI masters.

The archive holds ``SystemStructure.ssd`` and one FMU per component: ``resources/car1.fmu`` …
(a copy of the FMU that car runs: ``VehicleNative.fmu`` for the C vehicle, ``Vehicle.fmu`` for the
pythonfmu one, or a user's FMU of ``[train.fmus]``) and ``resources/bridge.fmu`` (a copy of the
bridge the study runs by ``engine.bridge_fmu``: ``BridgeNative.fmu`` or ``Bridge.fmu``),
all of the study's ``engine.fmi`` version (FMI 3.0 components are typed ``Real``/``Integer`` in
the SSD, SSP 1.0's types of ``Float64``/``Int32``):
one ``Vehicle`` component per car with the study's parameters (``x0`` from the train layout,
``speed``), one ``Bridge`` component, and the one-to-one connections of docs/interfaces.md:

* ``car{i}.wheelset[k].{x, Fy_s, Mx_s, Fz_s, m, J}`` → ``bridge.contact[c].{x, Fy, Mx, Fz, m, J}``
* ``bridge.contact[c].{y, roll, z, vy, vroll, vz, ay, aroll, az}`` → ``car{i}.wheelset[k].*``

with ``c = 4(i−1) + k``. The default experiment is libcosim's fixed-step algorithm with the study's
step (an OSP annotation), from 0 to the end of the study's time grid. libcosim
(``libcosimpy.CosimExecution.from_ssp_file``) and ecos (``ecos simulate --path system.ssp``) run it
with no option; their results equal the project's ``--coupling jacobi`` run, which mirrors their
ordering.

Parameters reach every reader. Each component's parameters are a ``ParameterBinding`` (one set
named ``trainbridge`` in every component, values with their units, Integer parameters as
``ssv:Integer``) and parameter connectors; and each component's FMU copy carries the same values as
the start values of its model description and in ``resources/start_values.json``, because the
bindings are not applied by every reader without an option (ecos 0.7 applies a set only when
``--parameterSet`` names it, and sets no start values itself). The project's FMUs read that file
when they are instantiated: the pythonfmu vehicle and bridge, and the native C vehicle and bridge
(the layer they share, ``fmus/native_fmi``, also under their FMI 3.0 interface). A user's FMU of
``[train.fmus]`` gets the same copy, but its
binary need not read either: in a host that applies no parameter set it may run with its own
defaults, so name the set (``ecos simulate --parameterSet trainbridge``) for such a system.
Connectors carry the FMU variables' units, defined in ``ssd:Units``.
"""

from __future__ import annotations

import io
import json
import logging
import os
import zipfile
from pathlib import Path
from typing import TYPE_CHECKING
from xml.etree import ElementTree
from xml.sax.saxutils import quoteattr

from fmus.slave_support import START_VALUES_FILE

from ..coupling.layout import time_grid, train_layout
from ..coupling.variables import MOTION_SUFFIXES
from .locate import locate_fmus
from .vehicle_fmus import bridge_choice, vehicle_plan

if TYPE_CHECKING:
    from ..config.study import Study

logger = logging.getLogger(__name__)

__all__ = ["export_ssp", "ssd_text"]

_TO_BRIDGE = (("x", "x"), ("Fy_s", "Fy"), ("Mx_s", "Mx"), ("Fz_s", "Fz"), ("m", "m"), ("J", "J"))
#: The one ParameterSet name of every component.
PARAMETER_SET = "trainbridge"
_BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
#: SSP 1.0 types of FMI 3.0 variables (SSP 1.0 has FMI 2.0's Real and Integer).
_SSP_TYPES = {"Float64": "Real", "Int32": "Integer"}


class _Interface:
    """FMI types, units and unit definitions of the variables of one FMU (from its description).

    Parameters
    ----------
    fmu : str or Path or None
        The FMU; ``None`` gives Real variables without units.
    """

    def __init__(self, fmu):
        self.types, self.units, self.definitions = {}, {}, {}
        if fmu is None:
            return
        from fmpy import read_model_description

        md = read_model_description(str(fmu))
        for v in md.modelVariables:
            self.types[v.name] = _SSP_TYPES.get(v.type, v.type)
            if v.unit:
                self.units[v.name] = v.unit
        for unit in md.unitDefinitions:
            base = unit.baseUnit
            self.definitions[unit.name] = {k: getattr(base, k) for k in _BASE_UNITS
                                           if base is not None and getattr(base, k)}

    def type_element(self, name: str, prefix: str) -> str:
        """``<ssc:Real unit="m"/>`` (or ``ssv:``) for the variable ``name``."""
        unit = self.units.get(name)
        unit_attr = f" unit={quoteattr(unit)}" if unit else ""
        return f"<{prefix}:{self.types.get(name, 'Real')}{unit_attr}/>"


def _connector(name: str, kind: str, interface: _Interface) -> str:
    return (f'          <ssd:Connector name={quoteattr(name)} kind="{kind}">'
            f'{interface.type_element(name, "ssc")}</ssd:Connector>')


def _parameters(params: dict[str, float], interface: _Interface) -> list[str]:
    lines = ["        <ssd:ParameterBindings>", "          <ssd:ParameterBinding>",
             "            <ssd:ParameterValues>",
             f'              <ssv:ParameterSet version="1.0" name="{PARAMETER_SET}">',
             "                <ssv:Parameters>"]
    for key, value in params.items():
        unit = interface.units.get(key)
        unit_attr = f" unit={quoteattr(unit)}" if unit else ""
        if interface.types.get(key) == "Integer":
            typed = f'<ssv:Integer value="{int(value)}"/>'
        else:
            typed = f'<ssv:Real value="{float(value)!r}"{unit_attr}/>'
        lines.append(f"                  <ssv:Parameter name={quoteattr(key)}>{typed}</ssv:Parameter>")
    lines += ["                </ssv:Parameters>", "              </ssv:ParameterSet>",
              "            </ssd:ParameterValues>", "          </ssd:ParameterBinding>",
              "        </ssd:ParameterBindings>"]
    return lines


def component_parameters(study: Study) -> dict[str, dict[str, float]]:
    """Component name (``car1``…, ``bridge``) → its parameters by FMI name."""
    layout = train_layout(study.train.cars)
    grid = time_grid(study, layout)
    fronts = layout.car_fronts(grid.x_start)
    out = {}
    for i in range(1, study.train.n_cars + 1):
        params = dict(study.train.cars[i - 1])
        params.update(speed=grid.speed, x0=float(fronts[i - 1]))
        out[f"car{i}"] = params
    out["bridge"] = study.bridge.fmu_parameters()
    return out


def ssd_text(study: Study, vehicle_fmu=None, bridge_fmu=None) -> str:
    """``SystemStructure.ssd`` of the study's smooth-rail system (text).

    Parameters
    ----------
    study : Study
    vehicle_fmu, bridge_fmu : str or Path, optional
        The FMUs whose variable types and units the connectors and bindings declare.
    """
    layout = train_layout(study.train.cars)
    grid = time_grid(study, layout)
    t_end = grid.t(grid.n_steps)
    vehicle, bridge = _Interface(vehicle_fmu), _Interface(bridge_fmu)
    parameters = component_parameters(study)
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        '<ssd:SystemStructureDescription version="1.0" name="trainbridge"',
        '    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"',
        '    xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"',
        '    xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"',
        '    xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations">',
        '  <ssd:System name="train_on_bridge" description="smooth-rail train-bridge system '
        '(Yu, Mao, Guo and Guo 2016), exported by trainbridge">',
        "    <ssd:Elements>",
    ]
    for i in range(1, study.train.n_cars + 1):
        params = parameters[f"car{i}"]
        lines.append(f'      <ssd:Component name="car{i}" source="resources/car{i}.fmu">')
        lines.append("        <ssd:Connectors>")
        for key in params:
            lines.append(_connector(key, "parameter", vehicle))
        for k in range(1, 5):
            for out, _ in _TO_BRIDGE:
                lines.append(_connector(f"wheelset[{k}].{out}", "output", vehicle))
            for m in MOTION_SUFFIXES:
                lines.append(_connector(f"wheelset[{k}].{m}", "input", vehicle))
        lines.append("        </ssd:Connectors>")
        lines += _parameters(params, vehicle)
        lines.append("      </ssd:Component>")
    lines.append('      <ssd:Component name="bridge" source="resources/bridge.fmu">')
    lines.append("        <ssd:Connectors>")
    for key in parameters["bridge"]:
        lines.append(_connector(key, "parameter", bridge))
    for c in range(1, layout.n_contacts + 1):
        for _, inp in _TO_BRIDGE:
            lines.append(_connector(f"contact[{c}].{inp}", "input", bridge))
        for m in MOTION_SUFFIXES:
            lines.append(_connector(f"contact[{c}].{m}", "output", bridge))
    lines.append("        </ssd:Connectors>")
    lines += _parameters(parameters["bridge"], bridge)
    lines.append("      </ssd:Component>")
    lines.append("    </ssd:Elements>")
    lines.append("    <ssd:Connections>")
    for i in range(1, study.train.n_cars + 1):
        for k in range(1, 5):
            c = 4 * (i - 1) + k
            for out, inp in _TO_BRIDGE:
                lines.append(f'      <ssd:Connection startElement="car{i}" '
                             f'startConnector="wheelset[{k}].{out}" endElement="bridge" '
                             f'endConnector="contact[{c}].{inp}"/>')
            for m in MOTION_SUFFIXES:
                lines.append(f'      <ssd:Connection startElement="bridge" '
                             f'startConnector="contact[{c}].{m}" endElement="car{i}" '
                             f'endConnector="wheelset[{k}].{m}"/>')
    lines.append("    </ssd:Connections>")
    lines.append("  </ssd:System>")
    definitions = {**vehicle.definitions, **bridge.definitions}
    if definitions:
        lines.append("  <ssd:Units>")
        for name, exponents in sorted(definitions.items()):
            attrs = "".join(f' {k}="{e}"' for k, e in exponents.items())
            lines.append(f"    <ssc:Unit name={quoteattr(name)}><ssc:BaseUnit{attrs}/></ssc:Unit>")
        lines.append("  </ssd:Units>")
    lines.append(f'  <ssd:DefaultExperiment startTime="0.0" stopTime="{t_end!r}">')
    lines.append("    <ssd:Annotations>")
    lines.append('      <ssc:Annotation type="com.opensimulationplatform">')
    lines.append("        <osp:Algorithm>")
    lines.append(f'          <osp:FixedStepAlgorithm baseStepSize="{grid.h!r}"/>')
    lines.append("        </osp:Algorithm>")
    lines.append("      </ssc:Annotation>")
    lines.append("    </ssd:Annotations>")
    lines.append("  </ssd:DefaultExperiment>")
    lines.append("</ssd:SystemStructureDescription>")
    return "\n".join(lines) + "\n"


def export_ssp(study: Study, out: str | Path, fmu_dir: str | Path | None = None) -> Path:
    """Write the SSP archive of the study's smooth-rail system.

    Parameters
    ----------
    study : Study
    out : str or Path
        The ``.ssp`` file to write (replaced if present).
    fmu_dir : str or Path, optional
        Where the FMUs are; default the study's ``engine.fmu_dir`` or the build cache.

    Returns
    -------
    Path

    Raises
    ------
    StudyError
        ``engine.vehicle_fmu`` or ``engine.bridge_fmu`` is ``"native"`` where that FMU was not
        built (before anything is written).
    """
    out = Path(out)
    if out.suffix != ".ssp":
        raise ValueError(f"`out` must end in .ssp, got {out.name}")
    layout = train_layout(study.train.cars)
    vehicle, bridge = locate_fmus(fmu_dir or study.engine.fmu_dir or None,
                                  n_contacts=layout.n_contacts, fmi=study.engine.fmi)
    plan = vehicle_plan(study, vehicle)  # engine.vehicle_fmu and [train.fmus]
    bridge, _ = bridge_choice(study, bridge)  # engine.bridge_fmu, as the co-simulation runs
    out.parent.mkdir(parents=True, exist_ok=True)
    # written under a temporary name beside `out`, then renamed: a reader never sees a partial
    # archive, and a failure leaves the previous one in place
    partial = out.with_name(f".{out.name}.{os.getpid()}.partial")
    try:
        with zipfile.ZipFile(partial, "w", compression=zipfile.ZIP_DEFLATED) as z:
            z.writestr("SystemStructure.ssd", ssd_text(study, vehicle, bridge))
            for name, params in component_parameters(study).items():
                source = bridge if name == "bridge" else plan.paths[int(name[3:]) - 1]
                z.writestr(f"resources/{name}.fmu", fmu_with_start_values(source, params))
        os.replace(partial, out)
    finally:
        partial.unlink(missing_ok=True)
    logger.debug("wrote %s", out)
    return out


def fmu_with_start_values(fmu: str | Path, starts: dict[str, float]) -> bytes:
    """The bytes of a copy of ``fmu`` that starts its parameters at ``starts`` (name → value).

    The values go into the copy's model description (``start``) and into
    ``resources/start_values.json``, from which the FMU takes them when it is instantiated (hosts
    need not extract the model description, and need not set start values).

    Raises
    ------
    KeyError
        If a name is not a variable of the FMU with a start value (a parameter).
    """
    with zipfile.ZipFile(fmu) as src:
        root = ElementTree.fromstring(src.read("modelDescription.xml"))
        fmi3 = root.get("fmiVersion", "").startswith("3")
        missing = set(starts)
        # FMI 2.0: <ScalarVariable name=...><Real start=.../>; FMI 3.0: <Float64 name=... start=.../>
        for var in root.find("ModelVariables") if fmi3 else root.iter("ScalarVariable"):
            name = var.get("name")
            if name in starts:
                typed = var if fmi3 else var[0]
                if "start" not in typed.attrib:
                    raise KeyError(f"{Path(fmu).name}: {name} has no start value to set")
                value = starts[name]
                integer = typed.tag in ("Integer", "Int32")
                typed.set("start", str(int(value)) if integer else repr(float(value)))
                missing.discard(name)
        if missing:
            raise KeyError(f"{Path(fmu).name} has no variable {sorted(missing)[0]!r}")
        buffer = io.BytesIO()
        with zipfile.ZipFile(buffer, "w", compression=zipfile.ZIP_DEFLATED) as dst:
            for item in src.infolist():
                data = src.read(item)
                if item.filename == "modelDescription.xml":
                    data = ElementTree.tostring(root, encoding="UTF-8", xml_declaration=True)
                dst.writestr(item, data)
            dst.writestr(f"resources/{START_VALUES_FILE}", json.dumps(
                {k: (int(v) if float(v).is_integer() else float(v)) for k, v in starts.items()},
                indent=1))
    return buffer.getvalue()
