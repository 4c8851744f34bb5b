"""The embedded simulator: N robots on one track, one batched core.

Every quantity is an array over the N robots; a single robot is N = 1. One call of ``step`` is one
camera frame: the wheel command goes through the drivetrain for ``1 / camera.rate`` seconds
(latency, the motor plugin's rate, wheel dynamics, slip: ``robot.Drivetrain``, configured by
``SimConfig.physics``; with ``PhysicsConfig.ideal()`` the command is simply held), then each
robot's camera renders its row (plus sensor noise, when set) and perception reads the line
state. Robots do not see each other.

The Gymnasium environments, the trainers, the evaluation and the ROS stand-in for Gazebo are all
thin layers over this class.
"""

from __future__ import annotations

import collections
import threading
import time

import numpy as np

from linefollow.config import STEP_LIMIT, SimConfig
from linefollow.engines.base import Engine
from linefollow.engines.core import _kernels, analytic, robot
from linefollow.engines.frame import Frame
from linefollow.world import perception
from linefollow.world.actions import wheel_table
from linefollow.world.camera import Camera
from linefollow.world.track import BEYOND_ROAD, Pose, Track

_NO_LIMIT = np.iinfo(np.int64).max
# numba's default threading layer must not be entered by two threads at once: a step that finds
# it busy (another thread's simulator is stepping in parallel) runs serially instead.
_PARALLEL = threading.Lock()
# The choice between one loop and threads (Simulator._use_threads): the faster, the other path
# timed again for two steps every PROBE_EVERY steps (2 of 128 idle: about 1 % of the time).
PROBE_EVERY = 128
PACE_WINDOW = 5   # a path's estimate: the median of its last steps' times


class Simulator(Engine):
    """Kinematic three_pi robots with one-row cameras on a track."""

    def __init__(self, track: Track, num_robots: int = 1, cfg: SimConfig | None = None,
                 max_steps: int | None = STEP_LIMIT, backend: str | None = None):
        if num_robots < 1:
            raise ValueError("num_robots must be at least 1")
        if not track.start_poses:
            raise ValueError(f"track {track.name} has no start pose")
        self.track = track
        self.cfg = cfg or SimConfig()
        self.n = num_robots
        self.camera = Camera(self.cfg.camera)
        # The analytic renderer's geometry of the floor (None: the camera reads the texture).
        self._geom = (analytic.geometry_of(track) if self.cfg.camera.renderer == "analytic"
                      else None)
        # How far from a robot's own segment its rows' may lie (analytic.reach).
        self._reach = analytic.reach(self.camera, self._geom) if self._geom is not None else 0
        self.wheels = wheel_table(self.cfg.actions)
        self.rewards = self.cfg.reward.table()     # the line reward of each state
        self.dt = 1.0 / self.cfg.camera.rate
        self.max_steps = max_steps
        if backend is None:
            backend = "numba" if _kernels.AVAILABLE else "numpy"
        if backend not in ("numba", "numpy"):
            raise ValueError(f"backend must be 'numba' or 'numpy', not {backend!r}")
        if backend == "numba" and not _kernels.AVAILABLE:
            from linefollow.common.extras import install_hint

            raise ImportError("the numba backend needs numba: " + install_hint("fast"))
        self.backend = backend
        n = num_robots
        self.x = np.zeros(n)
        self.y = np.zeros(n)
        self.yaw = np.zeros(n)
        self.steps = np.zeros(n, dtype=np.int64)     # steps since the robot's last reset
        self.progress = np.zeros(n)                  # metres along the line since the reset
        self.cross_track = np.zeros(n)               # signed distance to the line, left positive
        self.odometer = np.zeros(n)                  # metres driven since the reset
        self._s = np.zeros(n)                        # arc length of the nearest point on the line
        self._seg = np.zeros(n, dtype=np.int64)      # its segment: the hint for the next search
        self._row_seg = np.zeros(n, dtype=np.int64)  # the analytic renderer's hint, and _seg
        self._row_from = np.zeros(n, dtype=np.int64)  # when it was found (analytic.render)
        self._still = np.zeros((n, 2))
        self._view: tuple[np.ndarray, np.ndarray] | None = None  # last (image, state) of all robots
        self._start_proj: dict[tuple[float, float], tuple[float, float, int]] = {}
        self._pace: list[float | None] = [None, None]   # seconds per step: one loop, threads
        self._paces = (collections.deque(maxlen=PACE_WINDOW), collections.deque(maxlen=PACE_WINDOW))
        self._probes = 0
        self._last_path: int | None = None   # the path of the last clocked step (_clock)
        self.physics = self.cfg.physics
        self.drivetrain = robot.Drivetrain(self.cfg.robot, self.physics, self.dt, n)
        # Sensor noise is drawn here, in numpy, for both backends (same draws, same images).
        self.noise_rng = np.random.default_rng(self.physics.noise_seed)
        self._threads_ok = True   # may split a step over threads (sb3.make_vec turns it off)
        self._kargs = self._kernel_args()   # (robots, drive, eye, floor, line): _kernels' tuples
        self._starts = None   # _kernels.Start: where step_autoreset restarts each robot
        self._starts_default = False   # whether every entry of _starts is the default start

    # -- poses -------------------------------------------------------------------------------

    def reset(self, which: np.ndarray | None = None, poses: list[Pose] | None = None,
              speeds: np.ndarray | None = None) -> Frame:
        """Put robots ``which`` (bool mask or indices; all when None) at ``poses``, standing
        still, or with ``speeds`` (rad/s, one per reset robot) rolling straight ahead at that
        wheel speed (``robot.Drivetrain.reset``; the dynamic drivetrain only).

        Without poses every robot starts at the track's default start (its first start pose).
        Returns the frame the reset robots now see. Only they are rendered: the other robots'
        entries are copied from the last frame (so a frame's arrays must not be modified in
        place). Start positions are projected onto the line once and cached.
        """
        if which is None:
            idx = np.arange(self.n)
        else:
            which = np.asarray(which)
            idx = np.flatnonzero(which) if which.dtype == bool else which.astype(np.int64).ravel()
        xs, ys, yaws = self._start_arrays(poses, len(idx))
        self.x[idx] = xs
        self.y[idx] = ys
        self.yaw[idx] = yaws
        self.steps[idx] = 0
        self.progress[idx] = 0.0
        self.odometer[idx] = 0.0
        self.drivetrain.reset(idx, speeds)
        self._s[idx], self.cross_track[idx], self._seg[idx] = self._locate(xs, ys, len(idx))
        self._row_seg[idx] = self._row_from[idx] = self._seg[idx]
        return self._observe(step_taken=False, move=False, idx=idx)

    def _locate(self, xs, ys, count: int):
        """Global projection of reset positions; start positions are projected once and cached."""
        if np.ndim(xs) == 0:
            key = (float(xs), float(ys))
            if key not in self._start_proj:
                if len(self._start_proj) > 64:
                    self._start_proj.clear()
                s, d, seg = self.track.line.project(np.array([key]))
                self._start_proj[key] = (float(s[0]), float(d[0]), int(seg[0]))
            return self._start_proj[key]
        if count == 1 or (count and (xs == xs[0]).all() and (ys == ys[0]).all()):
            return self._locate(xs[0], ys[0], count)
        return self.track.line.project(np.stack([xs, ys], axis=1))

    def step_wheels(self, wheels: np.ndarray) -> Frame:
        """Apply wheel speeds (N, 2) in rad/s, columns (right = linear.x, left = linear.y)."""
        wheels = self.wheel_command(wheels)
        if self.backend == "numba":
            return self._observe(step_taken=True, move=True, wheels=wheels)
        self._drive(wheels)
        self._project()
        return self._observe(step_taken=True)

    def step_autoreset(self, actions: np.ndarray, again: np.ndarray, table: np.ndarray,
                       poses: list[Pose] | None = None, encoders: bool = True) -> Frame:
        """One frame of the vector env's autoreset (NEXT_STEP) in one compiled call: robots
        ``again`` back at ``poses`` (one per such robot, in order), or the track's default
        start without them, as ``reset`` puts them; the others driven at wheel speeds
        ``table[actions]`` (int64 actions, clamped table). ``encoders=False`` leaves the frame's
        ``wheel_speeds`` out (None; a copy of the drivetrain's, 5 us at N = 4096).

        The same numbers as ``step_wheels`` with the reset robots at the stop command followed
        by ``reset`` of them (a reset overwrites everything their drive changed), except that a
        reset robot's reward is 0 and its lost and truncated flags are False, as the env's
        autoreset step reports them. ValueError, before anything changes, when an action is
        not a row of ``table``. Numba backend without sensor noise only.
        """
        if self.backend != "numba" or self.physics.sensor_noise > 0:
            raise ValueError("step_autoreset needs the numba backend without sensor noise")
        if self._starts is None:
            n = self.n
            self._starts = _kernels.Start(x=np.zeros(n), y=np.zeros(n), yaw=np.zeros(n),
                                          s_near=np.zeros(n), cross=np.zeros(n),
                                          seg=np.zeros(n, dtype=np.int64))
            self._set_starts(np.arange(n), None)
            self._starts_default = True     # every robot restarts at the default start
        # Which robots restart matters here only for new start poses: the kernel reads ``again``.
        if poses is not None or not self._starts_default:
            idx = np.flatnonzero(again)
            if len(idx):
                self._set_starts(idx, poses)
        limit = self._limit()
        out = self._out()
        table = np.ascontiguousarray(table, dtype=np.float64)
        if not self._dispatch("step_auto", (actions, again, table, self._starts, *self._kargs,
                                            out), (self.rewards, limit)):
            raise ValueError(f"actions must be 0-{len(table) - 1}, got {actions}")
        frame = self._frame_of(out, encoders)
        self._view = (frame.image, frame.state)
        return frame

    def _set_starts(self, idx: np.ndarray, poses: list[Pose] | None) -> None:
        """Where robots ``idx`` restart in ``step_autoreset``, and its projection (as ``reset``)."""
        xs, ys, yaws = self._start_arrays(poses, len(idx))
        self._starts_default = False
        st = self._starts
        st.x[idx], st.y[idx], st.yaw[idx] = xs, ys, yaws
        st.s_near[idx], st.cross[idx], st.seg[idx] = self._locate(xs, ys, len(idx))

    def default_start(self) -> _kernels.Start:
        """Robot 0's default start and its projection onto the line, as ``reset`` puts it there
        (a ``_kernels.Start`` of one entry, for kernels that restart the robot themselves)."""
        x, y, yaw = self._start_arrays(None, 1)
        s, cross, seg = self._locate(x, y, 1)
        one = lambda v, dtype=np.float64: np.array([v], dtype=dtype)  # noqa: E731
        return _kernels.Start(x=one(x), y=one(y), yaw=one(yaw), s_near=one(s), cross=one(cross),
                              seg=one(seg, np.int64))

    def _start_arrays(self, poses: list[Pose] | None, count: int):
        """(x, y, yaw) of ``poses`` as arrays (as ``reset`` builds them), or of the default start."""
        if poses is None:
            p = self.track.start_poses[0]
            return p.x, p.y, p.yaw
        if len(poses) != count:
            raise ValueError(f"{count} robots to reset but {len(poses)} poses")
        return (np.array([p.x for p in poses], dtype=np.float64),
                np.array([p.y for p in poses], dtype=np.float64),
                np.array([p.yaw for p in poses], dtype=np.float64))

    def _limit(self) -> int:
        """The kernels' step limit (``_NO_LIMIT`` for none)."""
        return _NO_LIMIT if self.max_steps is None else int(self.max_steps)

    def single_stepper(self, table: np.ndarray):
        """For one robot on the compiled path without sensor noise (else None): a function of an
        action a that steps robot 0 at wheel speeds ``table[a]`` (clamped as the caller needs) and
        returns (state, reward, lost, truncated, progress, cross-track) as Python numbers.

        ``step`` gives the same numbers (the same kernel pieces) but builds a ``Frame`` of fresh
        arrays; this writes the image into one buffer, ``single_image``, and does not update the
        view ``reset`` copies (with one robot a reset renders it anew). ``LineFollowEnv``'s fast
        path.
        """
        if not self.fused_ok:
            return None
        table = np.ascontiguousarray(table, dtype=np.float64)
        limit = self._limit()
        self.single_image = np.empty((1, self._pixels), np.uint8)
        robots, drive, eye, floor, line = self._kargs
        rest = (robots, drive, eye, floor, line, self.single_image, self._scratch[0], self.rewards,
                limit)
        run = _kernels.bind_named("step_one", self.analytic, self.portable, 0, table, *rest)

        def step_one(a: int):
            return run(a, table, *rest)

        return step_one

    def table_stepper(self, table: np.ndarray):
        """For one robot on the compiled path without sensor noise (else None): a function of an
        action a that steps robot 0 at wheel speeds ``table[a]`` as ``step_wheels`` does and
        returns (state, lost, progress, cross-track) as Python numbers (a drive of a Q-table:
        ``drive._drive_by_state``). It calls the kernel ``step_wheels`` calls, so a drive loads
        no other (``single_stepper``'s own kernel is built once more ahead of time: 20 s)."""
        if not self.fused_ok:
            return None
        rows = [np.ascontiguousarray(row.reshape(1, 2), dtype=np.float64) for row in table]
        out = self._out()
        limit = self._limit()
        kargs, scratch, rewards = self._kargs, self._scratch[0], self.rewards
        lanes = self._lanes[0]
        run = self._bound("step", (0, 1, rows[0], *kargs, True, out, scratch, lanes, rewards,
                                   limit))
        state, lost, progress, cross = out.state, out.lost, out.progress, out.cross

        def step(a: int):
            run(0, 1, rows[a], *kargs, True, out, scratch, lanes, rewards, limit)
            return int(state[0]), bool(lost[0]), float(progress[0]), float(cross[0])

        return step

    def _drive(self, wheels: np.ndarray) -> None:
        if self.drivetrain.dynamic:
            self.drivetrain.step(self.x, self.y, self.yaw, self.odometer, self.steps, wheels)
            self.steps += 1
            return
        cap = self.physics.max_wheel_speed   # the saturated motor (Drivetrain clamps its own)
        wheels = np.minimum(np.maximum(wheels, -cap), cap)
        v, omega = robot.body_velocity(self.cfg.robot, wheels[:, 0], wheels[:, 1])
        self.x[:], self.y[:], self.yaw[:] = robot.integrate(self.x, self.y, self.yaw, v, omega,
                                                            self.dt, self.portable)
        self.odometer += np.abs(v) * self.dt
        self.steps += 1

    def _project(self) -> None:
        """Where each robot is along the line: progress, cross-track, and the next search hint."""
        line = self.track.line
        s, d, seg = line.project(np.stack([self.x, self.y], axis=1), hint=self._seg)
        ds = s - self._s
        ds -= line.length * np.round(ds / line.length)   # across the start of the loop
        self.progress += ds
        self._s[:], self.cross_track[:], self._seg[:] = s, d, seg

    def _observe(self, step_taken: bool, move: bool = False, wheels=None, idx=None) -> Frame:
        """Render and perceive; after a reset (``idx``) only the reset robots are rendered."""
        noisy = self.physics.sensor_noise > 0
        if idx is None and self.backend == "numba" and not noisy:
            frame = self._kernel_step(move, wheels, step_taken)
            self._view = (frame.image, frame.state)
            return frame
        if idx is not None and self._view is not None and not noisy:
            image, state = self._view[0].copy(), self._view[1].copy()
            if len(idx):
                if self.backend == "numba":
                    self._look_some(np.ascontiguousarray(idx, dtype=np.int64), image, state)
                else:
                    image[idx], state[idx] = self._render(idx)
        elif self.backend == "numba":
            frame = self._kernel_step(move, wheels, step_taken)
            image, state = frame.image, frame.state
        else:
            image, state = self._render(np.arange(self.n))
        if noisy:
            image, state = self._add_noise(image)
        else:
            self._view = (image, state)
        return self._frame(image, state, step_taken, self._encoders())

    def _render(self, idx: np.ndarray):
        """The numpy path: camera images and line states of robots ``idx``."""
        x, y, yaw = self.x[idx], self.y[idx], self.yaw[idx]
        if self._geom is None:
            image = self.camera.render(self.track.floor, x, y, yaw, self.portable)
        else:
            hint = self._row_seg[idx] + (self._seg[idx] - self._row_from[idx])
            image = analytic.render(self.camera, self._geom, x, y, yaw, hint, self._seg[idx],
                                    self._reach, self.portable)
            self._row_seg[idx], self._row_from[idx] = hint, self._seg[idx]
        row = perception.middle_rows(image)
        return image, perception.states_from_mask(perception.segment(row))

    def _add_noise(self, image: np.ndarray):
        """Gaussian grey-level noise on every pixel (rounded, clipped), and the states it gives."""
        noise = self.noise_rng.standard_normal(image.shape) * self.physics.sensor_noise
        image = np.clip(np.rint(image + noise), 0, 255).astype(np.uint8)
        row = perception.middle_rows(image)
        return image, perception.states_from_mask(perception.segment(row))

    @property
    def analytic(self) -> bool:
        """Whether the camera draws the floor from its geometry (``analytic``), not its texture."""
        return self._geom is not None

    @property
    def portable(self) -> bool:
        """Whether the step takes trig's own sines and cosines (``PhysicsConfig.trig``)."""
        return self.drivetrain.portable

    def kernel(self, name: str):
        """The compiled kernel ``name`` of this simulator's renderer and sines (``_kernels.kernel``)."""
        return _kernels.kernel(name, self.analytic, self.portable)

    @property
    def fused_ok(self) -> bool:
        """Whether the fused compiled trainer, and one robot's steppers (``single_stepper``,
        ``table_stepper``), reproduce this simulator: one robot, numba, no numpy-side noise."""
        return self.backend == "numba" and self.n == 1 and self.physics.sensor_noise == 0

    def _kernel_args(self):
        """The compiled kernels' view of this simulator (arrays shared, updated in place)."""
        k = _kernels
        cam, floor, line = self.camera, self.track.floor, self.track.line
        h, w = cam.shape
        dtr = self.drivetrain
        robots = k.Robots(x=self.x, y=self.y, yaw=self.yaw, seg=self._seg, s_near=self._s,
                          progress=self.progress, cross=self.cross_track, odometer=self.odometer,
                          steps=self.steps, buf=dtr.buf, recv=dtr.recv, applied=dtr.applied,
                          w=dtr.w, seen_yaw=np.full(self.n, np.nan), seen_sin=np.zeros(self.n),
                          seen_cos=np.zeros(self.n), row_seg=self._row_seg,
                          row_from=self._row_from)
        eye = k.Eye(row_x=cam.row_x, row_y0=cam.row_y0, row_dy=cam.row_dy,
                    row_all_hit=cam.row_all_hit, hits=cam.hits.ravel().copy(),
                    row_start=(h // 2) * w, width=w,
                    bounds=w * (perception._BOUNDS_PERCENT / 100.0),
                    line_max=int(perception.LINE_MAX), lost=int(perception.LOST),
                    beyond=int(BEYOND_ROAD), row_any_hit=cam.row_any_hit,
                    pixel=np.arange(w, dtype=np.float64))
        if self._geom is None:
            tex = k.Floor(image=floor.image, flat=floor.image.reshape(-1), x_min=floor.x_min,
                          y_max=floor.y_max, texel=floor.texel)
        else:   # the analytic kernels get the geometry where the texture would be (_kernels.kernel)
            tex = self._geometry_args()
        ln = k.Line(points=line.points, seg_dir=line.seg_dir, seg_len=line.seg_len, seg_s=line.s,
                    length=line.length, max_walk=len(line))
        # A row of int32 texel indices per thread (int32: the float to integer conversion
        # vectorises, int64's does not without AVX-512), padded so that two threads' rows never
        # share a cache line (each thread writes its row at every pixel).
        if floor.image.size >= 2**31:
            raise ValueError("a floor texture of 2^31 texels or more")   # track.MAX_FLOOR_TEXELS
        row = -(-(h * w) // 16) * 16 + 16
        self._scratch = np.empty((k.THREADS, row), np.int32)
        self._lanes = np.zeros((k.THREADS, k.LANE_ROW))   # the lanes' drivetrain's, per thread
        self._pixels = h * w
        self._kernels: dict = {}                                   # bound kernels by name
        return robots, dtr.params(), eye, tex, ln

    def _geometry_args(self):
        """The analytic renderer's ``_kernels.Geom``: what its kernels get instead of the
        texture."""
        g = self._geom
        return _kernels.Geom(points=g.line.points, seg_dir=g.line.seg_dir, seg_len=g.line.seg_len,
                             walk=len(g.line), reach=self._reach,
                             circle=g.circle, cx=g.cx, cy=g.cy, lo=g.lo, hi=g.hi,
                             value=g.values.astype(np.int32), base=np.int32(g.base),
                             pixel=np.arange(self.cfg.camera.width, dtype=np.float32))

    def _out(self):
        n = self.n
        return _kernels.Out(image=np.empty((n, self._pixels), dtype=np.uint8),
                            state=np.empty(n, dtype=np.int64), reward=np.empty(n),
                            lost=np.empty(n, dtype=bool), truncated=np.empty(n, dtype=bool),
                            progress=np.empty(n), cross=np.empty(n),
                            laps=np.empty(n, dtype=np.int64))

    def _call(self, name: str, args: tuple):
        """Kernel ``name`` on ``args``, bound to their types at the first call (``_kernels.bind``):
        the arrays are the simulator's own, of fixed dtypes, so the types never change."""
        return self._bound(name, args)(*args)

    def _bound(self, name: str, args: tuple):
        """Kernel ``name`` bound to the types of ``args`` (once per simulator)."""
        fn = self._kernels.get(name)
        if fn is None:
            fn = self._kernels[name] = _kernels.bind_named(name, self.analytic, self.portable,
                                                             *args)
        return fn

    def __getstate__(self):
        state = dict(self.__dict__)
        state["_kernels"] = {}        # compiled entry points do not pickle; bound again on use
        # A pickle or deep copy gives read-only arrays (the floor's texture) back writeable,
        # and numba types those apart: every kernel would be compiled again (30 s). Their
        # places in the kernels' arguments, to be made read-only again.
        state["_readonly"] = [(t, name) for t, args in enumerate(self._kargs)
                              for name, a in zip(args._fields, args)
                              if isinstance(a, np.ndarray) and not a.flags.writeable]
        return state

    def __setstate__(self, state):
        readonly = state.pop("_readonly", ())
        self.__dict__.update(state)
        for t, name in readonly:
            getattr(self._kargs[t], name).flags.writeable = False

    def _look_some(self, idx: np.ndarray, image: np.ndarray, state: np.ndarray) -> None:
        robots, _, eye, floor, _ = self._kargs
        self._call("look_some", (idx, robots, eye, floor, image.reshape(self.n, -1), state,
                                 self._scratch[0]))

    def _kernel_step(self, move: bool, wheels, step_taken: bool) -> Frame:
        """The compiled step of all robots."""
        out = self._out()
        limit = int(self.max_steps) if step_taken and self.max_steps is not None else _NO_LIMIT
        wheels = np.ascontiguousarray(wheels) if move else self._still
        self._dispatch("step", (wheels, *self._kargs, move, out), (self.rewards, limit))
        return self._frame_of(out)

    def _dispatch(self, name: str, head: tuple, tail: tuple):
        """Kernel ``name`` over all robots, called as name(0, n, *head, scratch, lanes, *tail);
        from ``PARALLEL_FROM`` robots name_threads(parts, *head, scratches, lane rows, *tail) over
        numba's threads instead, when the last steps found that faster. Returns what the
        kernel returns."""
        n = self.n
        scratch = self._scratch
        parts = min(len(scratch), n // _kernels.PARALLEL_FROM) if self._threads_ok else 1
        if parts >= 2 and self._use_threads() and _PARALLEL.acquire(blocking=False):
            try:
                t0 = time.perf_counter()
                res = self._call(name + "_threads", (parts, *head, scratch, self._lanes, *tail))
                self._clock(1, time.perf_counter() - t0)
            finally:
                _PARALLEL.release()
            return res
        t0 = time.perf_counter()
        res = self._call(name, (0, n, *head, scratch[0], self._lanes[0], *tail))
        if parts >= 2:
            self._clock(0, time.perf_counter() - t0)
        return res

    def _frame_of(self, out, encoders: bool = True) -> Frame:
        return Frame(out.image.reshape(self.n, *self.camera.shape), out.state, out.reward,
                     out.lost, out.truncated, self._encoders() if encoders else None,
                     out.progress, out.cross, out.laps)

    def _encoders(self) -> np.ndarray | None:
        """What the wheel encoders read now (a copy: the drivetrain updates its array in place)."""
        return self.drivetrain.w.copy() if self.drivetrain.dynamic else None

    def _use_threads(self) -> bool:
        """Threads or one loop, whichever the last steps found faster (same results either way).

        Threads win on idle cores and lose when another process holds a core (each step then
        waits for the scheduler), so both are timed and the other is re-tried now and then, for
        two steps of which ``_clock`` times the second. With the first timed too, the path in
        use kept a margin it had not earned: idle, the loop ran 2217 to 2951 of 3000 steps in
        four of six runs with threads 1.6 x as fast, and beside a busy process threads stayed
        at 1.04 x the loop's time (hence an older margin of 1.25 for threads, which let them
        run at up to 1.25 x).
        """
        serial, threads = self._pace
        self._probes += 1
        if threads is None or serial is None:
            return serial is not None
        favour = threads <= serial
        if self._probes % PROBE_EVERY in (0, 1):
            return not favour            # re-try the one not in use, for two steps (_clock)
        return favour

    def _clock(self, k: int, dt: float) -> None:
        """A step's duration into the estimate of its path (0: one loop, 1: threads): the median
        of its last ``PACE_WINDOW``, leaving out the first step after the other path (or the
        first of all). That step is slow for the path, not for its pace: a path's first call
        loads its kernel (0.3 s for the threaded one), and most likely the other core still
        holds half the robots' state in its caches. A smoothed mean let one preempted loop
        step keep threads in use at twice the loop's time with other processes busy (loop
        median 0.75 ms, threads 1.5 ms, 1400 of 1500 steps threaded, N = 4096 at load 11 on 2
        cores)."""
        first, self._last_path = self._last_path != k, k
        if first:
            return
        times = self._paces[k]
        times.append(dt)
        self._pace[k] = sorted(times)[len(times) // 2]
