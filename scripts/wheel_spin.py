"""A driver's first seconds from the default start of race_city in both engines: what its wheel
encoders read, how fast the robot moves over the ground, and their ratio (ground speed over the
wheels' surface speed: 0.925 in the core, whose wheels slip 7.5 %; far below it where a wheel
spins). Made to see why the learned racing drivers lose the line in MuJoCo (docs/fidelity.md).

    python scripts/wheel_spin.py RUN/model.zip [--seconds 3] [--every 4]

The core drives with the friction circle (the physics the racing drivers for the circle learn
in), MuJoCo with its own contact.
"""

from __future__ import annotations

import argparse

import numpy as np

from linefollow import load_policy, load_track
from linefollow.common.cache import keep_torch_cache_here
from linefollow.config import SimConfig
from linefollow.driving.drive import drive
from linefollow.learners.cem import with_circle


def first_seconds(policy, engine: str, seconds: float) -> np.ndarray:
    """(t, ground speed, right encoder, left encoder) of every frame but the first."""
    cfg = with_circle(getattr(policy, "sim_cfg", None) or SimConfig(), engine == "core")
    traj: list = []
    drive(load_track("race_city"), policy, laps=1, sim_cfg=cfg, max_time_s=seconds,
          trajectory=traj, engine=engine)
    a = np.array(traj)
    speed = np.hypot(np.diff(a[:, 1]), np.diff(a[:, 2])) / np.diff(a[:, 0])
    return np.column_stack([a[1:, 0], speed, a[1:, 5], a[1:, 6]])


def main() -> None:
    keep_torch_cache_here()   # torch's compiler cache, not $TMPDIR/torchinductor_USER
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("model")
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--every", type=int, default=4, help="print every k-th frame")
    a = ap.parse_args()
    policy = load_policy(a.model)
    radius = SimConfig().robot.wheel_radius
    for engine in ("core", "mujoco"):
        print(f"{engine}: t [s], ground speed [m/s], encoders right, left [rad/s], "
              "ground / wheel surface speed")
        for t, v, r, l in first_seconds(policy, engine, a.seconds)[::a.every]:
            surface = radius * (r + l) / 2
            ratio = f"{v / surface:.3f}" if surface > 0 else "-"
            print(f"  {t:5.2f}  {v:5.2f}  {r:6.1f} {l:6.1f}  {ratio}")


if __name__ == "__main__":
    main()
