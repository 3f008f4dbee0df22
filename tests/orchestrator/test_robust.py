"""Nothing lost, ever: bad input, concurrent writers, kills at any moment, FMU records.

The study is the cheap one of ``test_stochastic.py`` (one trailer over one 10-element span, 636
steps) with the monolithic engine in-process. References are independent of the code under test:
an uninterrupted run of the same command is the reference of every interrupted one (bit for bit),
the sha256 of an FMU is recomputed here with hashlib, and each bad input is refused before any
computation (the engines and the driver are replaced by tripwires).

Kills are SIGKILLs of a forked copy of the test process running the command, at the k-th HDF5
operation (dataset write, dataset/attribute creation, deletion, link move, flush) of the phase,
k drawn from a seeded generator, before or after the operation. SIGKILL cannot be caught, so the
process dies exactly there; what was written before stays in the kernel's page cache, as after
a real kill.
"""

from __future__ import annotations

import hashlib
import json
import os
import signal
import time
import tomllib
import zipfile
from pathlib import Path

import h5py
import numpy as np
import pytest

from orchestrator.fmi.locate import locate_fmus

from orchestrator.io import results

from orchestrator.analysis import running, stochastic
from orchestrator.cli.main import main



N = 8
CHANNELS = "bridge.span1.mid.az,car1.body.az"


def pdem_args(study_file, out, *extra):
    return ["-q", "pdem", "--config", str(study_file), "--points", str(N), "--engine",
            "monolithic", "--workers", "1", "--batch-size", "1", "--channels", CHANNELS,
            "--out", str(out), *extra]


@pytest.fixture(scope="module")
def pdem_file(study_file, tmp_path_factory):
    out = tmp_path_factory.mktemp("pdem") / "pdem.h5"
    assert main(pdem_args(study_file, out)) == 0
    return out


@pytest.fixture(scope="module")
def mcs_file(study_file, tmp_path_factory):
    out = tmp_path_factory.mktemp("mcs") / "mcs.h5"
    assert main(["-q", "mcs", "--config", str(study_file), "--samples", "4", "--engine",
                 "monolithic", "--workers", "1", "--channels", CHANNELS, "--out",
                 str(out)]) == 0
    return out


def _datasets(path) -> dict:
    out = {}
    with h5py.File(path, "r") as f:
        f.visititems(lambda name, node: out.__setitem__(name, node[()])
                     if isinstance(node, h5py.Dataset) else None)
    return out


def assert_same_results(a, b):
    da, db = _datasets(a), _datasets(b)
    assert sorted(da) == sorted(db)
    for name in da:
        np.testing.assert_array_equal(db[name], da[name], err_msg=name)


# --------------------------------------------------------------------------------------------
# every bad input: exit 2 before any computation, naming the setting and the file
# --------------------------------------------------------------------------------------------


@pytest.fixture
def tripwires(monkeypatch):
    """Any computation fails the test: the refusal must come first."""
    def trip(*args, **kwargs):
        raise AssertionError("a computation started before the input was refused")

    monkeypatch.setattr(running, "run_samples", trip)
    from orchestrator.cli import runner

    monkeypatch.setattr(runner, "make_engine", trip)
    monkeypatch.setattr("fmus.build.build_all", trip)


def _zero_first_chunk(src, dst):
    """Copy ``src`` with the first stored chunk of a sample dataset overwritten by zeros."""
    dst.write_bytes(src.read_bytes())
    with h5py.File(dst, "r") as f:
        info = f["channels/car1.body.az/samples"].id.get_chunk_info(0)
    with open(dst, "r+b") as f:
        f.seek(info.byte_offset)
        f.write(b"\0" * info.size)


def _case(name, tmp, study_file, pdem_file, mcs_file):
    """argv and the texts the message must hold, for one bad-input case."""
    tiny = str(study_file)
    run = ["-q", "run", "--config", tiny, "--engine", "monolithic"]
    if name == "config-binary":
        p = tmp / "bin.toml"
        p.write_bytes(b"\x00\xff\xfe\x01binary")
        return pdem_args(p, tmp / "a.h5"), ["--config", str(p), "not a TOML study file"]
    if name in ("compare-truncated", "plot-truncated"):
        p = tmp / "trunc.h5"
        p.write_bytes(pdem_file.read_bytes()[:3000])
        argv = ["compare", str(p), str(mcs_file)] if name.startswith("compare") \
            else ["plot", str(p), "--out", str(tmp / "figs")]
        return argv, [str(p), "not a trainbridge result file", "truncated"]
    if name == "compare-not-hdf5":
        p = tmp / "text.h5"
        p.write_text("hello")
        return ["compare", str(pdem_file), str(p)], [str(p), "not an HDF5 file"]
    if name == "compare-foreign-hdf5":
        p = tmp / "other.h5"
        with h5py.File(p, "w") as f:
            f["x"] = [1, 2, 3]
        return ["compare", str(p), str(mcs_file)], [str(p), "not a trainbridge result file"]
    if name in ("compare-zeroed-block", "plot-zeroed-block"):
        p = tmp / "zeroed.h5"
        _zero_first_chunk(pdem_file, p)
        argv = ["compare", str(p), str(mcs_file)] if name.startswith("compare") \
            else ["plot", str(p), "--out", str(tmp / "figs")]
        return argv, [str(p), "damaged", "channels/car1.body.az"]
    if name in ("resume-truncated", "resume-foreign-hdf5"):
        p = tmp / "partial.h5"
        if name == "resume-truncated":
            p.write_bytes(pdem_file.read_bytes()[:3000])
        else:
            with h5py.File(p, "w") as f:
                f["x"] = [1, 2, 3]
        return pdem_args(study_file, p), ["--out", f"cannot resume {p}", "--overwrite"]
    if name == "compare-missing":
        return ["compare", str(tmp / "none.h5"), str(mcs_file)], [str(tmp / "none.h5"),
                                                                  "does not exist"]
    if name == "compare-a-single-run":
        p = tmp / "single.h5"
        with h5py.File(p, "w") as f:
            f.attrs["study"], f.attrs["version"] = "", "0"
            for key in ("time", "front_position"):
                f[key] = np.zeros(3)
            f.create_group("channels")
        return ["compare", str(p), str(mcs_file)], [str(p), "single run"]
    if name == "build-contacts-0":
        return ["build", "--contacts", "0", "--out", str(tmp / "b")], ["--contacts", "got 0"]
    if name == "fmu-dir-missing":
        d = tmp / "nowhere"
        return ["-q", "run", "--config", tiny, "--fmu-dir", str(d), "--out", str(tmp / "r.h5")], \
            ["--fmu-dir", str(d / "Vehicle.fmu"), "does not exist"]
    if name == "fmu-dir-truncated":
        d = tmp / "fmus"
        d.mkdir()
        (d / "Vehicle.fmu").write_bytes(b"PK\x03\x04" + b"\0" * 100)
        (d / "Bridge.fmu").write_bytes(b"PK\x03\x04" + b"\0" * 100)
        return ["-q", "pdem", "--config", tiny, "--fmu-dir", str(d), "--points", "4",
                "--workers", "1", "--out", str(tmp / "r.h5")], \
            ["--fmu-dir", str(d / "Vehicle.fmu"), "truncated", f"trainbridge build --out {d}"]
    if name == "out-unwritable":
        return pdem_args(study_file, "/proc/x.h5"), ["--out", "/proc/x.h5", "cannot write"]
    if name == "out-under-a-file":
        (tmp / "afile").write_text("")
        return pdem_args(study_file, tmp / "afile" / "x.h5"), ["--out", "is a file, not a folder"]
    if name == "figures-an-existing-file":
        (tmp / "afile").write_text("")
        return pdem_args(study_file, tmp / "f.h5", "--figures", str(tmp / "afile")), \
            ["--figures", str(tmp / "afile"), "existing file"]
    if name == "plot-out-an-existing-file":
        (tmp / "afile").write_text("")
        return ["plot", str(pdem_file), "--out", str(tmp / "afile")], ["--out", "existing file"]
    if name == "run-plot-an-existing-file":
        (tmp / "afile").write_text("")
        return run + ["--out", str(tmp / "r.h5"), "--plot", str(tmp / "afile")], \
            ["--plot", "existing file"]
    if name == "points-1e9":
        return pdem_args(study_file, tmp / "big.h5", "--points", "1000000000"), \
            ["--points", "GiB of memory", "available"]
    if name == "samples-1e9":
        return ["-q", "mcs", "--config", tiny, "--engine", "monolithic", "--samples",
                "1000000000", "--out", str(tmp / "big.h5")], ["--samples", "GiB of memory"]
    if name == "wavelength-min-1e-6":
        p = tmp / "wl.toml"
        p.write_text("[track]\nwavelength_min = 1e-6\n")
        return ["-q", "run", "--config", str(p), "--engine", "monolithic", "--out",
                str(tmp / "wl.h5")], ["track.wavelength_min", "steps, more than the limit"]
    if name == "dt-tiny":
        return run + ["--dt", "1e-9", "--out", str(tmp / "dt.h5")], ["run.dt", "steps"]
    if name == "sobol-seed-negative":
        return pdem_args(study_file, tmp / "s.h5", "--point-set", "sobol", "--seed", "-1"), \
            ["--seed", "non-negative"]
    if name == "out-not-h5":
        return pdem_args(study_file, tmp / "x.txt"), ["--out", ".h5"]
    if name == "unknown-channel":
        return pdem_args(study_file, tmp / "y.h5")[:-4] + ["--channels", "car9.body.az", "--out",
                                                           str(tmp / "y.h5")], ["channels"]
    if name == "points-1":
        return pdem_args(study_file, tmp / "z.h5", "--points", "1"), ["--points"]
    if name == "speed-out-of-range":
        return run + ["--speed", "700", "--out", str(tmp / "v.h5")], ["train.speed_kmh"]
    if name == "unknown-setting":
        p = tmp / "bad.toml"
        p.write_text("[train]\nspeeed = 3\n")
        return pdem_args(p, tmp / "u.h5"), ["train.speeed", "not a known"]
    raise KeyError(name)


BAD_INPUTS = [
    "config-binary", "compare-truncated", "plot-truncated", "compare-not-hdf5",
    "compare-foreign-hdf5", "compare-zeroed-block", "plot-zeroed-block", "resume-truncated",
    "resume-foreign-hdf5", "compare-missing",
    "compare-a-single-run", "build-contacts-0", "fmu-dir-missing", "fmu-dir-truncated",
    "out-unwritable", "out-under-a-file", "figures-an-existing-file",
    "plot-out-an-existing-file", "run-plot-an-existing-file", "points-1e9", "samples-1e9",
    "wavelength-min-1e-6", "dt-tiny", "sobol-seed-negative",
    # the classes of bad input handled first, kept from regressing
    "out-not-h5", "unknown-channel", "points-1", "speed-out-of-range", "unknown-setting",
]


@pytest.mark.parametrize("name", BAD_INPUTS)
def test_bad_input_exits_2_naming_setting_and_file(name, tmp_path, study_file, pdem_file,
                                                   mcs_file, tripwires, capsys):
    argv, expected = _case(name, tmp_path, study_file, pdem_file, mcs_file)
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    for text in expected:
        assert text in err, f"{text!r} not in {err!r}"


def test_a_corrupt_cached_fmu_is_rebuilt(tmp_path, monkeypatch):
    """Before: BadZipFile on every run, the cache never rebuilt."""
    monkeypatch.setenv("TRAINBRIDGE_CACHE", str(tmp_path))
    built = []

    def fake_build(out, n_contacts):
        built.append(n_contacts)
        paths = tuple(Path(out) / f"{name}.fmu" for name in ("Vehicle", "Bridge"))
        for p in paths:
            with zipfile.ZipFile(p, "w") as z:
                z.writestr("modelDescription.xml", f'<fmiModelDescription guid="{p.stem}"/>')
        return paths

    monkeypatch.setattr("fmus.build.build_all", fake_build)
    # only the pythonfmu pair is faked; the cache builds no native vehicle in this test
    monkeypatch.setattr("fmus.native.compiler_available", lambda: "disabled by the test")
    vehicle, bridge = locate_fmus()
    assert built == [32]
    vehicle.write_bytes(vehicle.read_bytes()[:50])  # truncated in the cache
    assert locate_fmus() == (vehicle, bridge)
    assert built == [32, 32]
    assert zipfile.ZipFile(vehicle).testzip() is None


# --------------------------------------------------------------------------------------------
# run must not replace a PDEM or MCS file
# --------------------------------------------------------------------------------------------


def test_run_refuses_to_replace_a_study_file(pdem_file, study_file, tmp_path, capsys):
    """Before: `run --out pdem.h5` replaced the finished PDEM study without a word (exit 0)."""
    target = tmp_path / "p.h5"
    target.write_bytes(pdem_file.read_bytes())
    digest = hashlib.sha256(target.read_bytes()).hexdigest()
    argv = ["-q", "run", "--config", str(study_file), "--engine", "monolithic", "--out",
            str(target)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert str(target) in err and "PDEM study" in err and "--overwrite" in err
    assert hashlib.sha256(target.read_bytes()).hexdigest() == digest
    assert main(argv + ["--overwrite"]) == 0
    with h5py.File(target, "r") as f:
        assert "method" not in f.attrs and f["done"].shape == (1,)


# --------------------------------------------------------------------------------------------
# a second writer never touches a running study's file
# --------------------------------------------------------------------------------------------


def _fork(run):
    """Run ``run()`` in a forked child; return its pid (it exits with run's result)."""
    pid = os.fork()
    if pid == 0:  # the child: never returns into pytest
        code = 1
        try:
            code = int(run() or 0)
        finally:
            os._exit(code)
    return pid


def test_a_second_writer_is_refused_and_the_first_file_survives(pdem_file, study_file,
                                                                tmp_path, capsys):
    out = tmp_path / "CB.h5"
    started = tmp_path / "started"
    original = stochastic.TrainBridgeModel.__call__

    def slow(self, point):
        started.touch()
        time.sleep(0.15)
        return original(self, point)

    def first():
        stochastic.TrainBridgeModel.__call__ = slow
        return main(pdem_args(study_file, out))

    pid = _fork(first)
    try:
        deadline = time.monotonic() + 60
        while not started.exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        assert started.exists()
        capsys.readouterr()
        assert main(pdem_args(study_file, out, "--overwrite")) == 2
        err = capsys.readouterr().err
        assert f"{out} is being written by process {pid}" in err
        assert main(["-q", "run", "--config", str(study_file), "--engine", "monolithic",
                     "--out", str(out), "--overwrite"]) == 2
        assert f"process {pid}" in capsys.readouterr().err
    finally:
        _, status = os.waitpid(pid, 0)
    assert os.WIFEXITED(status) and os.WEXITSTATUS(status) == 0
    assert_same_results(pdem_file, out)  # intact, readable, and the same as an undisturbed run
    assert not (tmp_path / "CB.h5.lock").exists()


# --------------------------------------------------------------------------------------------
# the fault injection: SIGKILL at seeded moments of each phase, then resume
# --------------------------------------------------------------------------------------------


PHASES = {"create": (results.ResultWriter, "__init__"),
          "samples": (running, "run_samples"),
          "statistics": (running, "write_statistics")}

HDF5_OPS = [(h5py.Dataset, "__setitem__"), (h5py.Group, "create_dataset"),
            (h5py.Group, "create_group"), (h5py.Group, "__delitem__"), (h5py.Group, "move"),
            (h5py.AttributeManager, "__setitem__"), (h5py.AttributeManager, "__delitem__"),
            (h5py.File, "flush"), (h5py.File, "close")]


class Tracer:
    """Counts the HDF5 operations of each phase; SIGKILLs the process at one of them."""

    def __init__(self, kill: tuple[str, int, bool] | None = None):
        self.phase = None
        self.counts = dict.fromkeys(PHASES, 0)
        self.kill = kill

    def install(self, monkeypatch):
        for phase, (owner, name) in PHASES.items():
            monkeypatch.setattr(owner, name, self._phase(phase, getattr(owner, name)))
        for owner, name in HDF5_OPS:
            monkeypatch.setattr(owner, name, self._op(getattr(owner, name)))

    def _phase(self, phase, fn):
        def wrapped(*args, **kwargs):
            outer, self.phase = self.phase, phase
            try:
                return fn(*args, **kwargs)
            finally:
                self.phase = outer
        return wrapped

    def _op(self, fn):
        def wrapped(*args, **kwargs):
            if self.phase is None:
                return fn(*args, **kwargs)
            self.counts[self.phase] += 1
            hit = self.kill is not None and self.kill[:2] == (self.phase,
                                                              self.counts[self.phase])
            if hit and not self.kill[2]:
                os.kill(os.getpid(), signal.SIGKILL)
            out = fn(*args, **kwargs)
            if hit:
                os.kill(os.getpid(), signal.SIGKILL)
            return out
        return wrapped


@pytest.fixture(scope="module")
def traced_reference(study_file, tmp_path_factory):
    """An uninterrupted run, and how many HDF5 operations each of its phases made."""
    mp = pytest.MonkeyPatch()
    tracer = Tracer()
    tracer.install(mp)
    out = tmp_path_factory.mktemp("ref") / "ref.h5"
    try:
        assert main(pdem_args(study_file, out)) == 0
    finally:
        mp.undo()
    return out, dict(tracer.counts)


@pytest.mark.parametrize("phase", list(PHASES))
def test_sigkill_at_seeded_moments_then_resume_is_bit_identical(phase, traced_reference,
                                                                study_file, tmp_path,
                                                                monkeypatch, capsys):
    """Three seeded SIGKILLs per phase (file creation, samples, statistics); each resumed."""
    reference, counts = traced_reference
    assert counts[phase] > 3
    rng = np.random.default_rng([9, list(PHASES).index(phase)])
    for trial in range(3):
        out = tmp_path / f"{phase}{trial}.h5"
        kill = (phase, int(rng.integers(1, counts[phase] + 1)), bool(rng.integers(2)))

        def victim():
            Tracer(kill).install(monkeypatch)
            return main(pdem_args(study_file, out))

        _, status = os.waitpid(_fork(victim), 0)
        assert os.WIFSIGNALED(status) and os.WTERMSIG(status) == signal.SIGKILL, kill
        if out.exists() and phase != "create":  # an interrupted study is never shown as final
            assert main(["plot", str(out), "--out", str(tmp_path / "figs")]) == 2
            assert "incomplete statistics" in capsys.readouterr().err
        assert main(pdem_args(study_file, out)) == 0, kill
        assert_same_results(reference, out)
        assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []


def test_a_killed_rerun_with_another_grid_is_marked_and_finished(pdem_file, study_file,
                                                                 tmp_path, capsys):
    """Before: after a rerun with --grid 151 was killed, pdf_grid sizes were [201, 151, ...]
    and nothing said so. Now plot/compare name the channels that are not final, and the
    rerun computes exactly those."""
    out = tmp_path / "g.h5"
    out.write_bytes(pdem_file.read_bytes())
    original = results.ResultWriter.swap_statistics

    def victim():
        def once(self, *args, **kwargs):
            original(self, *args, **kwargs)
            os.kill(os.getpid(), signal.SIGKILL)

        results.ResultWriter.swap_statistics = once
        return main(pdem_args(study_file, out, "--grid", "31"))

    _, status = os.waitpid(_fork(victim), 0)
    assert os.WIFSIGNALED(status)
    with h5py.File(out, "r") as f:
        sizes = {n: f[f"channels/{n}/pdf_grid"].shape[0] for n in f["channels"]}
        final = {n: f[f"channels/{n}"].attrs.get("statistics_complete") for n in f["channels"]}
        assert not f.attrs["statistics_complete"]
    assert sorted(sizes.values()) == [31, 201]  # mixed, as before ...
    stale = [n for n, s in sizes.items() if s == 201]
    assert json.loads(final[stale[0]])["n_grid"] == 201  # ... but marked: final for grid 201
    capsys.readouterr()
    assert main(["compare", str(out), str(pdem_file)]) == 2
    err = capsys.readouterr().err
    assert f"incomplete statistics: {stale[0]}" in err and str(out) in err
    assert main(["plot", str(out), "--out", str(tmp_path / "figs")]) == 2
    assert main(pdem_args(study_file, out, "--grid", "31")) == 0
    with h5py.File(out, "r") as f:
        assert all(f[f"channels/{n}/pdf_grid"].shape == (31,) for n in f["channels"])
        assert f.attrs["statistics_complete"]
    # final again: plot takes it (compare of two PDEM files is refused as same-method since PEM)
    assert main(["plot", str(out), "--out", str(tmp_path / "figs_final")]) == 0


# --------------------------------------------------------------------------------------------
# FMUs are code
# --------------------------------------------------------------------------------------------


def test_result_records_the_fmus_and_never_stores_their_folder(fmu_dir, tmp_path):
    cfg = tmp_path / "study.toml"
    cfg.write_text('[train]\ncars = ["trailer"]\n[run]\nrun_in = 0.0\ntail = 0.0\n'
                   '[track]\nirregularity = "none"\n[output]\nchannels = ["car1.body.az"]\n')
    out = tmp_path / "run.h5"
    assert main(["-q", "run", "--config", str(cfg), "--fmu-dir", str(fmu_dir), "--speed", "360",
                 "--out", str(out)]) == 0
    with h5py.File(out, "r") as f:
        study = tomllib.loads(f.attrs["study"])
        fmus = json.loads(f.attrs["fmus"])
    # the stored study cannot send a later --config or resume to a folder of code
    assert study["engine"]["fmu_dir"] == ""
    assert [r["name"] for r in fmus] == ["Vehicle.fmu", "Bridge.fmu"]
    for record in fmus:
        path = Path(fmu_dir).resolve() / record["name"]
        assert record["path"] == str(path)
        assert record["sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()
        with zipfile.ZipFile(path) as z:
            assert f'guid="{record["guid"]}"' in z.read("modelDescription.xml").decode()
