"""Save and restore the host's current OpenGL context around the tracer's own work.

glcontext makes a new context current when it creates it and leaves *no* context current on exit, so
a host (Blender, with its EGL or GLX context current on this thread) would lose its context. This guard
records what was current through the platform's own API, releases it, and makes it current again
afterwards. The release matters: with libglvnd, a GLX context still marked current while another API's
context took over makes the later glXMakeContextCurrent of the same context a no-op, and every GL call
of the host then goes nowhere (Blender's viewport drew nothing after the tracer's EGL work).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import sys
from contextlib import contextmanager

_EGL_DRAW, _EGL_READ = 0x3059, 0x305A

# Per window-system API: libraries to try, the calls whose results make up "what is current" (a call
# is a name, or a name and an int argument), the call that makes it current again, which of the saved
# values is the context (null: nothing was current through this API), and how many leading values the
# call keeps to release it (EGL's and GLX's display; the rest null).
_APIS = {
    "linux": [
        (("EGL", "libEGL.so.1"), ("eglGetCurrentDisplay", ("eglGetCurrentSurface", _EGL_DRAW),
                                  ("eglGetCurrentSurface", _EGL_READ), "eglGetCurrentContext"),
         "eglMakeCurrent", 3, 1),
        (("GL", "libGL.so.1"), ("glXGetCurrentDisplay", "glXGetCurrentDrawable", "glXGetCurrentReadDrawable",
                                "glXGetCurrentContext"), "glXMakeContextCurrent", 3, 1),
    ],
    "win32": [(("opengl32",), ("wglGetCurrentDC", "wglGetCurrentContext"), "wglMakeCurrent", 1, 0)],
    "darwin": [(("OpenGL", "/System/Library/Frameworks/OpenGL.framework/OpenGL"),
                ("CGLGetCurrentContext",), "CGLSetCurrentContext", 0, 0)],
}


class _Api:
    def __init__(self, library, getters, make_current: str, context_index: int, kept_to_release: int):
        self.calls = []
        for getter in getters:
            name, args = (getter, ()) if isinstance(getter, str) else (getter[0], getter[1:])
            function = getattr(library, name)
            function.restype = ctypes.c_void_p
            self.calls.append((function, args))
        self.make_current = getattr(library, make_current)
        self.context_index = context_index
        self.kept_to_release = kept_to_release

    def save(self) -> tuple:
        return tuple(function(*args) for function, args in self.calls)

    def release(self, state: tuple) -> None:
        """Make nothing current through this API, if ``state`` had a context current."""
        if state[self.context_index]:
            kept = state[:self.kept_to_release]
            self.make_current(*(ctypes.c_void_p(value) for value in kept + (None,) * (len(state) - len(kept))))

    def restore(self, state: tuple) -> bool:
        if not state[self.context_index]:
            return False
        self.make_current(*(ctypes.c_void_p(value) for value in state))
        return True


def _find_apis() -> list[_Api]:
    platform = "linux" if sys.platform.startswith(("linux", "freebsd")) else sys.platform
    apis = []
    for names, getters, make_current, context_index, kept_to_release in _APIS.get(platform, []):
        for name in names:
            try:
                library = ctypes.CDLL(ctypes.util.find_library(name) or name)
                apis.append(_Api(library, getters, make_current, context_index, kept_to_release))
                break
            except (OSError, AttributeError):  # not installed, or a library without that API
                continue
    return apis


_apis: list[_Api] | None = None


@contextmanager
def preserve_host_context():
    """Run the body, then make current again whatever context was current before it."""
    global _apis
    if _apis is None:
        _apis = _find_apis()
    saved = [(api, api.save()) for api in _apis]
    for api, state in saved:
        api.release(state)
    try:
        yield
    finally:
        for api, state in saved:
            if api.restore(state):
                break
