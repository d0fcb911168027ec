"""The tracer must not disturb a host's current GL context (Blender's), nor be fooled by it."""

import ctypes
import ctypes.util

import moderngl
import numpy as np

from tracer import Renderer, load_scene, with_settings

EGL = ctypes.CDLL(ctypes.util.find_library("EGL") or "libEGL.so.1")
EGL.eglGetCurrentContext.restype = ctypes.c_void_p


def test_host_context_stays_current_and_usable(scenes_dir):
    host = moderngl.create_standalone_context(backend="egl")  # stands in for Blender's context
    host.__enter__()
    host_handle = EGL.eglGetCurrentContext()
    assert host_handle
    target = host.simple_framebuffer((4, 4))
    try:
        with Renderer("compute") as renderer:  # creating a context must not steal the host's
            assert EGL.eglGetCurrentContext() == host_handle
            scene, settings = load_scene(scenes_dir / "whitted.json")
            image = renderer.render(scene, with_settings(settings, width=32, height=24)).image
            assert EGL.eglGetCurrentContext() == host_handle
        assert EGL.eglGetCurrentContext() == host_handle  # closing it must not either
        assert image[..., 3].max() == 1.0 and image[..., :3].max() > 0.1  # not zeros read from the host
        # The host's own calls, made without entering any context, still reach the host.
        target.use()
        host.clear(0.25, 0.5, 0.75, 1.0)
        pixels = np.frombuffer(target.read(components=4), dtype=np.uint8).reshape(4, 4, 4)
        assert np.all(pixels[..., :3] == [64, 128, 191])
    finally:
        host.__exit__(None, None, None)
        host.release()


def test_render_is_right_whatever_context_is_current(compute_renderer, scenes_dir):
    """A foreign current context (as after a Blender render) does not change the tracer's image."""
    scene, settings = load_scene(scenes_dir / "light_point.json")
    settings = with_settings(settings, width=32, height=24)
    renderer = compute_renderer
    alone = renderer.render(scene, settings).image
    other = moderngl.create_standalone_context(backend="egl")
    other.__enter__()
    try:
        beside = renderer.render(scene, settings).image
    finally:
        other.__exit__(None, None, None)
        other.release()
    np.testing.assert_array_equal(alone, beside)
