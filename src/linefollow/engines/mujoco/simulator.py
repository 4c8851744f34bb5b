"""``MujocoSimulator``: N three_pi robots in MuJoCo behind the core ``Simulator``'s interface.

One compiled model (``world.py``), one ``MjData`` per robot (so robots never see or touch each
other), one renderer that draws each robot's camera in turn. A ``step`` is one camera frame:
the command is held for ``1 / camera.rate`` s of simulated time at 1 ms physics steps, the
motor plugin re-applying the latest command only when more than ``1 / plugin_rate`` s has
passed since it last did (the original plugin's rule, seed-system.md 1a), then each camera
renders and perception reads the line state exactly as the core's frames are read.
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from linefollow.config import STEP_LIMIT, MujocoConfig, SimConfig
from linefollow.engines.base import Engine
from linefollow.engines.frame import Frame
from linefollow.engines.mujoco import world
from linefollow.engines.mujoco.gl import MujocoWarning, OffscreenRenderer, mujoco_module
from linefollow.world import perception
from linefollow.world.actions import wheel_table
from linefollow.world.camera import Camera
from linefollow.world.track import Pose, Track

# Simulated time the robot is let settle onto its caster before its rest pose is read [s].
SETTLE_S = 0.5


@dataclass(frozen=True)
class Rest:
    """The settled robot at yaw 0 with its axle midpoint at the origin."""

    offset: tuple[float, float]   # chassis origin minus axle midpoint (x, y) [m]
    z: float                      # chassis origin height [m]
    quat: np.ndarray              # chassis orientation (w, x, y, z): the rest tilt
    camera: tuple[float, float, float]   # optical centre ahead of the axle and above the floor
    #                                      [m], its downward pitch [rad]


class MujocoSimulator(Engine):
    """MuJoCo three_pi robots with one-row cameras on a track (``Simulator``'s interface)."""

    backend = "mujoco"
    analytic = False
    fused_ok = False

    def __init__(self, track: Track, num_robots: int = 1, cfg: SimConfig | None = None,
                 max_steps: int | None = STEP_LIMIT, backend: str | None = None,
                 mujoco: MujocoConfig | None = None, threads: int = 1):
        if num_robots < 1:
            raise ValueError("num_robots must be at least 1")
        if not track.start_poses:
            raise ValueError(f"track {track.name} has no start pose")
        self._mj = mujoco_module()
        self.track, self.n, self.max_steps = track, num_robots, max_steps
        self.cfg = cfg or SimConfig()
        self.tune = mujoco or MujocoConfig()
        self.physics = self.cfg.physics
        self.camera = Camera(self.cfg.camera)       # shape and footprint for the callers
        self.wheels = wheel_table(self.cfg.actions)
        self.rewards = self.cfg.reward.table()
        self.dt = 1.0 / self.cfg.camera.rate
        self.portable = self.physics.trig == "portable"
        self.model = world.cached_model(track, self.cfg, self.tune)
        self.datas = [self._mj.MjData(self.model) for _ in range(num_robots)]
        self._ids()
        self._plugin_setup()
        self._arrays(num_robots)
        self.rest = self._settle()
        self.noise_rng = np.random.default_rng(self.physics.noise_seed)
        self._renderer = self._make_renderer(self.tune.texture_filter)
        self._threads = threads
        self._pool = ThreadPoolExecutor(threads) if threads > 1 and num_robots > 1 else None
        self._view: tuple[np.ndarray, np.ndarray] | None = None

    # -- construction ------------------------------------------------------------------------

    def _ids(self) -> None:
        mujoco = self._mj
        m, obj = self.model, mujoco.mjtObj
        self._cam = mujoco.mj_name2id(m, obj.mjOBJ_CAMERA, "eye")
        self._chassis = mujoco.mj_name2id(m, obj.mjOBJ_BODY, "chassis")
        self._wheel_bodies = [mujoco.mj_name2id(m, obj.mjOBJ_BODY, f"wheel_{s}")
                              for s in ("right", "left")]
        joints = [mujoco.mj_name2id(m, obj.mjOBJ_JOINT, s) for s in ("right", "left")]
        self._wheel_dofs = np.array([m.jnt_dofadr[j] for j in joints])
        self._wheel_qpos = np.array([m.jnt_qposadr[j] for j in joints])

    def _plugin_setup(self) -> None:
        """Physics steps per plugin period ("more than 1/rate s passed": the first step count
        past the period) and per latency."""
        h, phys = self.model.opt.timestep, self.physics
        self._h = h
        self._period = (int(math.floor(1.0 / (phys.plugin_rate * h) + 1e-9)) + 1
                        if phys.plugin_rate > 0 else 1)
        self._delay = int(round(phys.latency / h))

    def _arrays(self, n: int) -> None:
        self.x, self.y, self.yaw = np.zeros(n), np.zeros(n), np.zeros(n)
        self.steps = np.zeros(n, dtype=np.int64)
        self.progress, self.cross_track = np.zeros(n), np.zeros(n)
        self.odometer = np.zeros(n)
        self._s, self._seg = np.zeros(n), np.zeros(n, dtype=np.int64)
        self._ms = np.zeros(n, dtype=np.int64)          # physics steps since the reset
        self._since = np.zeros(n, dtype=np.int64)       # physics steps since the last tick
        self._recv = np.zeros((n, 2))                   # the plugin's latest command
        self._queue: list[list[tuple[int, np.ndarray]]] = [[] for _ in range(n)]
        self._start_proj: dict[tuple[float, float], tuple[float, float, int]] = {}

    def _settle(self) -> Rest:
        """Drop one robot at yaw 0 onto the floor, let it come to rest on wheels and caster,
        and read its pose relative to the axle midpoint (so a reset needs no settling)."""
        mujoco = self._mj
        d = mujoco.MjData(self.model)
        mujoco.mj_step(self.model, d, nstep=int(round(SETTLE_S / self._h)))
        self._check(d)
        mid = self._axle(d)
        q = d.xquat[self._chassis].copy()
        eye, look = d.cam_xpos[self._cam], d.cam_xmat[self._cam].reshape(3, 3)
        # A MuJoCo camera looks along its frame's -z: its pitch below the horizon is asin(z_z).
        camera = (float(eye[0] - mid[0]), float(eye[2]), math.asin(float(look[2, 2])))
        return Rest((float(d.qpos[0] - mid[0]), float(d.qpos[1] - mid[1])), float(d.qpos[2]), q,
                    camera)

    def camera_at_rest(self):
        """The camera config with the settled robot's camera pose (ahead of the axle, height,
        pitch: what the core's CameraConfig holds as its effective pose)."""
        import dataclasses

        ahead, height, pitch = self.rest.camera
        return dataclasses.replace(self.cfg.camera, forward_of_axle=ahead,
                                   height_above_ground=height, pitch=pitch)

    def _make_renderer(self, texture_filter: str) -> OffscreenRenderer:
        h, w = self.camera.shape
        return OffscreenRenderer(self.model, h, w, texture_filter)

    # -- poses -------------------------------------------------------------------------------

    def reset(self, which: np.ndarray | None = None, poses: list[Pose] | None = None,
              speeds: np.ndarray | None = None) -> Frame:
        """Put robots ``which`` (mask or indices; all when None) at ``poses`` (default: the
        track's first start pose) at rest on their caster, or rolling straight ahead with both
        wheels at ``speeds`` rad/s; returns the frame (only the reset robots rendered)."""
        idx = _indices(which, self.n)
        chosen = self._poses(poses, len(idx))
        for k, i in enumerate(idx):
            w = 0.0 if speeds is None else float(np.asarray(speeds).ravel()[k])
            self._place(int(i), chosen[k], w)
        pts = np.stack([self.x[idx], self.y[idx]], axis=1)
        self._s[idx], self.cross_track[idx], self._seg[idx] = self._locate(pts)
        return self._observe(idx, step_taken=False)

    def _poses(self, poses: list[Pose] | None, count: int) -> list[Pose]:
        if poses is None:
            return [self.track.start_poses[0]] * count
        if len(poses) != count:
            raise ValueError(f"{count} robots to reset but {len(poses)} poses")
        return list(poses)

    def _place(self, i: int, pose: Pose, w: float) -> None:
        """Robot i at the rest pose, axle midpoint at (x, y), heading yaw, wheels at w rad/s."""
        d, rest, mujoco = self.datas[i], self.rest, self._mj
        mujoco.mj_resetData(self.model, d)
        c, s = math.cos(pose.yaw), math.sin(pose.yaw)
        ox, oy = rest.offset
        d.qpos[0:3] = (pose.x + c * ox - s * oy, pose.y + s * ox + c * oy, rest.z)
        yaw_q = np.array([math.cos(pose.yaw / 2), 0.0, 0.0, math.sin(pose.yaw / 2)])
        mujoco.mju_mulQuat(d.qpos[3:7], yaw_q, rest.quat)
        if w:
            v = w * self.cfg.robot.wheel_radius
            d.qvel[0:2] = (v * c, v * s)
            d.qvel[self._wheel_dofs] = w
        d.ctrl[:] = w
        mujoco.mj_forward(self.model, d)
        self.x[i], self.y[i] = self._axle(d)
        self.yaw[i] = pose.yaw
        self.steps[i] = self._ms[i] = 0
        self.progress[i] = self.odometer[i] = 0.0
        self._since[i] = self._period           # the first physics step applies a command
        self._recv[i] = w
        self._queue[i] = []

    def _locate(self, pts: np.ndarray):
        """Global projection of reset positions; each distinct start projected once."""
        if len(pts) and (pts == pts[0]).all():
            key = (float(pts[0, 0]), float(pts[0, 1]))
            if key not in self._start_proj:
                s, d, seg = self.track.line.project(pts[:1])
                self._start_proj[key] = (float(s[0]), float(d[0]), int(seg[0]))
            return self._start_proj[key]
        return self.track.line.project(pts)

    def step_wheels(self, wheels: np.ndarray) -> Frame:
        """Apply wheel speeds (N, 2) rad/s, columns (right = linear.x, left = linear.y)."""
        wheels = self.wheel_command(wheels)
        cmd = self._commands(wheels)
        if self._pool is None:
            for i in range(self.n):
                self._drive(i, cmd[i])
        else:
            list(self._pool.map(lambda i: self._drive(i, cmd[i]), range(self.n)))
        for d in self.datas:
            self._check(d)
        self.steps += 1
        self._project()
        return self._observe(None, step_taken=True)

    def _commands(self, wheels: np.ndarray) -> np.ndarray:
        """What the plugin receives: the command times the motor gain and imbalance, clamped
        to the saturated motor's speed (as the core's drivetrain does)."""
        p = self.physics
        gain = np.array([p.motor_gain * (1 + p.motor_imbalance),
                         p.motor_gain * (1 - p.motor_imbalance)])
        return np.clip(wheels * gain, -p.max_wheel_speed, p.max_wheel_speed)

    def _drive(self, i: int, cmd: np.ndarray) -> None:
        """One frame of robot i: physics steps in runs between plugin ticks (the servo
        target only changes at a tick)."""
        d, m, step = self.datas[i], self.model, self._mj.mj_step
        start = int(self._ms[i])
        m_frame = int(self.steps[i])
        end = int(round((m_frame + 1) * self.dt / self._h))
        end = max(end, start + 1)
        self._queue[i].append((start + self._delay, cmd.copy()))
        t = start
        while t < end:
            self._deliver(i, t)
            if self._since[i] >= self._period:
                d.ctrl[:] = self._recv[i]
                self._since[i] = 0
            run = min(end - t, self._period - int(self._since[i]), self._next_arrival(i, t) - t)
            run = max(run, 1)
            step(m, d, nstep=run)
            t += run
            self._since[i] += run
        self._ms[i] = end
        x0, y0 = self.x[i], self.y[i]
        self.x[i], self.y[i] = self._axle(d)
        self.odometer[i] += math.hypot(self.x[i] - x0, self.y[i] - y0)
        xm = d.xmat[self._chassis]
        self.yaw[i] = math.atan2(xm[3], xm[0])

    def _deliver(self, i: int, t: int) -> None:
        """Commands whose latency has passed reach the plugin (the latest one counts)."""
        q = self._queue[i]
        while q and q[0][0] <= t:
            self._recv[i] = q.pop(0)[1]

    def _next_arrival(self, i: int, t: int) -> int:
        q = self._queue[i]
        return q[0][0] if q and q[0][0] > t else t + 1_000_000_000

    def _axle(self, d) -> tuple[float, float]:
        """The wheel axle's midpoint on the floor plane: the robot's position (as the core's)."""
        a, b = (d.xpos[k] for k in self._wheel_bodies)
        return float((a[0] + b[0]) / 2), float((a[1] + b[1]) / 2)

    def _check(self, d) -> None:
        """MuJoCo only warns (and resets the data) when a simulation goes unstable: raise."""
        bad = [(self._mj.mjtWarning(k).name, d.warning[k].number) for k in range(len(d.warning))
               if d.warning[k].number]
        if bad:
            raise MujocoWarning(f"MuJoCo warnings at t = {d.time:.3f} s: {bad}")

    def _project(self) -> None:
        """Progress and cross-track along the line, as the core's ``Simulator._project``."""
        line = self.track.line
        s, d, seg = line.project(np.stack([self.x, self.y], axis=1), hint=self._seg)
        ds = s - self._s
        ds -= line.length * np.round(ds / line.length)
        self.progress += ds
        self._s[:], self.cross_track[:], self._seg[:] = s, d, seg

    # -- camera and perception ---------------------------------------------------------------

    def _observe(self, idx: np.ndarray | None, step_taken: bool) -> Frame:
        """Render robots ``idx`` (all when None; the others' last view is kept) and perceive."""
        h, w = self.camera.shape
        if idx is None or self._view is None:
            image = np.empty((self.n, h, w), np.uint8)
            todo = np.arange(self.n)
        else:
            image = self._view[0].copy()
            todo = idx
        for i in todo:
            image[i] = self.render_one(int(i))
        noisy = self.physics.sensor_noise > 0
        if noisy:
            noise = self.noise_rng.standard_normal(image.shape) * self.physics.sensor_noise
            image = np.clip(np.rint(image + noise), 0, 255).astype(np.uint8)
        state = perception.states_from_mask(perception.segment(perception.middle_rows(image)))
        if not noisy:
            self._view = (image, state)
        return self._frame(image, state, step_taken, self.encoders())

    def render_one(self, i: int) -> np.ndarray:
        """Robot i's camera image (H, W) grey: the largest of R, G, B, so that a grey pixel is
        line (<= 50) exactly when every channel of the RGB frame is, as perception reads a
        colour frame."""
        return self._renderer.render(self.datas[i], self._cam).max(axis=2)

    def encoders(self) -> np.ndarray:
        """(N, 2) wheel joint speeds (right, left) [rad/s]."""
        return np.array([d.qvel[self._wheel_dofs] for d in self.datas])

    # -- measurements ------------------------------------------------------------------------

    def physics_time(self) -> np.ndarray:
        """Each robot's MuJoCo clock since its reset [s] (frames end on whole 1 ms steps)."""
        return self._ms * self._h

    def body_state(self, i: int) -> dict[str, float]:
        """Robot i's pitch and roll [rad], its forward and lateral speed [m/s] and its turn
        rate about the world's vertical [rad/s], from MuJoCo's state."""
        d = self.datas[i]
        xm = d.xmat[self._chassis].reshape(3, 3)
        v = d.qvel[0:3]                    # the free joint's linear velocity, world frame
        fwd = np.array([xm[0, 0], xm[1, 0]])
        fwd /= np.hypot(*fwd)
        yaw_rate = float(xm[2] @ d.qvel[3:6])   # its angular velocity is in the body frame
        return {"pitch": math.asin(-xm[2, 0]), "roll": math.atan2(xm[2, 1], xm[2, 2]),
                "v": float(fwd @ v[:2]), "v_lat": float(-fwd[1] * v[0] + fwd[0] * v[1]),
                "yaw_rate": yaw_rate}

    # -- what the core's fast paths offer (none here) ---------------------------------------

    def single_stepper(self, table: np.ndarray):
        return None

    def step_autoreset(self, *args, **kwargs) -> Frame:
        raise ValueError("step_autoreset is the core's compiled path; the MuJoCo engine steps "
                         "with step and reset")

    def __getstate__(self):
        # The mujoco module, the GL renderer (its thread holds the context) and the thread
        # pool do not pickle: made again on unpickling. Model and data pickle whole (MuJoCo's).
        state = dict(self.__dict__)
        state.update(_mj=None, _renderer=None, _pool=None)
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._mj = mujoco_module()
        self._renderer = self._make_renderer(self.tune.texture_filter)
        threads = self._threads
        self._pool = ThreadPoolExecutor(threads) if threads > 1 and self.n > 1 else None

    def close(self) -> None:
        self._renderer.close()
        if self._pool is not None:
            self._pool.shutdown()


def _indices(which: np.ndarray | None, n: int) -> np.ndarray:
    if which is None:
        return np.arange(n)
    which = np.asarray(which)
    return np.flatnonzero(which) if which.dtype == bool else which.astype(np.int64).ravel()
