import json

import numpy as np
import pytest

from linefollow.common.imageio import read_image
from linefollow.world import perception as P

from .conftest import FRAMES, need_shared


def row_with_line(width, start, stop, road=74, line=0):
    row = np.full(width, road, np.uint8)
    row[start:stop] = line
    return row


def reference_state(row):
    """The original's get_line_state, written out as in MyImage_4.py."""
    mask = row <= 50
    width = len(row)
    idx = np.flatnonzero(mask)
    left = idx[0] if len(idx) else width
    right = width - 1 - idx[-1] if len(idx) else width
    middle = float(left + (width - right)) / 2.0
    if left >= width * (99.0 / 100.0) or right >= width * (99.0 / 100.0):
        return 7
    for s, (lo, hi) in enumerate([(0, 2.5), (2.5, 21.5), (21.5, 40.5), (40.5, 59.5),
                                  (59.5, 78.5), (78.5, 97.5), (97.5, 100)]):
        if (middle >= width * lo / 100 if s == 0 else middle > width * lo / 100) and \
                middle <= width * hi / 100:
            return s
    return 7


@pytest.mark.parametrize("width", [50, 64, 640])
def test_every_line_position_matches_the_original_rule(width):
    for start in range(width):
        for w in (1, 3, 11, 20):
            row = row_with_line(width, start, min(width, start + w))
            assert P.line_state(row) == reference_state(row), (width, start, w)


def test_named_states_on_a_50_pixel_row():
    assert P.line_state(row_with_line(50, 20, 31)) == 3
    assert P.line_state(row_with_line(50, 0, 2)) == 0
    assert P.line_state(row_with_line(50, 48, 50)) == 6
    assert P.line_state(np.full(50, 74, np.uint8)) == 7
    assert P.line_state(np.full(50, 178, np.uint8)) == 7


def test_rgb_mono_and_multi_row_images_agree():
    row = row_with_line(50, 30, 41)
    rgb = np.repeat(row[:, None], 3, axis=1)
    assert P.line_state(row) == P.line_state(row[None, :]) == P.line_state(rgb[None]) == 4
    # a pixel is line only when every channel is dark
    red = rgb.copy()
    red[30:41, 0] = 200
    assert P.line_state(red[None]) == 7
    # several rows: the middle one counts
    img = np.full((5, 50), 74, np.uint8)
    img[2] = row
    assert P.line_state(img) == 4
    rgba = np.concatenate([rgb, np.full((50, 1), 255, np.uint8)], axis=1)[None]
    assert P.line_state(rgba) == 4


def test_batched_states_equal_one_by_one():
    rng = np.random.default_rng(0)
    rows = np.where(rng.random((200, 50)) < 0.05, 0, 74).astype(np.uint8)
    batch = P.states_from_mask(P.segment(rows))
    assert list(batch) == [P.line_state(r) for r in rows]


@pytest.mark.parametrize("bad", [np.zeros((2, 2, 2, 2), np.uint8), np.zeros((4, 4, 2), np.uint8),
                                 np.zeros(5, np.float32)])
def test_bad_images_are_clear_errors(bad):
    with pytest.raises(P.ImageError):
        P.line_state(bad)


@pytest.mark.shared
def test_recorded_gazebo_rows_give_the_original_states():
    folder = need_shared(FRAMES / "row-50x1-mono")
    files = sorted(folder.glob("*.jpg"))
    assert len(files) > 5000
    counts = np.zeros(8, int)
    for f in files:
        img = read_image(f)
        assert img.shape[-1] == 50
        row = P.middle_row(img)
        s = P.line_state(img)
        assert s == reference_state(row)
        counts[s] += 1
    # The frames were recorded while driving along the line: most see it, and the ones without
    # a line pixel (288 of them in the recording) are lost.
    assert counts[7] >= 250
    assert counts[:7].sum() > 0.9 * len(files)
    assert counts[3] == counts.max()


@pytest.mark.shared
def test_full_640x480_round_is_mostly_on_the_line():
    folder = need_shared(FRAMES / "full-round-640x480-rgb")
    files = sorted(folder.glob("*.jpg"))
    assert len(files) > 1000
    states = np.array([P.line_state(read_image(f)) for f in files])
    assert read_image(files[0]).shape == (480, 640, 3)
    assert np.mean(states != 7) > 0.9
    assert np.mean(np.isin(states, [2, 3, 4])) > 0.5


@pytest.mark.shared
def test_perceive_command_prints_every_frame(capsys):
    from linefollow.cli.app import main

    files = sorted(need_shared(FRAMES / "row-50x1-mono").glob("*.jpg"))[:20]
    assert main(["perceive", "--json", *map(str, files)]) == 0
    out = json.loads(capsys.readouterr().out)
    # the command is a thin edge: each frame's state is the library's line state of that file
    assert [r["state"] for r in out] == [int(P.line_state(read_image(f))) for f in files]
    assert [r["file"] for r in out] == list(map(str, files))
