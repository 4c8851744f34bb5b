"""Where a driver loses the line in the MuJoCo engine: for each line loss of a 3-lap drive of
race_city, the distance along the line (and of the line's lap), the position, the speed over
the last half second and the line's sharpest curvature in the 1.5 m before the loss
(docs/fidelity.md, the transfer table).

    python scripts/mujoco_losses.py hand 34,30.6,29.2,27.8,27
    python scripts/mujoco_losses.py model runs/race/seed0/model.pt
    python scripts/mujoco_losses.py q-table runs/q0/q_table.npy
"""

from __future__ import annotations

import json
import math
import sys

import numpy as np

from linefollow.config import SimConfig
from linefollow.driving.drive import HandPolicy, drive
from linefollow.driving.hand import HandController, HandSpeeds
from linefollow.world.perception import LOST
from linefollow.world.track import race_city

BEFORE_M = 1.5      # how far back along the line the corner is looked for [m]
SPEED_FRAMES = 7    # frames the speed is averaged over (half a second at 14 frames/s)


def _policy(kind: str, what: str, cfg: SimConfig):
    if kind == "hand":
        return HandPolicy(HandController(HandSpeeds.parse(what)))
    from linefollow.options import trained_config
    from linefollow.policies import model_policy, table_policy

    if kind == "q-table":
        return table_policy(what, trained_config(what), cfg)
    return model_policy(what, cfg)


def _curvature(track, s: float) -> float:
    """The line's sharpest curvature [1/m] over the BEFORE_M metres up to ``s``."""
    ks = []
    for d in np.linspace(0.0, BEFORE_M, 16):
        (_, yaw0), (_, yaw1) = (track.line.point_at((s - d - 0.05) % track.length),
                                track.line.point_at((s - d + 0.05) % track.length))
        ks.append(abs(math.remainder(yaw1 - yaw0, 2 * math.pi)) / 0.1)
    return max(ks)


def main(argv: list[str]) -> int:
    kind, what = argv[0], argv[1]
    track, cfg = race_city(), SimConfig()
    traj: list = []
    rep = drive(track, _policy(kind, what, cfg), laps=3, sim_cfg=cfg, trajectory=traj,
                engine="mujoco")
    print(rep.summary())
    for k in range(1, len(traj)):
        if traj[k][4] != LOST or traj[k - 1][4] == LOST:
            continue
        t, x, y = traj[k][:3]
        j = max(0, k - SPEED_FRAMES)
        speed = math.hypot(x - traj[j][1], y - traj[j][2]) / (t - traj[j][0])
        s, _, _ = track.line.project(np.array([[x, y]]))
        print(json.dumps({"t_s": round(t, 2), "along_m": round(float(s[0]), 2),
                          "x": round(x, 2), "y": round(y, 2), "speed_m_s": round(speed, 3),
                          "sharpest_curvature_before": round(_curvature(track, float(s[0])), 2)}))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
