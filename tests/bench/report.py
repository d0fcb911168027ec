"""The tables of docs/benchmarks.md and README.md, generated from tests/bench/results/*.json.

Each generated table sits between two marker comments in the Markdown,

    <!-- table:NAME -->
    ...                      (rewritten from the JSON)
    <!-- /table -->

and everything outside the markers is written by hand. `python -m tests.bench report` rewrites the
tables without measuring anything; `make bench` does it after the benchmarks. tests/test_docs.py
checks that the committed tables are what this module makes of the committed JSON, so the numbers in
the docs cannot drift from the measurements.

When and where each benchmark ran is in results/measured.json (written by tests/bench/__main__.py
after each benchmark); the device string comes from the benchmark's own JSON where it records one.
"""

from __future__ import annotations

import json
import math
import re
from functools import lru_cache, partial
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
RESULTS = Path(__file__).parent / "results"
MEASURED = RESULTS / "measured.json"
DOCUMENTS = [ROOT / "README.md", ROOT / "docs" / "benchmarks.md", ROOT / "docs" / "blender.md"]
MARKER = re.compile(r"(<!-- table:([\w-]+) -->\n)(.*?)(<!-- /table -->)", re.S)
# Result files written by a benchmark of another name.
BENCHMARK_OF = {"stability_intersection": "stability", "stability_offsets": "stability",
                "stability_ground": "stability", "fuzz": "stability"}
SCENE_NAMES = {"whitted": "Whitted", "lights": "lights", "instances": "instances"}
# tests/bench/cycles_sphereflake.py's result files by sphereflake level (level 4's predate the others).
FLAKE_RESULTS = {4: "cycles_sphereflake", 6: "cycles_sphereflake_6"}


# ---- reading and formatting ---------------------------------------------------------------------------

@lru_cache(maxsize=None)
def load(name: str) -> dict:
    return json.loads((RESULTS / f"{name}.json").read_text())


def stamp(name: str) -> dict:
    stamps = json.loads(MEASURED.read_text()) if MEASURED.exists() else {}
    return stamps.get(BENCHMARK_OF.get(name, name), {})


def measured(*names: str) -> str:
    """One line saying when, and on what, the named result files were measured."""
    groups: dict[str, list[str]] = {}
    for name in names:
        data, when = load(name), stamp(name)
        where = data.get("device") or when.get("device", "an unrecorded device")
        if "cpus" in when:
            where += f" with {when['cpus']} CPUs ({when.get('machine', '?')})"
        file = f"`{name}.json` {when.get('date', '(undated)')}"
        if "blender" in data:
            file += f" (Blender {data['blender']})"
        groups.setdefault(where, []).append(file)
    return "*Measured: " + "; ".join(f"{', '.join(files)} on {where}" for where, files in groups.items()) + ".*"


def table(header: list[str], rows: list[list]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(cell).replace("|", "\\|") for cell in row) + " |" for row in rows]
    return "\n".join(lines)


def block(caption: str, *tables: str) -> str:
    return "\n\n".join([caption, *tables]) + "\n\n"  # a blank line ends the table before the marker


def sci(x: float, digits: int = 2) -> str:
    """`digits` significant digits: 2.6e-7 (not 2.6e-07) below 0.001, 0.0016, 464, 4,649."""
    if x == 0:
        return "0"
    if abs(x) >= 10 ** digits:
        return f"{x:,.0f}"
    if abs(x) >= 1e-3:
        return f"{x:.{digits}g}"
    mantissa, exponent = f"{x:.{digits - 1}e}".split("e")
    return f"{mantissa}e{int(exponent)}"


def decade(x: float) -> str:
    """A power of ten as 1e-4, 1, 1e6."""
    exponent = round(math.log10(x))
    return "1" if exponent == 0 else f"1e{exponent}"


def signed(x: float) -> str:
    return ("+" if x > 0 else "") + sci(x)


def pct(x: float) -> str:
    return f"{100 * x:.1f}%"


def times(x: float | None) -> str:
    return "—" if x is None else f"{x:.1f}×" if x >= 10 else f"{x:.2f}×"


def mega(x: float) -> str:
    return f"{x / 1e6:.2f} M"


# ---- paths ----------------------------------------------------------------------------------------------

def paths() -> str:
    data = load("paths")
    rows = [[path, f"{s['render_ms_median']:.0f}", f"{s['cpu_ms_median']:.0f}", f"{s['rays']:,}",
             mega(s["rays_per_s_median"]), mega(s["rays_per_cpu_s_median"])]
            for path, s in data["summary"].items() if isinstance(s, dict)]
    caption = (measured("paths") + f" {data['scene'].capitalize()} scene, {data['width']}×{data['height']}, "
               f"{data['spp']} spp, medians of {data['repeats']} interleaved runs; fragment / compute wall "
               f"time {data['summary']['fragment_over_compute_wall']:.2f}.")
    return block(caption, table(["path", "wall ms", "CPU ms", "rays", "rays/s", "rays/CPU s"], rows))


def against() -> str:
    data = load("against")
    rows = [[c["case"], f"{c['rays']:,}", f"{c['baseline_cpu_ms']:.0f}", f"{c['current_cpu_ms']:.0f}",
             times(c["speedup_cpu"]), mega(c["rays_per_cpu_s"])] for c in data["cases"]]
    caption = (measured("against") + f" Commit {data['current']} against {data['baseline']}: fresh processes "
               f"alternated {data['rounds']} times, each the minimum CPU time of {data['repeats']} renders "
               "after a warm-up; both trace the same rays.")
    return block(caption, table(["case", "rays", f"CPU ms at {data['baseline']}", "CPU ms now", "speed-up",
                                 "rays/CPU s now"], rows))


# ---- stability ------------------------------------------------------------------------------------------

def intersection() -> str:
    data = load("stability_intersection")
    methods = data["methods"]
    shown = [1.0, 10.0, 100.0, 1e3, 1e4, 1e5, 1e6, 1e7]
    rows = []
    for by_method in zip(*methods.values()):   # one row per distance ratio, in every method's list
        ratio = by_method[0]["distance_over_radius"]
        if any(abs(ratio - s) <= 1e-9 * s for s in shown):
            rows.append([decade(ratio)] + [sci(r["max_relative_error_t"]) for r in by_method])
    errors = table(["distance / radius"] + [f"{m}: max relative error of t" for m in methods], rows)
    decisions = []
    for ratio, by_method in data["summary"].items():
        if isinstance(by_method, dict):
            for method, r in by_method.items():
                decisions.append([ratio, method, sci(r["max_relative_error_t"]), sci(r["max_error_t_in_radii"]),
                                  pct(r["decision_error_rate_across"]), pct(r["decision_error_rate_silhouette"])])
    decision_table = table(["distance / radius", "method", "max relative error of t", "error of t in radii",
                            "wrong hit/miss, rays across", "wrong hit/miss, near the silhouette"], decisions)
    caption = (measured("stability_intersection") + f" {data['rays']:,} float32 rays, radii "
               f"{decade(data['radii'][0])} to {decade(data['radii'][-1])}; the geometric method is "
               f"{data['summary']['geometric_over_tracer_error_at_1e6']:.0f}× the tracer's error at 10⁶.")
    return block(caption, errors, decision_table)


def offsets() -> str:
    data = load("stability_offsets")
    totals = data["totals_per_scale"]
    scales = [f"{s:g}" for s in data["scales"]]  # the JSON's keys
    per_scale = table(["method (acne / leaks)"] + [f"scale {decade(s)}" for s in data["scales"]],
                      [[m] + [f"{t['acne'][s]} / {t['leaks'][s]}" for s in scales] for m, t in totals.items()])
    kinds = list(next(iter(totals.values())))
    overall = table(["method"] + [k.replace("_", " ") for k in kinds],
                    [[m] + [sum(t[k].values()) for k in kinds] for m, t in totals.items()])
    rows = data["rows"]
    caption = (measured("stability_offsets") + f" Per scale, {len(data['sun_elevations_deg'])} sun elevations "
               f"pooled ({', '.join(f'{e:g}°' for e in data['sun_elevations_deg'])}); about "
               f"{sum(r['lit_samples'] for r in rows) // len(scales)} lit and "
               f"{sum(r['contact_shadow_samples'] for r in rows) // len(scales)} contact-shadow samples per scale.")
    methods = table(["method", "ray origin"], [[m, text] for m, text in data["methods"].items()])
    return block(caption, methods, per_scale, "Totals over all scales:", overall)


def ground() -> str:
    data = load("stability_ground")
    methods = list(data["methods"])
    rows = [[decade(row["radius"])] + [f"{pct(row[m]['over_1e-3'])} / {signed(row[m]['mean_error'])}" for m in methods]
            for row in data["rows"]]
    caption = (measured("stability_ground") + f" {data['size'][0]}×{data['size'][1]}; per method, the pixels with "
               "error over 1e-3 (the tests allow 1%) / the error of the image's mean.")
    return block(caption, table(["ground radius"] + methods, rows),
                 table(["method", "the ground"], [[m, text] for m, text in data["methods"].items()]))


def fuzz() -> str:
    data = load("fuzz")
    q, bound = data["quantiles_over_scenes"], data["bound"]
    names = {"median": "median pixel error", "over_1e-2": "fraction of pixels over 1e-2",
             "max": "worst pixel error", "coverage": "coverage (fraction of pixels hit)"}
    rows = [[names[key], *(sci(q[key][p]) for p in ("p50", "p90", "p99", "p100")),
             sci(bound[key]) if key in bound else ""] for key in names]
    caption = (measured("fuzz") + f" {data['seeds']} seeded scenes; all pixels finite: "
               f"{'yes' if data['all_finite'] else 'NO'}; within the test's bound: {data['within_bound']}.")
    return block(caption, table(["per scene", "50%", "90%", "99%", "worst scene", "bound"], rows))


# ---- scaling ----------------------------------------------------------------------------------------------

def _flake_row(row: dict) -> list:
    bvh, brute = row["bvh"], row.get("brute_force")
    return [f"level {row['level']}", f"{row['spheres']:,}", f"{bvh['cpu_ms'] / 1000:.2f}",
            mega(bvh["rays"] / (bvh["cpu_ms"] / 1000)),
            f"{brute['cpu_ms'] / 1000:.2f}" if brute else "(not run)",
            times(row["bvh_speedup_cpu_per_ray"]) if brute else ""]


def _build_time(ms: float) -> str:
    return f"{ms:.1f} ms" if ms < 1000 else f"{ms / 1000:.1f} s"


def scaling() -> str:
    data = load("scaling")
    flakes = table(["sphereflake", "spheres", "BVH CPU s", "BVH rays per CPU s", "brute force CPU s",
                    "BVH speed-up (per ray)", "BVH build", "GPU bytes per sphere"],
                   [_flake_row(r) + [_build_time(r["bvh_build_ms"]), f"{r['gpu_bytes_per_sphere']:.1f}"]
                    for r in data["sphereflake"]])
    crossover = table(["random spheres", "brute force CPU ms", "BVH CPU ms", "BVH / brute force"],
                      [[r["spheres"], f"{r['brute_force_cpu_ms']:.1f}", f"{r['bvh_cpu_ms']:.1f}",
                        f"{r['bvh_over_brute_force']:.2f}"] for r in data["crossover_random_256x192"]])
    s = data["summary"]
    level4 = data["sphereflake"][3]
    caption = (measured("scaling") + f" {data['image']}. Level 4: BVH speed-up per ray "
               f"{times(s['level4_bvh_speedup_cpu_per_ray'])} (its pairs "
               + ", ".join(times(x) for x in level4["bvh_speedup_cpu_per_frame_runs"])
               + f"); level 6 takes {times(s['level6_over_level4_cpu_per_frame'])} level 4's time.")
    return block(caption, flakes, f"Crossover (random scenes at 256×192; `auto` uses the BVH from "
                 f"{s['crossover_spheres_in_use']} spheres on):", crossover)


# ---- speed against accuracy -------------------------------------------------------------------------------

def _scenes() -> list[dict]:
    return load("speed_vs_accuracy")["scenes"]


def _speedup(entry: dict, time_key: str) -> str:
    """An equal-quality speed-up, or its bound where Cycles' curve does not reach the tracer's error."""
    return ("≥ " if entry.get("lower_bound") else "") + times(entry[time_key])


def sva_defaults() -> str:
    rows = []
    for s in _scenes():
        d = s["defaults_vs_cycles"]
        mse, flip = d["equal_quality_speedup"]["relative_mse"], d["equal_quality_speedup"]["flip"]
        rows.append([SCENE_NAMES[s["scene"]], f"{s['resolution'][0]}×{s['resolution'][1]}", s["spheres"],
                     sci(d["error"]), sci(d["flip"]), f"{1000 * d['wall_s']:.0f} / {1000 * d['cpu_s']:.0f}",
                     sci(d["cycles_16"]["error"]), f"{d['cycles_16']['wall_s']:.2f}",
                     f"{_speedup(mse, 'wall_s')} / {_speedup(mse, 'cpu_s')}",
                     f"{_speedup(flip, 'wall_s')} / {_speedup(flip, 'cpu_s')}"])
    defaults = _scenes()[0]["engine_defaults"]
    check = load("speed_vs_accuracy")["truth_check"]
    caption = (measured("speed_vs_accuracy") + " Engine defaults: " + ", ".join(
        f"{k.replace('_', ' ')} {v:g}" if isinstance(v, float) else f"{k.replace('_', ' ')} {v}"
        for k, v in defaults.items()) + f". Errors against the Mitsuba truth, which agrees with the float64 "
        f"reference to {check['srgb_rmse']:.4f} sRGB RMSE ({check['scene']}, {check['size'][0]}×{check['size'][1]}, "
        f"roughness ≥ {check['roughness_at_least']:g}).")
    return block(caption, table(["scene", "size", "spheres", "tracer rel. MSE", "tracer FLIP",
                                 "tracer ms wall / CPU", "Cycles 16 spp rel. MSE", "Cycles 16 spp s wall",
                                 "equal-quality speed-up by rel. MSE, wall / CPU",
                                 "by FLIP, wall / CPU"], rows))


def defaults() -> str:
    data = load("defaults")
    scenes = data["scenes"]
    rows = []
    for label in scenes[0]["candidates"]:
        name = f"**{label}** (the engine's defaults)" if label == data["engine_defaults"] else label
        rows.append([name] + [f"{sci(s['candidates'][label]['relative_mse'])}, "
                              f"{1000 * s['candidates'][label]['cpu_s']:.0f} ms" for s in scenes])
    caption = (measured("defaults") + f" Relative MSE against the tracer's own {data['truth_spp']} samples, "
               f"minimum CPU time of {data['repeats']} round-robin renders; "
               f"{scenes[0]['size'][0]} px wide, one shadow sample.")
    return block(caption, table(["setting"] + [SCENE_NAMES[s["scene"]] for s in scenes], rows))


def sva_cycles() -> str:
    scenes = _scenes()
    rows = []
    for i, point in enumerate(scenes[0]["cycles"]):
        rows.append([point["samples"]] + [f"{sci(s['cycles'][i]['error'])} · {s['cycles'][i]['wall_s']:.2f} s"
                                          for s in scenes])
    return block(measured("speed_vs_accuracy") + " Relative MSE against the physical truth · wall time.",
                 table(["Cycles samples"] + [SCENE_NAMES[s["scene"]] for s in scenes], rows))


def _setting(point: dict) -> str:
    sweep, value = point["sweep"], point["value"]
    if sweep == "defaults":
        return "**defaults**"
    if sweep == "spp x shadow":
        return f"{value.replace('x', ' × ')} (samples × shadow samples)"
    if sweep == "specular":
        return f"{value} highlights"
    return f"{sweep.replace('_', ' ')} {value:g}" if isinstance(value, float) else f"{sweep.replace('_', ' ')} {value}"


def sva_sweeps() -> str:
    scenes = _scenes()
    rows = []
    for i, point in enumerate(scenes[0]["tracer"]):
        cells = []
        for s in scenes:
            p = s["tracer"][i]
            front = "¹" if i in s["pareto_front"]["error"] else ""
            cells.append(f"{sci(p['error'])}{front} · {1000 * p['wall_s']:.0f} ms")
        rows.append([_setting(point)] + cells)
    caption = (measured("speed_vs_accuracy") + " One setting changed from the defaults at a time, then "
               "samples × shadow samples; relative MSE against the physical truth · wall time. "
               "¹ on the Pareto front of error against time.")
    return block(caption, table(["setting"] + [SCENE_NAMES[s["scene"]] for s in scenes], rows))


def sva_budget() -> str:
    scenes = _scenes()
    budgets = [s["error_budget"] for s in scenes]
    rows = [["bias of the converged tracer"] + [sci(b["bias_converged_tracer"]) for b in budgets],
            ["Cycles' own noise at 256 samples"] + [sci(b["cycles_noise"]) for b in budgets],
            ["left when both sides drop the specular layer"]
            + [sci(b["residual_without_specular_layer"]) for b in budgets]]
    for cause in budgets[0]["causes_delta_relative_mse"]:
        rows.append([cause] + [signed(b["causes_delta_relative_mse"][cause]) for b in budgets])
    converged = budgets[0]["converged_tracer"]
    caption = (measured("speed_vs_accuracy") + " Converged tracer: " + ", ".join(
        f"{k.replace('_', ' ')} {v:g}" for k, v in converged.items()) + "; relative MSE against "
        "converged Cycles, and the change each cause makes when it alone is put back.")
    return block(caption, table(["cause"] + [SCENE_NAMES[s["scene"]] for s in scenes], rows))


# ---- the sphereflake against Cycles ---------------------------------------------------------------------------

def _tracer_at(data: dict, samples: int) -> dict:
    return next(t for t in data["tracer"] if t["samples"] == samples)


def flake(level: int = 4) -> str:
    data = load(FLAKE_RESULTS[level])
    spp, q, fit = data["engine_settings"]["samples"], data["equal_quality"], data["cycles_fit"]
    t = _tracer_at(data, spp)
    below = max((c for c in data["cycles"] if c["samples"] <= q["cycles_samples"]), key=lambda c: c["samples"])
    above = min((c for c in data["cycles"] if c["samples"] > q["cycles_samples"]), key=lambda c: c["samples"])
    end_to_end = data["pixels"] * q["cycles_samples"] / q["cycles_op_wall_s"]
    rows = [
        ["samples per pixel", f"{spp} (the .blend's engine setting)",
         f"{q['cycles_samples']:.1f} (equal quality, between {below['samples']} and {above['samples']})"],
        [f"relative MSE against Cycles {data['converged']['samples']} spp", sci(q["tracer_error"], 3),
         f"{sci(q['tracer_error'], 3)} ({below['samples']} spp: {sci(below['error'], 3)}, "
         f"{above['samples']} spp: {sci(above['error'], 3)})"],
        ["rays/s", f"{mega(t['rays_per_s'])} ({t['rays']:,} rays)", "not reported by Cycles"],
        ["camera samples/s", f"{t['camera_samples_per_s'] / 1e3:.0f} k (tracing)",
         f"{fit['sampling_camera_samples_per_s'] / 1e3:.0f} k (sampling, the fit's slope); "
         f"{end_to_end / 1e3:.0f} k end to end"],
        ["time per frame, render operator, wall", f"{t['op_wall_s']:.2f} s (export {t['export_s']:.2f} s)",
         f"{q['cycles_op_wall_s']:.2f} s (setup {fit['setup_wall_s']:.2f} s)"],
        ["time per frame, render operator, CPU", f"{t['op_cpu_s']:.2f} s", f"{q['cycles_op_cpu_s']:.2f} s"],
        ["tracing only, wall / CPU", f"{t['render_s']:.2f} s / {t['render_cpu_s']:.2f} s",
         f"{q['cycles_sampling_wall_s']:.2f} s / {q['cycles_sampling_cpu_s']:.2f} s (samples × slope)"],
        ["**speed-up at equal quality** (Cycles' time / the tracer's)",
         f"**{times(q['speedup_op_wall'])} wall, {times(q['speedup_op_cpu'])} CPU**",
         f"tracing only: {times(q['speedup_sampling_vs_tracer_render'])} wall, "
         f"{times(q['speedup_sampling_cpu_vs_tracer_render_cpu'])} CPU"],
    ]
    load_avg = ", ".join(f"{x:.1f}" for x in data["load_avg_before"])
    caption = (measured(FLAKE_RESULTS[level]) + f" {data['size'][0]}×{data['size'][1]}, {data['spheres']:,} "
               f"spheres; load average (1, 5, 15 min) at the start {load_avg}.")
    return block(caption, table(["", "tracer (WHITTED_GL)", f"Cycles {data['cycles_settings']['device']}"], rows))


def flake_sweep(level: int = 4) -> str:
    data = load(FLAKE_RESULTS[level])
    rows = [[t["samples"], sci(t["error"], 3), f"{t['equal_quality_cycles_samples']:.1f}",
             f"{t['op_wall_s']:.2f}", times(t["equal_quality_speedup_op_wall"])] for t in data["tracer"]]
    direct = data[f"tracer_direct_sphereflake{level}"]
    caption = (measured(FLAKE_RESULTS[level]) + f" The CLI's own sphereflake({level}) scene ({direct['width']}×"
               f"{direct['height']}, {direct['spp']} spp, depth {direct['max_depth']}, {direct['specular']}): "
               f"{mega(direct['rays_per_s'])} rays/s.")
    return block(caption, table(["tracer samples", "relative MSE", "Cycles samples at equal quality",
                                 "operator wall s", "speed-up at equal quality (wall)"], rows))


# ---- README headlines -------------------------------------------------------------------------------------------

# ---- viewport ----------------------------------------------------------------------------------------------

VIEWPORT_ROWS = [   # (result key, what was measured, its target in results["targets"])
    ("whitted_edit", "Whitted scene: move a sphere → first complete frame, pixel size 2", "edit_ms"),
    ("whitted_converge", "Whitted scene: move the camera → 16 samples, pixel size 1", "converge_s"),
    ("flake_edit", "sphereflake + 1 sphere: move it → first complete frame, pixel size 2", "flake_edit_ms"),
]


def _viewport_ms(ms: float, target: str) -> str:
    return f"{ms / 1000:.2f} s" if target.endswith("_s") else f"{ms:.0f} ms"


def _viewport_rows() -> list[tuple[str, dict, str, str]]:
    """(label, result row, wall time, target) per measurement."""
    data = load("viewport")
    return [(label, data[key], _viewport_ms(data[key]["wall_ms"], target),
             _viewport_ms(data["targets"][target] * (1000.0 if target.endswith("_s") else 1.0), target))
            for key, label, target in VIEWPORT_ROWS]


def viewport() -> str:
    data = load("viewport")
    rows = [[label, "×".join(map(str, row["frame"])), wall, f"{row['cpu_ms'] / 1000:.2f} s", f"{row['slices']:.0f}",
             f"{row['longest_slice_ms']:.0f} ms", goal] for label, row, wall, goal in _viewport_rows()]
    caption = (measured("viewport") + f" Region {data['region'][0]}×{data['region'][1]}, camera view; medians of "
               f"{data['whitted_edit']['runs']} runs. The sphereflake moves refit the BVH, with "
               f"{data['flake_edit']['full_exports']} full exports. The 16 samples rendered as F12 renders them "
               f"take {data['whitted_converge']['one_shot_wall_ms'] / 1000:.2f} s wall, "
               f"{data['whitted_converge']['one_shot_cpu_ms'] / 1000:.2f} s CPU.")
    return block(caption, table(["Rendered mode", "frame", "wall", "CPU", "slices", "longest slice", "target"],
                                rows))


def readme_viewport() -> str:
    rows = [[label, f"{wall} (target {goal})"] for label, _, wall, goal in _viewport_rows()]
    return block(measured("viewport"), table(["Rendered mode, 960×540 camera view", "wall"], rows))


# ---- calls -------------------------------------------------------------------------------------------------

def calls() -> str:
    data = load("calls")
    rows = [[case["name"], f"{case['render_s']:.2f} s", case["calls"], f"{case['longest_call_ms']:.0f} ms",
             f"{case['median_call_ms']:.0f} ms", case["largest_batch"], f"{case['longest_cancel_wait_ms']:.0f} ms"]
            for case in data["cases"]]
    caption = measured("calls") + f" Call budget {data['call_budget_ms']:.0f} ms; Whitted scene."
    return block(caption, table(["one-shot render", "time", "GPU calls", "longest call", "median call",
                                 "largest batch", "longest Esc wait"], rows))


def readme_accuracy() -> str:
    q, bound = load("fuzz")["quantiles_over_scenes"], load("fuzz")["bound"]
    at_1e6 = load("stability_intersection")["summary"]["1e6"]
    totals = load("stability_offsets")["totals_per_scale"]
    faults = {m: sum(t["acne"].values()) + sum(t["leaks"].values()) for m, t in totals.items()}
    errors = ", ".join(sci(s["defaults_vs_cycles"]["error"]) for s in _scenes())
    rows = [
        [f"GPU against the float64 reference, {load('fuzz')['seeds']} random scenes: worst scene's median "
         "pixel error", f"{sci(q['median']['p100'])} (bound {sci(bound['median'])})"],
        ["… and its share of pixels off by more than 1e-2",
         f"{pct(q['over_1e-2']['p100'])} (bound {pct(bound['over_1e-2'])})"],
        ["ray–sphere distance t at distance/radius 10⁶, relative error: tracer / textbook geometric",
         f"{sci(at_1e6['tracer']['max_relative_error_t'])} / {sci(at_1e6['geometric']['max_relative_error_t'])}"],
        ["shadow acne + light leaks at a contact, scales 1e-3 to 1e5: error-bounded offset / fixed epsilon",
         f"{faults['error_bounded']:,} / {faults['fixed_epsilon']:,}"],
        ["relative MSE against the analytic truth (Mitsuba) at the engine defaults (Whitted, lights, instances)",
         errors],
        ["… and of converged Cycles (4096 samples, fine meshes)",
         ", ".join(sci(s["converged_cycles_vs_physical_truth"]["error"]) for s in _scenes())],
    ]
    return block(measured("fuzz", "stability_intersection", "stability_offsets", "speed_vs_accuracy"),
                 table(["accuracy", "measured"], rows))


def _ratio(entry: dict) -> str:
    """An equal-quality CPU ratio, or its bound where the other curve does not reach the error."""
    cpu = entry["cpu"]
    if cpu["ratio"] is not None:
        return times(cpu["ratio"])
    return f"≥ {times(cpu['ratio_at_least'])}" if "ratio_at_least" in cpu else f"≤ {times(cpu['ratio_at_most'])}"


def equal_quality() -> str:
    data = load("equal_quality")
    rows = [[p["renderer"], p["settings_name"], f"{p['rmse']:.4f}", f"{p['cpu_s']:.3f}", f"{p['wall_s']:.3f}"]
            for p in data["points"] if p["cpu_s"] is not None]
    targets = [[label.replace("tracer defaults", "the scene file's (1 spp)").replace("tracer ", ""), f"{entry['rmse']:.4f}", f"{entry['cpu_s']:.3f}", _ratio(entry["mitsuba"]),
                _ratio(entry["cycles"])] for label, entry in data["equal_quality"].items()]
    truth = data["truth"]
    caption = (measured("equal_quality") + f" whitted.json at {data['width']}×{data['height']}, box filter; sRGB "
               f"RMSE against Mitsuba {data['versions']['mitsuba']} ({truth['variant']}, the Whitted integrator) at "
               f"{truth['spp']} spp, which agrees with the float64 reference to {data['truth_check']['rmse']:.4f}; "
               "CPU and wall seconds, minimum of the interleaved runs.")
    addon = data["addon"]
    through = (f"Through the add-on (blend_scenes/whitted.blend, its own materials, the engine's defaults, "
               f"{addon['settings']['spp']} + {addon['settings']['adaptive_spp']} adaptive samples): "
               f"{addon['addon_cpu_s']:.3f} CPU s for export and render against {addon['direct_cpu_s']:.3f} for "
               f"the render alone; sRGB RMSE {addon['rmse_against_its_own_truth']:.4f} against a Mitsuba truth of "
               "the .blend's own export.")
    return block(caption, through, table(["tracer setting", "its RMSE", "its CPU s", "Mitsuba CPU / tracer CPU",
                                 "Cycles CPU / tracer CPU"], targets),
                 table(["renderer", "setting", "sRGB RMSE", "CPU s", "wall s"], rows))


def _samples(settings: dict) -> str:
    """'2 + 8 adaptive samples', or '8 samples'."""
    extra = settings.get("adaptive_spp", 0)
    return f"{settings['spp']} + {extra} adaptive samples" if extra else f"{settings['spp']} samples"


def readme_speed() -> str:
    paths_summary = load("paths")["summary"]
    scenes = _scenes()
    quality = load("equal_quality")
    engine = quality["equal_quality"][f"tracer {quality['engine_defaults']}"]
    rows = [
        ["Whitted scene, 640×480, 1 spp, depth 5: compute / fragment path",
         " / ".join(f"{mega(paths_summary[path]['rays'] / (paths_summary[path]['cpu_ms_median'] / 1000))}"
                    for path in ("compute", "fragment")) + " rays per CPU second", ""],
        [f"Whitted scene, {quality['width']}×{quality['height']}, {quality['engine_defaults']} samples (the engine's defaults): "
         f"against Mitsuba 3 / Cycles", f"{engine['cpu_s']:.2f} CPU s",
         f"{_ratio(engine['mitsuba'])} / {_ratio(engine['cycles'])} CPU"],
        [f"three .blend scenes, 160 px wide, {_samples(scenes[0]['engine_defaults'])}: Whitted / lights / instances",
         " / ".join(f"{1000 * s['defaults_vs_cycles']['wall_s']:.0f}" for s in scenes) + " ms",
         " / ".join(_speedup(s["defaults_vs_cycles"]["equal_quality_speedup"]["relative_mse"], "wall_s")
                    for s in scenes) + " (wall)"],
    ]
    for flake_data in map(load, FLAKE_RESULTS.values()):
        q = flake_data["equal_quality"]
        rows.append([f"sphereflake, {flake_data['spheres']:,} spheres, {flake_data['size'][0]}×{flake_data['size'][1]}, "
                     f"{flake_data['engine_settings']['samples']} spp, through Blender: against Cycles",
                     f"{_tracer_at(flake_data, flake_data['engine_settings']['samples'])['op_wall_s']:.2f} s",
                     f"{times(q['speedup_op_wall'])} wall, {times(q['speedup_op_cpu'])} CPU"])
    return block(measured("paths", "equal_quality", "speed_vs_accuracy", *FLAKE_RESULTS.values()),
                 table(["speed", "tracer", "faster at equal error"], rows))


def world() -> str:
    data = load("world")
    rows = [[name, row["world_samples"], row["world_samples"] * data["samples"], f"{row['mean_ratio']:.4f}",
             f"{row['relative_rmse']:.4f}", f"{row['cpu_ms']:.0f} ms"]
            for name, scene_rows in data["scenes"].items() for row in scene_rows]
    caption = measured("world") + (f" {data['size'][0]}×{data['size'][1]}, {data['samples']} camera samples; "
                                   f"Cycles (no bounces) {data['cycles_samples']} samples; world {data['world']}.")
    return block(caption, table(["scene", "world samples", "per pixel", "ours / Cycles", "relative RMSE",
                                 "tracer CPU"], rows))


def million() -> str:
    """tests/bench/million.py: BVH builders side by side, Haines' level 8, a million-point cloud against Cycles."""
    data = load("million")
    rows = []
    for row in data["trees"]:
        old, new = row["build"]["old"], row["build"]["new"]
        render = row.get("render")
        rows.append([row["case"], f"{row['spheres']:,}", f"{old['cpu_s']:.2f} / {new['cpu_s']:.2f}",
                     f"{old['cpu_s'] / new['cpu_s']:.1f}×", f"{old['cost']:.1f} / {new['cost']:.1f}",
                     "" if render is None else f"{render['old']['cpu_ms']:.0f} / {render['new']['cpu_ms']:.0f}",
                     "" if render is None else f"{render['new']['cpu_ms'] / render['old']['cpu_ms']:.2f}"])
    trees = table(["case", "spheres", f"build CPU s: binned SAH ({data['baseline']}) / PLOC", "faster",
                   "SAH cost: old / new", "render CPU ms: old / new tree", "new / old"], rows)
    level8, cloud = data["level8"], data["point_cloud"]
    level8_rows = [["sphereflake 8 (48,427,561 spheres)", f"failed: {level8['error']}"]] if "error" in level8 else [
        [f"sphereflake 8 ({level8['spheres']:,} spheres): BVH build", f"{level8['build']['wall_s']:.0f} s wall, "
         f"{level8['build']['cpu_s']:.0f} CPU s ({level8['nodes']:,} nodes)"],
        ["… first render, 256×256, 1 spp (build, layout, upload included) / with the tree cached",
         f"{level8['first_render']['wall_s']:.0f} s / {level8['second_render']['wall_s']:.0f} s wall "
         f"(tracing {level8['second_render']['render_ms'] / 1e3:.2f} s)"],
        ["… peak resident memory", f"{level8['peak_rss_gib']:.1f} GiB"]]
    extremes = table(["case", "measured"], level8_rows + [
        [f"{cloud['points']:,}-point cloud, {cloud['image']}, F12 at the engine's defaults: first / BVH cached",
         f"{cloud['engine_first']['wall_s']:.1f} s / {cloud['engine_cached_bvh']['wall_s']:.1f} s wall"],
        ["… Cycles, 16 samples", f"{cloud['cycles_16']['wall_s']:.1f} s wall "
                                 f"(Cycles / engine {cloud['cycles_over_engine_wall']:.2f})"]])
    return block(measured("million") + " Trees: 640×480, 1 spp, depth 5, least CPU time of "
                 "alternating runs; the build of each builder once.", trees, extremes)


def versions() -> str:
    """make test-versions (tests/versions.py): the add-on's tests and the batch render on each bpy release."""
    data = load("versions")
    rows = [[f"{r['bpy']} (Python {r['python']})", r["passed"], r["failed"] + r["errors"], r["skipped"],
             f"{r['tests_s']:.0f}" if r["tests_exit"] is not None else "hung",
             "exit 0" if r["render_exit"] == 0 else f"exit {r['render_exit']}", f"{r['render_s']:.2f}",
             len(r["render_warnings"] or [])] for r in data["versions"]]
    return block(f"Measured {data['date']} on {data['cpus']} CPUs ({data['machine']}), `make test-versions`.",
                 table(["bpy", "tests passed", "failed", "skipped", "tests s", "`python -m addon whitted.blend`",
                        "render s (wall, with start-up)", "render warnings"], rows))


TABLES = {
    "paths": paths, "against": against, "stability-intersection": intersection, "stability-offsets": offsets, "stability-ground": ground,
    "fuzz": fuzz,
    "scaling": scaling, "speed-defaults": sva_defaults, "speed-cycles": sva_cycles, "speed-sweeps": sva_sweeps,
    "speed-budget": sva_budget, "defaults": defaults, "sphereflake": flake, "sphereflake-sweep": flake_sweep,
    "sphereflake-6": partial(flake, 6), "sphereflake-6-sweep": partial(flake_sweep, 6),
    "viewport": viewport, "calls": calls, "equal-quality": equal_quality, "readme-viewport": readme_viewport, "readme-accuracy": readme_accuracy, "readme-speed": readme_speed,
    "versions": versions, "world": world, "million": million,
}


# ---- filling the documents ----------------------------------------------------------------------------------------

def fill(text: str) -> str:
    """`text` with every marked table regenerated from the JSON."""
    def replace(match: re.Match) -> str:
        name = match.group(2)
        if name not in TABLES:
            raise KeyError(f"unknown table marker {name!r}; known: {', '.join(TABLES)}")
        return match.group(1) + TABLES[name]() + match.group(4)

    return MARKER.sub(replace, text)


def main() -> None:
    load.cache_clear()
    for document in DOCUMENTS:
        old = document.read_text()
        new = fill(old)
        if new != old:
            document.write_text(new)
        print(f"{document.relative_to(ROOT)}: {len(MARKER.findall(new))} tables, "
              f"{'rewritten' if new != old else 'unchanged'}")


if __name__ == "__main__":
    main()
