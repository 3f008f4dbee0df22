"""Fixed-step runs of an SSP archive for the export tests (a host written on FMPy's FMU classes,
and the ecos library), and the project's own run they are compared with.

It reads the archive's SSD with FMPy's reader, instantiates each component's FMU copy with
FMPy's ``FMU2Slave`` or ``FMU3Slave`` (by the copy's FMI version), sets no start value (so the
parameters reach the FMUs only through the copies' own start values and ``start_values.json``),
and after every step moves each connection's value from its start to its end connector: a Jacobi
step with zero-order hold, the ordering of libcosim's and ecos's fixed-step algorithms and of the
project's ``--coupling jacobi``.
"""

from __future__ import annotations

import zipfile
from pathlib import Path


def fmpy_jacobi(ssp: Path, workdir: Path, n_steps: int, h: float,
                probes: dict[str, tuple[str, str]]) -> dict[str, list[float]]:
    """Run the archive ``ssp`` for ``n_steps`` steps of ``h`` seconds; return each probe's
    series (``n_steps + 1`` values, from t = 0), ``probes`` mapping a channel to
    ``(component, variable)``."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    from fmpy.fmi3 import FMU3Slave
    from fmpy.ssp.ssd import read_ssd

    with zipfile.ZipFile(ssp) as z:
        z.extractall(workdir)
    ssd = read_ssd(str(ssp))
    slaves, vrs, getters, setters = {}, {}, {}, {}
    for c in ssd.system.elements:
        path = str(workdir / c.source)
        md = read_model_description(path)
        vrs[c.name] = {v.name: v.valueReference for v in md.modelVariables}
        common = {"unzipDirectory": extract(path), "instanceName": c.name,
                  "modelIdentifier": md.coSimulation.modelIdentifier}
        if md.fmiVersion == "3.0":
            fmu = FMU3Slave(guid=md.instantiationToken, **common)
            fmu.instantiate()
            fmu.enterInitializationMode(startTime=0.0)
            getters[c.name], setters[c.name] = fmu.getFloat64, fmu.setFloat64
        else:
            fmu = FMU2Slave(guid=md.guid, **common)
            fmu.instantiate()
            fmu.setupExperiment(startTime=0.0)
            fmu.enterInitializationMode()
            getters[c.name], setters[c.name] = fmu.getReal, fmu.setReal
        fmu.exitInitializationMode()
        slaves[c.name] = fmu
    links = [(k.startElement, vrs[k.startElement][k.startConnector], k.endElement,
              vrs[k.endElement][k.endConnector]) for k in ssd.system.connections]

    def transfer():
        values = [getters[a]([va])[0] for a, va, _, _ in links]
        for (_, _, b, vb), value in zip(links, values):
            setters[b]([vb], [value])

    def probe(series):
        for channel, (s, v) in probes.items():
            series[channel].append(getters[s]([vrs[s][v]])[0])

    series = {channel: [] for channel in probes}
    try:
        transfer()
        probe(series)
        for n in range(n_steps):
            for fmu in slaves.values():
                fmu.doStep(n * h, h)
            transfer()
            probe(series)
        for fmu in slaves.values():
            fmu.terminate()
    finally:
        for fmu in slaves.values():
            fmu.freeInstance()
    return series


def ecos_series(ssp: Path, n_steps: int, h: float,
                probes: dict[str, tuple[str, str]]) -> dict[str, list[float]]:
    """Run the archive ``ssp`` in ecos (its C API, full precision, no parameter set named) for
    ``n_steps`` steps of ``h`` seconds; each probe's series as :func:`fmpy_jacobi`'s."""
    from ecospy.EcosSimulation import EcosSimulation

    sim = EcosSimulation(step_size=h, ssp_path=str(ssp))
    try:
        sim.init()
        series = {c: [sim.get_real(f"{s}::{v}")] for c, (s, v) in probes.items()}
        for _ in range(n_steps):
            sim.step()
            for c, (s, v) in probes.items():
                series[c].append(sim.get_real(f"{s}::{v}"))
        sim.terminate()
    finally:
        sim.free()
    return series


def jacobi_reference(study, fmu_dir: Path):
    """``(result, n_steps, h)`` of the project's ``--coupling jacobi`` run of ``study`` on the
    FMUs of ``fmu_dir``: the ordering of a fixed-step SSP host (zero-order hold)."""
    from orchestrator.engines.cosim import CosimEngine

    engine = CosimEngine(study, fmu_dir=fmu_dir, coupling="jacobi")
    try:
        return engine.run(None), engine.grid.n_steps, engine.grid.h
    finally:
        engine.close()
