"""The memory driver (``drive --policy memory``) on the 20 held-out tracks random:9000-9019.

    .venv/bin/python scripts/drive_memory_held.py [--no-circle] [--engine mujoco] [--laps N]

Each track: ``--laps`` laps (3) from the default start, with the friction circle unless
``--no-circle``. Prints every lap, whether the line was lost, the length the driver measured
for the lap against the track's, and at the end how many tracks lapped clean and the mean of
laps 2 on over each track's limit (the first lap is the mapping lap, at 0.9 m/s).
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from linefollow.config import ENGINES, SimConfig
from linefollow.driving.drive import drive
from linefollow.driving.memory import MemoryPolicy
from linefollow.world.track import load_track

HELD_OUT = [f"random:{s}" for s in range(9000, 9020)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--no-circle", action="store_true", help="without the friction circle")
    ap.add_argument("--engine", choices=list(ENGINES), default="core")
    ap.add_argument("--laps", type=int, default=3)
    args = ap.parse_args()
    cfg = SimConfig()
    cfg = dataclasses.replace(cfg, physics=dataclasses.replace(
        cfg.physics, friction_circle=not args.no_circle))
    clean, ratios = 0, []
    for name in HELD_OUT:
        track = load_track(name)
        policy = MemoryPolicy(cfg)
        rep = drive(track, policy, laps=args.laps, sim_cfg=cfg, engine=args.engine)
        ok = rep.laps_completed >= args.laps and rep.line_lost == 0
        clean += ok
        later = [t / rep.limit_lap_s for t in rep.lap_times_s[1:]]
        ratios += later
        measured = f"{policy.lap_length:.2f} m" if policy.lap_length else "not closed"
        print(f"{name}: {'clean' if ok else 'LOST'} (line lost {rep.line_lost}x), laps "
              + ", ".join(f"{t:.2f}" for t in rep.lap_times_s)
              + f" s, laps 2 on {np.mean(later) if later else float('nan'):.3f} x limit; "
              f"lap measured {measured}, track {track.length:.2f} m", flush=True)
    mean = f"{np.mean(ratios):.3f}" if ratios else "-"
    print(f"{clean}/{len(HELD_OUT)} tracks clean; laps 2 on: mean {mean} x each track's limit")


if __name__ == "__main__":
    main()
