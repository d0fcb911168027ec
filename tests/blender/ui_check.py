"""The render engine in Blender's real UI (run by tests/blender/blender_ui.sh under Xvfb, full UI, not -b):

    blender --python ui_check.py -- ENGINE OUTDIR [--blend whitted.blend] [--samples 16] ...

A state machine on bpy.app.timers (a generator: each `yield` is the delay to the next step) opens the
Whitted scene, fills the window with one 3D view in camera view at 1:1 zoom with RENDERED shading, and
checks what a user sees:

* viewport_vs_f12: the viewport's camera frame against an F12 render saved with the same view transform;
* sphere_move: moving the red sphere changes pixels only where it (or its shadow or reflection) was or is;
* toggle: 20 SOLID/RENDERED switches leave Blender working and the camera frame rendered again;
* python_errors: no Python traceback was printed on sys.stderr (where engine callbacks' exceptions go).

Captures come from outside Blender (its own screenshots read a black buffer under Xvfb): the script writes
OUTDIR/capture_N.request ("x y width height margin": the camera frame in X screen coordinates, top left
origin) and waits for the driver's OUTDIR/capture_N.ppm, that rectangle grown by the margin (numpy reads
it: loading an image through bpy would restart the viewport render), beside capture_N.png (the whole
screen) and capture_N_frame.png (the camera frame); each step keeps its last capture. A step's capture is
taken once the camera frame stops changing (--stable seconds). Everything measured goes to
OUTDIR/results.json; OUTDIR/FAILED (the reason; the traceback is in OUTDIR/ui_check.log) marks a run that
broke off.
"""

import argparse
import json
import os
import shutil
import sys
import time
import traceback

import bpy
from bpy_extras.view3d_utils import location_3d_to_region_2d
from mathutils import Vector

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import ui_compare  # noqa: E402


def parse_args():
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    parser = argparse.ArgumentParser(prog="ui_check.py")
    parser.add_argument("engine")
    parser.add_argument("outdir")
    parser.add_argument("--blend", default=os.path.join(HERE, "whitted.blend"))
    parser.add_argument("--resolution", default="480x360", help="render size; the camera frame at 1:1")
    parser.add_argument("--samples", type=int, default=16, help="render and viewport samples")
    parser.add_argument("--settle", type=float, default=3.0, help="seconds after a change before polling")
    parser.add_argument("--stable", type=float, default=3.0,
                        help="converged: the camera frame unchanged over this many seconds")
    parser.add_argument("--poll", type=float, default=1.0, help="seconds between captures while converging")
    parser.add_argument("--converge-timeout", type=float, default=90.0)
    parser.add_argument("--capture-timeout", type=float, default=20.0)
    parser.add_argument("--max-mean", type=float, help="viewport vs F12: mean |diff| limit (levels)")
    parser.add_argument("--max-p99", type=float, help="viewport vs F12: 99th percentile limit (levels)")
    parser.add_argument("--move-object", default="Sphere.03 red")
    parser.add_argument("--move-x", type=float, default=-1.0)
    parser.add_argument("--change-threshold", type=int, default=24, help="levels: a pixel that changed")
    parser.add_argument("--toggles", type=int, default=20)
    parser.add_argument("--toggle-delay", type=float, default=0.3)
    parser.add_argument("--previews-only", action="store_true", help="check the material tab's previews only")
    args = parser.parse_args(argv)
    # Cycles' viewport and F12 draw different noise (16 samples: mean 4.5, p99 41 measured). Whitted GL's
    # converged viewport takes F12's samples through a camera rebuilt from the view's matrices: measured
    # mean 0.18, p99 4 (8-bit levels; a few edge pixels whose rays round differently reach 71).
    noisy = args.engine == "CYCLES"
    args.max_mean = args.max_mean if args.max_mean is not None else (6.0 if noisy else 1.0)
    args.max_p99 = args.max_p99 if args.max_p99 is not None else (64.0 if noisy else 8.0)
    return args


TRACEBACK = "Traceback (most recent call last)"


class StderrWatch:
    """sys.stderr, keeping what is written through it: Blender prints the exceptions of engine callbacks
    (view_update, view_draw) and handlers there; they never reach the timer, nor sys.last_exc."""

    def __init__(self, stream):
        self.stream, self.text = stream, ""

    def write(self, text):
        self.text = (self.text + text)[-20000:]
        return self.stream.write(text)

    def take(self):
        text, self.text = self.text, ""
        return text

    def __getattr__(self, name):
        return getattr(self.stream, name)


STDERR = sys.stderr = StderrWatch(sys.stderr)


class UICheck:
    def __init__(self, args):
        self.args = args
        self.out = args.outdir
        os.makedirs(self.out, exist_ok=True)
        self.results = dict(engine=args.engine, blender=bpy.app.version_string, args=vars(args), checks={},
                            timings={})
        self.captures = 0
        self.t0 = time.monotonic()
        self.errors = []
        self.window = bpy.context.window_manager.windows[0]

    # ---- plumbing -----------------------------------------------------------------------------------
    def log(self, message):
        line = f"[{time.monotonic() - self.t0:7.2f}s] {message}"
        print(f"ui_check: {line}", flush=True)
        with open(os.path.join(self.out, "ui_check.log"), "a") as log:
            log.write(line + "\n")

    def path(self, name):
        return os.path.join(self.out, name)

    def override(self, **kwargs):
        return bpy.context.temp_override(window=self.window, **kwargs)

    def check(self, name, passed, **values):
        self.results["checks"][name] = dict(passed=bool(passed), **values)
        self.log(f"check {name}: {'PASS' if passed else 'FAIL'} {json.dumps(values)}")

    def note_python_errors(self, where):
        printed = STDERR.take()
        if TRACEBACK in printed:
            # The exception lines: what follows each traceback's unindented "File" block.
            lines = [line for line in printed.splitlines() if line and not line.startswith(" ")
                     and not line.startswith(TRACEBACK)]
            self.errors.append(dict(where=where, count=printed.count(TRACEBACK), lines=lines[:6]))
            self.log(f"python error seen at {where}: {lines[:6]}")

    def write_results(self):
        self.results["passed"] = bool(self.results["checks"]) and all(
            c["passed"] for c in self.results["checks"].values())
        self.results["timings"]["total_s"] = round(time.monotonic() - self.t0, 2)
        with open(self.path("results.json"), "w") as f:
            json.dump(self.results, f, indent=2)

    # ---- the steps ----------------------------------------------------------------------------------
    def steps(self):
        yield from self.open_scene()
        yield from self.setup_view()
        if self.args.previews_only:   # UI_ARGS=--previews-only: the material tab's previews alone
            results = yield from self.material_preview()
            self.check("material_preview", results.pop("passed"), **results)
            return
        first = yield from self.converged_capture("viewport")
        yield from self.f12_check(first)
        moved = yield from self.move_check(first)
        yield from self.toggle_check(moved)
        yield from self.robustness_check(first)
        self.note_python_errors("end")
        self.check("python_errors", not self.errors, errors=self.errors)

    def open_scene(self):
        self.note_python_errors("start")
        if os.path.abspath(bpy.data.filepath) != os.path.abspath(self.args.blend):
            with self.override():
                bpy.ops.wm.open_mainfile(filepath=self.args.blend, load_ui=False)
            yield 1.0
            self.window = bpy.context.window_manager.windows[0]
        self.scene = scene = self.window.scene
        engine = self.args.engine
        scene.render.engine = engine
        if scene.render.engine != engine:
            raise RuntimeError(f"engine {engine!r} not available")
        view = scene.view_settings
        view.view_transform, view.look, view.exposure, view.gamma = "Standard", "None", 0.0, 1.0
        scene.display_settings.display_device = "sRGB"
        render = scene.render
        render.resolution_x, render.resolution_y = (int(v) for v in self.args.resolution.split("x"))
        render.resolution_percentage = 100
        render.dither_intensity = 0.0         # the viewport does not dither: keep F12 comparable
        render.preview_pixel_size = "1"       # viewport pixels = F12 pixels at 1:1
        render.image_settings.file_format = "PNG"
        render.image_settings.color_mode = "RGB"
        render.image_settings.color_depth = "8"
        samples = self.args.samples
        if engine == "CYCLES":
            cycles = scene.cycles
            cycles.device = "CPU"
            cycles.samples = cycles.preview_samples = samples
            cycles.use_denoising = cycles.use_preview_denoising = False
            cycles.use_adaptive_sampling = cycles.use_preview_adaptive_sampling = False
            cycles.seed, cycles.use_animated_seed = 0, False
        settings = getattr(scene, "whitted_gl", None)
        for name in ("samples", "viewport_samples"):
            if settings is not None and hasattr(settings, name):
                setattr(settings, name, samples)
        if settings is not None:
            settings.adaptive_samples = 0   # the viewport takes none: F12 at the same uniform samples
        self.log(f"opened {bpy.data.filepath}, engine {engine}, {render.resolution_x}x{render.resolution_y}")

    def view3d(self):
        areas = [a for a in self.window.screen.areas if a.type == "VIEW_3D"]
        if not areas:
            raise RuntimeError("no 3D view in the window")
        area = max(areas, key=lambda a: a.width * a.height)
        region = next(r for r in area.regions if r.type == "WINDOW")
        return area, region, area.spaces.active

    def setup_view(self):
        area, region, space = self.view3d()
        with self.override(area=area, region=region):
            bpy.ops.screen.screen_full_area(use_hide_panels=True)   # one area over the whole window
        yield 0.5
        area, region, space = self.view3d()
        space.overlay.show_overlays = False
        space.show_gizmo = False
        for name in ("header", "tool_header", "toolbar", "ui", "hud", "asset_shelf"):
            if hasattr(space, f"show_region_{name}"):
                setattr(space, f"show_region_{name}", False)
        rv3d = space.region_3d
        rv3d.view_perspective = "CAMERA"
        rv3d.view_camera_offset = (0.0, 0.0)
        yield 0.5   # a redraw, so the zoom sees camera view
        area, region, space = self.view3d()
        with self.override(area=area, region=region):
            bpy.ops.view3d.zoom_camera_1_to_1()
        if "RENDERED" not in space.shading.bl_rna.properties["type"].enum_items.keys():
            raise RuntimeError(f"{self.args.engine} offers no Rendered shading (no view_draw?)")
        space.shading.type = "RENDERED"
        yield 0.5
        self.area, self.region, self.space = self.view3d()
        win, region = self.window, self.region
        self.results["layout"] = dict(
            window=[win.x, win.y, win.width, win.height],
            region=[region.x, region.y, region.width, region.height],
            driver_window=self.driver_window())
        self.log(f"layout {self.results['layout']}")
        x0, y0, x1, y1 = self.frame_rect()
        if x0 - self.MARGIN < region.x or y0 - self.MARGIN < region.y or \
                x1 + self.MARGIN > region.x + region.width or y1 + self.MARGIN > region.y + region.height:
            raise RuntimeError(f"the camera frame {self.frame_float} does not fit the region at 1:1: "
                               "a larger window (SCREEN) or a smaller --resolution")

    def driver_window(self):
        """The Blender window's X geometry as the driver found it (xdotool getwindowgeometry --shell)."""
        try:
            with open(self.path("window.geometry")) as f:
                pairs = (line.strip().split("=", 1) for line in f if "=" in line)
                return {k: int(v) for k, v in pairs if k in ("X", "Y", "WIDTH", "HEIGHT")}
        except (OSError, ValueError):
            return None

    # ---- geometry: Blender's window coordinates (bottom left origin) to the camera frame crop --------
    def to_window(self, point):
        co = location_3d_to_region_2d(self.region, self.space.region_3d, point)
        return None if co is None else (self.region.x + co.x, self.region.y + co.y)

    def frame_rect(self):
        """The camera frame in window coordinates (rounded: x0, y0, x1, y1, bottom left origin)."""
        camera = self.scene.camera
        corners = [self.to_window(camera.matrix_world @ v) for v in camera.data.view_frame(scene=self.scene)]
        xs, ys = [c[0] for c in corners], [c[1] for c in corners]
        self.frame_float = [min(xs), min(ys), max(xs), max(ys)]
        return [round(v) for v in self.frame_float]

    def screen_rect(self):
        """The camera frame as the X screen sees it: x, y (top left), width, height."""
        x0, y0, x1, y1 = self.frame_rect()
        geometry = self.driver_window() or {}
        left, top = geometry.get("X", 0), geometry.get("Y", 0)
        return [left + x0, top + self.window.height - y1, x1 - x0, y1 - y0]

    def frame_box(self, points):
        """Screen-space bounds of 3D points in camera frame crop pixels (top left origin)."""
        x0, y0, x1, y1 = self.frame_rect()
        co = [c for c in (self.to_window(p) for p in points) if c is not None]
        xs, ys = [c[0] - x0 for c in co], [y1 - c[1] for c in co]
        return [min(xs), min(ys), max(xs), max(ys)]

    def object_corners(self, obj):
        return [obj.matrix_world @ Vector(c) for c in obj.bound_box]

    def shadow_points(self, points):
        """The points projected from each (non-sun) light onto the ground plane z = 0."""
        shadows = []
        for light in (o for o in self.scene.objects if o.type == "LIGHT" and o.data.type != "SUN"):
            origin = light.matrix_world.translation
            for p in points:
                if p.z < origin.z:
                    shadows.append(origin + (p - origin) * (origin.z / (origin.z - p.z)))
        return shadows

    # ---- captures -----------------------------------------------------------------------------------
    MARGIN = 4   # pixels of screen around the camera frame in each capture, for the alignment search

    def capture(self, label, rect=None):
        """Ask the driver for a screenshot. Returns a dict: name, rect (default the camera frame, on the X
        screen: x, y, width, height), screen (the rect grown by MARGIN) and frame (uint8 arrays, top row
        first)."""
        self.captures += 1
        name = f"capture_{self.captures}"
        rect = rect or self.screen_rect()
        request = self.path(f"{name}.request")
        with open(request + ".tmp", "w") as f:
            f.write(" ".join(str(v) for v in rect + [self.MARGIN]) + "\n")
        os.replace(request + ".tmp", request)   # the driver must never see half a request
        ppm = self.path(f"{name}.ppm")
        start = time.monotonic()
        while not os.path.exists(ppm):
            if time.monotonic() - start > self.args.capture_timeout:
                raise RuntimeError(f"no {ppm} from the driver after {self.args.capture_timeout} s")
            yield 0.1
        screen = ui_compare.load_image(ppm)
        m, (width, height) = self.MARGIN, rect[2:]
        if screen.shape != (height + 2 * m, width + 2 * m, 3):
            raise RuntimeError(f"{ppm}: {screen.shape}, not the requested {rect} with margin {m}")
        return dict(name=name, label=label, rect=rect, screen=screen, frame=screen[m:m + height, m:m + width])

    def discard(self, capture):
        for suffix in (".request", ".ppm", ".png", "_frame.png"):
            try:
                os.remove(self.path(capture["name"] + suffix))
            except FileNotFoundError:
                pass

    def converged_capture(self, label):
        """Capture until the camera frame stops changing for --stable seconds; keeps the last capture."""
        start = time.monotonic()
        yield self.args.settle
        last = yield from self.capture(label)
        stable_since, count = time.monotonic(), 1
        while True:
            self.note_python_errors(f"converging {label}")
            if time.monotonic() - stable_since >= self.args.stable:
                converged = True
                break
            if time.monotonic() - start > self.args.converge_timeout:
                converged = False
                break
            yield self.args.poll
            new = yield from self.capture(label)
            count += 1
            self.discard(last)
            changed = int((new["frame"] != last["frame"]).any(axis=2).sum())
            if changed:
                stable_since = time.monotonic()
            self.log(f"{label}: {new['name']}: {changed} pixels changed")
            last = new
        seconds = round(time.monotonic() - start, 2)
        last["converged"] = converged
        self.results["timings"][f"converge_{label}_s"] = seconds
        self.results.setdefault("captures", []).append(
            dict(name=last["name"], label=label, rect=last["rect"], converged=converged, polls=count,
                 seconds=seconds))
        self.log(f"{label}: {last['name']} after {seconds} s ({count} captures, converged: {converged}), "
                 f"frame {last['rect']}")
        return last

    # ---- the checks ---------------------------------------------------------------------------------
    def f12_check(self, viewport):
        start = time.monotonic()
        with self.override():
            bpy.ops.render.render(write_still=False)
        self.results["timings"]["f12_s"] = round(time.monotonic() - start, 2)
        settings = self.scene.render.image_settings
        for file_format in ("BMP", "PNG"):   # BMP for numpy, PNG to look at
            settings.file_format = file_format
            bpy.data.images["Render Result"].save_render(filepath=self.path(f"f12.{file_format.lower()}"),
                                                         scene=self.scene)
        reference = ui_compare.load_image(self.path("f12.bmp"))
        rect, frame = viewport["rect"], viewport["frame"]
        render = self.scene.render
        values = dict(frame=rect, frame_float=[round(v, 3) for v in self.frame_float])
        if (rect[2], rect[3]) != (render.resolution_x, render.resolution_y) or reference.shape != frame.shape:
            self.check("viewport_vs_f12", False, **values, f12_shape=list(reference.shape),
                       reason="the camera frame is not at 1:1 with the render")
            return
        stats = ui_compare.diff_stats(frame, reference)
        offset = ui_compare.best_offset(viewport["screen"], reference, self.MARGIN, self.MARGIN)
        passed = (stats["mean"] <= self.args.max_mean and stats["p99"] <= self.args.max_p99
                  and (offset["dx"], offset["dy"]) == (0, 0) and viewport["converged"])
        self.check("viewport_vs_f12", passed, **stats, best_offset=offset, converged=viewport["converged"],
                   limits=[self.args.max_mean, self.args.max_p99], **values,
                   viewport_mean_level=ui_compare.mean_level(frame),
                   f12_mean_level=ui_compare.mean_level(reference))
        yield 0.1

    def move_check(self, before):
        obj = self.scene.objects[self.args.move_object]
        watched = [o for o in self.scene.objects if o.type == "MESH" and o is not obj
                   and max(o.dimensions) < 100.0]   # mirror, glass: may show the sphere; not the ground
        corners_before = self.object_corners(obj)
        obj.location.x += self.args.move_x
        bpy.context.view_layer.update()
        corners_after = self.object_corners(obj)
        sphere_boxes = [self.frame_box(corners_before), self.frame_box(corners_after)]
        shadow_boxes = [self.frame_box(self.shadow_points(c)) for c in (corners_before, corners_after)]
        other_boxes = [self.frame_box(self.object_corners(o)) for o in watched]
        after = yield from self.converged_capture("moved")
        changed = ui_compare.changed_mask(before["frame"], after["frame"], self.args.change_threshold)
        margin = 3
        count = int(changed.sum())
        in_spheres = ui_compare.fraction_inside(changed, sphere_boxes, margin)
        in_expected = ui_compare.fraction_inside(changed, sphere_boxes + shadow_boxes + other_boxes, margin)
        # The sphere must really have moved: changed pixels over a good part of where it was and is.
        sphere_area = ui_compare.box_mask(changed.shape, sphere_boxes).sum()
        passed = in_expected >= 0.95 and count >= 0.25 * sphere_area and after["converged"]
        r = lambda box: [round(v, 1) for v in box]  # noqa: E731
        self.check("sphere_move", passed, changed_pixels=count, changed_bbox=ui_compare.bbox(changed),
                   fraction_in_spheres=round(in_spheres, 4), fraction_in_expected=round(in_expected, 4),
                   sphere_boxes=[r(b) for b in sphere_boxes], shadow_boxes=[r(b) for b in shadow_boxes],
                   other_boxes=[r(b) for b in other_boxes], object=obj.name, move_x=self.args.move_x,
                   converged=after["converged"])
        return after

    def toggle_check(self, moved):
        start = time.monotonic()
        for i in range(self.args.toggles):
            self.space.shading.type = "SOLID" if i % 2 == 0 else "RENDERED"
            yield self.args.toggle_delay
            self.note_python_errors(f"toggle {i + 1}")
        self.space.shading.type = "RENDERED"
        self.results["timings"]["toggles_s"] = round(time.monotonic() - start, 2)
        final = yield from self.converged_capture("after_toggles")
        level = ui_compare.mean_level(final["frame"])
        stats = ui_compare.diff_stats(final["frame"], moved["frame"])
        # Rendered again (not black, not the solid view): close to the capture before the toggles.
        passed = level > 10.0 and stats["mean"] <= self.args.max_mean and final["converged"]
        self.check("toggle", passed, toggles=self.args.toggles, mean_level=level, vs_before_toggles=stats,
                   converged=final["converged"])

    def when_blend_data_editable(self, tries=50):
        """Wait until operators may edit blend data: once in six runs, after the F12 job had ended and the
        view had converged, Blender refused them ("can't modify blend data in this state (drawing/rendering)")."""
        for attempt in range(tries):
            try:
                with self.override(area=self.area, region=self.region):
                    bpy.ops.ed.undo_push(message="probe")
                return
            except RuntimeError as error:
                if "can't modify blend data" not in str(error) or attempt == tries - 1:
                    raise
                self.log(f"blend data not editable yet ({attempt + 1})")
                yield 0.2

    def robustness_check(self, first):
        """While the view refines: F12 as a job (its own thread and GL context), undo, a change of engine
        and back, the view closed (its area made an Image Editor) and reopened. After each, the view
        converges to the image it showed before (the sphere back where it started) or at least renders;
        and no render session is left holding GPU objects but the open view's."""
        obj = self.scene.objects[self.args.move_object]
        results, start = {}, time.monotonic()
        bpy.context.preferences.view.render_display_type = "NONE"   # F12 keeps the window as it is
        obj.location.x -= self.args.move_x                          # back: the view starts refining
        with self.override(area=self.area, region=self.region):
            bpy.ops.render.render("INVOKE_DEFAULT")
        job_seen, job_start = bpy.app.is_job_running("RENDER"), time.monotonic()
        while bpy.app.is_job_running("RENDER"):
            yield 0.2
        job_s = round(time.monotonic() - job_start, 2)
        results["f12_job"] = yield from self.same_as(first, "after_f12_job")
        results["f12_job"].update(job_seen=job_seen, job_s=job_s)
        results["f12_job"]["passed"] &= job_seen
        yield from self.when_blend_data_editable()
        with self.override(area=self.area, region=self.region):
            bpy.ops.ed.undo_push(message="before the move")
            obj.location.x += self.args.move_x
            bpy.ops.ed.undo_push(message="moved")
            bpy.ops.ed.undo()
        self.scene = self.window.scene      # undo replaced the scene's data
        results["undo"] = yield from self.same_as(first, "after_undo")
        engine = self.scene.render.engine
        self.scene.render.engine = "BLENDER_WORKBENCH"
        yield 1.0
        self.scene.render.engine = engine
        results["engine_switch"] = yield from self.same_as(first, "after_engine_switch")
        self.area.type = "IMAGE_EDITOR"     # closes the 3D view's render while it may still refine
        yield 1.0
        self.area.type = "VIEW_3D"
        self.area, self.region, self.space = self.view3d()
        results["view_reopened"] = yield from self.same_as(first, "after_reopen")
        results["material_preview"] = yield from self.material_preview()
        results["live_sessions"] = live_render_sessions()
        self.results["timings"]["robustness_s"] = round(time.monotonic() - start, 2)
        passed = all(r["passed"] for k, r in results.items() if k != "live_sessions") \
            and (results["live_sessions"] or 0) <= 1
        self.check("robustness", passed, **results)

    # The Preview panel in the Properties editor's material tab, in pixels below the top of its main region
    # (UI scale 1): its header (the material slots and the material's name above it), then the preview box.
    PREVIEW_HEADER_Y, PREVIEW_BOX_Y, PREVIEW_BOX_HEIGHT = 177, 200, 150
    PREVIEW_BOX_X, PREVIEW_BOX_RIGHT = 20, 70    # the box's left inset; the shape buttons on its right
    PREVIEW_MATERIALS = {"diffuse": "red", "mirror": "mirror", "glass": "glass"}
    PREVIEW_MIN_STD = 8.0   # levels over the box: an empty box measured 0.8, Cycles' glass preview 30.6

    def material_preview(self):
        """The material tab: the slot icon of the red sphere's material is rendered by the engine, red inside;
        the Preview panel, opened by a click on its header as a user opens it, shows an image (not a flat box)
        for a diffuse, a mirror and a glass material. The 3D view's area is a Properties editor meanwhile."""
        results, frame = {}, None
        for kind, suffix in self.PREVIEW_MATERIALS.items():
            obj = next(o for o in self.scene.objects if o.name.endswith(" " + suffix))
            bpy.context.view_layer.objects.active = obj   # before the tab is picked: it needs a material
            if kind == "diffuse":
                self.area.type = "PROPERTIES"
                yield 0.5   # its tabs exist once it has been drawn
                self.area.spaces.active.context = "MATERIAL"
                results["icon"] = yield from self.material_icon(obj.active_material)
                yield from self.click(self.PREVIEW_HEADER_Y)
            results[kind], frame = yield from self.preview_box(kind, frame)
        self.area.type = "VIEW_3D"
        self.area, self.region, self.space = self.view3d()
        results["passed"] = all(r["passed"] for r in results.values())
        return results

    def material_icon(self, material):
        preview = material.preview_ensure()
        pixels, start = [], time.monotonic()
        while time.monotonic() - start < 30.0:
            yield 0.5
            width, height = preview.icon_size
            pixels = list(preview.icon_pixels_float) if width else []
            if any(pixels):
                break
        width, height = preview.icon_size
        if not any(pixels):
            return dict(passed=False, icon_size=[width, height])
        reds = [pixels[i:i + 4] for i in range(0, len(pixels), 4)]
        red_share = sum(1 for r, g, b, a in reds if r > 2 * max(g, b) and r > 0.05) / len(reds)
        return dict(passed=red_share > 0.1, icon_size=[width, height], red_share=round(red_share, 3))

    def properties_region_top(self):
        """The X screen position of the Properties editor's main region: left, top."""
        region = next(r for r in self.area.regions if r.type == "WINDOW")
        geometry = self.driver_window() or {}
        return (geometry.get("X", 0) + region.x,
                geometry.get("Y", 0) + self.window.height - (region.y + region.height), region.width)

    def click(self, below_top):
        """A left click on the Properties editor's main region, ``below_top`` pixels down, by the driver."""
        left, top, width = self.properties_region_top()
        request = self.path("click.request")
        with open(request + ".tmp", "w") as f:
            f.write(f"{left + width // 2} {top + below_top}\n")
        os.replace(request + ".tmp", request)
        while os.path.exists(request):
            yield 0.1
        yield 0.5

    def preview_box(self, kind, before=None):
        """Capture the preview box until it shows this material: changed from ``before`` (the previous
        material's box) and unchanged between two captures a second apart, or 30 s pass. The last capture
        stays as capture_N_frame.png, copied to preview_KIND.png; returns the check and that frame."""
        left, top, width = self.properties_region_top()
        rect = [left + self.PREVIEW_BOX_X, top + self.PREVIEW_BOX_Y,
                width - self.PREVIEW_BOX_X - self.PREVIEW_BOX_RIGHT, self.PREVIEW_BOX_HEIGHT]
        start, last = time.monotonic(), None
        while True:
            yield 1.0
            capture = yield from self.capture(f"preview_{kind}", rect)
            frame = capture["frame"].astype(float)
            changed = before is None or abs(frame - before).mean() > 1.0
            stable = last is not None and abs(frame - last["frame"].astype(float)).mean() < 0.5
            if last is not None:
                self.discard(last)
            last = capture
            if (changed and stable) or time.monotonic() - start > 30.0:
                break
        shutil.copy(self.path(capture["name"] + "_frame.png"), self.path(f"preview_{kind}.png"))
        std = float(frame.std())
        return dict(passed=bool(changed and std > self.PREVIEW_MIN_STD), std=round(std, 2),
                    changed=bool(changed), seconds=round(time.monotonic() - start, 1)), frame

    def capture_screen(self, label):
        """The whole window to OUTDIR/capture_LABEL.png (the driver answers any capture request)."""
        with open(self.path(f"capture_{label}.request"), "w") as f:
            f.write(f"0 0 {self.window.width} {self.window.height} 0\n")

    def same_as(self, expected, label):
        final = yield from self.converged_capture(label)
        stats = ui_compare.diff_stats(final["frame"], expected["frame"])
        self.note_python_errors(label)
        return dict(stats, passed=bool(final["converged"] and stats["mean"] <= self.args.max_mean))


def live_render_sessions():
    """Whitted GL's render sessions still holding GPU textures (None for another engine)."""
    import gc
    classes = [module.RenderSession for name, module in sys.modules.items()
               if name.endswith("tracer.session") and hasattr(module, "RenderSession")]
    if not classes:
        return None
    gc.collect()
    return sum(1 for obj in gc.get_objects() if isinstance(obj, tuple(classes)) and obj._textures)


def main():
    check = UICheck(parse_args())
    steps = check.steps()

    def finish(reason=None):
        if reason:
            with open(check.path("FAILED"), "w") as f:
                f.write(reason + "\n")
        check.write_results()
        check.log(f"done: {'PASS' if check.results['passed'] and not reason else 'FAIL'}")
        prefs = bpy.context.preferences
        prefs.use_preferences_save = False   # leave the user's preferences as they were
        prefs.view.use_save_prompt = False    # the scene changed: quit without asking
        with check.override():
            bpy.ops.wm.quit_blender()

    def tick():
        try:
            return next(steps)
        except StopIteration:
            finish()
        except Exception:
            check.log(traceback.format_exc())
            finish(traceback.format_exc().strip().splitlines()[-1])
        return None

    bpy.app.timers.register(tick, first_interval=1.0, persistent=True)   # persistent: survives the file load


main()
