"""Output files that are never left half-written: written beside the target, checked, then renamed over it."""

from __future__ import annotations

import os
from contextlib import contextmanager
from pathlib import Path
from typing import Callable


@contextmanager
def replaced_when_complete(path: Path, read_back: Callable[[Path], tuple]):
    """A temporary file beside ``path`` (same folder, same extension) for the block to write. It replaces
    ``path`` only once the block has ended and ``read_back(temporary)`` gives the image's (height, width);
    otherwise it is removed and the previous file stays as it was. A full disk or a writer that fails
    silently raises OSError naming ``path``."""
    temporary = path.with_name(f".{path.stem}.{os.getpid()}.partial{path.suffix}")
    try:
        try:
            yield temporary
        except OSError as error:
            raise OSError(f"{path}: cannot write the image ({error.strerror or error}); "
                          f"the previous file is unchanged") from None
        try:
            read_back(temporary)
        except Exception as error:
            raise OSError(f"{path}: the image written is incomplete or unreadable ({error}); "
                          f"the previous file is unchanged (is the disk full?)") from None
        os.replace(temporary, path)
    finally:
        temporary.unlink(missing_ok=True)


def check_writable(path: Path) -> Path:
    """``path`` if a file can be written there (its folder is made): checked before a render, so that a
    long render is not lost to a folder, a read-only file or a typo."""
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.is_dir():
        raise OSError(f"{path}: is a folder, not an image file")
    if not os.access(path.parent, os.W_OK) or (path.exists() and not os.access(path, os.W_OK)):
        raise OSError(f"{path}: cannot write there (permission denied)")
    return path
