"""Run in a fresh process (BLENDER_USER_RESOURCES pointing at an empty folder, the project NOT on
sys.path): install the extension zip, enable it, render a blend scene with it.

    python tests/addon/install_check.py ZIP BLEND OUT.png
"""

import sys
from pathlib import Path

import bpy
import addon_utils

zip_path, blend, out = sys.argv[1:4]
assert "addon" not in sys.modules and "tracer" not in sys.modules
result = bpy.ops.extensions.package_install_files(filepath=zip_path, repo="user_default", enable_on_install=True)
assert result == {"FINISHED"}, result
module = "bl_ext.user_default.whitted_gl"
enabled = [a.module for a in bpy.context.preferences.addons]
assert module in enabled, enabled
assert hasattr(bpy.types.Scene, "whitted_gl"), "the extension did not register its settings"
bpy.ops.wm.open_mainfile(filepath=blend)
scene = bpy.context.scene
scene.render.engine = "WHITTED_GL"
scene.render.resolution_percentage = 25
engine = sys.modules[module + ".engine"]
with engine.recorded_renders() as renders:
    bpy.ops.render.render()
((_, stats),) = renders
scene.render.image_settings.file_format = "PNG"
bpy.data.images["Render Result"].save_render(out, scene=scene)
tracer = sys.modules[module + ".tracer"]
assert "tracer" not in sys.modules, "the installed add-on used the checkout's tracer"
shader_dir = sys.modules[module + ".tracer.program"].SHADER_DIR
assert Path(shader_dir).is_relative_to(Path(bpy.utils.user_resource("EXTENSIONS"))), shader_dir
import moderngl
print("moderngl from", moderngl.__file__)
print("STATS", stats["spheres"], stats["width"], stats["height"])
