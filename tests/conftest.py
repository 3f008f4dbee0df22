"""Test-wide settings, and the one FMU fixture: the FMUs built once per test session."""

import os

# The matrices of this problem are small (at most a few hundred rows): BLAS threads only add
# synchronisation, and on a busy machine they make a 100x100 product 10-100 times slower.
# Parallelism comes from sample-level workers (--workers); the tests run the same way. Set
# before NumPy loads; a value the user chose is kept.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import pytest  # noqa: E402


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory):
    """``Vehicle.fmu`` and ``Bridge.fmu`` (FMI 2.0), built once per session for every test."""
    from fmus.build import build_all

    out = tmp_path_factory.mktemp("fmus")
    build_all(out)
    return out


@pytest.fixture(scope="session")
def native_fmu_dir(tmp_path_factory, fmu_dir):
    """``fmu_dir``'s two FMUs and ``VehicleNative.fmu`` compiled from its ``Vehicle.fmu`` (needs
    CMake and a C compiler: callers mark themselves with ``fmus.native.compiler_available``)."""
    import shutil

    from fmus.native import build_native_vehicle

    out = tmp_path_factory.mktemp("fmus_with_native")
    for name in ("Vehicle.fmu", "Bridge.fmu"):
        shutil.copy2(fmu_dir / name, out / name)
    build_native_vehicle(out, out / "Vehicle.fmu")
    return out
