"""whitted-gl's Blender add-on: the Whitted GL render engine (WHITTED_GL).

Split as BlendLuxCore: ``engine`` (the RenderEngine), ``export`` (depsgraph -> scene model),
``materials`` (node trees -> tracer materials), ``properties`` (scene settings), ``ui`` (panels).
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

_modules = None


def _load():
    global _modules
    if _modules is None:
        from . import engine, properties, ui
        _modules = (properties, engine, ui)
    return _modules


def register():
    for module in _load():
        module.register()


def unregister():
    for module in reversed(_load()):
        module.unregister()
