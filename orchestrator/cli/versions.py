"""The installed versions of trainbridge's dependencies against the versions last known good
(``trainbridge info --versions``).

The known-good versions are ``orchestrator/constraints.txt`` (``name==version`` per line, the
``pip freeze`` of an environment in which the whole test suite passed; the repository's top-level
``constraints.txt`` points pip at it). CI installs unpinned, as the README does, so that a new
release of a dependency shows up as a failure there; this report tells a user whose fresh
install fails which versions moved.
"""

from __future__ import annotations

import platform
import re
from importlib import metadata, resources

__all__ = ["known_good", "version_report", "CONSTRAINTS"]

#: The package resource holding the known-good versions.
CONSTRAINTS = "constraints.txt"


def _canonical(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def known_good(text: str | None = None) -> dict[str, str]:
    """Canonical package name → version, from the constraints text (default: the shipped
    ``orchestrator/constraints.txt``); comments and other lines are skipped."""
    if text is None:
        text = resources.files("orchestrator").joinpath(CONSTRAINTS).read_text()
    out = {}
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if "==" in line:
            name, version = (s.strip() for s in line.split("==", 1))
            out[_canonical(name)] = version
    return out


def _direct_requirements() -> list[str]:
    """trainbridge's own requirements, the test extra's included (canonical names, in order)."""
    names: list[str] = []
    for req in metadata.requires("trainbridge") or []:
        name = _canonical(re.split(r"[\s;<>=!~\[]", req, maxsplit=1)[0])
        if name not in names:
            names.append(name)
    return names


def _installed(name: str) -> str | None:
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return None


def _status(installed: str | None, good: str | None) -> str:
    if good is None:
        return "not in the known-good list"
    if installed is None:
        return "not installed"
    return "ok" if installed == good else "differs"


def version_report(constraints: str | None = None) -> dict:
    """Installed against known-good versions.

    Parameters
    ----------
    constraints : str, optional
        Constraints text (default: the shipped file).

    Returns
    -------
    dict
        ``trainbridge``, ``python``, ``blas`` (numpy's BLAS and its version), ``constraints``
        (where the known-good versions come from) and ``packages``: one dict per direct
        requirement, then per other package of the constraints that is installed in another
        version, with ``name``, ``installed``, ``known_good`` and ``status`` (``ok``,
        ``differs``, ``not installed``, ``not in the known-good list``).
    """
    good = known_good(constraints)
    direct = _direct_requirements()
    rows = []
    for name in direct:
        inst = _installed(name)
        rows.append({"name": name, "installed": inst, "known_good": good.get(name),
                     "status": _status(inst, good.get(name))})
    for name, version in good.items():
        inst = _installed(name)
        if name not in direct and inst is not None and inst != version:
            rows.append({"name": name, "installed": inst, "known_good": version,
                         "status": "differs"})
    try:
        import numpy as np

        blas = np.show_config(mode="dicts")["Build Dependencies"]["blas"]
        blas_text = f"{blas.get('name', '?')} {blas.get('version', '?')}"
    except Exception:  # numpy without the build information: not worth failing the report
        blas_text = "unknown"
    return {"trainbridge": _installed("trainbridge") or "unknown",
            "python": platform.python_version(), "blas": blas_text,
            "constraints": "orchestrator/constraints.txt" if constraints is None
            else "the given text", "packages": rows}
