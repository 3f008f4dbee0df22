"""Two independent FMU checkers find nothing in any FMU kind: FMPy's ``validate_fmu`` (schema and
model-structure rules) and fmu-manipulation-toolbox's ``fmutool -check`` (generic conformity and
semantic checks against FMI 2.0 / 3.0)."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from fmpy.validation import validate_fmu

KIND_NAMES = ["Vehicle2", "Bridge2", "Vehicle3", "Bridge3", "VehicleNative2"]


def _kind(fmu_kinds, name):
    if name not in fmu_kinds:
        pytest.skip(f"{name} was not built (no C toolchain)")
    return fmu_kinds[name]


@pytest.mark.parametrize("name", KIND_NAMES)
def test_fmpy_validate_reports_nothing(fmu_kinds, name):
    assert validate_fmu(str(_kind(fmu_kinds, name).fmu)) == []


@pytest.mark.parametrize("name", KIND_NAMES)
def test_fmutool_check_reports_nothing(fmu_kinds, name):
    kind = _kind(fmu_kinds, name)
    fmutool = shutil.which("fmutool", path=str(Path(sys.executable).parent)) or shutil.which("fmutool")
    if fmutool is None:
        pytest.skip("fmu-manipulation-toolbox is not installed (pip install -e '.[test]')")
    done = subprocess.run([fmutool, "-input", str(kind.fmu), "-check"], capture_output=True,
                          text=True, timeout=300)
    text = done.stdout + done.stderr
    assert done.returncode == 0, text
    assert f"This FMU seems to be compliant with FMI-{kind.fmi}.0." in text, text
    assert f"No semantic error against the FMI-{kind.fmi} standard." in text, text
    flagged = [line for line in text.splitlines()
               if line.split("|")[0].strip() in ("WARNING", "ERROR", "CRITICAL")]
    assert flagged == [], flagged


@pytest.mark.parametrize("name", KIND_NAMES)
def test_zip_entries_have_unix_file_modes(fmu_kinds, name):
    """Every entry is a regular file with Unix mode bits: 0755 for binaries, 0644 otherwise
    (no entry without file-type bits or readable by its owner only); no Windows binary without
    the guard is shipped."""
    kind = _kind(fmu_kinds, name)
    with zipfile.ZipFile(kind.fmu) as z:
        for info in z.infolist():
            mode = info.external_attr >> 16
            expected = 0o100755 if info.filename.endswith(".so") else 0o100644
            assert info.create_system == 3 and mode == expected, (info.filename, oct(mode))
            assert not info.filename.startswith(("binaries/win64/", "binaries/x86_64-windows/"))


@pytest.mark.parametrize("name", ["Vehicle2", "Bridge3"])
def test_guard_carries_no_path_of_the_build_machine(fmu_kinds, name):
    """The guard finds libpython at run time: neither the build Python's library folder nor its
    prefix is compiled into the FMU's binary, only the soname."""
    import sysconfig

    kind = _kind(fmu_kinds, name)
    folder = "linux64" if kind.fmi == 2 else "x86_64-linux"
    model_identifier, _ = kind.description()
    with zipfile.ZipFile(kind.fmu) as z:
        binary = z.read(f"binaries/{folder}/{model_identifier}.so")
    for path in {sysconfig.get_config_var("LIBDIR"), sys.prefix, sys.base_prefix}:
        if path:
            assert path.encode() not in binary, path
    soname = sysconfig.get_config_var("INSTSONAME")
    if soname and ".so" in soname:
        assert soname.encode() in binary
