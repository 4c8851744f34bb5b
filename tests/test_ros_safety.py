"""Issue 15, the ROS items: no unsafe command, a stop and a save on every signal, checked
numbers and parameters, a master or simulator restart survived, no learned table lost."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import xmlrpc.client
from types import SimpleNamespace

import numpy as np
import pytest

from linefollow.ros.harness import RosMaster, default_sigint, ros_available

from .test_ros import _ECHO, _wait, needs_ros, ros, with_faults  # noqa: F401 (the ros fixture)
from .test_ros_conventions import _wait_for

ROS_WHY = ros_available()


# -- without a master -------------------------------------------------------------------------------


class _FakePub:
    resolved_name = "/cmd_vel"

    def __init__(self, *a, **k):
        self.sent = []

    def publish(self, msg):
        self.sent.append((msg.linear.x, msg.linear.y, msg.angular.z))

    def get_num_connections(self):
        return 1


def _node(brain, **opts):
    pytest.importorskip("geometry_msgs.msg", reason=ROS_WHY or "")
    from linefollow.ros.node import AgentNode, NodeOptions

    rospy = SimpleNamespace(Publisher=_FakePub, Subscriber=lambda *a, **k: SimpleNamespace(),
                            logwarn=lambda *a: None, loginfo=lambda *a: None)
    return AgentNode(rospy, NodeOptions(**opts), brain)


@pytest.mark.parametrize("wheels,want", [((1e9, -1e9), (60.0, -60.0)), ((20.0, 70.0), (20.0, 60.0)),
                                         ((float("nan"), 3.0), (0.0, 0.0)),
                                         ((float("inf"), 1.0), (0.0, 0.0))])
def test_every_published_velocity_is_finite_and_within_the_wheel_limit(wheels, want):
    node = _node(None)
    node._publish(np.array(wheels))
    assert node.pub.sent == [(*want, 0.0)]


def test_the_wheel_limit_holds_in_the_diff_drive_convention_too():
    from linefollow.ros.convert import TwistConvention

    node = _node(None, convention=TwistConvention("diff-drive"), max_wheel_speed=10.0)
    node._publish(np.array([1e6, 1e6]))
    assert node.pub.sent[0][0] == pytest.approx(0.04 * 10.0)


def test_numbers_and_parameters_are_checked():
    from linefollow.config import ConfigError
    from linefollow.ros.params import AgentNumbers, SimNumbers, numbers

    rospy = SimpleNamespace(get_param=lambda name, default: {"~watchdog": "abc"}.get(name, default))
    args = SimpleNamespace()
    with pytest.raises(ConfigError, match="watchdog.*expected a number, got 'abc'"):
        numbers(AgentNumbers, rospy, args)
    ok = SimpleNamespace(get_param=lambda name, default: default)
    for name, bad in [("watchdog", "-1"), ("watchdog", "nan"), ("twist_scale", "inf"),
                      ("twist_scale", "0"), ("max_wheel_speed", "-3"), ("settle_frames", "1.5")]:
        with pytest.raises(ConfigError):
            numbers(AgentNumbers, ok, SimpleNamespace(**{name: bad}))
    with pytest.raises(ConfigError):
        numbers(SimNumbers, ok, SimpleNamespace(lockstep_timeout="nan"))
    assert numbers(AgentNumbers, ok, SimpleNamespace(watchdog="0")).watchdog == 0.0   # 0 = off


# -- against a real roscore ---------------------------------------------------------------------------


def _run(ros, args, timeout=60):
    return subprocess.run([sys.executable, "-m", "linefollow", *args], env=ros.env,
                          capture_output=True, text=True, timeout=timeout)


@needs_ros
@pytest.mark.ros
@pytest.mark.parametrize("bad", [["--twist-scale", "nan"], ["--twist-scale", "inf"],
                                 ["--watchdog", "-1"], ["--watchdog", "nan"],
                                 ["_watchdog:=abc"], ["_twist_scale:=inf"]])
def test_bad_numbers_one_error_line_and_no_parameter_left_behind(ros, tmp_path, bad):
    from linefollow.ros.latency import distinct_table

    table = tmp_path / "q.npy"
    distinct_table().save(table)
    out = _run(ros, ["ros", "drive", "--q-table", str(table), "--reset", "none", *bad])
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "error:" in lines[0], out.stderr
    master = xmlrpc.client.ServerProxy(ros.uri)
    for name in ("watchdog", "twist_scale"):
        assert not master.hasParam("/t", f"/linefollow_driver/{name}")[2]


def _echo(ros, tmp_path, topic="/cmd_vel"):
    log = open(tmp_path / "echo.txt", "w")
    p = subprocess.Popen([sys.executable, "-c", _ECHO.replace('"/cmd_vel"', repr(topic))],
                         env=ros.env, stdout=log, stderr=subprocess.DEVNULL, text=True,
                         start_new_session=True, preexec_fn=default_sigint)
    log.close()
    return p


def _twists(tmp_path):
    return [[float(v) for v in ln.split(",")[1:7]]
            for ln in (tmp_path / "echo.txt").read_text().splitlines() if ln.startswith("twist,")]


@needs_ros
@pytest.mark.ros
@pytest.mark.parametrize("sig,code", [(signal.SIGTERM, 143), (signal.SIGHUP, 129)])
def test_signals_stop_the_robot_and_save_what_was_learned(ros, tmp_path, sig, code):
    sim = ros.spawn(["ros", "sim", "--use-sim-time"], "sim")
    out = tmp_path / "run"
    learner = ros.spawn(["ros", "learn", "--use-sim-time", "--episodes", "100000", "--out",
                         str(out), "--log-every", "20"], "learn")
    echo = _echo(ros, tmp_path)
    try:
        _wait_for(lambda: "episode 20/" in ros.output(learner) or learner.poll() is not None, 60,
                  "20 episodes")
        time.sleep(1.0)            # the echo is connected by now
        os.kill(learner.pid, sig)
        rc = _wait(learner, 30, ros, "ros learn")
        time.sleep(0.5)
    finally:
        RosMaster.stop(echo)
        ros.stop(sim)
    assert rc == code, ros.output(learner)[-3000:]
    rec = json.loads((out / "records.json").read_text())
    assert rec["interrupted"] and rec["episodes"] >= 20 and np.load(out / "q_table.npy").any()
    tw = _twists(tmp_path)
    assert len(tw) > 10 and any(t != [0.0] * 6 for t in tw) and tw[-1] == [0.0] * 6, tw[-5:]


@needs_ros
@pytest.mark.ros
@pytest.mark.parametrize("call", ["registerService", "registerSubscriber"])
def test_a_signal_inside_a_master_call_still_unregisters_the_node(ros, call):
    """A stop signal that lands while the simulator's set-up waits for the master's answer
    (tests/ros_faults raises it there, once: in rospy.init_node at its first service, in
    SimNode at its subscription): the node still leaves the master's lists. Before the fix
    its topics stayed listed, rospy's cleanup call failing on the unread answer."""
    env = with_faults(ros.env, interrupt_at=call)
    sim = ros.spawn(["ros", "sim", "--node-name", "interrupted_sim"], "sim-interrupted", env=env)
    assert _wait(sim, 60, ros, "ros sim") == 130, ros.output(sim)[-3000:]
    state = xmlrpc.client.ServerProxy(ros.uri).getSystemState("/test")[2]
    left = [name for kind in state for name, nodes in kind if "/interrupted_sim" in nodes]
    assert not left, (left, ros.output(sim)[-3000:])


@needs_ros
@pytest.mark.ros
@pytest.mark.parametrize("node", ["sim", "drive"])
def test_a_ctrl_c_whose_interrupt_was_lost_still_stops_the_node(ros, tmp_path, node):
    """The first Ctrl-C's KeyboardInterrupt is lost (tests/ros_faults; CPython ignores one
    raised in a finalizer): the node still stops on it. Before the fix it ran on, and
    roslaunch's SIGTERM, a second signal, was only recorded: it ended by SIGKILL."""
    from linefollow.ros.latency import distinct_table

    env = with_faults(ros.env, lose_interrupt="1")
    table = tmp_path / "q.npy"
    distinct_table().save(table)
    args = ["sim"] if node == "sim" else ["drive", "--q-table", str(table), "--reset", "none"]
    proc = ros.spawn(["ros", *args], f"{node}-lost", env=env)
    try:
        _wait_for(lambda: f"linefollow {node}:" in ros.output(proc) or proc.poll() is not None,
                  60, f"{node} running")
        os.kill(proc.pid, signal.SIGINT)
        rc = _wait(proc, 30, ros, f"ros {node} after one Ctrl-C")
    finally:
        ros.stop(proc)
    assert rc == 130, ros.output(proc)[-3000:]


@needs_ros
@pytest.mark.ros
def test_sighup_stops_ros_drive(ros, tmp_path):
    from linefollow.ros.latency import distinct_table

    table = tmp_path / "q.npy"
    distinct_table().save(table)
    sim = ros.spawn(["ros", "sim"], "sim")
    drive = ros.spawn(["ros", "drive", "--q-table", str(table), "--reset", "none"], "drive")
    echo = _echo(ros, tmp_path)
    try:
        _wait_for(lambda: any(t != [0.0] * 6 for t in _twists(tmp_path)), 60, "driving")
        os.kill(drive.pid, signal.SIGHUP)
        rc = _wait(drive, 30, ros, "ros drive")
        time.sleep(0.3)
    finally:
        RosMaster.stop(echo)
        ros.stop(sim)
    assert rc == 129, ros.output(drive)[-3000:]
    assert _twists(tmp_path)[-1] == [0.0] * 6


@needs_ros
@pytest.mark.ros
def test_after_a_master_restart_the_nodes_register_again(ros, tmp_path):
    """A subscriber that comes after the restart still gets the driver's commands, and the
    driver still gets the sim's frames (both re-registered with the new master)."""
    from linefollow.ros.latency import distinct_table

    table = tmp_path / "q.npy"
    distinct_table().save(table)
    ros.spawn(["ros", "sim"], "sim")
    drive = ros.spawn(["ros", "drive", "--q-table", str(table), "--reset", "none"], "drive")
    _wait_for(lambda: "linefollow drive:" in ros.output(drive), 60, "the driver")
    ros.restart_master()
    _wait_for(lambda: ros.output(drive).count("registered this node") >= 1, 30, "re-registration")
    echo = _echo(ros, tmp_path)
    try:
        _wait_for(lambda: any(t != [0.0] * 6 for t in _twists(tmp_path)), 30,
                  "commands after the restart")
    finally:
        RosMaster.stop(echo)
    code, _, (pubs, subs, srvs) = xmlrpc.client.ServerProxy(ros.uri).getSystemState("/t")
    assert "/gazebo/set_model_state" in {s for s, _ in srvs}
    assert drive.poll() is None


@needs_ros
@pytest.mark.ros
def test_after_a_sim_restart_the_learner_recovers(ros, tmp_path):
    out = tmp_path / "run"
    sim = ros.spawn(["ros", "sim", "--use-sim-time"], "sim")
    learner = ros.spawn(["ros", "learn", "--use-sim-time", "--episodes", "100000", "--out",
                         str(out), "--log-every", "20", "--stats", str(tmp_path / "s.json")],
                        "learn")
    _wait_for(lambda: "episode 40/" in ros.output(learner), 60, "40 episodes")
    ros.stop(sim)
    ros.spawn(["ros", "sim", "--use-sim-time"], "sim2")
    _wait_for(lambda: "episode 100/" in ros.output(learner), 60,
              "episodes after the restart: " + ros.output(learner)[-1500:])
    rc = RosMaster.stop(learner)
    assert rc == 130
    stats = json.loads((tmp_path / "s.json").read_text())
    assert stats["clock_jumps"] >= 1 and stats["stale_skipped"] < stats["frames"] / 10, stats


@needs_ros
@pytest.mark.ros
def test_a_failed_learn_leaves_an_earlier_run_as_it_was(ros, tmp_path):
    from linefollow.records.rundir import RunFolder

    out = tmp_path / "run"
    with RunFolder(out) as earlier:   # a run folder (rundir.py replaces only those)
        earlier.path("q_table.npy").write_bytes(b"earlier run")
        earlier.write_text("config.json", "{}")
    # no simulator: the reset service never comes
    res = _run(ros, ["ros", "learn", "--episodes", "5", "--out", str(out), "--service-timeout",
                     "0.5"])
    assert res.returncode == 2, res.stderr
    assert (out / "q_table.npy").read_bytes() == b"earlier run"
    assert sorted(p.name for p in out.iterdir()) == [".linefollow.json", "config.json",
                                                      "q_table.npy"]
    # interrupted before any step (SIGTERM while it waits for the service): nothing written
    p = ros.spawn(["ros", "learn", "--episodes", "5", "--out", str(out)], "learn")
    master = xmlrpc.client.ServerProxy(ros.uri)
    _wait_for(lambda: master.lookupNode("/t", "/linefollow_learner")[0] == 1, 30, "the start")
    time.sleep(0.5)
    os.kill(p.pid, signal.SIGTERM)
    assert _wait(p, 30, ros, "ros learn") == 143, ros.output(p)
    assert (out / "q_table.npy").read_bytes() == b"earlier run"
    assert "left as it was" in ros.output(p)


def test_learn_checks_out_before_anything(tmp_path):
    """A bad --out is one line before connecting to any master (nothing is learned first)."""
    bad = tmp_path / "file"
    bad.write_text("x")
    env = dict(os.environ, ROS_MASTER_URI="http://127.0.0.1:9")
    res = subprocess.run([sys.executable, "-m", "linefollow", "ros", "learn", "--out", str(bad)],
                         env=env, capture_output=True, text=True, timeout=60)
    assert res.returncode == 2
    assert res.stderr.strip().splitlines() == [
        f"linefollow ros: error: {bad} exists and is not a folder"]


@pytest.mark.parametrize("option,words", [(("--twist-scale", "nan"), "not finite"),
                                          (("--watchdog", "-1"), "outside")])
def test_drive_checks_its_numbers_before_connecting(tmp_path, option, words):
    """A NaN or out-of-range number is one line with no master to answer (port 9: none)."""
    table = tmp_path / "q.npy"
    np.save(table, np.zeros((8, 7)))
    env = dict(os.environ, ROS_MASTER_URI="http://127.0.0.1:9")
    res = subprocess.run([sys.executable, "-m", "linefollow", "ros", "drive", "--q-table",
                          str(table), *option], env=env, capture_output=True, text=True,
                         timeout=60)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and words in lines[0], lines


# -- a racing driver over ROS: every frame answered (issue 27) -------------------------------------


def _race_model(**change) -> dict:
    """A tiny racing driver (CEM model.pt contents, random weights): no training needed."""
    from linefollow import config
    from linefollow.config import CEMConfig, SimConfig
    from linefollow.learners import cem

    cfg = CEMConfig()
    sim = SimConfig()
    sim = config.replace(sim, actions=config.replace(sim.actions, actions="wheels"))
    n_in = cem.n_inputs(cfg.k, True)
    mean = np.random.default_rng(0).normal(0.0, 0.1, cem.n_weights(n_in, cfg.hidden))
    return {**cem._model(mean, cfg, sim, 0, n_in), **change}


def _frame(width: int, height: int = 1, stamp: float = 0.0):
    """A valid rgb8 sensor_msgs/Image: white floor, a dark line in the middle."""
    msgs = pytest.importorskip("sensor_msgs.msg", reason=ROS_WHY or "")
    import rospy

    pixels = np.full((height, width, 3), 200, np.uint8)
    pixels[:, width * 2 // 5: width * 3 // 5] = 20
    msg = msgs.Image(height=height, width=width, encoding="rgb8", step=3 * width,
                     data=pixels.tobytes())
    msg.header.stamp = rospy.Time.from_sec(stamp)
    return msg


def _racing_node(policy, **opts):
    from linefollow.ros.node import PolicyBrain

    node = _node(PolicyBrain(policy), reset="none", **opts)
    warnings = []
    node.rospy.logwarn = warnings.append
    node.ready = True
    return node, warnings


def test_a_racing_driver_answers_every_frame_of_any_width_within_the_cap():
    """A 4096-pixel rgb8 frame between 50-pixel ones (and a 64 x 64 one): each frame gets one
    Twist, finite and within the wheel limit; the model starts over at a new width."""
    pytest.importorskip("geometry_msgs.msg", reason=ROS_WHY or "")
    from linefollow import policies

    policy = policies.policy_from_model(_race_model())
    node, warnings = _racing_node(policy, max_wheel_speed=30.0)
    frames = [_frame(50), _frame(4096), _frame(50), _frame(64, 64), _frame(64, 64), _frame(50)]
    for i, msg in enumerate(frames):
        msg.header.stamp = msg.header.stamp.from_sec(0.033 * i)
        node._on_image(msg)
    sent = np.array(node.pub.sent)
    assert len(sent) == len(frames) and np.all(np.isfinite(sent))
    assert np.all(np.abs(sent[:, 0]) <= 30.0) and np.all(np.abs(sent[:, 1]) <= 30.0)
    assert np.any(sent[:, :2] != 0.0, axis=1).all(), sent   # each width is driven, none stopped
    assert node.counts["undrivable"] == 0 and not any("cannot drive" in w for w in warnings)


class _Raising:
    """A policy that cannot drive some frames (a DQN fed another width raises like this)."""

    def __init__(self):
        self.resets = 0

    def wheels(self, frame):
        if frame.image.shape[2] != 50:
            raise ValueError("mat1 and mat2 shapes cannot be multiplied\n(a torch message)")
        return np.array([[5.0, 6.0]])

    def reset(self):
        self.resets += 1


def test_a_frame_the_model_cannot_drive_is_answered_with_a_stop_and_one_warning():
    pytest.importorskip("geometry_msgs.msg", reason=ROS_WHY or "")
    policy = _Raising()
    node, warnings = _racing_node(policy)
    for width in (50, 4096, 4096, 50, 4096, 50):
        node._on_image(_frame(width))
    assert node.pub.sent == [(5.0, 6.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0),
                             (5.0, 6.0, 0.0), (0.0, 0.0, 0.0), (5.0, 6.0, 0.0)]
    assert node.counts["undrivable"] == 3 and policy.resets >= 3
    assert len(warnings) == 1 and "4096-pixel" in warnings[0] and "\n" not in warnings[0], warnings


@pytest.mark.parametrize("change", [{"sim": "race"}, {"sim": {"physics": {"max_wheel_speed": 1e308}}},
                                    {"k": "4"}])
def test_ros_drive_refuses_a_racing_model_it_cannot_drive_in_one_line(tmp_path, change):
    """Checked before connecting (port 9: no master), as `drive` checks it."""
    torch = pytest.importorskip("torch")
    pytest.importorskip("geometry_msgs.msg", reason=ROS_WHY or "")
    torch.save(_race_model(**change), tmp_path / "model.pt")
    env = dict(os.environ, ROS_MASTER_URI="http://127.0.0.1:9")
    res = subprocess.run([sys.executable, "-m", "linefollow", "ros", "drive", "--model",
                          str(tmp_path / "model.pt")], env=env, capture_output=True, text=True,
                         timeout=120)
    lines = res.stderr.strip().splitlines()
    assert res.returncode == 2 and len(lines) == 1 and "model" in lines[0], res.stderr[-2000:]


def test_under_sim_time_the_watchdog_counts_the_simulator_s_seconds(monkeypatch):
    """A lock-step simulator that is slow to send its next frame must not get a watchdog stop:
    it would take that Twist for the frame's answer. Sim time standing still moves nothing."""
    pytest.importorskip("geometry_msgs.msg", reason=ROS_WHY or "")
    from linefollow.ros import node as node_mod

    sim_now = [10.0]
    node, _ = _racing_node(_Raising(), watchdog=0.5, watchdog_clock="sim")
    node.rospy.get_time = lambda: sim_now[0]
    node._on_image(_frame(50, stamp=10.0))
    later = node_mod.time.monotonic() + 5.0
    monkeypatch.setattr(node_mod.time, "monotonic", lambda: later)   # 5 wall seconds later
    node._watchdog()
    assert node.counts["watchdog_stops"] == 0 and len(node.pub.sent) == 1
    sim_now[0] = 10.4                    # the node's /clock ran on, but not past the frame's
    node._watchdog()                     # stamp by 0.5 s
    assert node.counts["watchdog_stops"] == 0
    node._on_image(_frame(50, stamp=10.45))
    sim_now[0] = 10.0                    # its copy of /clock lags behind the frames
    node._watchdog()
    sim_now[0] = 10.9                    # then catches up at once: 0.45 s past the last frame
    node._watchdog()
    assert node.counts["watchdog_stops"] == 0 and len(node.pub.sent) == 2
    sim_now[0] = 11.0                    # the sim clock ran on 0.55 s without a frame
    node._watchdog()
    assert node.counts["watchdog_stops"] == 1 and node.pub.sent[-1] == (0.0, 0.0, 0.0)
    on_wall, _ = _racing_node(_Raising(), watchdog=0.5)
    on_wall._last_valid = later - 1.0
    on_wall._watchdog()                                              # the wall clock: a stop
    assert on_wall.counts["watchdog_stops"] == 1


def test_lock_step_waits_for_a_slow_agent_that_is_still_connected():
    """Under load an answer can come after --lockstep-timeout: taken for the next frame's, the
    run went another way. While the agent is connected the simulator waits on for it."""
    import threading

    from linefollow.ros.simnode import SimNode

    def sim(connected: bool):
        fake = SimpleNamespace(opts=SimpleNamespace(lockstep_timeout=0.05), cmd_count=0,
                               cond=threading.Condition(), rospy=SimpleNamespace(is_shutdown=lambda: False),
                               counts={"lockstep_timeouts": 0, "lockstep_late": 0},
                               _agent_connected=lambda: connected, _go_on=lambda: True)

        def answer():
            with fake.cond:
                fake.cmd_count += 1
                fake.cond.notify_all()
        return fake, threading.Timer(0.4, answer)

    slow, timer = sim(connected=True)
    timer.start()
    SimNode._await_answer(slow, 0)
    assert slow.cmd_count == 1 and slow.counts == {"lockstep_timeouts": 0, "lockstep_late": 1}
    gone, timer = sim(connected=False)
    timer.start()
    SimNode._await_answer(gone, 0)
    assert gone.cmd_count == 0 and gone.counts["lockstep_timeouts"] == 1
    timer.join()


def test_a_first_frame_waits_for_encoders_only_while_someone_publishes_them():
    from linefollow.ros.node import Encoders

    enc = Encoders(wait_s=30.0)
    t0 = time.perf_counter()
    assert enc.at(0.0, publishing=False) is None
    assert time.perf_counter() - t0 < 5.0
