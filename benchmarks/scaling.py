"""How wall time, peak memory and file size of a study grow with samples and channels.

Run::

    python benchmarks/scaling.py --json scaling.json [--samples 100,1000,5000]
        [--channels 4,20] [--channels-samples 1000] [--big 20000] [--workers 2] [--out-dir DIR]
        [--config STUDY.toml]

Every measurement is one ``trainbridge`` command (MCS of the default study on the monolithic
engine, the storage defaults: float32 histories, gzip + shuffle, the first 5000 histories kept)
run in a child process of its own, so that its peak resident memory is its own:

* ``samples``: MCS with 4 channels (the default stochastic ones) for each ``--samples`` count;
* ``channels``: MCS with ``--channels-samples`` samples for 4 and 20 channels (20: the five
  mid-span channels of the three spans and five of the car-1 body);
* ``big`` (``--big N``): MCS-N with 4 channels, a PDEM-300 study of the same case, and then
  ``trainbridge compare`` and ``trainbridge plot --mcs`` of the two files.

For each: ``wall_s`` (the command's wall time), ``peak_rss_mb`` (the command's own process),
``peak_rss_worker_mb`` (the largest of its worker processes), ``file_mb`` and
``file_mb_per_1000_samples``. The JSON is rewritten after every measurement, so a long run that
is stopped keeps what it measured.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

#: The 20-channel set: mid-span of the three spans (5 each) and the car-1 body (5).
CHANNELS_20 = ("bridge.span*.mid.*,car1.body.z,car1.body.az,car1.body.y,car1.body.ay,"
               "car1.body.roll")
CHANNELS_4 = "bridge.span1.mid.az,bridge.span1.mid.z,car1.body.az,car1.body.z"


def _child(argv: list[str]) -> int:
    """Run one ``trainbridge`` command here and print its measurements as JSON."""
    from orchestrator.cli.main import main

    t0 = time.perf_counter()
    code = main(argv)
    wall = time.perf_counter() - t0
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # KiB on Linux
    workers = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0
    print("SCALING " + json.dumps({"code": code, "wall_s": wall, "peak_rss_mb": own,
                                   "peak_rss_worker_mb": workers}))
    return code


def _measure(argv: list[str], out: Path | None, n_samples: int | None) -> dict:
    proc = subprocess.run([sys.executable, __file__, "--child", "--", *argv],
                          capture_output=True, text=True,
                          env={**os.environ, "OPENBLAS_NUM_THREADS": "1"})
    line = [x for x in proc.stdout.splitlines() if x.startswith("SCALING ")]
    if proc.returncode != 0 or not line:
        raise RuntimeError(f"{' '.join(argv)} failed ({proc.returncode}):\n{proc.stderr[-3000:]}")
    row = json.loads(line[-1][len("SCALING "):])
    row["command"] = "trainbridge " + " ".join(argv)
    if out is not None:
        row["file_mb"] = out.stat().st_size / 1e6
        if n_samples:
            row["file_mb_per_1000_samples"] = row["file_mb"] / n_samples * 1000
    return row


#: ``--config FILE`` of every command (empty: the default study).
_CONFIG: list[str] = []


def _mcs(out: Path, n: int, channels: str, workers: int) -> list[str]:
    return ["-q", "mcs", *_CONFIG, "--engine", "monolithic", "--samples", str(n), "--seed", "0",
            "--channels", channels, "--workers", str(workers), "--overwrite", "--out", str(out)]


def main(argv=None) -> int:
    if argv is None and "--child" in sys.argv:
        return _child(sys.argv[sys.argv.index("--") + 1:])
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--json", required=True, metavar="OUT")
    parser.add_argument("--samples", default="100,1000,5000", metavar="LIST")
    parser.add_argument("--channels", default="4,20", metavar="LIST",
                        help="channel counts of the channel series (4 and/or 20)")
    parser.add_argument("--channels-samples", type=int, default=1000, metavar="N")
    parser.add_argument("--big", type=int, default=None, metavar="N",
                        help="also MCS-N, PDEM-300, and compare and plot of the two")
    parser.add_argument("--workers", type=int, default=2, metavar="N")
    parser.add_argument("--out-dir", default="results/scaling", metavar="DIR")
    parser.add_argument("--config", default=None, metavar="STUDY.toml",
                        help="study of every command (default: the paper's case)")
    args = parser.parse_args(argv)
    if args.config:
        _CONFIG[:] = ["--config", str(args.config)]
    out_dir = Path(args.out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    results: dict = {"machine": os.uname().nodename, "cpus": os.cpu_count(),
                     "workers": args.workers, "study": args.config or "default",
                     "load_average_at_start": os.getloadavg(), "samples": [],
                     "channels": [], "big": {}}

    def save() -> None:
        Path(args.json).write_text(json.dumps(results, indent=2) + "\n")

    counts = sorted(int(v) for v in args.samples.split(",") if v)
    channel_counts = [int(v) for v in args.channels.split(",") if v]
    if any(c not in (4, 20) for c in channel_counts):
        parser.error(f"--channels: 4 or 20, got {args.channels}")

    def samples_series(ns) -> None:
        for n in ns:
            path = out_dir / f"mcs{n}_4ch.h5"
            row = _measure(_mcs(path, n, CHANNELS_4, args.workers), path, n)
            results["samples"].append({"n_samples": n, "n_channels": 4, **row})
            print(json.dumps(results["samples"][-1]), flush=True)
            save()

    # cheap measurements first: a long run that is stopped keeps the growth rates
    samples_series([n for n in counts if n <= args.channels_samples])
    for c in channel_counts:
        n = args.channels_samples
        same = [r for r in results["samples"] if r["n_samples"] == n and c == 4]
        if same:  # the 4-channel point of the samples series
            results["channels"].append(dict(same[0]))
            continue
        path = out_dir / f"mcs{n}_{c}ch.h5"
        row = _measure(_mcs(path, n, CHANNELS_4 if c == 4 else CHANNELS_20, args.workers),
                       path, n)
        results["channels"].append({"n_samples": n, "n_channels": c, **row})
        print(json.dumps(results["channels"][-1]), flush=True)
        save()
    samples_series([n for n in counts if n > args.channels_samples and n != args.big])
    if args.big:
        n = args.big
        mcs = out_dir / f"mcs{n}_4ch.h5"
        pdem = out_dir / "pdem300_4ch.h5"
        results["big"]["mcs"] = {"n_samples": n, **_measure(
            _mcs(mcs, n, CHANNELS_4, args.workers), mcs, n)}
        results["samples"].append({"n_channels": 4, **results["big"]["mcs"]})
        save()
        results["big"]["pdem"] = {"n_samples": 300, **_measure(
            ["-q", "pdem", *_CONFIG, "--engine", "monolithic", "--workers", str(args.workers),
             "--overwrite", "--out", str(pdem)], pdem, 300)}
        save()
        results["big"]["compare"] = _measure(["compare", str(pdem), str(mcs)], None, None)
        save()
        results["big"]["plot"] = _measure(["plot", str(pdem), "--mcs", str(mcs), "--out",
                                           str(out_dir / "figures")], None, None)
        save()
        print(json.dumps(results["big"], indent=2), flush=True)
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
