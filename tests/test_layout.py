"""The layout the brief asks for: tracer/ knows nothing of Blender, the reference knows nothing of the
GPU, shaders stay in rooms of at most 300 lines and Python functions at most 60 lines."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PYTHON_DIRS = ("tracer", "addon")


def imported_modules(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            names.add("." * node.level + (node.module or ""))
    return names


@pytest.mark.parametrize("path", sorted((ROOT / "tracer").glob("*.py")), ids=lambda p: p.name)
def test_tracer_does_not_import_blender(path):
    assert not {name for name in imported_modules(path) if name.split(".")[0] in ("bpy", "mathutils")}


def test_reference_does_not_import_the_gpu_renderer():
    modules = imported_modules(ROOT / "tracer" / "reference.py")
    assert not modules & {".renderer", ".program", ".glstate", "moderngl", "tracer.renderer"}, modules


@pytest.mark.parametrize("path", sorted((ROOT / "shaders").glob("*.glsl")), ids=lambda p: p.name)
def test_shader_files_are_small(path):
    assert len(path.read_text().splitlines()) <= 300


def test_python_functions_are_short():
    long = []
    for folder in PYTHON_DIRS:
        for path in sorted((ROOT / folder).rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    lines = node.end_lineno - node.lineno + 1
                    if lines > 60:
                        long.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.name} ({lines} lines)")
    assert not long, long
