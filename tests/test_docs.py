"""The docs: the README stays a short front door, links resolve inside the repository, and the generated
tables equal what tests/bench/report.py makes of the committed JSON (so they cannot drift from it)."""

import re
from pathlib import Path

import pytest

from tests.bench import report

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCUMENTS = [README, *sorted((ROOT / "docs").glob("*.md"))]
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")
FENCE = re.compile(r"^```.*?^```", re.S | re.M)


def links(document: Path) -> list[str]:
    """Relative link targets of a Markdown file, outside fenced code, without #anchors."""
    text = FENCE.sub("", document.read_text())
    targets = [target.split("#")[0] for target in LINK.findall(text)]
    return [t for t in targets if t and not re.match(r"[a-z]+:", t)]


def test_readme_is_short():
    assert len(README.read_text().splitlines()) <= 200


def test_readme_points_nowhere_outside_the_repository():
    assert "../" not in README.read_text()


@pytest.mark.parametrize("document", DOCUMENTS, ids=lambda path: path.name)
def test_relative_links_resolve(document):
    for target in links(document):
        path = (document.parent / target).resolve()
        assert path.is_relative_to(ROOT), f"{document.name} links outside the repository: {target}"
        assert path.exists(), f"{document.name} links to a missing file: {target}"


@pytest.mark.parametrize("document", report.DOCUMENTS, ids=lambda path: path.name)
def test_generated_tables_match_the_committed_json(document):
    text = document.read_text()
    assert report.MARKER.search(text), f"{document.name} has no generated tables"
    assert report.fill(text) == text, (f"{document.name}'s tables differ from tests/bench/results/*.json: "
                                       "run `python -m tests.bench report`")


def test_every_table_is_shown():
    shown = {match[1] for document in report.DOCUMENTS for match in report.MARKER.findall(document.read_text())}
    assert shown == set(report.TABLES)
