"""Writing renders: .png (8-bit sRGB, RGB), .exr (float32 linear RGBA), .npy (float32 linear RGBA)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image

from .outputs import check_writable, replaced_when_complete

FORMATS = (".png", ".exr", ".npy")


def linear_to_srgb(linear: np.ndarray) -> np.ndarray:
    """The sRGB transfer function (IEC 61966-2-1) on linear values clipped to [0, 1]."""
    x = np.clip(linear, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)


def _openexr():
    try:
        import OpenEXR
    except ImportError as error:   # an optional dependency: only .exr needs it
        raise ValueError("writing .exr needs the OpenEXR package (pip install OpenEXR)") from error
    return OpenEXR


def check_output(path: str | Path) -> Path:
    """``path`` if an image can be written there (a known format, a writable folder, which it creates):
    checked before a render, so that a long render is not lost to a typo."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in FORMATS:
        raise ValueError(f"{path}: unknown image format {suffix!r} (one of {', '.join(FORMATS)})")
    if suffix == ".exr":
        _openexr()
    return check_writable(path)


def read_back(path: Path) -> tuple:
    """The (height, width) of an image this module wrote, read in full (a truncated file raises)."""
    suffix = path.suffix.lower()
    if suffix == ".png":
        with Image.open(path) as image:
            image.load()
            return image.height, image.width
    if suffix == ".exr":
        return read_exr(path).shape[:2]
    return np.load(path).shape[:2]


def write_image(path: str | Path, rgba: np.ndarray) -> None:
    """Write an (H, W, 4) linear RGBA image, row 0 at the top, in the format its extension names; the
    previous file at ``path`` is replaced only by a complete image (replaced_when_complete)."""
    path = check_output(path)
    with replaced_when_complete(path, read_back) as temporary:
        _write(temporary, np.ascontiguousarray(rgba, dtype=np.float32))


def _write(path: Path, rgba: np.ndarray) -> None:
    suffix = path.suffix.lower()
    if suffix == ".png":
        srgb = np.round(linear_to_srgb(rgba[..., :3]) * 255.0).astype(np.uint8)
        Image.fromarray(srgb).save(path)
    elif suffix == ".exr":
        openexr = _openexr()
        header = {"compression": openexr.ZIP_COMPRESSION, "type": openexr.scanlineimage}
        try:
            with openexr.File(header, {"RGBA": rgba}) as exr:
                exr.write(str(path))
        except RuntimeError as error:   # OpenEXR's own, e.g. a full disk
            raise OSError(str(error)) from None
    else:
        with open(path, "wb") as handle:   # np.save(str) would append .npy to another suffix
            np.save(handle, rgba)


def read_exr(path: str | Path) -> np.ndarray:
    with _openexr().File(str(path)) as exr:
        return np.asarray(exr.channels()["RGBA"].pixels, dtype=np.float32)
