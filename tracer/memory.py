"""What the machine can still give, asked before a frame or a scene file is allocated: what does not fit is
refused in one line (size, need, available) instead of growing until the kernel kills the process; and how
numpy asks for the pages of the large arrays the tracer makes (:func:`small_pages`)."""

from __future__ import annotations

import functools
import importlib
import os
import threading
from contextlib import contextmanager


def available_bytes() -> int | None:
    """The memory the system can give without swapping (Linux's MemAvailable), or None where unknown."""
    try:
        with open("/proc/meminfo") as meminfo:
            for line in meminfo:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def gib(size: float) -> str:
    return f"{size / 2 ** 30:.3g} GiB" if size >= 2 ** 30 else f"{size / 2 ** 20:.3g} MiB"


def shortfall(need: int, what: str) -> str | None:
    """None where ``need`` bytes fit in the available memory; otherwise the sentence that says they don't."""
    available = available_bytes()
    if available is None or need <= available:
        return None
    return f"{what} needs about {gib(need)} of memory, and {gib(available)} is available"


class _SmallPages:
    """Who holds huge pages off, and numpy's setting to restore when the last of them leaves."""
    lock = threading.Lock()
    holders = 0
    before = True


@contextmanager
def small_pages():
    """numpy asks the kernel for huge pages for its large arrays (madvise). Where the kernel compacts memory
    to find them at each fault (THP defrag "madvise", Linux's default) a fresh BVH build over 5 million
    spheres spent 40% of its time there (11.7 CPU s against 7.0 with small pages). The setting is the whole
    process's, and threads overlap here (the viewport's BVH worker and the main thread): the first to enter
    turns huge pages off, the last to leave restores numpy's setting. Where numpy lacks the switch, nothing
    changes."""
    switch = _hugepage_switch()
    if switch is None:
        yield
        return
    with _SmallPages.lock:
        if _SmallPages.holders == 0:
            _SmallPages.before = switch(False)
        _SmallPages.holders += 1
    try:
        yield
    finally:
        with _SmallPages.lock:
            _SmallPages.holders -= 1
            if _SmallPages.holders == 0:
                switch(_SmallPages.before)


@functools.cache
def _hugepage_switch():
    """numpy's private toggle of its madvise(MADV_HUGEPAGE) calls (numpy 1.x and 2.x), or None."""
    for name in ("numpy._core.multiarray", "numpy.core.multiarray"):
        try:
            module = importlib.import_module(name)
        except ImportError:
            continue
        return getattr(module, "_set_madvise_hugepage", None)
    return None
