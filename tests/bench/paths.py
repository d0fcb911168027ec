"""Benchmark: speed of the tracer's entry points on the Whitted scene, measured side by side.

Writes tests/bench/results/paths.json and prints a short table. Runs are interleaved (compute, fragment,
compute, ...) so that load on the machine affects both alike; wall and CPU times are both reported.
"""

import json
import statistics
from pathlib import Path

from tracer import Renderer, load_scene, with_settings

ROOT = Path(__file__).resolve().parents[2]
RESULTS = Path(__file__).parent / "results"
REPEATS = 7


def main() -> None:
    scene, settings = load_scene(ROOT / "tests/scenes/whitted.json")
    settings = with_settings(settings, width=640, height=480, spp=1)
    with Renderer("compute") as compute, Renderer("fragment") as fragment:
        renderers = {"compute": compute, "fragment": fragment}
        runs = {path: [] for path in renderers}
        for path, renderer in renderers.items():
            renderer.render(scene, settings)  # compile and warm up outside the timed runs
        for _ in range(REPEATS):
            for path, renderer in renderers.items():
                runs[path].append(renderer.render(scene, settings).stats)
    summary = {}
    for path, stats in runs.items():
        summary[path] = {
            "render_ms_median": statistics.median(s["render_ms"] for s in stats),
            "cpu_ms_median": statistics.median(s["cpu_ms"] for s in stats),
            "rays": stats[0]["rays"],
            "rays_per_s_median": statistics.median(s["rays_per_s"] for s in stats),
            "rays_per_cpu_s_median": statistics.median(s["rays"] / (s["cpu_ms"] / 1000.0) for s in stats),
        }
    summary["fragment_over_compute_wall"] = (summary["fragment"]["render_ms_median"]
                                             / summary["compute"]["render_ms_median"])
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "paths.json").write_text(json.dumps({"scene": "whitted", "width": 640, "height": 480, "spp": 1,
                                                    "repeats": REPEATS, "device": runs["compute"][0]["device"],
                                                    "summary": summary, "runs": runs}, indent=1) + "\n")
    print(f"{'path':10} {'render ms':>10} {'cpu ms':>10} {'Mrays/s':>10} {'Mrays/CPU s':>12}")
    for path in runs:
        s = summary[path]
        print(f"{path:10} {s['render_ms_median']:10.1f} {s['cpu_ms_median']:10.1f} {s['rays_per_s_median'] / 1e6:10.2f}"
              f" {s['rays_per_cpu_s_median'] / 1e6:12.2f}")
    print(f"fragment / compute wall time: {summary['fragment_over_compute_wall']:.2f}")

