"""Benchmark (issue 14): how long one GPU call of a one-shot render runs, and how long Esc waits.

A one-shot render sends each tile's samples in calls of a batch each, sized from the calls before so
that one takes about CALL_BUDGET_MS (tracer/planner.py). Measured on the Whitted scene (tests/scenes) in
the two settings that ran long before batches: 1024-px tiles at 16 samples (one call was 4.5 s) and
128-px tiles at 256 samples (3.1 s). For each: every call's length (RenderSession.calls), and the wait
for a cancel: ``should_cancel`` turns True at a random moment, and the time until render() returns is
the wait a user sees after Esc. Writes results/calls.json and prints a table; asserts nothing.
"""

from __future__ import annotations

import json
import random
import statistics
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
RESULTS = Path(__file__).parent / "results"
CASES = [dict(name="1024-px tiles, 16 spp", width=1024, height=1024, tile_size=1024, spp=16),
         dict(name="128-px tiles, 256 spp", width=256, height=256, tile_size=128, spp=256)]
CANCELS = 5


def measure(renderer, scene, settings) -> dict:
    with renderer.session() as session:
        session.update(scene, settings)
        start = time.perf_counter()
        session.render()
        render_s = time.perf_counter() - start
        lengths = [ms for _, _, ms in session.calls]
        batches = [samples for _, samples, _ in session.calls]
        rng, waits = random.Random(1), []
        for _ in range(CANCELS):   # Esc at a random moment: the wait is until render() returns
            pressed = time.perf_counter() + rng.uniform(0.05, min(render_s, 2.0) * 0.8)
            session.render(should_cancel=lambda: time.perf_counter() >= pressed)
            waits.append((time.perf_counter() - pressed) * 1000.0)
    return {"render_s": round(render_s, 3), "calls": len(lengths), "longest_call_ms": round(max(lengths), 1),
            "median_call_ms": round(statistics.median(lengths), 1), "largest_batch": max(batches),
            "longest_cancel_wait_ms": round(max(waits), 1)}


def main() -> None:
    from tracer import Renderer, load_scene, with_settings
    from tracer.planner import CALL_BUDGET_MS
    scene, settings = load_scene(ROOT / "tests" / "scenes" / "whitted.json")
    results = {"call_budget_ms": CALL_BUDGET_MS, "cases": []}
    with Renderer() as renderer:
        results["device"] = renderer.device
        for case in CASES:
            case_settings = with_settings(settings, **{k: v for k, v in case.items() if k != "name"})
            results["cases"].append({"name": case["name"], **measure(renderer, scene, case_settings)})
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "calls.json").write_text(json.dumps(results, indent=1) + "\n")
    print(f"{'case':24} {'render s':>9} {'calls':>6} {'longest ms':>11} {'median ms':>10} {'Esc wait ms':>12}")
    for case in results["cases"]:
        print(f"{case['name']:24} {case['render_s']:9.2f} {case['calls']:6d} {case['longest_call_ms']:11.1f} "
              f"{case['median_call_ms']:10.1f} {case['longest_cancel_wait_ms']:12.1f}")


if __name__ == "__main__":
    main()
