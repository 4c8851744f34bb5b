"""Driving a track with a fixed policy and measuring it: laps, lap times, cross-track error.

When the line is lost the robot is stopped and reset to the start pose, as the original did
after learning; the loss is counted and lap timing starts again from the start pose.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Protocol

import numpy as np

from linefollow.common.errors import LinefollowError
from linefollow.config import MAX_DRIVE_TIME_S, MujocoConfig, SimConfig
from linefollow.engines import simulator
from linefollow.engines.base import Engine
from linefollow.engines.frame import Frame
from linefollow.world.perception import LOST, middle_rows
from linefollow.world.track import Pose, Track


class Policy(Protocol):
    name: str

    def wheels(self, frame: Frame) -> np.ndarray:
        """(N, 2) wheel speeds (right, left) in rad/s for what the N robots see."""


class HandPolicy:
    """The original's hand-written ladder controller on the camera row."""

    name = "hand"

    def __init__(self, controller):
        self.controller = controller

    def wheels(self, frame: Frame) -> np.ndarray:
        return self.controller.wheels(middle_rows(frame.image))


@dataclass
class DriveReport:
    track: str
    policy: str
    laps_requested: int
    laps_completed: int = 0
    lap_times_s: list[float] = field(default_factory=list)
    rms_cross_track_mm: float = 0.0
    line_lost: int = 0
    steps: int = 0
    simulated_time_s: float = 0.0
    distance_m: float = 0.0
    mean_speed_m_per_s: float = 0.0
    steering_smoothness: float = 0.0   # mean |change of turn rate| per step [rad/s]
    limit_lap_s: float = 0.0           # the track's limit (``limit.lap_limit``) [s]
    camera_limit_lap_s: float = 0.0    # the camera-only limit (``limit.camera_lap_limit``) [s]
    engine: str = "core"               # the simulation engine driven in (engines.ENGINES)

    @property
    def lap_ratios(self) -> list[float]:
        """Every lap time as a multiple of the limit."""
        return [t / self.limit_lap_s for t in self.lap_times_s] if self.limit_lap_s else []

    @property
    def camera_lap_ratios(self) -> list[float]:
        """Every lap time as a multiple of the camera-only limit."""
        lim = self.camera_limit_lap_s
        return [t / lim for t in self.lap_times_s] if lim else []

    def to_dict(self) -> dict:
        d = asdict(self)
        d["lap_times_s"] = [round(t, 3) for t in self.lap_times_s]
        d["limit_lap_s"] = round(self.limit_lap_s, 3)
        d["lap_ratios_to_limit"] = [round(r, 4) for r in self.lap_ratios]
        d["camera_limit_lap_s"] = round(self.camera_limit_lap_s, 3)
        d["lap_ratios_to_camera_limit"] = [round(r, 4) for r in self.camera_lap_ratios]
        for k in ("rms_cross_track_mm", "simulated_time_s", "distance_m", "mean_speed_m_per_s",
                  "steering_smoothness"):
            d[k] = round(d[k], 4)
        if self.engine == "core":   # the default engine goes unnamed, as before engines were two
            del d["engine"]
        return d

    def summary(self) -> str:
        laps = ", ".join(f"{t:.2f} s = {r:.3f} x ({c:.3f} x camera)" for t, r, c in
                         zip(self.lap_times_s, self.lap_ratios, self.camera_lap_ratios))
        laps = (f"{laps or 'none'}; limit {self.limit_lap_s:.2f} s, camera-only "
                f"{self.camera_limit_lap_s:.2f} s")
        where = self.track if self.engine == "core" else f"{self.track} ({self.engine})"
        return (f"{self.policy} on {where}: {self.laps_completed}/{self.laps_requested} laps "
                f"(lap times {laps}), RMS cross-track {self.rms_cross_track_mm:.1f} mm, "
                f"line lost {self.line_lost}x, {self.distance_m:.1f} m in {self.simulated_time_s:.1f} s "
                f"({self.mean_speed_m_per_s:.3f} m/s)")


# The budget assumes at least this base wheel speed [rad/s]: a policy told to stand still
# (--speed 0) is stopped by the budget in seconds instead of driving for ever.
MIN_BUDGET_SPEED = 5.0


def default_budget_s(track: Track, laps: int, sim_cfg: SimConfig) -> float:
    """Simulated seconds allowed: each lap at half the base speed, at least 60 s."""
    a = sim_cfg.actions
    v = sim_cfg.robot.wheel_radius * max(a.speed, MIN_BUDGET_SPEED)
    return min(MAX_DRIVE_TIME_S, max(60.0, laps * track.length / (0.5 * v)))


class _Tally:
    """What one drive adds up frame by frame: squared cross-track error, turn-rate changes, and
    when the current lap started (reset by a lap and by a loss of the line)."""

    def __init__(self, rep: DriveReport, sim_cfg: SimConfig):
        self.rep = rep
        self.r, self.b = sim_cfg.robot.wheel_radius, sim_cfg.robot.wheel_separation
        self.sq_sum = 0.0
        self.turn_changes = 0.0
        self.prev_omega = None
        self.lap_start_t = 0.0
        self.laps_since_reset = 0

    def command(self, cmd: np.ndarray) -> None:
        """A wheel command: how much the turn rate changed since the last one."""
        self.turn(cmd[0, 0], cmd[0, 1])

    def turn(self, right: float, left: float) -> None:
        """``command`` of wheel speeds (right, left)."""
        omega = self.r * (right - left) / self.b
        if self.prev_omega is not None:
            self.turn_changes += abs(omega - self.prev_omega)
        self.prev_omega = omega

    def frame(self, sim: Engine, t: float) -> bool:
        """After a step at time ``t``: True when the drive has its laps."""
        return self.at(t, float(sim.cross_track[0]), sim.laps_of(0))

    def at(self, t: float, cross: float, now_laps: int) -> bool:
        """``frame`` with the robot's cross-track error and whole laps since its reset."""
        rep = self.rep
        rep.steps += 1
        self.sq_sum += cross ** 2
        if now_laps > self.laps_since_reset:
            self.laps_since_reset = now_laps
            rep.lap_times_s.append(t - self.lap_start_t)
            self.lap_start_t = t
            rep.laps_completed += 1
        return rep.laps_completed >= rep.laps_requested

    def lost(self, sim: Engine, t: float) -> None:
        """The line was lost at ``t``: the distance so far counts, lap timing starts again."""
        self.rep.line_lost += 1
        self.rep.distance_m += float(sim.odometer[0])
        self.laps_since_reset = 0
        self.lap_start_t = t
        self.prev_omega = None

    def finish(self, sim: Engine, t: float) -> DriveReport:
        rep = self.rep
        rep.distance_m += float(sim.odometer[0])
        rep.simulated_time_s = t
        rep.rms_cross_track_mm = 1000.0 * math.sqrt(self.sq_sum / max(rep.steps, 1))
        rep.mean_speed_m_per_s = rep.distance_m / t if t else 0.0
        rep.steering_smoothness = self.turn_changes / max(rep.steps - 1, 1)
        return rep


def drive(track: Track, policy: Policy, laps: int = 3, sim_cfg: SimConfig | None = None,
          max_time_s: float | None = None, start: Pose | None = None,
          trajectory: list | None = None, on_frame=None, engine: str = "core",
          mujoco: MujocoConfig | None = None) -> DriveReport:
    """Drive until ``laps`` laps are completed or the simulated time budget is used up, in the
    simulation engine ``engine`` (``engines.ENGINES``; ``mujoco``: the MuJoCo engine's config).

    ``trajectory``, when a list, receives (t, x, y, yaw, state, right, left) of every frame:
    the pose, the line state and the wheel speeds [rad/s] the encoders read (the command where
    nothing measures them; 0 at a start). ``on_frame(t, sim, frame)``, when given, is called
    after every frame (a live view); it returns False to stop the drive there.
    """
    if laps < 1:
        raise ValueError("laps must be at least 1")
    sim_cfg = sim_cfg or SimConfig()
    sim = simulator(track, 1, sim_cfg, max_steps=None, engine=engine, mujoco=mujoco)
    if max_time_s is not None and not (0 < max_time_s <= MAX_DRIVE_TIME_S):
        raise LinefollowError(f"--max-time {max_time_s}: give simulated seconds in "
                              f"(0, {MAX_DRIVE_TIME_S:g}]")
    budget = max_time_s if max_time_s is not None else default_budget_s(track, laps, sim_cfg)
    poses = [start] if start is not None else None
    policy_reset = getattr(policy, "reset", lambda: None)   # policies with a memory (rows)
    frame = sim.reset(poses=poses)
    policy_reset()
    from linefollow.driving.limit import camera_lap_limit, lap_limit

    tally = _Tally(DriveReport(track.name, policy.name, laps, limit_lap_s=lap_limit(track, sim_cfg),
                               camera_limit_lap_s=camera_lap_limit(track, sim_cfg),
                               engine=engine), sim_cfg)
    t = 0.0
    if trajectory is not None:
        trajectory.append((t, sim.x[0], sim.y[0], sim.yaw[0], int(frame.state[0]), 0.0, 0.0))
    if on_frame is not None and on_frame(t, sim, frame) is False:
        return tally.finish(sim, t)
    frames = int(math.ceil(budget / sim.dt))
    # a command that is the line state's, from a policy with no memory (no reset), no frames
    # asked for: one compiled call a frame where the engine has it
    by_state = getattr(policy, "by_state", None)
    if by_state and trajectory is None and on_frame is None and not hasattr(policy, "reset"):
        step = getattr(sim, "table_stepper", lambda _: None)(by_state[1])
        if step is not None:
            t = _drive_by_state(sim, step, by_state, tally, frames, int(frame.state[0]), poses)
            return tally.finish(sim, t)
    for _ in range(frames):
        cmd = np.asarray(policy.wheels(frame), dtype=np.float64).reshape(1, 2)
        tally.command(cmd)
        frame = sim.step_wheels(cmd)
        t += sim.dt
        done = tally.frame(sim, t)
        if trajectory is not None:
            w = cmd[0] if frame.wheel_speeds is None else frame.wheel_speeds[0]
            trajectory.append((t, sim.x[0], sim.y[0], sim.yaw[0], int(frame.state[0]),
                               float(w[0]), float(w[1])))
        if (on_frame is not None and on_frame(t, sim, frame) is False) or done:
            break
        if frame.lost[0]:
            tally.lost(sim, t)
            frame = sim.reset(poses=poses)
            policy_reset()
    return tally.finish(sim, t)


def _drive_by_state(sim, step, by_state, tally: _Tally, frames: int, state: int, poses) -> float:
    """``drive``'s loop for a policy whose command is its line state's (``QTablePolicy``:
    ``by_state`` = (each state's action, the actions' wheel speeds)), one compiled call a
    frame returning Python numbers (``Simulator.table_stepper``): the same numbers as the
    loop in ``drive``, without a frame's arrays (3 laps of race_city: 27 ms against 83 ms with
    the frames kept, 17 ms of both the lap limits). Returns the time at the end."""
    actions, table = by_state
    rows = np.asarray(table, dtype=np.float64).tolist()
    length, dt, t = sim.track.length, sim.dt, 0.0
    for _ in range(frames):
        a = actions[state]
        tally.turn(*rows[a])
        state, lost, progress, cross = step(a)
        t += dt
        if tally.at(t, cross, math.floor(progress / length)):
            break
        if lost:
            tally.lost(sim, t)
            state = int(sim.reset(poses=poses).state[0])
    return t


def along_line(track: Track, trajectory: list) -> tuple[np.ndarray, np.ndarray]:
    """Cross-track error [m] and whole laps since the last reset, at each trajectory row."""
    rows = np.asarray([r[:5] for r in trajectory], dtype=np.float64).reshape(-1, 5)
    s, cross, _ = track.line.project(rows[:, 1:3])
    ds = np.diff(s, prepend=s[:1])
    length = track.length
    ds = (ds + length / 2) % length - length / 2          # across the start line
    lost_before = np.r_[False, rows[:-1, 4] == LOST]
    ds[lost_before] = 0.0                                   # the reset jump is not driven
    progress = np.zeros(len(ds))
    run = 0.0
    for i, (d, reset) in enumerate(zip(ds, lost_before)):
        run = 0.0 if reset else run + d
        progress[i] = run
    return cross, np.floor(np.maximum(progress, 0.0) / length).astype(np.int64)
