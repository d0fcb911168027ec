"""The layout the brief asks for: tracer/ knows nothing of Blender, the reference knows nothing of the
GPU, shaders stay in rooms of at most 300 lines, modules in addon/ and tracer/ of at most 400, functions
(Python and GLSL) of at most 60 lines, identifiers in American spelling, and the scripts for a real
Blender (tests/blender/) out of pytest's way."""

import ast
import fnmatch
import io
import json
import re
import subprocess
import sys
import tokenize
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FUNCTION_DIRS = ("tracer", "addon", "tests/bench")
MODULE_DIRS = ("tracer", "addon")
SPELLING_DIRS = ("tracer", "addon", "shaders", "tests")
MAX_FUNCTION_LINES = 60
MAX_MODULE_LINES = 400
BRITISH = re.compile("centre|colour", re.I)   # the project's prose is British; its identifiers are not
REAL_BLENDER_SCRIPTS = ROOT / "tests" / "blender"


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


@pytest.mark.parametrize("path", sorted((ROOT / "tracer").glob("reference*.py")), ids=lambda p: p.name)
def test_reference_does_not_import_the_gpu_renderer(path):
    modules = imported_modules(path)
    assert not modules & {".renderer", ".program", ".glstate", "moderngl", "tracer.renderer"}, modules


@pytest.mark.parametrize("path", sorted((ROOT / "shaders").glob("*.glsl")), ids=lambda p: p.name)
def test_shader_files_are_small(path):
    assert len(path.read_text().splitlines()) <= 300


# ---- functions and modules ------------------------------------------------------------------------

def python_files(folder: str) -> list[Path]:
    return sorted((ROOT / folder).rglob("*.py"))


@pytest.mark.parametrize("folder", FUNCTION_DIRS)
def test_python_functions_are_short(folder):
    long = []
    for path in python_files(folder):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                lines = node.end_lineno - node.lineno + 1
                if lines > MAX_FUNCTION_LINES:
                    long.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.name} ({lines} lines)")
    assert not long, long


@pytest.mark.parametrize("folder", MODULE_DIRS)
def test_modules_are_small(folder):
    large = [f"{path.relative_to(ROOT)} ({count} lines)" for path in python_files(folder)
             if (count := len(path.read_text().splitlines())) > MAX_MODULE_LINES]
    assert not large, large


GLSL_SIGNATURE = re.compile(r"^[ \t]*(?:[A-Za-z_]\w*[ \t]+)+([A-Za-z_]\w*)[ \t]*\([^;{}]*\)\s*\{", re.M)


def _blanked(match: re.Match) -> str:
    return re.sub(r"[^\n]", " ", match.group())


def glsl_without_comments(source: str) -> str:
    """GLSL with its comments blanked (line numbers kept)."""
    return re.sub(r"//[^\n]*|/\*.*?\*/", _blanked, source, flags=re.S)


def glsl_functions(source: str) -> list[tuple[str, int, int]]:
    """(name, first line, last line) of every function GLSL source defines: a signature at brace depth 0,
    its body up to the matching brace. Comments and preprocessor lines (macros' braces) do not count."""
    code = re.sub(r"^[ \t]*#(?:[^\n]*\\\n)*[^\n]*", _blanked, glsl_without_comments(source), flags=re.M)
    functions = []
    for match in GLSL_SIGNATURE.finditer(code):
        if code.count("{", 0, match.start()) != code.count("}", 0, match.start()):
            continue   # inside a body: a statement, not a signature
        depth, end = 0, match.end() - 1
        for end in range(match.end() - 1, len(code)):
            depth += {"{": 1, "}": -1}.get(code[end], 0)
            if depth == 0:
                break
        assert depth == 0, f"no closing brace for {match[1]}"
        functions.append((match[1], code.count("\n", 0, match.start()) + 1, code.count("\n", 0, end) + 1))
    return functions


def test_glsl_functions_are_found_with_their_bodies():
    source = "\n".join([
        "// a comment with a brace { and vec3 fake() {",        # 1
        "struct Hit { float t; int index; };",                  # 2
        "uniform vec3 u_color;",                                # 3
        "#define STEP(i) \\",                                   # 4
        "    { x += i; }",                                      # 5
        "float one(float x) { return x; }",                     # 6
        "/* vec3 hidden() {",                                   # 7
        "   } */",                                              # 8
        "highp vec3 two(vec3 a,",                               # 9
        "               out vec3 b)",                           # 10
        "{",                                                    # 11
        "    if (a.x > 0.0) {",                                 # 12
        "        b = a; // }",                                  # 13
        "    }",                                                # 14
        "    return b;",                                        # 15
        "}",                                                    # 16
        "void three();",                                        # 17
        "void main() {",                                        # 18
        "}",                                                    # 19
    ])
    assert glsl_functions(source) == [("one", 6, 6), ("two", 9, 16), ("main", 18, 19)]


@pytest.mark.parametrize("path", sorted((ROOT / "shaders").glob("*.glsl")), ids=lambda p: p.name)
def test_glsl_functions_are_short(path):
    long = [f"{name}:{first} ({last - first + 1} lines)" for name, first, last in glsl_functions(path.read_text())
            if last - first + 1 > MAX_FUNCTION_LINES]
    assert not long, long


# ---- spelling -------------------------------------------------------------------------------------

def british_identifiers(path: Path) -> set[str]:
    """Identifiers (not comments or strings) of a Python or GLSL file that spell centre or colour."""
    text = path.read_text()
    if path.suffix == ".py":   # the tokens, and the syntax tree for names inside f-strings (one token in 3.11)
        names = [token.string for token in tokenize.generate_tokens(io.StringIO(text).readline)
                 if token.type == tokenize.NAME]
        names += [node.id for node in ast.walk(ast.parse(text)) if isinstance(node, ast.Name)]
    else:
        names = re.findall(r"[A-Za-z_]\w*", glsl_without_comments(text))
    return {name for name in names if BRITISH.search(name)}


def test_british_identifiers_are_found_in_code_only(tmp_path):
    (tmp_path / "a.py").write_text('colour_of = 1  # centre\nname = "centre"\nclass Centred: pass\n'
                                   'shown = f"centre {colour_shown}"\n')
    (tmp_path / "a.glsl").write_text("// colour\nvec3 u_colour; /* centre */ float x = centre_of(1.0);\n")
    assert british_identifiers(tmp_path / "a.py") == {"colour_of", "Centred", "colour_shown"}
    assert british_identifiers(tmp_path / "a.glsl") == {"u_colour", "centre_of"}


@pytest.mark.parametrize("folder", SPELLING_DIRS)
def test_identifiers_use_american_spelling(folder):
    files = [p for suffix in ("*.py", "*.glsl", "*.vert") for p in (ROOT / folder).rglob(suffix)]
    british = {f"{path.relative_to(ROOT)}": sorted(names) for path in sorted(files)
               if (names := british_identifiers(path))}
    assert not british, british


# ---- the scripts for a real Blender -----------------------------------------------------------------

def test_real_blender_scripts_are_not_test_files(pytestconfig):
    patterns = [*pytestconfig.getini("python_files"), "conftest.py"]
    scripts = sorted(path.name for path in REAL_BLENDER_SCRIPTS.iterdir())
    assert "chroot_check.py" in scripts and "blender_chroot.sh" in scripts, scripts
    assert not [name for name in scripts if any(fnmatch.fnmatch(name, pattern) for pattern in patterns)]


def test_collecting_the_tests_imports_no_real_blender_script():
    """pytest --collect-only over tests/ in a fresh process: no test from tests/blender/, and no module
    loaded from there (chroot_check and ui_check run their checks when imported)."""
    code = ("import json, sys, pytest\n"
            "rc = pytest.main(['--collect-only', '-q', '-p', 'no:cacheprovider', 'tests'])\n"
            "files = [getattr(m, '__file__', None) or '' for m in list(sys.modules.values())]\n"
            "print('MODULES ' + json.dumps([f for f in files if 'tests/blender/' in f.replace(chr(92), '/')]))\n"
            "sys.exit(rc)\n")
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    assert not [line for line in done.stdout.splitlines() if line.startswith("tests/blender/")]
    (modules,) = [json.loads(line[len("MODULES "):]) for line in done.stdout.splitlines() if line.startswith("MODULES ")]
    assert not modules, modules
