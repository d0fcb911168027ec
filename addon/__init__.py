"""whitted-gl's Blender add-on: the Whitted GL render engine (WHITTED_GL).

Split as BlendLuxCore: ``engine`` (``render_scene`` and the RenderEngine), ``export`` (the package:
depsgraph -> scene model), ``viewport`` (Rendered mode in a 3D view), ``renderers`` (the renderers'
lifetime), ``materials`` (shader node trees -> tracer materials and the world's background),
``properties`` (scene settings), ``ui`` (panels).
Importable from the project root as the package ``addon``; packaged as the extension ``whitted_gl``.
"""

bl_info = {  # for Blender's legacy add-on loader; extensions use blender_manifest.toml
    "name": "Whitted GL",
    "author": "whitted-gl developers",
    "version": (0, 1, 0),
    "blender": (4, 2, 0),
    "location": "Properties > Render > Render Engine",
    "description": "Whitted ray tracer in GLSL (moderngl) for spheres, lights and Principled materials",
    "category": "Render",
}

# The add-on's modules, each after those it imports: Blender's Reload Scripts re-executes this file
# only, so it re-executes them here in this order (``register`` below imports them on first use).
SUBMODULES = ("tracer_link", "report", "renderers", "materials", "unmodelled", "passes", "preview", "export.meshes",
              "export.objects", "export.points", "export.lights", "export.camera", "export.settings", "export.result",
              "export.reader", "export.exporter", "export", "pixels", "view", "viewport", "engine", "properties", "ui")


def _reload_submodules() -> None:
    import importlib
    import sys
    for name in SUBMODULES:
        module = sys.modules.get(f"{__name__}.{name}")
        if module is not None:
            importlib.reload(module)


if "register" in globals():   # this file runs again in the same module: Reload Scripts
    _reload_submodules()


def _registered_modules():
    from . import engine, properties, ui
    return properties, engine, ui


def register():
    for module in _registered_modules():
        module.register()


def unregister():
    for module in reversed(_registered_modules()):
        module.unregister()
    from . import renderers
    renderers.release()   # their OpenGL contexts and compiled programs
