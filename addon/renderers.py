"""What outlives one RenderEngine, in one place: the add-on's two renderers and their lifetime, and the
warnings reported in the render under way (Blender makes a new engine for each frame of an animation).

F12 and material previews render on one renderer from their job threads, maybe together: one at a time,
under a lock (:func:`final_renderer`). Every 3D view renders on another, its own OpenGL context used on the
main thread only (:func:`viewport_renderer`); a view's render released from another thread is closed at
the next main-thread use (:func:`release_later`). Both are made on first use and closed by :func:`release`
(the add-on's unregister, and at exit), so programs compiled for one frame serve the next. A large
scene's BVH is built on one worker thread (:func:`in_background`), so that no redraw waits for it.
"""

from __future__ import annotations

import atexit
import os
import threading
from concurrent.futures import Future, ThreadPoolExecutor
from contextlib import contextmanager

from .report import ReportedWarnings
from .tracer_link import tracer


class _Renderers:
    def __init__(self, path: str):
        self.path = path                 # WHITTED_GL_PATH: the tracer's path ("auto", "compute", ...)
        self.final: tracer.Renderer | None = None
        self.final_lock = threading.Lock()
        self.viewport: tracer.Renderer | None = None
        self.pending_release: list = []  # views' renders released from other threads
        self.reported_warnings = ReportedWarnings()
        self.worker: ThreadPoolExecutor | None = None


_held = _Renderers(os.environ.get("WHITTED_GL_PATH", "auto"))


@contextmanager
def final_renderer():
    """The renderer of F12 and material previews, held by this thread for the block."""
    with _held.final_lock:
        if _held.final is None or _held.final.closed:
            _held.final = tracer.Renderer(_held.path)
        yield _held.final


def viewport_renderer() -> "tracer.Renderer":
    """The renderer all 3D views share (main thread only); it refits the BVH when spheres move. Closes
    the views' renders released from other threads first."""
    _release_pending()
    if _held.viewport is None or _held.viewport.closed:
        _held.viewport = tracer.Renderer(_held.path, refit_bvh=True)
    return _held.viewport


def release_later(render) -> None:
    """Close a view's render (from its engine's ``__del__``, which may run on any thread): at once on
    the main thread, else at the next main-thread use of the viewport renderer, whose context must not
    be current on two threads."""
    if threading.current_thread() is threading.main_thread():
        render.close()
    else:
        _held.pending_release.append(render)


def _release_pending() -> None:
    while _held.pending_release:
        _held.pending_release.pop().close()


def in_background(function, *args) -> Future:
    """``function(*args)`` on the add-on's worker thread (made on first use)."""
    if _held.worker is None:
        _held.worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix="whitted-gl")
    return _held.worker.submit(function, *args)


def reported_warnings() -> ReportedWarnings:
    """The warnings reported in the render under way (report.ReportedWarnings)."""
    return _held.reported_warnings


@atexit.register
def release() -> None:
    """Close both renderers (their OpenGL contexts and compiled programs), if made; the next use makes
    them anew."""
    if _held.worker is not None:   # a BVH being built finishes first
        _held.worker.shutdown(wait=True)
        _held.worker = None
    _release_pending()
    with _held.final_lock:
        for renderer in (_held.final, _held.viewport):
            if renderer is not None and not renderer.closed:
                renderer.close()
        _held.final = _held.viewport = None
