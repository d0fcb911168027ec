"""Benchmark: render time, rays/s and BVH build time against the sphere count, brute force and BVH.

Sphereflake levels 1..6 (10 to 597,871 spheres) at 512x512, depth 5, one sample per pixel; brute force
runs up to level 4 (7,381 spheres: 20 s a frame here; level 5 would take three minutes). Small random
scenes (16..512 spheres, 256x192) locate the crossover that `--accel auto` uses. Runs of the two
methods alternate and each reports its median run (sphereflakes: four BVH runs with three brute-force
runs between them; random scenes: five each). The speed-up is the median over the brute-force runs of
each one's time over the mean of the two BVH runs beside it, so that the host's load, which drifts over
minutes, meets both sides of a ratio alike. CPU time (llvmpipe's threads included) is the figure
compared, wall time beside it.
Writes tests/bench/results/scaling.json and scaling.png.
"""

import json
from pathlib import Path

import matplotlib
import numpy as np

from tracer import Camera, Material, PointLight, RenderSettings, Renderer, Scene, Spheres, World, with_settings
from tracer.bvh_build import build_bvh
from tracer.program import BVH_CROSSOVER
from tracer.sphereflake import sphereflake

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

RESULTS = Path(__file__).parent / "results"
LEVELS = range(1, 7)
BRUTE_FORCE_MAX_LEVEL = 4
CROSSOVER_COUNTS = (16, 32, 64, 128, 256, 512)


def random_scene(count: int, seed: int = 7) -> Scene:
    rng = np.random.default_rng(seed)
    centers = rng.uniform(-4, 4, (count, 3)) * [1, 1, 0.5] + [0, 8, 0]
    radii = rng.uniform(0.05, 0.4, count)
    return Scene(Camera(position=np.zeros(3), forward=np.array([0.0, 1.0, 0.0]), fov_deg=70.0),
                 Spheres(centers, radii, np.zeros(count, dtype=np.int64)),
                 [Material(color=np.array([0.8, 0.5, 0.3]), ks=0.3, kr=0.3, fresnel="none")],
                 [PointLight(position=np.array([3.0, 2.0, 6.0]), strength=60.0)],
                 World(background=np.array([0.2, 0.3, 0.5]))).validate()


def median_run(runs: list) -> dict:
    """The run of median CPU time (the host's load moves single runs by 10-40%), with every run's."""
    middle = sorted(runs, key=lambda stats: stats["cpu_ms"])[len(runs) // 2]
    picked = {key: middle[key] for key in ("render_ms", "cpu_ms", "rays", "rays_per_s", "bvh_nodes", "gpu_scene_bytes")}
    return {**picked, "cpu_ms_runs": [stats["cpu_ms"] for stats in runs]}


def alternated(renderer: Renderer, scene: Scene, settings: RenderSettings, schedule: str) -> tuple[dict, list]:
    """Renders in the order of `schedule` ("b": BVH, "n": brute force) after a warm-up of each method
    (compile, BVH build). Returns each method's median run and, for each brute-force run between two
    BVH runs, its CPU time over theirs (their mean)."""
    order = [{"b": "bvh", "n": "none"}[code] for code in schedule]
    for accel in dict.fromkeys(order):
        renderer.render(scene, with_settings(settings, width=16, height=16, accel=accel))
    runs = {accel: [] for accel in order}
    sequence = []
    for accel in order:
        stats = renderer.render(scene, with_settings(settings, accel=accel)).stats
        runs[accel].append(stats)
        sequence.append((accel, stats["cpu_ms"]))
    speedups = [cpu / ((sequence[i - 1][1] + sequence[i + 1][1]) / 2)
                for i, (accel, cpu) in enumerate(sequence)
                if accel == "none" and 0 < i < len(sequence) - 1
                and sequence[i - 1][0] == sequence[i + 1][0] == "bvh"]
    return {accel: median_run(done) for accel, done in runs.items()}, speedups


def main() -> None:
    with Renderer("compute") as renderer:
        flakes = []
        for level in LEVELS:
            scene, settings = sphereflake(level)
            settings = with_settings(settings, width=512, height=512, max_depth=5)
            row = {"level": level, "spheres": len(scene.spheres)}
            medians, speedups = alternated(renderer, scene, settings,
                                           "bnbnbnb" if level <= BRUTE_FORCE_MAX_LEVEL else "bbbbb")
            row["bvh"] = medians["bvh"]
            row["bvh_build_ms"] = build_bvh(scene.spheres.centers, scene.spheres.radii).build_ms
            if level <= BRUTE_FORCE_MAX_LEVEL:
                row["brute_force"] = medians["none"]
                row["bvh_speedup_cpu_per_frame_runs"] = speedups
                row["bvh_speedup_cpu_per_frame"] = float(np.median(speedups))
                row["bvh_speedup_cpu_per_ray"] = (row["bvh_speedup_cpu_per_frame"] * row["bvh"]["rays"]
                                                  / row["brute_force"]["rays"])
            row["gpu_bytes_per_sphere"] = row["bvh"]["gpu_scene_bytes"] / row["spheres"]
            flakes.append(row)
            print(f"level {level}: {row['spheres']:>7} spheres  bvh {row['bvh']['cpu_ms']:9.1f} ms cpu  "
                  f"{row['bvh']['rays_per_s'] / 1e6:6.2f} Mrays/s  build {row['bvh_build_ms']:8.1f} ms"
                  + (f"  brute {row['brute_force']['cpu_ms']:9.1f} ms cpu  speed-up/ray {row['bvh_speedup_cpu_per_ray']:.1f}x"
                     if "brute_force" in row else ""), flush=True)

        crossover = []
        for count in CROSSOVER_COUNTS:
            scene = random_scene(count)
            settings = RenderSettings(width=256, height=192, spp=1, shadow_samples=1, max_depth=5)
            medians, _ = alternated(renderer, scene, settings, "nb" * 5)
            pair = {accel: medians[accel]["cpu_ms"] for accel in ("none", "bvh")}
            crossover.append({"spheres": count, "brute_force_cpu_ms": pair["none"], "bvh_cpu_ms": pair["bvh"],
                              "bvh_over_brute_force": pair["bvh"] / pair["none"]})
            print(f"random {count:4} spheres: bvh/brute force CPU time {pair['bvh'] / pair['none']:.2f}", flush=True)
        level4, level6 = flakes[3], flakes[5]
        summary = {
            "level4_bvh_speedup_cpu_per_ray": level4["bvh_speedup_cpu_per_ray"],
            "level4_bvh_speedup_cpu_per_frame": level4["bvh_speedup_cpu_per_frame"],
            "level6_over_level4_cpu_per_frame": level6["bvh"]["cpu_ms"] / level4["bvh"]["cpu_ms"],
            "crossover_spheres_in_use": BVH_CROSSOVER,
        }
        RESULTS.mkdir(parents=True, exist_ok=True)
        (RESULTS / "scaling.json").write_text(json.dumps({
            "device": renderer.device, "image": "512x512, depth 5, 1 spp (sphereflake)", "summary": summary,
            "sphereflake": flakes, "crossover_random_256x192": crossover}, indent=1) + "\n")
        _chart(flakes)
        print(f"level 4: BVH {summary['level4_bvh_speedup_cpu_per_ray']:.1f}x brute force per ray "
              f"({summary['level4_bvh_speedup_cpu_per_frame']:.1f}x per frame); level 6 / level 4 frame time "
              f"{summary['level6_over_level4_cpu_per_frame']:.2f}")


def _chart(flakes: list) -> None:
    figure, (time_axis, rate_axis, build_axis) = plt.subplots(1, 3, figsize=(15, 4.5))
    n = [row["spheres"] for row in flakes]
    brute = [row for row in flakes if "brute_force" in row]
    time_axis.loglog(n, [row["bvh"]["cpu_ms"] / 1000 for row in flakes], "o-", label="BVH")
    time_axis.loglog([row["spheres"] for row in brute], [row["brute_force"]["cpu_ms"] / 1000 for row in brute],
                     "s-", label="brute force")
    time_axis.set(xlabel="spheres", ylabel="CPU seconds per frame", title="Sphereflake 512×512, depth 5")
    def per_cpu_second(stats: dict) -> float:
        return stats["rays"] / (stats["cpu_ms"] / 1000.0)

    rate_axis.loglog(n, [per_cpu_second(row["bvh"]) for row in flakes], "o-", label="BVH")
    rate_axis.loglog([row["spheres"] for row in brute], [per_cpu_second(row["brute_force"]) for row in brute],
                     "s-", label="brute force")
    rate_axis.set(xlabel="spheres", ylabel="rays per CPU second", title="Throughput (CPU time: load-independent)")
    build_axis.loglog(n, [row["bvh_build_ms"] / 1000 for row in flakes], "o-", label="build")
    build_axis.loglog(n, np.array(n) * flakes[-1]["bvh_build_ms"] / 1000 / n[-1], ":", label="linear in N")
    build_axis.set(xlabel="spheres", ylabel="seconds", title="BVH build (numpy)")
    for axis in (time_axis, rate_axis, build_axis):
        axis.grid(True, which="both", alpha=0.3)
        axis.legend()
    figure.tight_layout()
    figure.savefig(RESULTS / "scaling.png", dpi=110)
    plt.close(figure)
