"""Reading and writing image files (Pillow, imported only when a file is touched)."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from linefollow.common.errors import LinefollowError, not_a


class ImageFileError(LinefollowError):
    """An image file that is missing or cannot be decoded."""


# The largest image read (8192 x 8192): a camera frame or a track drawing is far smaller, and a
# bigger one would take gigabytes once decoded (a 20000 x 20000 PNG is a few kilobytes on disk).
MAX_PIXELS = 8192 * 8192


def _pil():
    try:
        from PIL import Image
    except ImportError as exc:  # pragma: no cover - Pillow is a core dependency
        raise ImageFileError("reading images needs Pillow: pip install pillow") from exc
    return Image


def read_image(path: str | Path) -> np.ndarray:
    """(H, W) uint8 for grey files, (H, W, 3) uint8 RGB for colour ones."""
    Image = _pil()
    p = Path(path)
    if not p.is_file():
        raise ImageFileError(not_a(p))
    try:
        with warnings.catch_warnings():
            # Pillow warns at 89 M pixels, above MAX_PIXELS: such an image is refused below in
            # one line, which the warning's two lines would join
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            im = Image.open(p)
        with im:
            w, h = im.size
            if w * h > MAX_PIXELS:
                raise ImageFileError(f"{p}: {w} x {h} pixels is more than the {MAX_PIXELS:,} "
                                     "this reads")
            im.load()
            if im.mode.startswith("I"):   # 16- or 32-bit grey: scale to 8 bits, do not clip
                return _to_8_bit(np.asarray(im), im.mode)
            if im.mode in ("L", "1"):
                return np.asarray(im.convert("L"))
            return np.asarray(im.convert("RGB"))
    except ImageFileError:
        raise
    except (OSError, ValueError, SyntaxError, Image.DecompressionBombError) as exc:
        raise ImageFileError(f"{p}: not a readable image ({exc})") from exc


def _to_8_bit(values: np.ndarray, mode: str) -> np.ndarray:
    """Grey levels of a 16-bit image (PNG's I;16, or I holding 16-bit data) as 0..255."""
    full = 65535.0 if mode.startswith("I;16") or values.max(initial=0) <= 65535 else 2.0**32 - 1
    scaled = np.round(values.astype(np.float64) * (255.0 / full))
    return np.clip(scaled, 0, 255).astype(np.uint8)


def read_grey(path: str | Path) -> np.ndarray:
    img = read_image(path)
    if img.ndim == 3:
        img = np.round(img @ np.array([0.299, 0.587, 0.114])).astype(np.uint8)
    return img


def write_png(path: str | Path, image: np.ndarray) -> None:
    _pil().fromarray(np.asarray(image, dtype=np.uint8)).save(path)
