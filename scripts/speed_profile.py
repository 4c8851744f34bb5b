"""Where along the lap a driver is fast: its mean speed in each stretch of the line, last lap.

    linefollow drive --model RUN/model.zip --laps 2 --friction-circle --out DRIVE
    .venv/bin/python scripts/speed_profile.py DRIVE [DRIVE ...] [--stretches 24] [--track race_city]

Each DRIVE is a folder with ``trajectory.csv`` (``drive --out``). Each frame's speed is its
distance from the frame before over the frame time; a frame belongs to the stretch of the line
nearest to it (``Centreline.project``). Only the frames of the last lap driven count (from the
last time the robot crossed the start). The figures show whether a driver slows for corners
and speeds up between them, or holds one speed all the way.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from linefollow.world.track import load_track


def last_lap(path: Path, line, length: float) -> tuple[np.ndarray, np.ndarray]:
    """(position along the line, speed) of each frame of the last whole lap of a drive."""
    try:
        rows = np.loadtxt(path / "trajectory.csv", delimiter=",", skiprows=1, ndmin=2)
    except (OSError, ValueError) as e:      # missing, or not drive's columns of numbers
        raise SystemExit(f"{path}: no trajectory.csv of drive --out to read ({e})") from None
    t, xy = rows[:, 0], rows[:, 1:3]
    speed = np.hypot(*np.diff(xy, axis=0).T) / np.diff(t)
    s = np.asarray(line.project(xy[1:])[0]) % length
    # where s falls by more than half a lap the robot crossed the start line
    crossings = np.flatnonzero(np.diff(s) < -0.5 * length) + 1
    if len(crossings) < 2:
        raise SystemExit(f"{path}: fewer than one whole lap driven (drive --laps 2 or more)")
    lap = slice(crossings[-2], crossings[-1])
    return s[lap], speed[lap]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("drives", nargs="+", type=Path, help="folders written by drive --out")
    p.add_argument("--track", default="race_city")
    p.add_argument("--stretches", type=int, default=24)
    args = p.parse_args(argv)
    track = load_track(args.track)
    laps = [last_lap(d, track.line, track.length) for d in args.drives]
    edges = np.linspace(0.0, track.length, args.stretches + 1)
    print("from m  to m  " + "  ".join(f"{d.name:>14}" for d in args.drives)
          + "   (mean speed m/s; frames in the stretch)")
    for a, b in zip(edges[:-1], edges[1:]):
        cells = []
        for s, v in laps:
            inside = (s >= a) & (s < b)
            cells.append(f"{v[inside].mean():6.2f} {inside.sum():4d} fr" if inside.any() else
                         f"{'-':>14}")
        print(f"{a:6.1f} {b:5.1f}  " + "  ".join(f"{c:>14}" for c in cells))
    print("whole lap     " + "  ".join(f"{v.mean():6.2f} m/s {len(v):3d} fr" for _, v in laps))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
