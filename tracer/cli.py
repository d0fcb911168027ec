"""Command line: ``python -m tracer render SCENE.json|SCENE.npz|SCENE.nff -o OUT [options]``."""

from __future__ import annotations

import argparse
import json
import sys

from . import interrupt
from .images import FORMATS, check_output, write_image
from .nff import SPD_RULES, load_nff
from .renderer import Renderer
from .results import RenderError
from .scene import SceneError, load_scene, save_scene, with_settings
from .sphereflake import FLOOR_NOTE, sphereflake


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m tracer", description="whitted-gl's Whitted ray tracer")
    commands = parser.add_subparsers(dest="command", required=True)
    render = commands.add_parser("render", help="render a scene file")
    render.add_argument("scene", help="scene file (.json; .npz: the spheres as arrays; .nff: Eric Haines' "
                                      "Neutral File Format)")
    render.add_argument("-o", "--output", required=True, help=f"output image ({', '.join(FORMATS)})")
    render.add_argument("--width", type=int)
    render.add_argument("--height", type=int)
    render.add_argument("--spp", type=int, help="camera samples per pixel")
    render.add_argument("--max-depth", type=int, help="ray segments per path (1: no reflections)")
    render.add_argument("--min-contribution", type=float, help="skip rays whose weight is below this (0: never)")
    render.add_argument("--shadow-samples", type=int, help="samples per light with a size, per hit")
    render.add_argument("--specular", choices=("phong", "ggx"))
    render.add_argument("--filter", dest="pixel_filter", choices=("box", "blackman-harris"))
    render.add_argument("--filter-width", type=float, help="pixel filter width in pixels (Blender's filter size)")
    render.add_argument("--adaptive-spp", type=int,
                        help="extra samples for pixels that differ from a neighbour after --spp (0: off)")
    render.add_argument("--adaptive-threshold", type=float, help="contrast that marks a pixel (default 0.05)")
    render.add_argument("--tile-size", type=int)
    render.add_argument("--accel", choices=("auto", "bvh", "none"),
                        help="brute force or a BVH over the spheres (auto: by the measured crossover)")
    render.add_argument("--path", choices=("auto", "compute", "fragment"), default="auto",
                        help="GPU entry point (auto: compute where GL 4.3 is available)")
    render.add_argument("--reference", action="store_true", help="render with the float64 numpy reference")
    render.add_argument("--stats", action="store_true", help="print one JSON line of statistics")
    render.add_argument("--spd-rules", action="store_true",
                        help="the SPD's rules for its ray counts (513x513, 1 spp, box filter, depth 5, no "
                             "contribution cut-off), over the options above; with --stats")
    flake = commands.add_parser("sphereflake", help="write the SPD 'balls' sphereflake scene")
    flake.add_argument("--level", type=int, default=4, help="recursion depth (4: 7,381 spheres)")
    flake.add_argument("-o", "--output", required=True,
                       help="scene file to write (.json, or .npz: arrays, for big levels)")
    return parser


def _sphereflake(args: argparse.Namespace) -> None:
    scene, settings = sphereflake(args.level)
    save_scene(args.output, scene, settings)
    print(f"note: {FLOOR_NOTE}", file=sys.stderr)
    print(f"wrote {args.output}: {len(scene.spheres)} spheres")


def _render(args: argparse.Namespace) -> None:
    check_output(args.output)   # before the render, not after it
    if args.scene.lower().endswith(".nff"):
        scene, settings, notes = load_nff(args.scene)
        for note in notes:
            print(f"note: {note}", file=sys.stderr)
    else:
        scene, settings = load_scene(args.scene)
    settings = with_settings(settings, width=args.width, height=args.height, spp=args.spp,
                             max_depth=args.max_depth, min_contribution=args.min_contribution,
                             shadow_samples=args.shadow_samples, specular=args.specular,
                             pixel_filter=args.pixel_filter, filter_width=args.filter_width,
                             tile_size=args.tile_size, accel=args.accel, adaptive_spp=args.adaptive_spp,
                             adaptive_threshold=args.adaptive_threshold)
    if args.spd_rules:
        settings = with_settings(settings, **SPD_RULES)
    with interrupt.interruptible() as interrupted:
        if args.reference:
            from .reference import render_reference
            result = render_reference(scene, settings)
        else:
            with Renderer(args.path) as renderer:   # its GL objects are released however the render ends
                result = renderer.render(scene, settings, should_cancel=interrupted)
    if interrupted():   # the GPU render cancelled; the reference, which cannot, finished: neither is written
        raise KeyboardInterrupt
    write_image(args.output, result.image)
    if args.stats:
        print(json.dumps(result.stats), flush=True)


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        (_render if args.command == "render" else _sphereflake)(args)
    except (SceneError, RenderError, ValueError, OSError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"interrupted: {args.output} was not written", file=sys.stderr)
        return interrupt.EXIT_STATUS
    return 0
