"""Line state from a camera image, exactly as the original (MyImage_4.py) computed it.

1. Segmentation: a pixel is line when every channel is <= 50 (``cv.inRange((0,0,0), (50,50,50))``).
2. ``left`` = pixels before the first line pixel, ``right`` = pixels after the last one,
   ``middle = (left + (width - right)) / 2``.
3. State 7 (lost) when ``left >= 0.99 width`` or ``right >= 0.99 width``; otherwise by ``middle``
   as a fraction of the width:

   ===== ============== =================
   state name           middle in
   ===== ============== =================
   0     far left       [0, 2.5 %]
   1     left           (2.5, 21.5 %]
   2     slightly left  (21.5, 40.5 %]
   3     middle         (40.5, 59.5 %]
   4     slightly right (59.5, 78.5 %]
   5     right          (78.5, 97.5 %]
   6     far right      (97.5, 100 %]
   7     lost           no line (or only within the outermost 1 %)
   ===== ============== =================

Images of several rows are read at their middle row, as the original's offline tool did.
"""

from __future__ import annotations

import numpy as np

from linefollow.common.errors import LinefollowError

LINE_MAX = 50
NUM_STATES = 8
LOST = 7
MIDDLE = 3
STATE_NAMES = ("far left", "left", "slightly left", "middle", "slightly right", "right",
               "far right", "lost")
_BOUNDS_PERCENT = np.array([2.5, 21.5, 40.5, 59.5, 78.5, 97.5])


class ImageError(LinefollowError):
    """An image that perception cannot read (wrong shape, type or channel count)."""


def middle_rows(images: np.ndarray) -> np.ndarray:
    """(N, W) grey rows: the middle row of each of N simulated camera images (N, H, W), the row
    the original's perception reads."""
    return images[:, images.shape[1] // 2]


def middle_row(image: np.ndarray) -> np.ndarray:
    """The row perception reads, as (W,) grey or (W, C) colour, from one image of any layout.

    Accepts (W,), (H, W) grey, or (H, W, C) with C in 1, 3 (RGB/BGR) or 4 (alpha ignored).
    """
    img = np.asarray(image)
    if img.dtype != np.uint8:
        raise ImageError(f"expected 8-bit pixels, got {img.dtype}")
    if img.ndim == 1:
        return img
    if img.ndim == 2:
        return img[img.shape[0] // 2]
    if img.ndim == 3 and img.shape[2] in (1, 3, 4):
        row = img[img.shape[0] // 2]
        return row[:, 0] if img.shape[2] == 1 else row[:, :3]
    raise ImageError(f"expected an image of shape (W,), (H, W) or (H, W, 1|3|4), got {img.shape}")


def segment(rows: np.ndarray, channel_axis: bool = False) -> np.ndarray:
    """Line mask: True where every channel is <= 50. ``rows`` (..., W) or (..., W, C)."""
    if channel_axis:
        return np.all(rows <= LINE_MAX, axis=-1)
    return rows <= LINE_MAX


def edges(mask: np.ndarray):
    """``left`` and ``right`` background pixel counts of line masks (..., W); W when no line."""
    width = mask.shape[-1]
    any_line = mask.any(axis=-1)
    left = np.where(any_line, np.argmax(mask, axis=-1), width)
    right = np.where(any_line, np.argmax(mask[..., ::-1], axis=-1), width)
    return left, right


def states_from_mask(mask: np.ndarray) -> np.ndarray:
    """Line states (...,) int64 of line masks (..., W)."""
    width = mask.shape[-1]
    if width < 1:
        raise ImageError("an image row needs at least one pixel")
    left, right = edges(mask)
    middle = (left + (width - right)) / 2.0
    state = np.searchsorted(width * (_BOUNDS_PERCENT / 100.0), middle, side="left")
    lost = (left >= width * (99.0 / 100.0)) | (right >= width * (99.0 / 100.0))
    return np.where(lost, LOST, state).astype(np.int64)


def line_state(image: np.ndarray) -> int:
    """The line state (0-7) of one camera image of any size, grey or colour."""
    row = middle_row(image)
    return int(states_from_mask(segment(row, channel_axis=row.ndim == 2)))
