"""Writing renders: .png (8-bit sRGB, RGB), .exr (float32 linear RGBA), .npy (float32 linear RGBA)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import OpenEXR
from PIL import Image

FORMATS = (".png", ".exr", ".npy")


def linear_to_srgb(linear: np.ndarray) -> np.ndarray:
    """The sRGB transfer function (IEC 61966-2-1) on linear values clipped to [0, 1]."""
    x = np.clip(linear, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)


def write_image(path: str | Path, rgba: np.ndarray) -> None:
    """Write an (H, W, 4) linear RGBA image, row 0 at the top, in the format its extension names."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in FORMATS:
        raise ValueError(f"{path}: unknown image format {suffix!r} (one of {', '.join(FORMATS)})")
    path.parent.mkdir(parents=True, exist_ok=True)
    rgba = np.ascontiguousarray(rgba, dtype=np.float32)
    if suffix == ".png":
        srgb = np.round(linear_to_srgb(rgba[..., :3]) * 255.0).astype(np.uint8)
        Image.fromarray(srgb, "RGB").save(path)
    elif suffix == ".exr":
        header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
        with OpenEXR.File(header, {"RGBA": rgba}) as exr:
            exr.write(str(path))
    else:
        np.save(path, rgba)


def read_exr(path: str | Path) -> np.ndarray:
    with OpenEXR.File(str(path)) as exr:
        return np.asarray(exr.channels()["RGBA"].pixels, dtype=np.float32)
