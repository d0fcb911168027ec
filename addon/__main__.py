"""Render a .blend with the Whitted GL engine through Blender's own pipeline (the ``bpy`` module):

    python -m addon FILE.blend -o OUT.png [--frame N] [--stats]

Registers the engine, selects it, renders with ``bpy.ops.render.render`` (recording the render's stats
with ``engine.recorded_renders``) and writes the image with Blender's colour management
(``Image.save_render``); the format follows OUT's extension. ``--stats`` prints the tracer's stats as
one JSON line. Exit status 1 on any render error."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

FORMATS = {".png": "PNG", ".exr": "OPEN_EXR", ".jpg": "JPEG", ".jpeg": "JPEG", ".tif": "TIFF",
           ".tiff": "TIFF", ".bmp": "BMP", ".hdr": "HDR"}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m addon", description=__doc__.splitlines()[0])
    parser.add_argument("blend", help="the .blend file to render")
    parser.add_argument("-o", "--output", required=True, help="the image to write (.png, .exr, .jpg, ...)")
    parser.add_argument("--frame", type=int, default=None, help="the frame to render (default: current)")
    parser.add_argument("--stats", action="store_true", help="print the tracer's stats as a JSON line")
    args = parser.parse_args(argv)
    output = Path(args.output)
    file_format = FORMATS.get(output.suffix.lower())
    if file_format is None:
        parser.error(f"unknown image format {output.suffix!r} (one of {', '.join(sorted(FORMATS))})")
    if not Path(args.blend).is_file():
        print(f"error: {args.blend}: no such file", file=sys.stderr)
        return 1
    from .tracer_link import tracer
    try:   # before the render, so that a long render is not lost to a bad output path
        tracer.check_writable(output)
    except OSError as error:
        print(f"error: {error}", file=sys.stderr)
        return 1

    with tracer.interrupt.interruptible() as interrupted:   # Ctrl+C from here on cancels as Esc does
        import bpy

        from . import register, unregister

        registered_here = not hasattr(bpy.types.Scene, "whitted_gl")
        if registered_here:
            register()   # before loading, so that the file's engine and settings are known
        try:
            status = _render(args, output, file_format, interrupted)
        finally:
            if registered_here:   # bpy 4.2 crashes and 4.5 hangs at exit while classes are registered
                unregister()
    if interrupted():
        print(f"interrupted: {output} was not written", file=sys.stderr)
        return tracer.interrupt.EXIT_STATUS
    return status


def _render(args, output: Path, file_format: str, interrupted) -> int:
    """Open, render and write; ``interrupted()`` (Ctrl+C) cancels the render and skips the writing."""
    import bpy

    from . import engine
    from .tracer_link import tracer

    try:
        bpy.ops.wm.open_mainfile(filepath=str(Path(args.blend).resolve()))
    except RuntimeError as error:   # not a .blend file, or one this Blender cannot read
        print(f"error: {args.blend}: cannot open it ({str(error).strip().splitlines()[-1]})", file=sys.stderr)
        return 1
    scene = bpy.context.scene
    scene.render.engine = "WHITTED_GL"
    if args.frame is not None:
        scene.frame_set(args.frame)
    failures = []
    try:
        with engine.recorded_renders(cancel=interrupted, failures=failures) as renders:
            bpy.ops.render.render(write_still=False)
    except RuntimeError as error:   # Blender's own (its reports), without its "Error: "
        failures.append(str(error).strip().splitlines()[-1].removeprefix("Error: "))
    if failures:
        print(f"error: {failures[0]}", file=sys.stderr)
        return 1
    if interrupted():   # cancelled: nothing to write; main reports the interrupt
        return 1
    if not renders or renders[-1][1]["cancelled"]:
        print("error: the render did not complete (see the messages above)", file=sys.stderr)
        return 1
    _, stats = renders[-1]
    scene.render.image_settings.file_format = file_format
    try:   # a temporary file, read back, then renamed over the output: a full disk keeps the old image
        views = _view_suffixes(scene)
        with tracer.replaced_when_complete(output.resolve(), _read_back, views) as temporary:
            try:
                bpy.data.images["Render Result"].save_render(str(temporary), scene=scene)
            except RuntimeError:
                if views == ("",):
                    raise
                # Blender writes every view of a multiview image, then reports a failure anyway: reading
                # each view's file back decides.
            if len(views) == 1 and views != ("",) and temporary.exists():
                # Blender 4.2 writes a lone view without its suffix, 4.5 and later with it: name it as they do.
                os.replace(temporary, tracer.with_view(temporary, views[0]))
    except RuntimeError as error:
        print(f"error: {output}: cannot write the image ({str(error).strip().splitlines()[-1]})", file=sys.stderr)
        return 1
    except OSError as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    if args.stats:
        print(json.dumps(stats))
    return 0


def _view_suffixes(scene) -> tuple:
    """The suffixes Blender adds to the file of each view it writes separately (stereo "_L", "_R"; a
    multiview's views in use), or ("",) for one file."""
    render = scene.render
    if not render.use_multiview or render.image_settings.views_format != "INDIVIDUAL":
        return ("",)
    stereo = render.views_format == "STEREO_3D"
    return tuple(view.file_suffix for view in render.views
                 if (view.name in ("left", "right") if stereo else view.use))


def _read_back(path: Path) -> tuple:
    """The (height, width) of an image file as Blender reads it; raises where it cannot."""
    import bpy
    image = bpy.data.images.load(str(path), check_existing=False)
    try:
        width, height = image.size
        if not image.has_data or width * height == 0:
            raise ValueError("Blender cannot read it")
        return height, width
    finally:
        bpy.data.images.remove(image)


if __name__ == "__main__":
    sys.exit(main())
