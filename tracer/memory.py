"""What the machine can still give, asked before a frame or a scene file is allocated: what does not fit is
refused in one line (size, need, available) instead of growing until the kernel kills the process."""

from __future__ import annotations

import os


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
