"""A PID line follower on the line's centre in the camera row: the classic baseline.

The error is where the line's centre lies in the row, as a fraction of the half width:
``e = (centre - (W - 1) / 2) / (W / 2)``, positive when the line is right of the robot (column
0 is the robot's left). The controller commands a turn rate (counter-clockwise positive)::

    omega = -(kp e + ki integral(e) dt + kd de/dt),   clipped to +-max_turn

around a base wheel speed: ``right = base + omega b / (2 r)``, ``left = base - omega b / (2 r)``
(rad/s, the plugin's convention). With no line in the row it turns at ``max_turn`` towards the
side the line was last seen on, and the integral is cleared.

The gains are tuned by ``tune`` (called from Python; no command runs it): a grid over kp and kd
(ki = 0, see docs/fidelity.md) on race_city and five seeded random tracks that no evaluation
suite uses, driving one lap each under the default (calibrated) simulator; the gains that lose
the line least, then have the least RMS cross-track error, win.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from linefollow.config import SimConfig
from linefollow.world import perception


@dataclass(frozen=True)
class PIDGains:
    kp: float = 2.0          # rad/s per unit error (line at the edge of the row: e = 1)
    ki: float = 0.0          # rad/s per unit error-second
    kd: float = 0.0          # rad/s per unit error per second
    max_turn: float = 1.5    # rad/s, also the search turn when the line is lost


# Tracks the gains were tuned on; evaluation suites (compare --suite) use other seeds.
TUNING_TRACKS = ("race_city", "random:101", "random:102", "random:103", "random:104", "random:105")


class PIDPolicy:
    """PID on the line's centre; ``driving.Policy`` for N robots."""

    name = "pid"

    def __init__(self, gains: PIDGains = PIDGains(), sim_cfg: SimConfig | None = None,
                 speed: float | None = None):
        cfg = sim_cfg or SimConfig()
        self.gains = gains
        self.base = cfg.actions.speed if speed is None else speed
        self.dt = 1.0 / cfg.camera.rate
        self.half_track = cfg.robot.wheel_separation / (2.0 * cfg.robot.wheel_radius)
        self._prev = None
        self._integral = None
        self._last_side = None

    def reset(self) -> None:
        self._prev = self._integral = self._last_side = None

    def errors(self, rows: np.ndarray):
        """Line-centre errors (N,) in [-1, 1] of grey rows (N, W), and which rows show a line."""
        mask = perception.segment(rows)
        width = mask.shape[-1]
        left, right = perception.edges(mask)
        seen = mask.any(axis=-1)
        centre = (left + (width - 1 - right)) / 2.0
        return np.where(seen, (centre - (width - 1) / 2.0) / (width / 2.0), 0.0), seen

    def wheels(self, frame) -> np.ndarray:
        e, seen = self.errors(perception.middle_rows(frame.image))
        g = self.gains
        n = len(e)
        if self._prev is None or len(self._prev) != n:
            self._prev = e.copy()
            self._integral = np.zeros(n)
            self._last_side = np.ones(n)
        self._integral = np.where(seen, self._integral + e * self.dt, 0.0)
        de = np.where(seen, (e - self._prev) / self.dt, 0.0)
        omega = -(g.kp * e + g.ki * self._integral + g.kd * de)
        omega = np.clip(omega, -g.max_turn, g.max_turn)
        self._last_side = np.where(seen & (e != 0), np.sign(e), self._last_side)
        omega = np.where(seen, omega, -self._last_side * g.max_turn)
        self._prev = np.where(seen, e, self._prev)
        d = omega * self.half_track
        return np.stack([self.base + d, self.base - d], axis=1)


def tune(kps=(0.8, 1.2, 1.6, 2.0, 2.5, 3.0), kds=(0.0, 0.04, 0.08, 0.12, 0.16),
         sim_cfg: SimConfig | None = None, tracks=TUNING_TRACKS, on_result=None):
    """Grid search of (kp, kd); returns the best gains and every result row.

    Score: (line losses, RMS cross-track error over the tracks), smaller is better; one lap per
    track from its default start.
    """
    from linefollow.driving.drive import drive
    from linefollow.world.track import load_track

    sim_cfg = sim_cfg or SimConfig()
    loaded = [load_track(t) for t in tracks]
    rows = []
    for kp in kps:
        for kd in kds:
            gains = PIDGains(kp=kp, kd=kd)
            lost, sq, steps, laps = 0, 0.0, 0, 0
            for tr in loaded:
                rep = drive(tr, PIDPolicy(gains, sim_cfg), laps=1, sim_cfg=sim_cfg)
                lost += rep.line_lost
                laps += rep.laps_completed
                sq += rep.rms_cross_track_mm ** 2 * rep.steps
                steps += rep.steps
            row = {"kp": kp, "kd": kd, "laps": laps, "line_lost": lost,
                   "rms_cross_track_mm": (sq / max(steps, 1)) ** 0.5}
            rows.append(row)
            if on_result is not None:
                on_result(row)
    best = min(rows, key=lambda r: (r["line_lost"], -r["laps"], r["rms_cross_track_mm"]))
    return PIDGains(kp=best["kp"], kd=best["kd"]), rows
