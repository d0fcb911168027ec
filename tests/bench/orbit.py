"""Benchmark (issue 25): complete 1-sample frames while the camera orbits, the per-pixel fixed cost, per ray.

    python -m tests.bench.orbit [--against COMMIT]

Through ``Renderer.session()`` on the Whitted scene (tests/scenes/whitted.json), as Rendered mode drives it
(addon/viewport.py's settings: 32-px tiles, Viewport Samples 16, 20 ms slices):

* orbit: each of STEPS steps turns the camera 2 degrees around the scene's look-at point, updates the
  session with ``Change.CAMERA`` and steps it until every pixel of the 480x270 frame has one sample (a
  complete frame). Frames per second are 1000 / the median step's wall ms; its CPU ms (this process's
  time, llvmpipe's threads included) is the figure to compare on a loaded machine.
* fixed cost: the same frame with the camera turned to the sky (every camera ray misses, one ray a pixel)
  against a full frame, interleaved; their ratio is what a pixel costs before it traces anything.
* per ray: the scene's own 640x480, 1 spp one-shot render: rays per CPU second (the minimum of REPEATS).

Each tree runs in fresh processes; ``--against COMMIT`` alternates this tree with COMMIT (a temporary git
worktree) ROUNDS times so that load affects both alike, and reports the ratios. Writes results/orbit.json
and prints a table; asserts nothing.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from contextlib import nullcontext
from pathlib import Path

from tests.bench.against import baseline_tree

ROOT = Path(__file__).resolve().parents[2]
RESULTS = Path(__file__).parent / "results"
STEPS, REPEATS, ROUNDS = 60, 9, 3
FRAME = (480, 270)
# Runs in a fresh interpreter with one tree's tracer first on its path and this file's measure_tree (the
# baseline may predate it); prints one line of JSON.
RUNNER = """
import importlib.util, sys
sys.path.insert(0, sys.argv[1])
spec = importlib.util.spec_from_file_location("orbit_bench", sys.argv[4])
bench = importlib.util.module_from_spec(spec)
spec.loader.exec_module(bench)
print(bench.measure_tree(sys.argv[1], int(sys.argv[2]), int(sys.argv[3])))
"""


def orbit_camera(camera, look_at, degrees: float):
    """``camera`` turned ``degrees`` around the vertical through ``look_at``, still looking at it."""
    import numpy as np
    from dataclasses import replace
    angle = np.radians(degrees)
    offset = camera.position - look_at
    turned = np.array([offset[0] * np.cos(angle) - offset[1] * np.sin(angle),
                       offset[0] * np.sin(angle) + offset[1] * np.cos(angle), offset[2]])
    return replace(camera, position=look_at + turned, forward=-turned / np.linalg.norm(turned))


def frame_ms(session, scene, settings, Change) -> tuple[float, float, int]:
    """Wall and CPU ms until a camera change gives a complete 1-sample frame; its rays."""
    import time
    wall, cpu = time.perf_counter(), time.process_time()
    session.update(scene, settings, Change.CAMERA)
    while session.samples < 1:
        session.step(20.0)
    return (time.perf_counter() - wall) * 1000.0, (time.process_time() - cpu) * 1000.0, session.rays


def measure_tree(root: str, steps: int, repeats: int) -> str:
    """This tree's figures (see the module's doc), as JSON."""
    import json
    import statistics
    from dataclasses import replace
    import numpy as np
    from tracer import Change, Renderer, load_scene, with_settings
    scene, settings = load_scene(f"{root}/tests/scenes/whitted.json")
    look_at = np.array([0.0, 0.0, 1.0])
    view = with_settings(settings, width=FRAME[0], height=FRAME[1], spp=1, adaptive_spp=0, tile_size=32)
    sky = replace(scene, camera=replace(scene.camera, forward=np.array([0.0, 0.0, 1.0]), up=np.array([0.0, 1.0, 0.0])))
    with Renderer("compute") as renderer, renderer.session() as session:
        session.update(scene, view)
        frame_ms(session, scene, view, Change)   # compiled, warm
        orbit = [frame_ms(session, replace(scene, camera=orbit_camera(scene.camera, look_at, 2.0 * step)), view, Change)
                 for step in range(1, steps + 1)]
        full, miss = [], []
        for _ in range(repeats):
            full.append(frame_ms(session, scene, view, Change))
            miss.append(frame_ms(session, sky, view, Change))
        renderer.render(scene, settings)
        one_shot = [renderer.render(scene, settings).stats for _ in range(repeats)]
        device = renderer.device
    best = min(one_shot, key=lambda s: s["cpu_ms"])
    return json.dumps({
        "orbit_wall_ms": statistics.median(w for w, _, _ in orbit), "orbit_cpu_ms": statistics.median(c for _, c, _ in orbit),
        "full_cpu_ms": min(c for _, c, _ in full), "miss_cpu_ms": min(c for _, c, _ in miss),
        "full_rays": full[0][2], "miss_rays": miss[0][2], "one_shot_cpu_ms": best["cpu_ms"], "one_shot_rays": best["rays"],
        "rays_per_cpu_s": best["rays"] / (best["cpu_ms"] / 1000.0), "device": device})


def run_tree(tree: Path) -> dict:
    done = subprocess.run([sys.executable, "-c", RUNNER, str(tree), str(STEPS), str(REPEATS), __file__],
                          capture_output=True, text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def best_of(runs: list[dict]) -> dict:
    """Each figure's best over the rounds (the least loaded); the rays of the first."""
    keys = ("orbit_wall_ms", "orbit_cpu_ms", "full_cpu_ms", "miss_cpu_ms", "one_shot_cpu_ms")
    best = {**runs[0], **{key: min(run[key] for run in runs) for key in keys}}
    best["rays_per_cpu_s"] = best["one_shot_rays"] / (best["one_shot_cpu_ms"] / 1000.0)
    best["fps_wall"], best["fps_cpu"] = 1000.0 / best["orbit_wall_ms"], 1000.0 / best["orbit_cpu_ms"]
    best["miss_over_full"] = best["miss_cpu_ms"] / best["full_cpu_ms"]
    return best


def print_table(trees: dict) -> None:
    rows = [("orbit: complete 1-sample frames/s (wall)", "fps_wall", "{:.1f}"),
            ("orbit: CPU ms a frame (median of steps)", "orbit_cpu_ms", "{:.1f}"),
            ("full frame, CPU ms", "full_cpu_ms", "{:.1f}"), ("all-miss frame, CPU ms", "miss_cpu_ms", "{:.1f}"),
            ("all-miss / full", "miss_over_full", "{:.2f}"),
            ("640x480 1 spp: M rays per CPU s", "rays_per_cpu_s", "{:.2e}")]
    print(f"{'measure':44}" + "".join(f"{name:>14}" for name in trees))
    for label, key, fmt in rows:
        print(f"{label:44}" + "".join(f"{fmt.format(tree[key]):>14}" for tree in trees.values()))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--against", help="a baseline commit to alternate with")
    baseline = parser.parse_args(argv or []).against
    trees, results = {"current": ROOT}, {"steps": STEPS, "repeats": REPEATS, "frame": list(FRAME)}
    with baseline_tree(baseline) if baseline else nullcontext((None, None)) as (commit, baseline_folder):
        if baseline:
            results["baseline"], trees = commit, {"baseline": baseline_folder, **trees}
        runs = {name: [] for name in trees}
        for _ in range(ROUNDS if baseline else 1):
            for name, tree in trees.items():
                runs[name].append(run_tree(tree))
    results["trees"] = {name: best_of(done) for name, done in runs.items()}
    results["runs"] = runs
    if baseline:
        base, current = results["trees"]["baseline"], results["trees"]["current"]
        if (base["full_rays"], base["one_shot_rays"]) != (current["full_rays"], current["one_shot_rays"]):
            sys.exit("the trees trace different rays: not the same work")
        results["speedup_orbit_cpu"] = base["orbit_cpu_ms"] / current["orbit_cpu_ms"]
        results["speedup_per_ray_cpu"] = base["one_shot_cpu_ms"] / current["one_shot_cpu_ms"]
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "orbit.json").write_text(json.dumps(results, indent=1) + "\n")
    print_table(results["trees"])


if __name__ == "__main__":
    from tests.bench.__main__ import record_run
    main(sys.argv[1:])
    record_run("orbit")
