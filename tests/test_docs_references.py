"""The repository stands alone: every page the code and the docs refer to is in the repository,
and every code path and dotted name the docs cite in backquotes exists.

Scans the sources, tests, benchmarks and docs for references to a folder outside the repository
(the working specs a clone does not have) and for references to ``docs/*.md`` pages, and checks
that every page referred to exists. A bare page name (``model.md``) resolves only inside
``docs/``; elsewhere it must carry its folder.
"""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCANNED = ("fmus", "orchestrator", "pdem", "track", "docs", "tests", "benchmarks")
SUFFIXES = (".py", ".md", ".toml")
#: The specification pages that were once outside the repository and now live in ``docs/``.
SPEC_PAGES = ("model", "pdem", "interfaces", "coupling")

_OUTSIDE = re.compile(r"(\.\./)?" + "shared" + r"/(spec|paper|STYLE)")
_DOCS_PAGE = re.compile(r"(?<![\w.-])docs/([\w./-]+\.md)")
_BARE_PAGE = re.compile(r"(?<![\w/.-])(" + "|".join(SPEC_PAGES) + r")\.md")


def _files():
    files = [ROOT / "README.md"]
    for folder in SCANNED:
        files += [p for p in sorted((ROOT / folder).rglob("*"))
                  if p.suffix in SUFFIXES and "__pycache__" not in p.parts]
    return [p for p in files if p.resolve() != Path(__file__).resolve()]


def _lines(path):
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        yield f"{path.relative_to(ROOT)}:{number}", line


def test_the_scan_sees_the_tree():
    names = {p.relative_to(ROOT).as_posix() for p in _files()}
    assert {"README.md", "docs/model.md", "pdem/gpdee.py", "fmus/bridge/README.md"} <= names


def test_nothing_points_outside_the_repository():
    hits = [where for path in _files() for where, line in _lines(path) if _OUTSIDE.search(line)]
    assert not hits, f"references outside the repository: {hits}"


def test_every_docs_page_referred_to_exists():
    missing = [(where, page) for path in _files() for where, line in _lines(path)
               for page in _DOCS_PAGE.findall(line) if not (ROOT / "docs" / page).is_file()]
    assert not missing, f"pages that do not exist: {missing}"


@pytest.mark.parametrize("page", SPEC_PAGES)
def test_spec_pages_are_in_docs(page):
    assert (ROOT / "docs" / f"{page}.md").is_file()


def test_bare_page_names_only_inside_docs():
    stray = [where for path in _files() if path.parent != ROOT / "docs"
             for where, line in _lines(path) if _BARE_PAGE.search(line)]
    assert not stray, f"bare page names outside docs/ (write docs/<page>.md): {stray}"


_CODE = re.compile(r"`([^`]+)`")
_PACKAGES = ("fmus", "orchestrator", "pdem", "track", "tests", "benchmarks")
_PATH = re.compile(r"(?<![\w./-])((?:" + "|".join(_PACKAGES) + r")/[\w/.-]*\w)")
_DOTTED = re.compile(r"(?<![\w./-])((?:fmus|orchestrator|pdem|track)(?:\.[A-Za-z_]\w*)+)")


def _resolves(dotted: str) -> bool:
    """A module, or a module and attributes below it (``pkg.mod.Class.method``)."""
    import importlib

    parts = dotted.split(".")
    for k in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:k]))
        except ImportError:
            continue
        try:
            for name in parts[k:]:
                obj = getattr(obj, name)
        except AttributeError:
            return False
        return True
    return False


def _cited(kind):
    for path in sorted((ROOT / "docs").glob("*.md")) + [ROOT / "README.md"]:
        for where, line in _lines(path):
            for span in _CODE.findall(line):
                yield from ((where, hit) for hit in kind.findall(span))


def test_every_code_path_the_docs_name_exists():
    missing = [(where, p) for where, p in _cited(_PATH)
               if not (ROOT / p).exists() and not (ROOT / p.split("::")[0]).exists()]
    assert not missing, f"paths the docs name that do not exist: {missing}"


def _claims_code(dotted: str) -> bool:
    """``pkg.module...`` with a module or subpackage of that name: a code name (``track.psd``),
    not a study setting of the same section (``track.wavelength_min``) or a file (``pdem.h5``)."""
    pkg, sub = dotted.split(".")[:2]
    return (ROOT / pkg / f"{sub}.py").is_file() or (ROOT / pkg / sub).is_dir()


def test_every_dotted_name_the_docs_cite_resolves():
    missing = [(where, d) for where, d in _cited(_DOTTED) if _claims_code(d) and not _resolves(d)]
    assert not missing, f"names the docs cite that do not resolve: {missing}"
