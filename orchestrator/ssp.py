"""Export the smooth-rail train–bridge system as an SSP 1.0 archive for other FMI masters.

The archive holds ``SystemStructure.ssd``, the vehicle FMUs the study's cars run
(``resources/VehicleNative.fmu`` for the C vehicle, ``resources/Vehicle.fmu`` for the pythonfmu
one, ``resources/car<i>_<name>.fmu`` for a user's FMU of ``[train.fmus]``) and
``resources/Bridge.fmu``:
one ``Vehicle`` component per car (``car1``…) with the study's parameters (``x0`` from the train
layout, ``speed``), one ``Bridge`` component, and the one-to-one connections of docs/interfaces.md:

* ``car{i}.wheelset[k].{x, Fy_s, Mx_s, Fz_s, m, J}`` → ``bridge.contact[c].{x, Fy, Mx, Fz, m, J}``
* ``bridge.contact[c].{y, roll, z, vy, vroll, vz, ay, aroll, az}`` → ``car{i}.wheelset[k].*``

with ``c = 4(i−1) + k``. The default experiment is libcosim's fixed-step algorithm with the study's
step (an OSP annotation), from 0 to the end of the study's time grid. libcosim
(``libcosimpy.CosimExecution.from_ssp_file``) runs it; its result equals the project's
``--coupling jacobi`` run, which mirrors libcosim's ordering.
"""

from __future__ import annotations

import logging
import zipfile
from pathlib import Path
from xml.sax.saxutils import quoteattr

from .cosim import MOTION_SUFFIXES
from .engines import locate_fmus
from .layout import time_grid, train_layout
from .study import Study

logger = logging.getLogger(__name__)

__all__ = ["export_ssp", "ssd_text"]

_TO_BRIDGE = (("x", "x"), ("Fy_s", "Fy"), ("Mx_s", "Mx"), ("Fz_s", "Fz"), ("m", "m"), ("J", "J"))


def _connector(name: str, kind: str) -> str:
    return f'          <ssd:Connector name={quoteattr(name)} kind="{kind}"><ssc:Real/></ssd:Connector>'


def _parameters(name: str, params: dict[str, float]) -> list[str]:
    lines = ["        <ssd:ParameterBindings>", "          <ssd:ParameterBinding>",
             "            <ssd:ParameterValues>",
             f'              <ssv:ParameterSet version="1.0" name={quoteattr(name)}>',
             "                <ssv:Parameters>"]
    for key, value in params.items():
        lines.append(f"                  <ssv:Parameter name={quoteattr(key)}>"
                     f'<ssv:Real value="{float(value)!r}"/></ssv:Parameter>')
    lines += ["                </ssv:Parameters>", "              </ssv:ParameterSet>",
              "            </ssd:ParameterValues>", "          </ssd:ParameterBinding>",
              "        </ssd:ParameterBindings>"]
    return lines


def ssd_text(study: Study, vehicle_sources: list[str] | None = None) -> str:
    """``SystemStructure.ssd`` of the study's smooth-rail system (text).

    ``vehicle_sources`` names each car's FMU inside the archive (default
    ``resources/Vehicle.fmu`` for every car).
    """
    layout = train_layout(study.train.cars)
    grid = time_grid(study, layout)
    fronts = layout.car_fronts(grid.x_start)
    t_end = grid.t(grid.n_steps)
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
        source = vehicle_sources[i - 1] if vehicle_sources else "resources/Vehicle.fmu"
        lines.append(f'      <ssd:Component name="car{i}" source={quoteattr(source)}>')
        lines.append("        <ssd:Connectors>")
        for k in range(1, 5):
            for out, _ in _TO_BRIDGE:
                lines.append(_connector(f"wheelset[{k}].{out}", "output"))
            for m in MOTION_SUFFIXES:
                lines.append(_connector(f"wheelset[{k}].{m}", "input"))
        lines.append("        </ssd:Connectors>")
        params = dict(study.train.cars[i - 1])
        params.update(speed=grid.speed, x0=float(fronts[i - 1]))
        lines += _parameters(f"car{i}", params)
        lines.append("      </ssd:Component>")
    lines.append('      <ssd:Component name="bridge" source="resources/Bridge.fmu">')
    lines.append("        <ssd:Connectors>")
    for c in range(1, layout.n_contacts + 1):
        for _, inp in _TO_BRIDGE:
            lines.append(_connector(f"contact[{c}].{inp}", "input"))
        for m in MOTION_SUFFIXES:
            lines.append(_connector(f"contact[{c}].{m}", "output"))
    lines.append("        </ssd:Connectors>")
    lines += _parameters("bridge", study.bridge.fmu_parameters())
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
    """
    out = Path(out)
    if out.suffix != ".ssp":
        raise ValueError(f"--out must end in .ssp, got {out.name}")
    from .vehicle_fmus import vehicle_plan

    layout = train_layout(study.train.cars)
    vehicle, bridge = locate_fmus(fmu_dir or study.engine.fmu_dir or None,
                                  n_contacts=layout.n_contacts)
    plan = vehicle_plan(study, vehicle)  # engine.vehicle_fmu and [train.fmus]
    members: dict[Path, str] = {}
    for i, (path, kind) in enumerate(zip(plan.paths, plan.kinds), start=1):
        if path not in members:
            name = path.name if kind != "user" else f"car{i}_{path.name}"
            members[path] = f"resources/{name}"
    out.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(out, "w", compression=zipfile.ZIP_DEFLATED) as z:
        z.writestr("SystemStructure.ssd", ssd_text(study, [members[p] for p in plan.paths]))
        for path, member in members.items():
            z.write(path, member)
        z.write(bridge, "resources/Bridge.fmu")
    logger.info("wrote %s", out)
    return out
