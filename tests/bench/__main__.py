"""make bench: runs every benchmark (or those named: python -m tests.bench paths ...), then the report.

Each module writes its figures (JSON) and charts (PNG) into tests/bench/results/ and prints a short table.
After each one, results/measured.json records when and on what it ran; at the end tests/bench/report.py
regenerates the tables of docs/benchmarks.md and README.md from the JSON. `python -m tests.bench report`
regenerates them alone, measuring nothing. Benchmarks are not tests: nothing here asserts a time.
"""

import datetime
import importlib
import json
import os
import platform
import sys

from tests.bench import report

BENCHMARKS = ["paths", "stability", "scaling", "speed_vs_accuracy", "defaults", "cycles_sphereflake",
              "cycles_sphereflake_6", "viewport", "calls", "equal_quality", "million", "world", "orbit"]
# Benchmarks that run another's module with arguments: name -> (module, its main's argv).
VARIANTS = {"cycles_sphereflake_6": ("cycles_sphereflake", ["--level", "6"])}


def record_run(name: str) -> None:
    """Note in results/measured.json when, and on what, benchmark `name` has just run."""
    from tracer import Renderer

    with Renderer() as renderer:
        device = renderer.device
    stamps = json.loads(report.MEASURED.read_text()) if report.MEASURED.exists() else {}
    stamps[name] = {"date": datetime.datetime.now(datetime.timezone.utc).date().isoformat(), "device": device,
                    "cpus": os.cpu_count(), "machine": platform.machine()}
    report.MEASURED.write_text(json.dumps(stamps, indent=1, sort_keys=True) + "\n")


def main(names: list[str]) -> None:
    if names == ["report"]:
        report.main()
        return
    for name in names:
        if name not in BENCHMARKS:
            sys.exit(f"unknown benchmark {name!r}; one of {', '.join(BENCHMARKS)}, or report")
    for name in names or BENCHMARKS:
        print(f"== {name}")
        module, *argv = VARIANTS.get(name, (name,))
        importlib.import_module(f"tests.bench.{module}").main(*argv)
        record_run(name)
    print("== report")
    report.main()


if __name__ == "__main__":
    main(sys.argv[1:])
