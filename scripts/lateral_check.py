"""Why a driver's "largest lateral acceleration" can read above mu g: the per-frame estimate
against the core's per-sub-step cap, and the slow pivots of a driver that beats the limit.

    .venv/bin/python scripts/lateral_check.py RUN_DIR

The core caps |v omega| at mu g in every drivetrain sub-step (``_kernels._wheel_substep``).
``race_results.py`` estimates the lateral acceleration per frame, as (distance / dt) x (yaw
change / dt): the product of a frame's mean speed and mean turn rate, which exceeds every
sub-step's product when the robot speeds up while it turns. This prints that estimate for a
steady turn (the cap), the frame of RUN_DIR's drive where it is largest with the speeds around
it, and how often per lap the driver slows below ``SLOW`` m/s (the pivots).
"""

from __future__ import annotations

import sys

import numpy as np

from linefollow import options, policies
from linefollow.cli import app as cli
from linefollow.config import SimConfig
from linefollow.driving.drive import drive
from linefollow.engines.core.robot import GRAVITY
from linefollow.engines.core.simulator import Simulator
from linefollow.world.track import load_track

SLOW = 0.5     # m/s
STEADY = 0.05  # m/s: a frame whose speed changes less than this from each neighbour
TOLERANCE = 1e-3  # an estimate this far above mu g counts as above it (rounding at the cap)


def per_frame(rows: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(speed, turn rate, their product) of each frame from (x, y, yaw) rows."""
    v = np.hypot(*np.diff(rows[:, :2], axis=0).T) / dt
    turn = ((np.diff(rows[:, 2]) + np.pi) % (2 * np.pi) - np.pi) / dt
    return v, turn, np.abs(v * turn)


def steady_turn(sim_cfg: SimConfig) -> float:
    sim = Simulator(load_track("race_city"), 1, sim_cfg, max_steps=None)
    sim.reset()
    rows = []
    for _ in range(60):                       # 60 frames of one wheel at the cap, one at half
        sim.step_wheels(np.array([[60.0, 30.0]]))
        rows.append((sim.x[0], sim.y[0], sim.yaw[0]))
    return float(per_frame(np.array(rows), 1.0 / sim_cfg.camera.rate)[2][30:].max())


def main() -> None:
    run = sys.argv[1]
    model = run + ("/model.zip" if not run.endswith((".zip", ".pt")) else "")
    args = cli.build_parser().parse_args(["drive", "--model", model])
    sim_cfg = options.trained_sim_config(args, options.trained_config(args.model))
    dt = 1.0 / sim_cfg.camera.rate
    print(f"a steady turn (60, 30 rad/s), per-frame estimate: {steady_turn(sim_cfg):.3f} m/s^2 "
          f"(mu g = {sim_cfg.physics.lateral_friction * GRAVITY:.3f})")
    traj: list = []
    rep = drive(load_track("race_city"), policies.model_policy(model, sim_cfg), laps=3,
                sim_cfg=sim_cfg, trajectory=traj)
    t = np.array([r[0] for r in traj])
    v, turn, lat = per_frame(np.array([r[1:4] for r in traj]), dt)
    start = int(round(1.0 / dt))
    i = start + int(np.argmax(lat[start:]))
    print(f"laps {[round(x, 2) for x in rep.lap_times_s]}; largest per-frame estimate "
          f"{lat[i]:.3f} m/s^2 at t = {t[i + 1]:.2f} s: speeds {np.round(v[i - 2:i + 3], 2)} m/s, "
          f"turn rates {np.round(turn[i - 2:i + 3], 2)} rad/s over frames {i - 2}..{i + 2}")
    mu_g = sim_cfg.physics.lateral_friction * GRAVITY
    above = lat > mu_g * (1 + TOLERANCE)
    dv = np.abs(np.diff(v))
    steady = np.r_[False, (dv[1:] < STEADY) & (dv[:-1] < STEADY), False]
    print(f"frames estimated above mu g (by 0.1 %): {int(np.sum(above))}, of them at a steady speed "
          f"(changing by under {STEADY} m/s on either side): {int(np.sum(above & steady))}; "
          f"the largest estimate at a steady speed: {lat[steady].max():.4f} m/s^2")
    last = t[1:] >= sum(rep.lap_times_s[:-1])
    slow = (v < SLOW) & last
    pivots = int(np.sum(slow & ~np.r_[False, slow[:-1]]))
    print(f"last lap: {pivots} slowdowns below {SLOW} m/s (slowest {v[last].min():.3f} m/s), "
          f"{int(np.sum(above[last]))} of "
          f"{int(last.sum())} frames estimated above mu g")


if __name__ == "__main__":
    main()
