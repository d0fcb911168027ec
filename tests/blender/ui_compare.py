"""Image comparisons for the UI check (tests/blender/ui_check.py). numpy only, so they run both in Blender's
Python (Debian's Blender has no Pillow) and on the host:

    .venv/bin/python tests/blender/ui_compare.py SCREEN.png F12.png X Y   # crop the screen at X,Y (top left)

Images are (height, width, 3) uint8 arrays, top row first (X screen order); differences are in 8-bit levels.
"""

from __future__ import annotations

import json
import sys

import numpy as np


def load_image(path: str) -> np.ndarray:
    """PPM (the driver's captures) and BMP (the F12 copy) with numpy alone: reading an image through
    bpy adds a datablock, and that restarts the viewport render being watched. Anything else with Pillow."""
    with open(path, "rb") as f:
        data = f.read()
    if data[:2] == b"P6":
        return _parse_ppm(data)
    if data[:2] == b"BM":
        return _parse_bmp(data)
    from PIL import Image
    with Image.open(path) as image:
        return np.asarray(image.convert("RGB"), dtype=np.uint8).copy()


def _parse_ppm(data: bytes) -> np.ndarray:
    fields, pos = [], 2
    while len(fields) < 3:   # width, height, maxval; whitespace and comments between them
        while data[pos:pos + 1].isspace():
            pos += 1
        if data[pos:pos + 1] == b"#":
            pos = data.index(b"\n", pos)
            continue
        end = pos
        while not data[end:end + 1].isspace():
            end += 1
        fields.append(int(data[pos:end]))
        pos = end
    width, height, maxval = fields
    if maxval != 255:
        raise ValueError(f"PPM with maxval {maxval}: only 8-bit is read")
    return np.frombuffer(data, np.uint8, width * height * 3, pos + 1).reshape(height, width, 3).copy()


def _parse_bmp(data: bytes) -> np.ndarray:
    number = lambda start, size: int.from_bytes(data[start:start + size], "little", signed=True)  # noqa: E731
    offset, width, height, bits = number(10, 4), number(18, 4), number(22, 4), number(28, 2)
    if bits not in (24, 32) or number(30, 4) not in (0, 3):
        raise ValueError(f"BMP with {bits} bits, compression {number(30, 4)}: only plain 24/32-bit is read")
    channels, rows = bits // 8, abs(height)
    stride = (width * channels + 3) & ~3
    pixels = np.frombuffer(data, np.uint8, stride * rows, offset).reshape(rows, stride)
    pixels = pixels[:, :width * channels].reshape(rows, width, channels)[:, :, 2::-1]   # BGR(A) to RGB
    return (pixels[::-1] if height > 0 else pixels).copy()   # positive height: bottom row first


def crop(image: np.ndarray, x: int, y: int, width: int, height: int) -> np.ndarray:
    if x < 0 or y < 0 or x + width > image.shape[1] or y + height > image.shape[0]:
        raise ValueError(f"crop {width}x{height}+{x}+{y} outside the {image.shape[1]}x{image.shape[0]} image")
    return image[y:y + height, x:x + width]


def diff_stats(a: np.ndarray, b: np.ndarray) -> dict:
    """Mean, 99th percentile and maximum of the absolute difference over all pixels and channels."""
    if a.shape != b.shape:
        raise ValueError(f"shapes differ: {a.shape} and {b.shape}")
    diff = np.abs(a.astype(np.int16) - b.astype(np.int16))
    return dict(mean=round(float(diff.mean()), 3), p99=float(np.percentile(diff, 99)), max=int(diff.max()))


def best_offset(screen: np.ndarray, reference: np.ndarray, x: int, y: int, radius: int = 2) -> dict:
    """The crop offset (dx, dy) around (x, y) where `reference` matches `screen` best: (0, 0) when the
    projected camera frame is where the viewport really draws it."""
    height, width = reference.shape[:2]
    scores = {}
    for dy in range(-radius, radius + 1):
        for dx in range(-radius, radius + 1):
            try:
                scores[dx, dy] = diff_stats(crop(screen, x + dx, y + dy, width, height), reference)["mean"]
            except ValueError:
                continue
    (dx, dy), mean = min(scores.items(), key=lambda item: item[1])
    return dict(dx=dx, dy=dy, mean=mean, mean_at_0=scores.get((0, 0)))


def changed_mask(a: np.ndarray, b: np.ndarray, threshold: int) -> np.ndarray:
    """Pixels where any channel differs by more than `threshold` levels."""
    return (np.abs(a.astype(np.int16) - b.astype(np.int16)) > threshold).any(axis=2)


def bbox(mask: np.ndarray):
    """[x0, y0, x1, y1] (exclusive) of the true pixels, or None."""
    ys, xs = np.nonzero(mask)
    if not len(xs):
        return None
    return [int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1]


def box_mask(shape, boxes, margin: int = 0) -> np.ndarray:
    """The union of boxes [x0, y0, x1, y1] (grown by `margin`) as a mask of `shape` (height, width)."""
    mask = np.zeros(shape[:2], dtype=bool)
    for x0, y0, x1, y1 in boxes:
        x0, y0 = max(int(np.floor(x0)) - margin, 0), max(int(np.floor(y0)) - margin, 0)
        x1, y1 = max(int(np.ceil(x1)) + margin, 0), max(int(np.ceil(y1)) + margin, 0)
        mask[y0:y1, x0:x1] = True
    return mask


def fraction_inside(mask: np.ndarray, boxes, margin: int = 0) -> float:
    total = int(mask.sum())
    return 1.0 if total == 0 else float((mask & box_mask(mask.shape, boxes, margin)).sum()) / total


def mean_level(image: np.ndarray) -> float:
    return round(float(image.mean()), 3)


if __name__ == "__main__":
    capture_path, reference_path, x, y = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
    screen, reference = load_image(capture_path), load_image(reference_path)
    height, width = reference.shape[:2]
    result = diff_stats(crop(screen, x, y, width, height), reference)
    result["best_offset"] = best_offset(screen, reference, x, y)
    print(json.dumps(result))
