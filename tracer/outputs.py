"""Output files that are never left half-written: written beside the target, checked, then renamed over it."""

from __future__ import annotations

import os
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Callable


def with_view(path: Path, suffix: str) -> Path:
    """The file of one view of a multiview image: ``suffix`` (Blender's "_L", "_R", ...) before the
    extension."""
    return path.with_name(f"{path.stem}{suffix}{path.suffix}")


@contextmanager
def replaced_when_complete(path: Path, read_back: Callable[[Path], tuple], view_suffixes: tuple = ("",)):
    """A temporary file beside ``path`` (same folder, same extension) for the block to write (or one per
    view, each ``view_suffixes`` inserted before the extension, where the writer adds them). Each replaces
    its target only once the block has ended and ``read_back`` has read every one in full; otherwise they
    are removed and the previous files stay as they were. A full disk or a writer that fails silently
    raises OSError naming the target."""
    temporary = path.with_name(f".{path.stem}.{os.getpid()}.partial{path.suffix}")
    written = [(with_view(temporary, suffix), with_view(path, suffix)) for suffix in view_suffixes]
    try:
        try:
            yield temporary
        except OSError as error:
            raise OSError(f"{path}: cannot write the image ({error.strerror or error}); "
                          f"the previous file is unchanged") from None
        for part, target in written:
            try:
                read_back(part)
            except Exception as error:
                raise OSError(f"{target}: the image written is incomplete or unreadable ({error}); "
                              f"the previous file is unchanged (is the disk full?)") from None
        for part, target in written:
            os.replace(part, target)
    finally:
        for part, _ in written:
            part.unlink(missing_ok=True)


def check_writable(path: Path) -> Path:
    """``path`` if a file can be written there (its folder is made): checked before a render, so that a
    long render is not lost to a folder, a read-only or immutable file or folder, or a typo. Tried, not
    inferred from permission bits, which say nothing of immutable files, read-only mounts or root."""
    if path.is_dir():
        raise OSError(f"{path}: is a folder, not an image file")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        if path.exists():
            with open(path, "ab"):   # appending nothing leaves the file as it is
                pass
        with tempfile.NamedTemporaryFile(dir=path.parent, prefix=f".{path.stem}.", suffix=".probe"):
            pass
    except OSError as error:
        raise OSError(f"{path}: cannot write there ({error.strerror})") from None
    return path
