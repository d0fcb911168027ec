"""make test-versions: the add-on's tests (tests/addon) and the documented batch render on every Blender the
extension supports, as the `bpy` module of each release, each in a virtual environment of its own.

    python -m tests.versions [--only 4.2.23 ...] [--no-docs]

bpy 5.1 and later are built for Python 3.13 only (requirements-py313.lock); earlier releases for Python
3.11 (requirements.lock, with its bpy pin swapped). 5.0.1 is make test's .venv. On the current release
the add-on's modules run with DeprecationWarnings as errors. Writes tests/bench/results/versions.json and
rewrites its table in docs/blender.md; exits 1 when any version fails a test, hangs, or fails the render.
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ElementTree
from dataclasses import asdict, dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "tests" / "bench" / "results" / "versions.json"
CURRENT = "5.3.1"
MAKE_TEST = "5.0.1"        # make test's own .venv (requirements.lock)
# Each release: the Python it is built for and the lock file its environment installs.
VERSIONS = {"4.2.23": "3.11", "4.5.18": "3.11", MAKE_TEST: "3.11", CURRENT: "3.13"}
LOCKS = {"3.11": ROOT / "requirements.lock", "3.13": ROOT / "requirements-py313.lock"}
PIP = "pip==25.3"
TEST_TIMEOUT_S = 1200      # a hang at exit (bpy 4.5's teardown) shows as this, not as a stuck CI
RENDER_TIMEOUT_S = 300
WARNING_LINE = re.compile(r"^Whitted GL: warning: (.*)$", re.M)


@dataclass
class VersionResult:
    bpy: str
    python: str
    passed: int = 0
    failed: int = 0
    skipped: int = 0
    errors: int = 0
    tests_exit: int | None = None      # None: killed at TEST_TIMEOUT_S
    tests_s: float = 0.0
    render_exit: int | None = None
    render_s: float = 0.0
    render_warnings: list | None = None
    skip_reasons: dict | None = None

    @property
    def ok(self) -> bool:
        return self.tests_exit == 0 and self.failed == 0 and self.errors == 0 and self.render_exit == 0


def find_python(version: str) -> str:
    """A Python interpreter of ``version`` (3.11, 3.13): on PATH, or pyenv's."""
    candidates = [shutil.which(f"python{version}")]
    pyenv = shutil.which("pyenv")
    if pyenv:
        root = subprocess.run([pyenv, "root"], capture_output=True, text=True).stdout.strip()
        candidates += sorted(glob.glob(f"{root}/versions/{version}*/bin/python{version}"), reverse=True)
    for candidate in filter(None, candidates):
        # pyenv's shims are on PATH for every version but fail for those not selected
        if subprocess.run([candidate, "-c", "import venv"], capture_output=True).returncode == 0:
            return candidate
    raise SystemExit(f"error: no Python {version} found (on PATH or through pyenv); bpy needs it")


def requirements(bpy_version: str) -> list[str]:
    """The lock file's pins with bpy at ``bpy_version``."""
    lines = LOCKS[VERSIONS[bpy_version]].read_text().splitlines()
    return [line for line in lines if line and not line.startswith("bpy==")] + [f"bpy=={bpy_version}"]


def environment(bpy_version: str) -> Path:
    """The virtual environment of one bpy release, made (or remade, when its pins changed) on demand."""
    if bpy_version == MAKE_TEST:
        subprocess.run(["make", "--no-print-directory", ".venv/.installed"], cwd=ROOT, check=True)
        return ROOT / ".venv"
    venv = ROOT / f".venv-bpy-{bpy_version}"
    pins = "\n".join(requirements(bpy_version)) + "\n"
    stamp = venv / ".versions-installed"
    if stamp.exists() and stamp.read_text() == pins:
        return venv
    python = find_python(VERSIONS[bpy_version])
    print(f"--- bpy {bpy_version}: installing into {venv.name} (Python {VERSIONS[bpy_version]})", flush=True)
    subprocess.run([python, "-m", "venv", "--clear", str(venv)], check=True)
    pip = [str(venv / "bin" / "python"), "-m", "pip", "install", "--quiet"]
    subprocess.run(pip + ["--upgrade", PIP], check=True)
    with tempfile.NamedTemporaryFile("w", suffix=".txt") as handle:
        handle.write(pins)
        handle.flush()
        subprocess.run(pip + ["-r", handle.name], check=True)
    stamp.write_text(pins)
    return venv


def run_tests(result: VersionResult, python: Path, workdir: Path) -> None:
    report = workdir / "junit.xml"
    command = [str(python), "-m", "pytest", "tests/addon", "-q", "-p", "no:cacheprovider",
               f"--junitxml={report}", "-o", "junit_family=xunit2"]
    if result.bpy == CURRENT:
        command += ["-W", "error::DeprecationWarning:addon"]
    start = time.perf_counter()
    try:
        completed = subprocess.run(command, cwd=ROOT, env=_env(), timeout=TEST_TIMEOUT_S)
        result.tests_exit = completed.returncode
    except subprocess.TimeoutExpired:
        result.tests_exit = None
    result.tests_s = round(time.perf_counter() - start, 1)
    if report.exists():
        _count(result, ElementTree.parse(report).getroot())


def _count(result: VersionResult, root) -> None:
    reasons: dict[str, int] = {}
    for case in root.iter("testcase"):
        outcome = next((child.tag for child in case if child.tag in ("failure", "error", "skipped")), "passed")
        if outcome == "skipped":
            reason = case.find("skipped").get("message", "").removeprefix("Skipped: ")
            reasons[reason] = reasons.get(reason, 0) + 1
        field = {"passed": "passed", "failure": "failed", "error": "errors", "skipped": "skipped"}[outcome]
        setattr(result, field, getattr(result, field) + 1)
    result.skip_reasons = reasons


def run_render(result: VersionResult, python: Path, workdir: Path) -> None:
    """The README's render: whitted.blend through `python -m addon`, its exit status, time and warnings."""
    command = [str(python), "-m", "addon", "blend_scenes/whitted.blend", "-o", str(workdir / "whitted.png")]
    start = time.perf_counter()
    try:
        completed = subprocess.run(command, cwd=ROOT, env=_env(), timeout=RENDER_TIMEOUT_S,
                                   capture_output=True, text=True)
        result.render_exit = completed.returncode
        result.render_warnings = WARNING_LINE.findall(completed.stdout)
        if completed.returncode != 0:
            print(completed.stdout[-2000:], completed.stderr[-2000:], sep="\n")
    except subprocess.TimeoutExpired:
        result.render_exit = None
    result.render_s = round(time.perf_counter() - start, 2)


def _env() -> dict:
    return {**os.environ, "PYTHONPATH": str(ROOT)}


def check(bpy_version: str) -> VersionResult:
    venv = environment(bpy_version)
    result = VersionResult(bpy=bpy_version, python=VERSIONS[bpy_version])
    python = venv / "bin" / "python"
    with tempfile.TemporaryDirectory() as workdir:
        print(f"--- bpy {bpy_version}: tests/addon", flush=True)
        run_tests(result, python, Path(workdir))
        print(f"--- bpy {bpy_version}: python -m addon blend_scenes/whitted.blend", flush=True)
        run_render(result, python, Path(workdir))
    return result


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tests.versions", description=__doc__.splitlines()[0])
    parser.add_argument("--only", nargs="+", choices=list(VERSIONS), help="these releases only")
    parser.add_argument("--no-docs", action="store_true", help="leave versions.json and docs/blender.md as they are")
    args = parser.parse_args(argv)
    results = [check(version) for version in (args.only or VERSIONS)]
    print(f"{'bpy':8} {'passed':>6} {'failed':>6} {'skipped':>7} {'tests s':>8} {'render':>6} {'s':>6} warnings")
    for r in results:
        print(f"{r.bpy:8} {r.passed:6} {r.failed + r.errors:6} {r.skipped:7} {r.tests_s:8.1f} "
              f"{str(r.render_exit):>6} {r.render_s:6.2f} {len(r.render_warnings or [])}")
    if not args.no_docs and not args.only:
        RESULTS.write_text(json.dumps({"machine": platform.machine(), "cpus": os.cpu_count(),
                                       "date": time.strftime("%Y-%m-%d"),
                                       "versions": [asdict(r) for r in results]}, indent=1) + "\n")
        from tests.bench import report
        report.main()
    failed = [r.bpy for r in results if not r.ok]
    if failed:
        print(f"make test-versions: FAILED on bpy {', '.join(failed)}", file=sys.stderr)
        return 1
    print("make test-versions: OK")
    return 0


if __name__ == "__main__":
    sys.exit(main())
