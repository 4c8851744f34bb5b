"""What MuJoCo's contact does that the core's model assumes (docs/fidelity.md, "The MuJoCo engine"):
the rest pose, braking (deceleration, nose-down tilt), cornering at constant wheel speeds (speed,
turn rate, lateral acceleration and sideways slip against the kinematic ones), for the calibrated
MujocoConfig and the original's contact values.

    python scripts/mujoco_probe.py
"""

from __future__ import annotations

import json
import math
import sys

import numpy as np

from linefollow.config import MujocoConfig, RobotConfig
from linefollow.engines.mujoco import world
from linefollow.engines.mujoco.simulator import MujocoSimulator
from linefollow.world.track import Pose, race_city

FAR = Pose(0.0, 0.0, 0.0)    # the middle of race_city's floor: nothing to leave
BRAKE_FROM = 30.0            # rad/s (1.2 m/s at the ground)
BRAKE_STEPS = 1500           # 1.5 s of 1 ms physics steps
WINDOW = 10                  # physics steps a deceleration is averaged over
CORNERS = ((34.0, 27.8), (25.0, 20.6), (40.0, 20.0))   # (right, left) rad/s
CORNER_FRAMES = 40


def _sim(cfg: MujocoConfig) -> MujocoSimulator:
    return MujocoSimulator(race_city(), 1, max_steps=None, mujoco=cfg)


def rest(cfg: MujocoConfig) -> dict:
    s = _sim(cfg)
    s.reset(poses=[FAR])
    cam = s.camera_at_rest()
    return {"pitch_deg": round(math.degrees(s.body_state(0)["pitch"]), 3),
            "camera_height_m": round(cam.height_above_ground, 4),
            "camera_ahead_of_axle_m": round(cam.forward_of_axle, 4),
            "camera_pitch_deg": round(math.degrees(cam.pitch), 3)}


def brake(cfg: MujocoConfig) -> dict:
    """Rolling at BRAKE_FROM rad/s, the servo's target drops to 0: the axle's deceleration
    (peak over WINDOW ms, and mean to standstill) and the largest nose-down tilt."""
    import mujoco

    s = _sim(cfg)
    s.reset(poses=[FAR], speeds=np.array([BRAKE_FROM]))
    d, m = s.datas[0], s.model
    d.ctrl[:] = 0.0
    xs, pitch = [s._axle(d)[0]], []
    for _ in range(BRAKE_STEPS):
        mujoco.mj_step(m, d)
        xs.append(s._axle(d)[0])
        pitch.append(s.body_state(0)["pitch"])
    s._check(d)
    h = m.opt.timestep
    v = np.diff(xs)[1:] / h      # mj_step leaves the step's start in xpos: drop the first
    vw = v[: len(v) // WINDOW * WINDOW].reshape(-1, WINDOW).mean(axis=1)
    stop = int(np.argmax(v < 0.01)) if (v < 0.01).any() else None
    return {"from_m_per_s": round(float(v[0]), 3),
            "peak_decel_m_s2": round(float(-np.diff(vw).min() / (WINDOW * h)), 2),
            "mean_decel_m_s2": round(float(v[0] / (stop * h)), 2) if stop else None,
            "stop_s": round(stop * h, 3) if stop else None,
            "peak_pitch_deg": round(math.degrees(max(pitch)), 2)}


def corner(cfg: MujocoConfig, right: float, left: float) -> dict:
    """Constant wheel speeds for CORNER_FRAMES frames: speed and turn rate against the
    kinematic ones, the lateral acceleration in g and the sideways slip speed."""
    s, rc = _sim(cfg), RobotConfig()
    s.reset(poses=[FAR])
    yaws = []
    for _ in range(CORNER_FRAMES):
        s.step_wheels(np.array([[right, left]]))
        yaws.append(float(s.yaw[0]))
    b = s.body_state(0)
    om = float(np.mean(np.diff(np.unwrap(yaws[-10:]))) / s.dt)
    v_kin = rc.wheel_radius * (right + left) / 2
    om_kin = rc.wheel_radius * (right - left) / rc.wheel_separation
    return {"wheels": [right, left], "v": round(b["v"], 4), "v_kin": round(v_kin, 4),
            "omega": round(om, 4), "omega_kin": round(om_kin, 4),
            "a_lat_g": round(b["v"] * om / world.GRAVITY, 4),
            "a_lat_kin_g": round(v_kin * om_kin / world.GRAVITY, 4),
            "v_lat": round(b["v_lat"], 4)}


def main() -> int:
    for name, cfg in (("calibrated", MujocoConfig()), ("original", MujocoConfig.original())):
        out = {"mujoco": name, "rest": rest(cfg), "brake": brake(cfg),
               "corners": [corner(cfg, r, left) for r, left in CORNERS]}
        print(json.dumps(out), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
