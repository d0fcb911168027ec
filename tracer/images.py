"""Writing renders: .png (8-bit sRGB, RGB), .exr (float32 linear RGBA), .npy (float32 linear RGBA)."""

from __future__ import annotations

from pathlib import Path

import os

import numpy as np
from PIL import Image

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
    path.parent.mkdir(parents=True, exist_ok=True)
    if not os.access(path.parent, os.W_OK) or (path.exists() and not os.access(path, os.W_OK)):
        raise OSError(f"{path}: cannot write there (permission denied)")
    return path


def write_image(path: str | Path, rgba: np.ndarray) -> None:
    """Write an (H, W, 4) linear RGBA image, row 0 at the top, in the format its extension names."""
    path = check_output(path)
    suffix = path.suffix.lower()
    rgba = np.ascontiguousarray(rgba, dtype=np.float32)
    if suffix == ".png":
        srgb = np.round(linear_to_srgb(rgba[..., :3]) * 255.0).astype(np.uint8)
        Image.fromarray(srgb, "RGB").save(path)
    elif suffix == ".exr":
        openexr = _openexr()
        header = {"compression": openexr.ZIP_COMPRESSION, "type": openexr.scanlineimage}
        try:
            with openexr.File(header, {"RGBA": rgba}) as exr:
                exr.write(str(path))
        except RuntimeError as error:   # OpenEXR's own, e.g. a full disk
            raise OSError(f"{path}: cannot write the EXR file ({error})") from None
    else:
        np.save(path, rgba)


def read_exr(path: str | Path) -> np.ndarray:
    with _openexr().File(str(path)) as exr:
        return np.asarray(exr.channels()["RGBA"].pixels, dtype=np.float32)
