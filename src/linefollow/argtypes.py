"""Checked argparse types for the command-line options that are not config fields.

A value that is not a number, not finite or out of its range is refused by argparse as one line
(``linefollow X: error: argument --laps: ...``) before any work starts.
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path

from linefollow.config import MAX_SEED


def int_in(lo: int, hi: int):
    """An argparse ``type``: a whole number in [lo, hi]."""
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"{v} is outside [{lo}, {hi}]")
        return v

    parse.__name__ = "int"   # argparse names the type in its messages
    return parse


def float_in(lo: float, hi: float, lo_open: bool = False):
    """An argparse ``type``: a finite number in [lo, hi] (or (lo, hi] with ``lo_open``)."""
    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        if not math.isfinite(v) or v > hi or v < lo or (lo_open and v == lo):
            raise argparse.ArgumentTypeError(
                f"{v} is outside {'(' if lo_open else '['}{lo:g}, {hi:g}]")
        return v

    parse.__name__ = "float"
    return parse


seed = int_in(0, MAX_SEED)


def shown(path) -> str:
    """A path as text that can always be printed: bytes that are not UTF-8 as ``\\xff``."""
    return os.fsencode(path).decode("utf-8", "backslashreplace")


def out_path(text: str) -> Path:
    """An argparse ``type`` for what a command writes (``--out``, ``--video``, ``--png``): a
    name that is valid UTF-8, since the run's records (JSON, markdown) name it."""
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        raise argparse.ArgumentTypeError(f"{shown(text)} is not a valid UTF-8 name (the records "
                                         "linefollow writes name it): choose another") from None
    if not text.strip():
        raise argparse.ArgumentTypeError("an empty name")
    return Path(text)
