"""Benchmark: the engine's sample settings (addon/properties.py) against their neighbours, side by side.

The three committed .blend scenes at speed_vs_accuracy's WIDTH px through the add-on's export, the engine
panel's defaults otherwise (one shadow sample). Each candidate's relative MSE is taken against the tracer's own TRUTH_SPP
uniform samples (4 shadow samples), so it measures sampling error alone, and its time is the minimum CPU
time of REPEATS renders after a warm-up, the candidates round-robin. Writes results/defaults.json and
prints a short table.
"""

import json
import math
import sys
import time
from pathlib import Path

from tests.bench import speed_vs_accuracy as sva

RESULTS = Path(__file__).parent / "results"
TRUTH_SPP, REPEATS = 512, 3
ENGINE_DEFAULTS = "2 + 16 adaptive, threshold 0.05"   # addon/properties.py's samples, adaptive samples, threshold
CANDIDATES = {
    "8 samples": dict(spp=8, adaptive_spp=0),
    "2 + 8 adaptive, threshold 0.1": dict(spp=2, adaptive_spp=8, adaptive_threshold=0.1),
    "2 + 8 adaptive, threshold 0.05": dict(spp=2, adaptive_spp=8, adaptive_threshold=0.05),
    "4 + 8 adaptive, threshold 0.05": dict(spp=4, adaptive_spp=8, adaptive_threshold=0.05),
    "1 + 16 adaptive, threshold 0.05": dict(spp=1, adaptive_spp=16, adaptive_threshold=0.05),
    ENGINE_DEFAULTS: dict(spp=2, adaptive_spp=16, adaptive_threshold=0.05),
    "2 + 16 adaptive, threshold 0.1": dict(spp=2, adaptive_spp=16, adaptive_threshold=0.1),
    "4 + 16 adaptive, threshold 0.05": dict(spp=4, adaptive_spp=16, adaptive_threshold=0.05),
    "2 + 32 adaptive, threshold 0.05": dict(spp=2, adaptive_spp=32, adaptive_threshold=0.05),
}


def main() -> None:
    from tracer import Renderer, with_settings

    bpy, bu = sva._blender()
    results = []
    with Renderer("compute") as renderer:
        for name in sva.SCENES:
            sva._open(bpy, bu, name)   # at sva.WIDTH, the engine panel's defaults
            exported = sva._export(bpy)
            base = exported.settings
            engine = {k: getattr(base, k) for k in CANDIDATES[ENGINE_DEFAULTS]}
            if not all(math.isclose(engine[k], v, rel_tol=1e-6) for k, v in CANDIDATES[ENGINE_DEFAULTS].items()):
                sys.exit(f"ENGINE_DEFAULTS is not what addon/properties.py exports: {engine}")
            truth = renderer.render(exported.scene, with_settings(base, spp=TRUTH_SPP, adaptive_spp=0,
                                                                  shadow_samples=4)).image
            settings = {label: with_settings(base, **values) for label, values in CANDIDATES.items()}
            images = {label: renderer.render(exported.scene, s).image for label, s in settings.items()}
            cpu = {label: [] for label in settings}
            for _ in range(REPEATS):
                for label, s in settings.items():
                    start = time.process_time()
                    renderer.render(exported.scene, s)
                    cpu[label].append(time.process_time() - start)
            row = {"scene": name, "size": [base.width, base.height], "candidates": {
                label: {"relative_mse": sva.relative_mse(images[label], truth), "cpu_s": min(cpu[label]),
                        "cpu_s_runs": cpu[label]} for label in settings}}
            results.append(row)
            print(f"{name:10} " + " | ".join(f"{label}: {c['relative_mse']:.5f} @ {1000 * c['cpu_s']:.0f} ms"
                                             for label, c in row["candidates"].items()), flush=True)
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "defaults.json").write_text(json.dumps(
        {"device": renderer.device, "truth_spp": TRUTH_SPP, "repeats": REPEATS, "engine_defaults": ENGINE_DEFAULTS,
         "scenes": results}, indent=1) + "\n")


if __name__ == "__main__":
    main()
