"""The exit-corruption reproducer, in a loop: every FMU kind's error path with stdout piped.

Run::

    python benchmarks/exit_loop.py --runs 200 [--json exit_loop.json] [--kinds Bridge3 Vehicle3]

Each run is a fresh child process (``tests/fmus/hostile_host.py``, case ``error_path``):
instantiate, initialise, one good step, one refused step (wrong communication point),
terminate, free, exit, with stdout and stderr piped to the parent. pythonfmu 0.7's and
pythonfmu3 0.3's binaries read freed memory at exit (their interpreter state is reset by an ELF
destructor after its static destructor ran) and in some exits corrupt the heap ("corrupted
double-linked list", exit code -6); the FMU's guard releases that state first (``fmus/fmi_guard.h``).
A run counts as an abort when the child's exit code is not 0. The counts per kind are printed
and, with ``--json``, written. The test suite runs the same loop with a few runs per kind
(``tests/fmus/test_exit_loop.py``); the full count is the slow test there and this script.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tests.fmus.hostile_host import build_kinds, run_case  # noqa: E402


def exit_loop(kinds, runs: int, workdir: Path) -> dict[str, dict]:
    """``{kind: {"runs", "aborts", "exit_codes", "seconds"}}`` for ``runs`` error-path runs each."""
    out = {}
    for kind in kinds:
        codes, start = [], time.perf_counter()
        for _ in range(runs):
            rc, record, _ = run_case(kind, "error_path", workdir)
            codes.append(rc if record is not None or rc != 0 else -999)
        bad = [c for c in codes if c != 0]
        out[kind.name] = {"runs": runs, "aborts": len(bad), "exit_codes": sorted(set(bad)),
                          "seconds": round(time.perf_counter() - start, 1)}
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--runs", type=int, default=200)
    parser.add_argument("--kinds", nargs="*", help="FMU kinds (default: all built)")
    parser.add_argument("--json", type=Path)
    args = parser.parse_args(argv)
    if args.runs < 1:
        parser.error("--runs must be at least 1")
    with tempfile.TemporaryDirectory(prefix="tb_exit_loop_") as tmp:
        kinds = build_kinds(Path(tmp) / "fmus")
        if args.kinds:
            unknown = set(args.kinds) - {k.name for k in kinds}
            if unknown:
                parser.error(f"--kinds: unknown {sorted(unknown)}")
            kinds = [k for k in kinds if k.name in args.kinds]
        result = exit_loop(kinds, args.runs, Path(tmp))
    for name, row in result.items():
        print(f"{name:16s} {row['aborts']:4d} aborts in {row['runs']} runs "
              f"({row['seconds']} s){'  exit codes ' + str(row['exit_codes']) if row['aborts'] else ''}")
    if args.json:
        args.json.write_text(json.dumps(result, indent=2) + "\n")
    return 1 if any(row["aborts"] for row in result.values()) else 0


if __name__ == "__main__":
    sys.exit(main())
