"""Benchmark: this tree against an earlier commit, side by side (not part of `make bench`).

    python -m tests.bench.against COMMIT

checks COMMIT out into a temporary git worktree and renders a few cases with each tree in turn, in fresh
processes (each warms up, then renders REPEATS times), alternating the trees ROUNDS times so that load on the
machine affects both alike. Every case must trace the same rays in both trees. Writes results/against.json
(the minimum CPU time of each tree per case, and their ratio) and prints a short table.
"""

import argparse
import json
import subprocess
import sys
import tempfile
from contextlib import contextmanager
from pathlib import Path

from tests.bench.__main__ import record_run

ROOT = Path(__file__).resolve().parents[2]
RESULTS = Path(__file__).parent / "results"
ROUNDS, REPEATS = 5, 5
# name, scene (a test scene or a sphereflake level), settings over the scene's own
CASES = [
    ("Whitted 640×480, 1 spp (per-ray throughput)", "whitted", {"width": 640, "height": 480, "spp": 1}),
    ("Whitted 320×240, 2 + 16 adaptive (the engine's defaults)", "whitted",
     {"width": 320, "height": 240, "spp": 2, "adaptive_spp": 16, "adaptive_threshold": 0.05}),
    ("lights scene 320×240, 4 spp", "area_light", {"width": 320, "height": 240, "spp": 4}),
    ("sphereflake level 4, 512×512, 1 spp (BVH)", "flake4", {}),
]
# Runs in a fresh interpreter with one tree first on its path: min CPU ms and rays of REPEATS renders.
RUNNER = """
import json, sys
sys.path.insert(0, sys.argv[1])
from tracer import Renderer, load_scene, with_settings
from tracer.sphereflake import sphereflake
name, overrides = sys.argv[2], json.loads(sys.argv[3])
scene, settings = sphereflake(4) if name == "flake4" else load_scene(f"{sys.argv[1]}/tests/scenes/{name}.json")
settings = with_settings(settings, **overrides)
with Renderer("compute") as renderer:
    renderer.render(scene, settings)
    runs = [renderer.render(scene, settings).stats for _ in range(int(sys.argv[4]))]
print(json.dumps({"cpu_ms": min(s["cpu_ms"] for s in runs), "wall_ms": min(s["render_ms"] for s in runs),
                  "rays": runs[0]["rays"], "device": runs[0]["device"]}))
"""


def run(tree: Path, scene: str, overrides: dict) -> dict:
    done = subprocess.run([sys.executable, "-c", RUNNER, str(tree), scene, json.dumps(overrides), str(REPEATS)],
                          capture_output=True, text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


@contextmanager
def baseline_tree(commit: str):
    """``commit`` of this repository checked out into a temporary git worktree, removed after the block:
    (its short hash, its folder)."""
    short = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", commit],
                           capture_output=True, text=True, check=True).stdout.strip()
    with tempfile.TemporaryDirectory() as scratch:
        tree = Path(scratch) / "baseline"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(tree), short],
                       capture_output=True, check=True)
        try:
            yield short, tree
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(tree)], capture_output=True)


def compared_cases(baseline: Path) -> list[dict]:
    """Every case rendered ROUNDS times by each tree in turn: the least CPU time of each, and their ratio."""
    cases = []
    for name, scene, overrides in CASES:
        runs = {"baseline": [], "current": []}
        for _ in range(ROUNDS):
            for tree, key in ((baseline, "baseline"), (ROOT, "current")):
                runs[key].append(run(tree, scene, overrides))
        best = {key: min(done, key=lambda r: r["cpu_ms"]) for key, done in runs.items()}
        if best["baseline"]["rays"] != best["current"]["rays"]:
            sys.exit(f"{name}: the trees trace different rays ({best['baseline']['rays']:,} against "
                     f"{best['current']['rays']:,}): not the same work")
        cases.append({"case": name, "rays": best["current"]["rays"],
                      "baseline_cpu_ms": best["baseline"]["cpu_ms"], "current_cpu_ms": best["current"]["cpu_ms"],
                      "baseline_wall_ms": best["baseline"]["wall_ms"], "current_wall_ms": best["current"]["wall_ms"],
                      "speedup_cpu": best["baseline"]["cpu_ms"] / best["current"]["cpu_ms"],
                      "rays_per_cpu_s": best["current"]["rays"] / (best["current"]["cpu_ms"] / 1000.0),
                      "runs": runs})
        print(f"{name:58} {cases[-1]['baseline_cpu_ms']:8.1f} -> {cases[-1]['current_cpu_ms']:8.1f} CPU ms"
              f"  {cases[-1]['speedup_cpu']:.2f}x", flush=True)
    return cases


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("commit", help="the baseline: any commit of this repository")
    with baseline_tree(parser.parse_args().commit) as (commit, baseline):
        cases = compared_cases(baseline)
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    changed = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "--", "tracer", "shaders", "addon"],
                             capture_output=True, text=True).stdout.strip()   # the renderer's code, not results
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "against.json").write_text(json.dumps(
        {"baseline": commit, "current": head.stdout.strip() + (" with uncommitted changes" if changed else ""),
         "device": cases[0]["runs"]["current"][0]["device"], "rounds": ROUNDS, "repeats": REPEATS, "cases": cases},
        indent=1) + "\n")
    record_run("against")


if __name__ == "__main__":
    main()
