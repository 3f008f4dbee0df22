"""The SSP export runs in libcosim (an independent FMI master) and agrees with `--coupling jacobi`.

libcosim's fixed-step algorithm steps every slave from the values transferred at the end of the
previous step (zero-order hold); orchestrator's ``jacobi`` mirrors that ordering, so the two must
agree to round-off. On the 8-car default case (smooth rail, 5977 steps) measured, relative to
the peak: 7.1e-13 (span-1 mid-span z), 2.2e-11 (az), 1.7e-12 and 3.3e-12 (car 1 and car 8
body az). Tolerance 1e-9 (margin 46 on the largest): far above the round-off of a few thousand
steps, far below any difference in the coupling order (Gauss–Seidel differs by 1e-3).
"""

import zipfile

import numpy as np

from orchestrator.cli import main


def test_libcosim_runs_the_export_like_jacobi(tmp_path, capsys, fmu_dir, default_smooth_runs):
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimObserver import CosimObserver

    cfg = tmp_path / "study.toml"
    cfg.write_text('[track]\nirregularity = "none"\n')  # the 8-car default, smooth rail
    ssp = tmp_path / "train_bridge.ssp"
    assert main(["export-ssp", "--config", str(cfg), "--fmu-dir", str(fmu_dir),
                 "--out", str(ssp)]) == 0
    assert f"wrote {ssp}" in capsys.readouterr().out
    with zipfile.ZipFile(ssp) as z:
        assert {"SystemStructure.ssd", "resources/Vehicle.fmu", "resources/Bridge.fmu"} <= \
            set(z.namelist())

    ref = default_smooth_runs["jacobi"]
    n_steps = ref.time.size - 1

    execution = CosimExecution.from_ssp_file(str(ssp))
    index = {s.name.decode(): s.index for s in execution.slave_infos()}
    refs = {name: {v.name.decode(): v.reference for v in execution.slave_variables(i)}
            for name, i in index.items()}
    observer = CosimObserver.create_time_series(buffer_size=n_steps + 10)
    execution.add_observer(observer)
    assert sorted(index) == ["bridge"] + [f"car{i}" for i in range(1, 9)]
    probes = {"bridge.span1.mid.z": ("bridge", "span[1].mid.z"),
              "bridge.span1.mid.az": ("bridge", "span[1].mid.az"),
              "car1.body.az": ("car1", "body.az"),
              "car8.body.az": ("car8", "body.az")}
    for slave, var in probes.values():
        observer.start_time_series(index[slave], refs[slave][var], CosimVariableType.REAL)
    execution.simulate_until(n_steps * 1_000_000)  # libcosim counts integer nanoseconds
    for channel, (slave, var) in probes.items():
        _, steps, values = observer.time_series_real_samples(
            index[slave], refs[slave][var], 0, n_steps + 1)
        steps, values = np.asarray(steps), np.asarray(values)
        assert steps.size == n_steps  # every step observed (steps 1..n)
        mine = ref.channels[channel][steps]
        err = np.abs(values - mine).max() / np.abs(ref.channels[channel]).max()
        assert err < 1e-9, f"{channel}: libcosim vs jacobi differ by {err:.3g} of peak"
