"""make bench: runs every benchmark (or those named: python -m tests.bench paths ...).

Each module writes its figures (JSON) and charts (PNG) into tests/bench/results/ and prints a short table.
Benchmarks are not tests: nothing here asserts a time.
"""

import importlib
import sys

BENCHMARKS = ["paths", "stability", "scaling", "speed_vs_accuracy", "cycles_sphereflake"]


def main(names: list[str]) -> None:
    for name in names or BENCHMARKS:
        if name not in BENCHMARKS:
            sys.exit(f"unknown benchmark {name!r}; one of {', '.join(BENCHMARKS)}")
        print(f"== {name}")
        importlib.import_module(f"tests.bench.{name}").main()


main(sys.argv[1:])
