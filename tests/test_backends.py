"""The numba kernels and the numpy path are the same simulator, bit for bit."""

import dataclasses

import numpy as np
import pytest

from linefollow.config import PhysicsConfig, SimConfig
from linefollow.engines.core import _kernels
from linefollow.engines.core.simulator import Simulator
from linefollow.world.track import Pose, race_city_inner

needs_numba = pytest.mark.skipif(not _kernels.AVAILABLE, reason="numba is not installed")

ROBOT_ARRAYS = ("x", "y", "yaw", "steps", "progress", "cross_track", "odometer", "_s", "_seg",
                "_row_seg", "_row_from")
FRAME_FIELDS = ("image", "state", "reward", "lost", "truncated")


def _where(sim: Simulator, frame) -> tuple:
    """Where the robots are at ``frame``: its own arrays (a compiled step writes them), else
    the simulator's (``Simulator.where``)."""
    return sim.where() if frame.progress is None else (frame.progress, frame.cross_track,
                                                        frame.laps)


def _same(a: Simulator, b: Simulator, fa, fb, where: str) -> None:
    for f in FRAME_FIELDS:
        x, y = getattr(fa, f), getattr(fb, f)
        assert x.dtype == y.dtype and np.array_equal(x, y), f"{where}: frame.{f} differs"
    for f, x, y in zip(("progress", "cross_track", "laps"), _where(a, fa), _where(b, fb)):
        assert x.dtype == y.dtype and np.array_equal(x, y), f"{where}: {f} differs"
    for f in ROBOT_ARRAYS:
        assert np.array_equal(getattr(a, f), getattr(b, f)), f"{where}: sim.{f} differs"


def _run_both(track, n: int, steps: int, cfg: SimConfig | None = None, seed: int = 0,
              max_steps: int = 150, threads: bool = False):
    """Random actions, lost and truncated robots reset (at varied poses), both backends."""
    a = Simulator(track, n, cfg, max_steps=max_steps, backend="numpy")
    b = Simulator(track, n, cfg, max_steps=max_steps, backend="numba")
    if threads:  # the threaded kernel looks faster: it is used (not only when it measures so)
        b._pace = [float("inf"), 0.0]
    rng = np.random.default_rng(seed)
    _same(a, b, a.reset(), b.reset(), "first reset")
    resets = 0
    for t in range(steps):
        act = rng.integers(0, 8, size=n)          # 0-6 steering and 7 stop
        fa, fb = a.step(act), b.step(act)
        _same(a, b, fa, fb, f"step {t}")
        done = fa.lost | fa.truncated
        if done.any():
            k = int(done.sum())
            resets += k
            if t % 2:   # default start pose (cached projection) or random poses on the line
                poses = None
            else:
                s = rng.uniform(0, track.length, k)
                xy, yaw = track.line.point_at(s)
                off = rng.uniform(-0.03, 0.03, k)
                poses = [Pose(float(x - np.sin(h) * o), float(y + np.cos(h) * o), float(h))
                         for (x, y), h, o in zip(xy, yaw, off)]
            _same(a, b, a.reset(done, poses), b.reset(done, poses), f"reset after step {t}")
    return a, b, resets


PHYSICS = {
    "default": PhysicsConfig(),
    "ideal": PhysicsConfig.ideal(),
    # the sharp turns (15 + 15/7 rad/s) saturate; the stop action brakes within the grip
    "capped": PhysicsConfig(max_wheel_speed=16.0),
    "ideal-capped": dataclasses.replace(PhysicsConfig.ideal(), max_wheel_speed=16.0),
    "friction-circle": PhysicsConfig(friction_circle=True, max_wheel_speed=16.5),
    # commands 2 frames and 9 sub-steps late (a queue of 3), a motor lag, the plugin at 25 Hz
    "latency": PhysicsConfig(latency=0.186, motor_time_constant=0.02, plugin_rate=25.0),
    # a motor lag alone: the wheels still short of the applied command when a frame begins
    "motor-lag": PhysicsConfig(motor_time_constant=0.02),
    # little grip: the lateral limit binds in the turns, where a change of steering at the same
    # speed leaves (v, omega) as they were (one arc over it)
    "slippery": PhysicsConfig(lateral_friction=0.005),
    # libm's sines and cosines (the others take trig's own, the default): their own kernels
    "libm": PhysicsConfig(trig="libm"),
    "libm-kinematic": dataclasses.replace(PhysicsConfig.ideal(), trig="libm"),
}


@needs_numba
@pytest.mark.parametrize("physics", list(PHYSICS))
@pytest.mark.parametrize("n", [7, _kernels.LANES + 7])
def test_backends_agree_step_by_step_with_resets(race_city, physics, n):
    """N = 7 drives robot by robot; LANES + 7 drives a block of LANES and one of 7 in the
    lanes (``_kernels._drive_range``), the frames they do not take robot by robot."""
    cfg = SimConfig(physics=PHYSICS[physics])
    a, b, resets = _run_both(race_city, n, 400, cfg, seed=1)
    assert resets > 10                              # the loop did exercise resets
    assert np.abs(a.progress).max() > 0.5           # and robots did drive along the line


@needs_numba
@pytest.mark.skipif(_kernels.THREADS < 2, reason="one numba thread (NUMBA_NUM_THREADS=1): "
                    "the step is never split over threads")
def test_backends_agree_at_large_n_on_the_threaded_path(race_city):
    n = 2 * _kernels.PARALLEL_FROM + 3              # split over threads when there are several
    a, b, resets = _run_both(race_city, n, 40, seed=2, threads=True)
    assert resets > 0 and b._pace[1] > 0.0         # the threaded kernel ran


@needs_numba
@pytest.mark.parametrize("width", [31, 300])   # 300: a row wider than 255 pixels
def test_backends_agree_on_another_track_and_camera(race_city, width):
    from linefollow.config import CameraConfig

    cfg = SimConfig(camera=CameraConfig(width=width, height=3), physics=PhysicsConfig.ideal())
    _run_both(race_city_inner(), 5, 200, cfg, seed=3)


@needs_numba
@pytest.mark.parametrize("where", ["race_city", "race_city_inner", "random:5", "threads",
                                   "kinematic"])
def test_backends_agree_with_the_analytic_renderer(race_city, where):
    """The analytic renderer (``analytic.render`` and ``_kernels._analytic_rows``), bit for bit:
    the default camera on the race tracks and a random one, a camera of 3 rows of 31 pixels
    on race_city_inner, the threaded kernel, and the kinematic drive. (libm's sines are tested
    with the texture only: the analytic family of them differs from the texture's by its
    ``_look`` alone, and a family's first compilation takes half a minute.)"""
    from linefollow.config import CameraConfig
    from linefollow.world.track import load_track

    cam = CameraConfig(renderer="analytic", **({"width": 31, "height": 3}
                                                if where == "race_city_inner" else {}))
    phys = {"kinematic": PhysicsConfig.ideal()}
    cfg = SimConfig(camera=cam, physics=phys.get(where, PhysicsConfig()))
    where = "race_city" if where in phys else where
    if where == "threads":
        n = 2 * _kernels.PARALLEL_FROM + 3
        a, b, resets = _run_both(race_city, n, 40, cfg, seed=2, threads=True)
    else:
        a, b, resets = _run_both(load_track(where), 7, 300, cfg, seed=1)
    assert resets > 0 and np.abs(a.progress).max() > 0.5


def test_walk_from_the_hint_finds_the_global_nearest_point(race_city):
    """The hinted projection (a walk) agrees with the search of every segment near the line."""
    line = race_city.line
    rng = np.random.default_rng(4)
    s = rng.uniform(0, line.length, 3000)
    xy, yaw = line.point_at(s)
    left = np.stack([-np.sin(yaw), np.cos(yaw)], axis=1)
    p0 = xy + rng.uniform(-0.25, 0.25, (len(s), 1)) * left
    _, _, hint = line.project(p0)                   # where the robot was
    heading = yaw + rng.uniform(-0.6, 0.6, len(s))
    move = rng.uniform(0.0, 0.08, len(s))           # up to 8 cm in one frame (0.6 m/s: 4.3 cm)
    p1 = p0 + move[:, None] * np.stack([np.cos(heading), np.sin(heading)], axis=1)
    s1, d1, _ = line.project(p1, hint=hint)
    s2, d2, _ = line.project(p1)
    ds = (s1 - s2 + line.length / 2) % line.length - line.length / 2
    assert np.abs(ds).max() < 1e-9 and np.abs(d1 - d2).max() < 1e-12


@needs_numba
def test_compiled_walk_is_the_numpy_walk(race_city):
    """Kernel projection == Centreline.project(hint=...) on random far and near positions."""
    line = race_city.line
    rng = np.random.default_rng(5)
    n = 500
    sim = Simulator(race_city, n, SimConfig(physics=PhysicsConfig.ideal()), backend="numba")
    sim.reset()
    sim._seg[:] = rng.integers(0, len(line), n)
    sim.x[:] = rng.uniform(-8, 8, n)
    sim.y[:] = rng.uniform(-8, 8, n)
    x, y = sim.x.copy(), sim.y.copy()
    s, d, seg = line.project(np.stack([x, y], axis=1), hint=sim._seg)
    sim.step_wheels(np.zeros((n, 2)))               # standing still: only the projection runs
    assert np.array_equal(sim.x, x) and np.array_equal(sim.y, y)
    assert np.array_equal(sim._seg, seg) and np.array_equal(sim._s, s)
    assert np.array_equal(sim.cross_track, d)


@needs_numba
def test_frame_laps_are_whole_laps_in_both_backends_and_in_the_fused_step(race_city):
    """Laps are floor(progress / length) wherever they are computed (``Simulator.where`` in
    numpy, the compiled step and the fused step in their kernels): around whole laps,
    backwards (negative), and far on."""
    length = race_city.length
    near = np.array([0.0, 1e-12, -1e-12, 0.5, -0.5, 0.999999999, 1.0, 2.0 - 1e-12, 7.0, -2.5])
    progress = np.concatenate([near * length, [1e6, -1e6]])
    n = len(progress)
    found = []
    for backend in ("numpy", "numba"):
        sim = Simulator(race_city, n, backend=backend)
        sim.reset()
        sim.progress[:] = progress
        frame = sim.step_wheels(np.zeros((n, 2)))    # standing still: progress kept
        assert (frame.progress is None) == (backend == "numpy")
        found += [sim.where(), _where(sim, frame)]
    sim.progress[:] = progress
    table = np.zeros((1, 2))
    frame = sim.step_autoreset(np.zeros(n, np.int64), np.zeros(n, bool), table)
    found.append((frame.progress, frame.cross_track, frame.laps))
    expected = [0, 0, -1, 0, -1, 0, 1, 1, 7, -3, int(1e6 // length), int(-1e6 // length)]
    for prog, cross, laps in found:
        assert laps.dtype == np.int64 and laps.tolist() == expected
        np.testing.assert_array_equal(prog, progress)
        assert prog is not sim.progress and cross is not sim.cross_track   # copies


def test_reset_renders_only_the_reset_robots_but_returns_every_view(race_city):
    for backend in ["numpy"] + (["numba"] if _kernels.AVAILABLE else []):
        sim = Simulator(race_city, 6, backend=backend)
        sim.reset()
        for _ in range(5):
            last = sim.step(np.array([0, 1, 2, 3, 4, 5]))
        frame = sim.reset(np.array([1, 4]))
        fresh = Simulator(race_city, 6, backend=backend).reset()
        keep = np.array([0, 2, 3, 5])
        assert np.array_equal(frame.image[keep], last.image[keep])
        assert np.array_equal(frame.state[keep], last.state[keep])
        assert np.array_equal(frame.image[[1, 4]], fresh.image[[1, 4]])
        assert not frame.truncated.any()


@needs_numba
def test_heading_wrap_is_the_numpy_wrap_bit_for_bit():
    """The kernels' wrap is robot.wrap bit for bit: headings in [-pi, pi) unchanged (the
    camera then looks along the heading whose sine the drive computed), the others (th + pi)
    % (2 pi) - pi, NaN kept."""
    from linefollow.engines.core.robot import wrap

    rng = np.random.default_rng(6)
    pi = np.pi
    edges = [pi, -pi, np.nextafter(pi, 0), np.nextafter(-pi, -4), np.nextafter(pi, 4), 0.0, -0.0,
             2 * pi, -2 * pi, 3 * pi, -3 * pi, 1e-300, 1e6, -1e6, np.nan]
    th = np.concatenate([rng.uniform(-7, 7, 20000), edges])
    fast = np.array([_kernels._wrap(t) for t in th])
    ref = wrap(th)
    assert np.array_equal(fast.view(np.int64), ref.view(np.int64))
    inside = (th >= -pi) & (th < pi)
    assert np.array_equal(ref[inside].view(np.int64), th[inside].view(np.int64))
    outside = ref[:20000][~inside[:20000]]     # (an edge's sum with pi can round to pi)
    assert len(outside) > 5000 and ((outside >= -pi) & (outside < pi)).all()
    assert np.isnan(ref[-1])


@needs_numba
@pytest.mark.parametrize("width", [50, 300])
def test_backends_agree_where_rows_leave_the_floor_or_miss_it(race_city, width):
    """The compiled renderer's per-pixel path (rows that cross the texture's edge or have
    pixels that hit nothing) and, at 300 pixels, a line state over 255 pixels, against numpy's."""
    from linefollow.config import CameraConfig
    from linefollow.world.track import Floor

    cfg = SimConfig(camera=CameraConfig(width=width, height=3, clip_far=0.5, hfov=2.0))
    # A floor of 1 m x 1 m of random greys around the start, the rest of the world beyond it.
    start = race_city.start_poses[0]
    grey = np.random.default_rng(4).integers(0, 178, (200, 200)).astype(np.uint8)
    floor = Floor(grey, start.x - 0.5, start.y + 0.5, 0.005)
    track = dataclasses.replace(race_city, floor=floor)
    a = Simulator(track, 6, cfg, backend="numpy")
    b = Simulator(track, 6, cfg, backend="numba")
    poses = [Pose(start.x, start.y, 0.0), Pose(start.x + 0.3, start.y, 0.5),
             Pose(start.x - 0.1, start.y + 0.1, 2.4), Pose(start.x - 0.2, start.y + 0.05, 1.57),
             Pose(start.x, start.y - 0.1, -1.6), Pose(start.x + 0.1, start.y - 0.1, 3.0)]
    fa, fb = a.reset(None, poses), b.reset(None, poses)
    _same(a, b, fa, fb, "reset at the edges")
    on_floor = (fa.image.reshape(6, -1) != 178).sum(axis=1)
    assert on_floor[0] == a.camera.hits.sum()               # robot 0: only the clipped rays miss
    assert (0 < on_floor[1:4]).all() and (on_floor[1:4] < on_floor[0]).all()  # rows cross the edge
    for t in range(5):
        act = np.full(6, 3)
        _same(a, b, a.step(act), b.step(act), f"step {t}")


@needs_numba
def test_a_heading_changed_without_a_look_drives_from_the_new_heading(race_city):
    """The compiled drive reuses the sine and cosine of the last look's heading only for that
    very heading: a pose written straight into the arrays between frames is driven from."""
    a = Simulator(race_city, 3, backend="numpy")
    b = Simulator(race_city, 3, backend="numba")
    _same(a, b, a.reset(), b.reset(), "reset")
    for sim in (a, b):
        sim.yaw[:] += np.array([0.3, -0.2, 1.0])
    for t in range(3):
        act = np.array([3, 0, 6])
        _same(a, b, a.step(act), b.step(act), f"step {t}")


def test_the_faster_path_is_taken_and_the_other_re_tried_for_two_steps(race_city):
    """The loop-or-threads choice: the faster by their estimates, the other path re-tried for
    two steps every PROBE_EVERY steps, each path's time the median of its last PACE_WINDOW
    steps, less the first step after the other path."""
    from linefollow.engines.core import simulator as simmod

    sim = Simulator(race_city, 1, backend="numpy")

    def choices(serial, threads, steps=2 * simmod.PROBE_EVERY):
        sim._pace, sim._probes = [serial, threads], 0
        return [sim._use_threads() for _ in range(steps)]

    every = simmod.PROBE_EVERY
    slower = choices(1.0, 1.05)             # beside a busy process: the loop, probing threads
    assert slower.count(True) == 4 and slower[every - 1] and slower[every]
    faster = choices(1.0, 0.6)              # idle: threads, probing the loop
    assert faster.count(False) == 4 and not faster[every - 1] and not faster[every]
    sim._paces[1].clear()
    sim._pace, sim._last_path = [1.0, None], 0
    sim._clock(1, 9.0)                      # the first threaded step after the loop: not timed
    assert sim._pace[1] is None
    sim._clock(1, 0.6)
    assert sim._pace[1] == 0.6
    sim._paces[0].clear()
    sim._pace, sim._last_path = [None, None], 0   # in the loop already: every step timed
    for dt in (1.0, 1.0, 9.0):              # one preempted step does not move the estimate
        sim._clock(0, dt)
    assert sim._pace[0] == 1.0
    for dt in (0.5, 0.5, 0.5):              # a majority of faster ones does
        sim._clock(0, dt)
    assert sim._pace[0] == 0.5


def _loop_arcs(one: bool, two: bool, t0: int, k: int, subs: list) -> list:
    """The arcs ``_drive_dynamic``'s loop integrates for a frame of these sub-steps' (v, omega):
    runs of equal ones (==), each at its last sub-step's numbers (its pending arc)."""
    (v0, o0), (v1, o1), (v2, o2) = subs
    if one:
        seq = [(v0, o0)] * k
    elif two:
        seq = [(v0, o0)] * t0 + [(v1, o1)] + [(v2, o2)] * (k - t0 - 1)
    else:
        seq = [(v0, o0)] * t0 + [(v1, o1)] * (k - t0)
    arcs = []
    for vo in seq:
        if arcs and arcs[-1][0] == vo:
            arcs[-1] = (vo, arcs[-1][1] + 1)
        else:
            arcs.append((vo, 1))
    return [(np.float64(v).tobytes(), np.float64(o).tobytes(), n) for (v, o), n in arcs]


@pytest.mark.parametrize("one, two", [(True, False), (False, False), (False, True)])
@pytest.mark.parametrize("same01, same12", [(a, b) for a in (True, False) for b in (True, False)])
def test_the_lanes_runs_are_the_loops_arcs(one, two, same01, same12):
    """``_kernels._lane_runs``: the arcs of a usual frame, merged where the loop merges them and
    at the later sub-step's numbers (0.0 and -0.0 compare equal but are other bytes)."""
    runs = getattr(_kernels._lane_runs, "py_func", _kernels._lane_runs)
    t0, k = 4, 15
    subs = [(0.0, 0.5), (-0.0, 0.5) if same01 else (1.0, 0.5),
            ((-0.0 if same01 else 1.0), 0.5) if same12 else (2.0, -0.25)]
    (v0, o0), (v1, o1), (v2, o2) = [(np.float64(v), np.float64(o)) for v, o in subs]
    ca, cb, cc, vc, oc = runs(one, two, float(t0), k, v0, o0, v1, o1, v2, o2)
    got = [(np.float64(v).tobytes(), np.float64(o).tobytes(), int(n))
           for v, o, n in ((v0, o0, ca), (v1, o1, cb), (vc, oc, cc)) if n > 0]
    assert got == _loop_arcs(one, two, t0, k, subs)
