"""The docs: the README stays a short front door, links resolve inside the repository, every source file
they name exists, docs/architecture.md's map names every module, and the generated tables equal what
tests/bench/report.py makes of the committed JSON (so they cannot drift from it)."""

import os
import re
from fnmatch import fnmatch
from pathlib import Path

import pytest

from tests.bench import report

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCUMENTS = [README, *sorted((ROOT / "docs").glob("*.md"))]
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")
FENCE = re.compile(r"^```.*?^```", re.S | re.M)
ARCHITECTURE = ROOT / "docs" / "architecture.md"
# A source file's name, with its folders or a glob (tracer/scene*.py), as the docs write it.
NAMED_FILE = re.compile(r"[\w./*-]*[\w*]\.(?:py|glsl|sh|vert)\b")
URL = re.compile(r"[a-z]+://\S+")
MODULE_FOLDERS = ("tracer", "addon", "shaders")
MODULE_SUFFIXES = (".py", ".glsl", ".vert")


def links(document: Path) -> list[str]:
    """Relative link targets of a Markdown file, outside fenced code, without #anchors."""
    text = FENCE.sub("", document.read_text())
    targets = [target.split("#")[0] for target in LINK.findall(text)]
    return [t for t in targets if t and not re.match(r"[a-z]+:", t)]


def repository_files() -> list[str]:
    """Every file of the checkout, as a path from its root (hidden folders, such as the venvs, left out)."""
    files = []
    for folder, subfolders, names in os.walk(ROOT):
        subfolders[:] = [name for name in subfolders if not name.startswith(".") and name != "__pycache__"]
        files += [(Path(folder) / name).relative_to(ROOT).as_posix() for name in names]
    return files


def named_files(text: str) -> list[str]:
    """The source files a text names (outside web addresses)."""
    return NAMED_FILE.findall(URL.sub("", text))


def exists(named: str, files: list[str]) -> bool:
    """A name with folders is a path from the root; a bare name is that of a file in any folder."""
    if "/" in named:
        return any(fnmatch(path, named) for path in files)
    return any(fnmatch(path.rsplit("/", 1)[-1], named) for path in files)


def test_named_files_are_found_in_prose_and_maps():
    text = "see `tracer/scene*.py` and bvh.glsl, https://example.org/x.py; tests/blender/blender_ui.sh: ok."
    assert named_files(text) == ["tracer/scene*.py", "bvh.glsl", "tests/blender/blender_ui.sh"]
    files = ["tracer/scene_types.py", "shaders/bvh.glsl"]
    assert exists("tracer/scene*.py", files) and exists("bvh.glsl", files)
    assert not exists("tracer/bvh.glsl", files) and not exists("frame.py", files)


@pytest.mark.parametrize("document", DOCUMENTS, ids=lambda path: path.name)
def test_named_files_exist(document):
    files = repository_files()
    missing = [named for named in named_files(document.read_text()) if not exists(named, files)]
    assert not missing, f"{document.name} names files that do not exist: {missing}"


def test_architecture_names_every_module():
    text = ARCHITECTURE.read_text()
    modules = [path for path in repository_files()
               if path.split("/", 1)[0] in MODULE_FOLDERS and path.endswith(MODULE_SUFFIXES)]
    assert len(modules) > 50
    unnamed = [path for path in modules if not re.search(rf"(?<![\w/]){re.escape(path)}\b", text)]
    assert not unnamed, f"docs/architecture.md's map does not name {unnamed}"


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
