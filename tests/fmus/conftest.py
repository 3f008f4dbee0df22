"""Fixtures shared by the FMU tests: every FMU kind, built once per session."""

import pytest

from .hostile_host import build_kinds


@pytest.fixture(scope="session")
def fmu_kinds(tmp_path_factory):
    """``{name: FmuKind}`` of every FMU kind (``hostile_host.build_kinds``)."""
    return {k.name: k for k in build_kinds(tmp_path_factory.mktemp("fmu_kinds"))}
