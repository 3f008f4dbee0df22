"""Mutation check: do the tests catch deliberate bugs in the kernels?

Each mutation replaces one exact piece of source text (which must occur exactly once) in a
**copy** of the repository, never the working tree: the tracked files are copied into a temporary
folder, the copy is patched, and the relevant tests run there with ``python -m pytest``, the copy
first on ``PYTHONPATH`` and a fresh ``TRAINBRIDGE_CACHE`` (the FMU cache key is a hash of the
``fmus/`` sources, so a mutated copy would get its own build anyway; a fresh folder makes sure
no FMU built elsewhere is used). A mutation is *caught* when the tests fail. Before the
mutations run, the unmutated copy must pass the same tests, or the table would mean nothing.

Run::

    python benchmarks/mutations.py [--only k2y-half,lateral-slope-sign] [--json out.json]
                                   [--full]

``--full`` runs the whole default test suite for every mutation instead of the targeted files
(stopping at the first failure; up to two minutes each). Prints a table of mutation, caught or
not, how many tests failed and in which files; exits 1 if any mutation survived. It is a
benchmark script, not part of CI.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

VEHICLE_TESTS = ("tests/fmus/test_vehicle_kernel.py", "tests/fmus/test_vehicle_lateral.py")
BRIDGE_TESTS = ("tests/fmus/test_bridge_kernel.py", "tests/fmus/test_bridge_offnode.py")
GPDEE_TESTS = ("tests/pdem/test_gpdee.py",)
#: the Hertz contact against its closed forms and hand-built linear car, and a lift-off run
HERTZ_TESTS = ("tests/fmus/test_hertz_contact.py",
               "tests/orchestrator/test_hertz.py::test_lift_off_run_from_the_cli_shows_the_lift")
#: co-simulation against the monolithic engine under all three irregularity fields (8 cars)
ENGINE_TESTS = ("tests/orchestrator/test_monolithic_acceptance.py::"
                "test_cosim_matches_monolithic_all_irregularity_fields",)


@dataclass(frozen=True)
class Mutation:
    """One deliberate bug: ``old`` (occurring exactly once in ``path``) becomes ``new``."""

    name: str
    description: str
    path: str
    old: str
    new: str
    tests: tuple[str, ...]


MUTATIONS = (
    Mutation("k2y-half", "secondary lateral stiffness × 0.5 in the vehicle's spring list",
             "fmus/vehicle/matrices.py",
             "springs.append(_Spring(0, r_a, j, r_b, 0, p.k2y, p.c2y))",
             "springs.append(_Spring(0, r_a, j, r_b, 0, 0.5 * p.k2y, p.c2y))", VEHICLE_TESTS),
    Mutation("k1y-double", "primary lateral stiffness × 2",
             "fmus/vehicle/matrices.py",
             "springs.append(_Spring(j, r_a, 3 + k, r_b, 0, p.k1y, p.c1y))",
             "springs.append(_Spring(j, r_a, 3 + k, r_b, 0, 2.0 * p.k1y, p.c1y))", VEHICLE_TESTS),
    Mutation("c2y-half", "secondary lateral damping × 0.5",
             "fmus/vehicle/matrices.py",
             "springs.append(_Spring(0, r_a, j, r_b, 0, p.k2y, p.c2y))",
             "springs.append(_Spring(0, r_a, j, r_b, 0, p.k2y, 0.5 * p.c2y))", VEHICLE_TESTS),
    Mutation("k2z-plus-10", "secondary vertical stiffness × 1.1",
             "fmus/vehicle/matrices.py",
             "springs.append(_Spring(0, r_a, j, r_b, 1, p.k2z, p.c2z))",
             "springs.append(_Spring(0, r_a, j, r_b, 1, 1.1 * p.k2z, p.c2z))", VEHICLE_TESTS),
    Mutation("h1-lever-sign", "secondary springs h1 above (not below) the body's CG",
             "fmus/vehicle/matrices.py",
             "r_a = (x_t, side * p.d2, -p.h1)",
             "r_a = (x_t, side * p.d2, p.h1)", VEHICLE_TESTS),
    Mutation("h3-lever-sign", "primary springs h3 above (not below) the bogie centre",
             "fmus/vehicle/matrices.py",
             "r_a = (dx, side * p.d1, -p.h3)",
             "r_a = (dx, side * p.d1, p.h3)", VEHICLE_TESTS),
    Mutation("roll-lever-sign", "sign of the roll term in a body point's lateral motion (−θ r_z)",
             "fmus/vehicle/matrices.py",
             "return np.array([[1.0, -rz, rx, 0.0, 0.0], [0.0, ry, 0.0, 1.0, -rx]])",
             "return np.array([[1.0, rz, rx, 0.0, 0.0], [0.0, ry, 0.0, 1.0, -rx]])",
             VEHICLE_TESTS),
    Mutation("wheelset-inertia-sign", "sign of the wheelset's lateral inertia in the rail force",
             "fmus/vehicle/matrices.py",
             "inertia_sign=np.tile([-1.0, -1.0, 1.0], 4),",
             "inertia_sign=np.tile([1.0, -1.0, 1.0], 4),", VEHICLE_TESTS),
    Mutation("hertz-exponent", "the Hertz law's exponent 3/2 becomes 1.4",
             "fmus/vehicle/hertz.py", "HERTZ_EXPONENT = 1.5", "HERTZ_EXPONENT = 1.4",
             HERTZ_TESTS),
    Mutation("hertz-contact-clip", "no loss of contact: a stretched spring pulls the wheel "
             "(|δ| instead of max(δ, 0))", "fmus/vehicle/hertz.py",
             "return (np.maximum(delta, 0.0) / G) ** HERTZ_EXPONENT",
             "return (np.abs(delta) / G) ** HERTZ_EXPONENT", HERTZ_TESTS),
    Mutation("hertz-contact-lever", "the wheel's contact point at ∓b instead of ±b on the "
             "wheelset (the rail's side unchanged)", "fmus/vehicle/hertz.py",
             "e[j, N_FREE + 2 * w + 0] = side * p.b",
             "e[j, N_FREE + 2 * w + 0] = -side * p.b", HERTZ_TESTS),
    Mutation("lateral-slope-sign", "sign of the lateral slope term in the bridge's contact "
             "interpolation", "fmus/bridge/beam.py",
             "coeff[e, :, 0, i + TZ] = L * HERMITE[1]",
             "coeff[e, :, 0, i + TZ] = -L * HERMITE[1]", BRIDGE_TESTS),
    Mutation("vertical-slope-sign", "sign of the vertical slope term at the element's far node",
             "fmus/bridge/beam.py",
             "coeff[e, :, 2, j + TY] = -L * HERMITE[3]",
             "coeff[e, :, 2, j + TY] = L * HERMITE[3]", BRIDGE_TESTS),
    Mutation("h4-lever-sign", "sign of the lever h4 from the deck section to the wheelset",
             "fmus/bridge/kernel.py",
             "lever = np.array([[1.0, -h4, 0.0], [0.0, 1.0, 0.0], [0.0, e, 1.0]])",
             "lever = np.array([[1.0, h4, 0.0], [0.0, 1.0, 0.0], [0.0, e, 1.0]])", BRIDGE_TESTS),
    Mutation("e-lever-sign", "sign of the track eccentricity e",
             "fmus/bridge/kernel.py",
             "lever = np.array([[1.0, -h4, 0.0], [0.0, 1.0, 0.0], [0.0, e, 1.0]])",
             "lever = np.array([[1.0, -h4, 0.0], [0.0, 1.0, 0.0], [0.0, -e, 1.0]])", BRIDGE_TESTS),
    Mutation("torsion-stiffness", "torsional stiffness of the beam element × 0.9",
             "fmus/bridge/beam.py",
             "K[np.ix_(twist, twist)] = section.GI_t / L * bar",
             "K[np.ix_(twist, twist)] = 0.9 * section.GI_t / L * bar", BRIDGE_TESTS),
    Mutation("contact-element-off-by-one", "stepping path: a contact placed one element early",
             "fmus/bridge/kernel.py",
             "element = u.astype(np.intp)  # floor, as u >= 0",
             "element = np.maximum(u.astype(np.intp) - 1, 0)", BRIDGE_TESTS),
    Mutation("rows-element-off-by-one", "contact rows: a position located one element early",
             "fmus/bridge/kernel.py",
             "        ge = np.floor(u)\n",
             "        ge = np.floor(u) - 1\n", BRIDGE_TESTS),
    Mutation("irregularity-inertia-z-sign", "co-simulation: sign of the wheelset inertia of the "
             "vertical profile in the loads handed to the bridge", "orchestrator/coupling/interface.py",
             "loads[:, 2] = m * motion[:, 8]", "loads[:, 2] = -m * motion[:, 8]", ENGINE_TESTS),
    Mutation("irregularity-inertia-y-sign", "co-simulation: sign of the wheelset inertia of the "
             "alignment in the loads handed to the bridge", "orchestrator/coupling/interface.py",
             "loads[:, 0] = -m * motion[:, 6]", "loads[:, 0] = m * motion[:, 6]", ENGINE_TESTS),
    Mutation("superbee-plateau", "superbee's plateau min(2r, 1) raised to 1.5",
             "pdem/gpdee.py",
             "    np.minimum(out, 1.0, out=out)\n    np.maximum(out, r, out=out)",
             "    np.minimum(out, 1.5, out=out)\n    np.maximum(out, r, out=out)", GPDEE_TESTS),
    Mutation("superbee-cap", "superbee's upper bound 2 raised to 2.5 (outside Sweby's region)",
             "pdem/gpdee.py",
             "return np.clip(out, 0.0, 2.0, out=out)",
             "return np.clip(out, 0.0, 2.5, out=out)", GPDEE_TESTS),
    Mutation("minmod-bound", "minmod's bound min(r, 1) loosened to min(r, 2) (still TVD)",
             "pdem/gpdee.py",
             "out = np.minimum(r, 1.0, out=out)",
             "out = np.minimum(r, 2.0, out=out)", GPDEE_TESTS),
)


def copy_tree(dest: Path) -> None:
    """Copy the repository's tracked files (as they are in the working tree) into ``dest``."""
    files = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True)
    for rel in files.stdout.decode().split("\0"):
        if not rel:
            continue
        src = ROOT / rel
        if not src.is_file():
            continue
        target = dest / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(src, target)


def apply(tree: Path, mutation: Mutation) -> None:
    """Patch the copy; the old text must occur exactly once (else the table would lie)."""
    path = tree / mutation.path
    text = path.read_text()
    count = text.count(mutation.old)
    if count != 1:
        raise SystemExit(f"mutation {mutation.name}: expected the text once in {mutation.path}, "
                         f"found it {count} times")
    path.write_text(text.replace(mutation.old, mutation.new))


def run_tests(tree: Path, tests: tuple[str, ...], cache: Path, stop_first: bool = False):
    """Run ``tests`` in the copy.

    Returns
    -------
    passed : bool
    failed : list of str
        The failing tests' node ids (at most the first with ``stop_first``).
    seconds : float
    """
    env = dict(os.environ)
    env["PYTHONPATH"] = str(tree) + os.pathsep + env.get("PYTHONPATH", "")
    env["TRAINBRIDGE_CACHE"] = str(cache)
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    cmd = [sys.executable, "-m", "pytest", "-q", "-rf", "-p", "no:cacheprovider", *tests]
    if stop_first:
        cmd.insert(3, "-x")
    t0 = time.perf_counter()
    out = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True)
    seconds = time.perf_counter() - t0
    failed = re.findall(r"^FAILED (\S+)", out.stdout, flags=re.MULTILINE)
    if out.returncode not in (0, 1):  # 2: interrupted/collection error, 4: usage, 5: no tests
        return False, failed or [f"pytest exit {out.returncode}: " + out.stdout[-300:]], seconds
    return out.returncode == 0, failed, seconds


def check_copy_is_used(tree: Path) -> None:
    """The copy's packages, not the working tree's (installed editable), must be imported."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    code = "import fmus, orchestrator, pdem; print(fmus.__file__, pdem.__file__)"
    out = subprocess.run([sys.executable, "-c", code], cwd=tree, env=env, capture_output=True,
                         text=True, check=True)
    if not all(Path(p).resolve().is_relative_to(tree.resolve()) for p in out.stdout.split()):
        raise SystemExit(f"the copy is not what gets imported: {out.stdout.strip()}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--only", help="comma-separated mutation names")
    parser.add_argument("--json", help="write the table as JSON here")
    parser.add_argument("--full", action="store_true",
                        help="run the whole default test suite for each mutation")
    args = parser.parse_args(argv)
    chosen = MUTATIONS
    if args.only:
        names = args.only.split(",")
        unknown = sorted(set(names) - {m.name for m in MUTATIONS})
        if unknown:
            parser.error(f"unknown mutation(s): {', '.join(unknown)}")
        chosen = tuple(m for m in MUTATIONS if m.name in names)

    rows = []
    with tempfile.TemporaryDirectory(prefix="tb-mutations-") as tmp:
        tmp = Path(tmp)
        base = tmp / "base"
        copy_tree(base)
        check_copy_is_used(base)
        suites = sorted({m.tests for m in chosen}) if not args.full else [("tests",)]
        for tests in suites:
            ok, failed, sec = run_tests(base, tests, tmp / "cache-base")
            if not ok:
                raise SystemExit(f"the unmutated copy fails {' '.join(tests)} ({failed}): "
                                 "fix that first")
            print(f"unmutated copy passes {' '.join(tests)} ({sec:.0f} s)", flush=True)
        for i, mutation in enumerate(chosen):
            tree = tmp / f"m{i:02d}"
            shutil.copytree(base, tree)
            apply(tree, mutation)
            tests = ("tests",) if args.full else mutation.tests
            passed, failed, sec = run_tests(tree, tests, tmp / f"cache-{i:02d}",
                                            stop_first=args.full)
            rows.append({"mutation": mutation.name, "description": mutation.description,
                         "file": mutation.path, "tests": list(tests), "caught": not passed,
                         "n_failed": len(failed), "failed": failed, "seconds": round(sec, 1)})
            print(f"{mutation.name:28s} {'caught' if not passed else 'SURVIVED':9s} "
                  f"{sec:5.0f} s  {len(failed)} failed", flush=True)
            shutil.rmtree(tree)

    print("\n| mutation | file | caught | failing tests | test files that fail |")
    print("|---|---|---|---|---|")
    for r in rows:
        files = sorted({f.split("::")[0].rsplit("/", 1)[-1] for f in r["failed"]})
        print(f"| {r['mutation']}: {r['description']} | `{r['file']}` | "
              f"{'yes' if r['caught'] else '**no**'} | {r['n_failed']} | "
              f"{', '.join(files) or '-'} |")
    caught = sum(r["caught"] for r in rows)
    print(f"\n{caught} of {len(rows)} mutations caught")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2) + "\n")
    return 0 if caught == len(rows) else 1


if __name__ == "__main__":
    sys.exit(main())
