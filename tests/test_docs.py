"""The documentation holds together: links resolve, pages are reachable, tables are current.

- every relative link of the README, the changelog and ``docs/*.md`` names a file that
  exists, and every ``#anchor`` a heading of its page (GitHub's slugs);
- every ``docs/`` page is linked from the README (a page nobody links is never read), and
  the README stays one or two screens;
- the errors table of ``docs/api.md`` is the service's ``PROBLEM_TYPES`` and its settings
  table lists every ``Settings`` field (the deployment page's compose table too);
- the sample files under ``examples/`` are what ``scripts/make_examples.py`` draws.

The examples' code blocks are run by ``tests/test_doc_examples.py``.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import re
import sys
from pathlib import Path
from types import ModuleType

import cv2
import numpy as np
import pytest

from service.problems import PROBLEM_TYPES
from service.settings import Settings, env_name

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
#: Notes the other engineers leave for the lead to fold into the pages; not pages.
INCOMING = re.compile(r"incoming-.*\.md$")
PAGES = sorted(p for p in DOCS.glob("*.md") if not INCOMING.search(p.name))
DOCUMENTS = [ROOT / "README.md", ROOT / "CHANGELOG.md", *PAGES]
README_MAX_LINES = 250  # "fits on a screen or two" (issue 20)

LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")
FENCE = re.compile(r"^```.*?^```", re.S | re.M)


def _without_code(text: str) -> str:
    """The Markdown outside fenced blocks and inline code, where a link is a link."""
    return re.sub(r"`[^`\n]*`", "", FENCE.sub("", text))


def slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"`|\*\*|\*", "", heading.strip().lower())
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def anchors(path: Path) -> set[str]:
    heads = re.findall(r"^#{1,6} (.+)$", FENCE.sub("", path.read_text()), re.M)
    return {slug(h) for h in heads}


def relative_links(path: Path) -> list[str]:
    links = LINK.findall(_without_code(path.read_text()))
    return [link for link in links if not re.match(r"[a-z][a-z0-9+.-]*:", link)]


def test_pages_exist() -> None:
    names = {p.name for p in PAGES}
    for page in ("api.md", "scenes.md", "calibration.md", "deployment.md", "quality.md"):
        assert page in names
    for page in ("benchmarks.md", "testing.md", "conventions.md", "robust.md"):
        assert page in names
    assert (ROOT / "CHANGELOG.md").is_file()


@pytest.mark.parametrize("doc", DOCUMENTS, ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_resolve(doc: Path) -> None:
    bad = []
    for link in relative_links(doc):
        target, _, anchor = link.partition("#")
        path = (doc.parent / target).resolve() if target else doc
        if not path.exists():
            bad.append(
                f"{link}: no file {path.relative_to(ROOT) if ROOT in path.parents else path}"
            )
        elif anchor and path.suffix == ".md" and anchor not in anchors(path):
            bad.append(f"{link}: no heading #{anchor} in {path.name}")
    assert not bad, f"{doc.name}: " + "; ".join(bad)


def test_link_checker_catches_a_broken_link(tmp_path: Path) -> None:
    # The checker itself: a missing file and a missing heading are both reported.
    (tmp_path / "a.md").write_text("# Title\n\n[x](b.md) [y](#nowhere) [z](#title) `[q](no.md)`\n")
    assert relative_links(tmp_path / "a.md") == ["b.md", "#nowhere", "#title"]
    assert anchors(tmp_path / "a.md") == {"title"}
    assert slug("Health, failures and restarts") == "health-failures-and-restarts"
    assert slug("Is there a part at all?") == "is-there-a-part-at-all"


def test_readme_names_every_page_and_fits_on_a_screen() -> None:
    readme = ROOT / "README.md"
    text = readme.read_text()
    named = {
        Path(link.partition("#")[0]).name
        for link in relative_links(readme)
        if link.startswith("docs/") and link.partition("#")[0].endswith(".md")
    }
    assert named == {p.name for p in PAGES}, "every docs/ page is linked from the README"
    lines = text.count("\n")
    assert lines <= README_MAX_LINES, f"README.md has {lines} lines"
    # The two commands of a fresh machine come first, with the port.
    assert text.index("scripts/serve.sh") < text.index("scripts/test.sh") < text.index("## A first")
    assert "--port" in text and "DUALGRASP_PORT" in text


def _table(text: str, heading: str) -> list[list[str]]:
    """The rows of the first table under ``## heading`` (cells stripped, header skipped)."""
    section = text.split(f"\n## {heading}\n", 1)[1].split("\n## ", 1)[0]
    rows = [line for line in section.splitlines() if line.startswith("|")]
    return [[c.strip() for c in row.strip("|").split("|")] for row in rows[2:]]


def test_errors_table_is_the_services_codes() -> None:
    rows = _table((DOCS / "api.md").read_text(), "Errors")
    documented = {row[1].strip("`"): (int(row[0]), row[2]) for row in rows}
    assert documented == {code: (status, text) for code, (status, text) in PROBLEM_TYPES.items()}


def test_every_setting_is_documented() -> None:
    names = {env_name(f.name) for f in dataclasses.fields(Settings)}
    api = {row[0].strip("`") for row in _table((DOCS / "api.md").read_text(), "Settings")}
    assert names <= api, f"missing from docs/api.md: {sorted(names - api)}"
    compose = " ".join(r[0] for r in _table((DOCS / "deployment.md").read_text(), "Configure"))
    # The test-only hold directory is no deployment setting.
    missing = {n for n in names if f"`{n}`" not in compose} - {"DUALGRASP_TEST_HOLD_DIR"}
    assert not missing, f"missing from docs/deployment.md's compose table: {sorted(missing)}"


def _make_examples() -> ModuleType:
    spec = importlib.util.spec_from_file_location(
        "make_examples", ROOT / "scripts" / "make_examples.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("make_examples", module)
    spec.loader.exec_module(module)
    return module


def test_examples_are_what_the_script_draws() -> None:
    make = _make_examples()
    for name, drawn in make.pictures().items():
        stored = cv2.imread(str(ROOT / "examples" / name), cv2.IMREAD_UNCHANGED)
        assert stored is not None, name
        assert stored.dtype == drawn.dtype and np.array_equal(stored, drawn), name
    stored_boundary = json.loads((ROOT / "examples" / "boundary.json").read_text())
    assert stored_boundary == make.boundary()
    total = sum(p.stat().st_size for p in (ROOT / "examples").iterdir())
    assert total < 400_000, f"examples/ holds {total} bytes"
