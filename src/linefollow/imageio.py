"""Reading and writing image files (Pillow, imported only when a file is touched)."""

from __future__ import annotations

from .errors import LinefollowError

from pathlib import Path

import numpy as np


class ImageFileError(LinefollowError):
    """An image file that is missing or cannot be decoded."""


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
        raise ImageFileError(f"{p}: no such file")
    try:
        with Image.open(p) as im:
            im.load()
            if im.mode in ("L", "1", "I;16", "I"):
                return np.asarray(im.convert("L"))
            return np.asarray(im.convert("RGB"))
    except (OSError, ValueError, SyntaxError) as exc:
        raise ImageFileError(f"{p}: not a readable image ({exc})") from exc


def read_grey(path: str | Path) -> np.ndarray:
    img = read_image(path)
    if img.ndim == 3:
        img = np.round(img @ np.array([0.299, 0.587, 0.114])).astype(np.uint8)
    return img


def write_png(path: str | Path, image: np.ndarray) -> None:
    _pil().fromarray(np.asarray(image, dtype=np.uint8)).save(path)
