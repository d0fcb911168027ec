"""Ctrl+C for the command lines: the first SIGINT asks the render to stop at its next GPU call (it
cancels, releases what it holds and leaves every output as it was); a second one interrupts at once."""

from __future__ import annotations

import signal
import threading
from contextlib import contextmanager

EXIT_STATUS = 130   # 128 + SIGINT, as shells report a program that SIGINT ended


@contextmanager
def interruptible():
    """Within the block, SIGINT sets a flag: yields the callable that tells whether it came."""
    if threading.current_thread() is not threading.main_thread():   # signals reach the main thread only
        yield lambda: False
        return
    requested = threading.Event()

    def on_sigint(signum, frame):
        if requested.is_set():
            raise KeyboardInterrupt
        requested.set()
    previous = signal.signal(signal.SIGINT, on_sigint)
    try:
        yield requested.is_set
    finally:
        signal.signal(signal.SIGINT, previous)
