"""The ROS 1 layer: conversions and the online learner (always), and integration tests against a
real roscore started here (skipped when rospy / roscore are not installed)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from linefollow import policies
from linefollow.ros.harness import RosMaster, default_sigint, ros_available

from .conftest import FRAMES, need_shared

REPO = Path(__file__).resolve().parents[1]
ROS_WHY = ros_available()
needs_ros = pytest.mark.skipif(ROS_WHY is not None, reason=ROS_WHY or "")
LEARN_EPISODES = int(os.environ.get("LINEFOLLOW_ROS_EPISODES", "1000"))


# -- without ROS ------------------------------------------------------------------------------------


def test_stopping_a_reaped_process_spares_the_process_that_has_its_pid_now():
    """RosMaster.stop of a process reaped before (fixture teardown, a test's own stop) sent
    SIGKILL to its pid's group: with pids reused, another test's node. Here the reaped one's
    pid is made that of a live session leader, as a reuse would."""
    gone = subprocess.Popen(["true"], start_new_session=True)
    gone.wait()
    other = subprocess.Popen(["sleep", "30"], start_new_session=True)
    try:
        gone.pid = other.pid
        RosMaster.stop(gone, timeout=0.0)
        time.sleep(0.2)
        assert other.poll() is None
    finally:
        other.kill()
        other.wait()


def test_importing_the_ros_cli_does_not_import_rospy():
    code = ("import sys, linefollow.ros.cli, linefollow.ros.replay, linefollow.cli.app as c; "
            "c.build_parser(); print('rospy' in sys.modules, 'torch' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]


def test_without_rospy_one_clear_error_line(tmp_path):
    code = """
import sys
class Block:
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in ('rospy', 'rosgraph', 'geometry_msgs', 'sensor_msgs'):
            raise ImportError('No module named ' + name)
sys.meta_path.insert(0, Block())
from linefollow.cli.app import main
sys.exit(main(['ros', 'learn', '--episodes', '1', '--out', sys.argv[1]]))
"""
    out = subprocess.run([sys.executable, "-c", code, str(tmp_path / "run")], capture_output=True,
                         text=True)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "make ros-deps" in lines[0], out.stderr
    assert not (tmp_path / "run").exists()


def test_online_learner_is_the_core_algorithm(race_city):
    from linefollow.config import QLearningConfig
    from linefollow.engines.core.simulator import Simulator
    from linefollow.learners.online import OnlineLearner
    from linefollow.learners.qlearning import train_qlearning

    cfg = QLearningConfig(episodes=200, max_steps=300)
    ref = train_qlearning(race_city, cfg, seed=5)
    sim = Simulator(race_city, 1, max_steps=None)
    learner = OnlineLearner(cfg, seed=5)
    frame = sim.reset()
    while not learner.done:
        d = learner.step(int(frame.state[0]))
        frame = sim.reset() if d.end else sim.step(np.array([d.action]))
    assert np.array_equal(learner.table.q, ref.table.q)
    assert [e.steps for e in learner.episodes] == [e.steps for e in ref.episodes]
    assert [e.end for e in learner.episodes] == [e.end for e in ref.episodes]


def test_online_learner_rules():
    from linefollow.config import QLearningConfig
    from linefollow.learners.online import OnlineLearner
    from linefollow.world.actions import STOP

    lr = OnlineLearner(QLearningConfig(episodes=2, max_steps=3), seed=0)
    assert lr.step(7).waiting                      # no episode starts on a lost line
    assert not lr.table.q.any()
    a = lr.step(3).action                          # first action: nothing updated yet
    assert 0 <= a < 7 and not lr.table.q.any()
    d = lr.step(7)                                 # lost: terminal, reward only
    assert d.end == "lost" and d.action == STOP
    assert lr.table.q[3, a] == pytest.approx(0.8 * -1000)
    lr.step(3), lr.step(3), lr.step(3)
    d = lr.step(3)                                 # third step: truncated
    assert d.end == "truncated" and lr.done
    assert [e.steps for e in lr.episodes] == [1, 3]


def _img(encoding, data, h, w, step):
    from types import SimpleNamespace

    return SimpleNamespace(encoding=encoding, data=data, height=h, width=w, step=step)


def test_image_conversion_and_malformed_images():
    from linefollow.ros.convert import MalformedImage, image_row, row_state
    from linefollow.world.perception import line_state

    rng = np.random.default_rng(0)
    for h, w in [(1, 50), (480, 640), (3, 7)]:
        rgb = rng.integers(0, 256, size=(h, w, 3), dtype=np.uint8)
        rgb[h // 2, w // 3:w // 2] = 10
        want = line_state(rgb)
        assert row_state(image_row(_img("rgb8", rgb.tobytes(), h, w, 3 * w))) == want
        bgr = rgb[..., ::-1].copy()
        assert np.array_equal(image_row(_img("bgr8", bgr.tobytes(), h, w, 3 * w)), rgb[h // 2])
        grey = rgb.max(axis=-1)
        padded = np.zeros((h, w + 5), np.uint8)
        padded[:, :w] = grey
        assert row_state(image_row(_img("mono8", padded.tobytes(), h, w, w + 5))) == line_state(grey)
        # rosbags gives numpy arrays
        assert row_state(image_row(_img("mono8", grey.ravel(), h, w, w))) == line_state(grey)
    for bad, kind in [(_img("yuv422", bytes(100), 1, 50, 100), "encoding:yuv422"),
                      (_img("rgb8", bytes(100), 1, 50, 100), "step"),
                      (_img("mono8", bytes(60), 2, 50, 50), "data"),
                      (_img("rgb8", b"", 0, 0, 0), "size")]:
        with pytest.raises(MalformedImage) as exc:
            image_row(bad)
        assert exc.value.kind == kind


def test_wheel_velocities_from_joint_states_and_malformed_ones():
    from types import SimpleNamespace as Msg

    from linefollow.ros.convert import MalformedJointState, wheel_velocities
    from linefollow.ros.params import WHEEL_JOINTS

    msg = Msg(name=["caster", "left_wheel_joint", "right_wheel_joint"], velocity=[9.0, 2.5, 3.5])
    assert wheel_velocities(msg, WHEEL_JOINTS).tolist() == [3.5, 2.5]     # (right, left)
    for bad in (Msg(name=["left_wheel_joint"], velocity=[1.0]),
                Msg(name=list(WHEEL_JOINTS), velocity=[1.0]),
                Msg(name=list(WHEEL_JOINTS), velocity=[1.0, float("nan")])):
        with pytest.raises(MalformedJointState):
            wheel_velocities(bad, WHEEL_JOINTS)


def test_twist_conventions():
    from linefollow.ros.convert import TwistConvention, quaternion_to_yaw, yaw_to_quaternion

    w = TwistConvention("wheels")
    assert w.to_twist(17.1, 12.9) == (17.1, 12.9, 0.0)
    assert w.to_wheels(17.1, 12.9, 5.0) == (17.1, 12.9)
    d = TwistConvention("diff-drive")
    lx, ly, az = d.to_twist(17.0, 13.0)
    assert lx == pytest.approx(0.04 * 15.0) and ly == 0.0 and az == pytest.approx(0.04 * 4 / 0.168)
    assert d.to_wheels(lx, ly, az) == pytest.approx((17.0, 13.0))
    assert TwistConvention("diff-drive", scale=0.5).to_twist(15, 15)[0] == pytest.approx(0.3)
    for yaw in (0.0, 1.0, -2.5, 3.1):
        assert quaternion_to_yaw(*yaw_to_quaternion(yaw)) == pytest.approx(yaw)


def _write_bag(path: Path, rows: list[np.ndarray], encoding="rgb8"):
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC)
    Image, Header = ts.types["sensor_msgs/msg/Image"], ts.types["std_msgs/msg/Header"]
    Time, Twist, Vector3 = (ts.types[n] for n in ("builtin_interfaces/msg/Time",
                                                  "geometry_msgs/msg/Twist",
                                                  "geometry_msgs/msg/Vector3"))
    with Writer(path) as w:
        ci = w.add_connection("/camera/image_raw", Image.__msgtype__, typestore=ts)
        ct = w.add_connection("/cmd_vel", Twist.__msgtype__, typestore=ts)
        for i, row in enumerate(rows):
            t_ns = 10**9 + i * 71_428_571
            data = np.repeat(row[..., None], 3, axis=-1) if encoding == "rgb8" else row
            img = Image(header=Header(seq=i, stamp=Time(sec=t_ns // 10**9, nanosec=t_ns % 10**9),
                                      frame_id="camera"), height=row.shape[0], width=row.shape[1],
                        encoding=encoding, is_bigendian=0, step=data.strides[0],
                        data=np.ascontiguousarray(data).ravel())
            w.write(ci, t_ns, ts.serialize_ros1(img, Image.__msgtype__))
            tw = Twist(linear=Vector3(x=float(i), y=0.0, z=0.0), angular=Vector3(x=0.0, y=0.0, z=0.0))
            w.write(ct, t_ns + 1000, ts.serialize_ros1(tw, Twist.__msgtype__))


def test_replay_a_bag(tmp_path, capsys):
    pytest.importorskip("rosbags")
    from linefollow.cli.app import main
    from linefollow.ros.latency import distinct_table, synthetic_images

    rows = synthetic_images()
    bag = tmp_path / "frames.bag"
    _write_bag(bag, rows)
    distinct_table().save(tmp_path / "q.npy")
    assert main(["replay", str(bag), "--q-table", str(tmp_path / "q.npy"), "--json"]) == 0
    recs = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [r["state"] for r in recs] == list(range(8))
    assert [r["action"] for r in recs] == [0, 1, 2, 3, 4, 5, 6, 7]
    assert [r["recorded_cmd"][0] for r in recs] == [float(i) for i in range(8)]
    assert main(["replay", str(bag), "--policy", "hand"]) == 0
    assert main(["replay", str(tmp_path / "missing.bag")]) == 2


# -- against a real roscore --------------------------------------------------------------------------


@pytest.fixture
def ros(node_kernels):
    if ROS_WHY:
        pytest.skip(ROS_WHY)
    m = RosMaster()
    with m:
        yield m
    m.cleanup()


def with_faults(env: dict, **faults: str) -> dict:
    """``env`` with tests/ros_faults on PYTHONPATH and its faults set: ``lose_interrupt="1"``
    sets LINEFOLLOW_TEST_LOSE_INTERRUPT=1 (the faults are described in that folder)."""
    path = os.pathsep.join(filter(None, [str(Path(__file__).parent / "ros_faults"),
                                         env.get("PYTHONPATH")]))
    return dict(env, PYTHONPATH=path, **{f"LINEFOLLOW_TEST_{k.upper()}": v for k, v in faults.items()})


def _wait(proc, timeout, m, what):
    try:
        return proc.wait(timeout)
    except subprocess.TimeoutExpired:
        pytest.fail(f"{what} did not finish in {timeout} s:\n{m.output(proc)[-3000:]}")


@needs_ros
@pytest.mark.ros
@pytest.mark.slow
def test_learn_over_ros_then_drive_three_laps(ros, race_city, tmp_path):
    """Sim node + learning node over a real roscore (sim time, lock-step): the learned table is
    exactly what `linefollow train` learns in-process, and it drives 3 laps."""
    from linefollow.config import QLearningConfig
    from linefollow.driving.drive import drive
    from linefollow.learners.qlearning import train_qlearning
    from linefollow.learners.qtable import QTable
    from linefollow.policies import QTablePolicy
    from linefollow.tools.plotting import _read_csv

    out = tmp_path / "run"
    t0 = time.perf_counter()
    sim = ros.spawn(["ros", "sim", "--use-sim-time", "--stats", str(tmp_path / "sim.json")], "sim")
    learner = ros.spawn(["ros", "learn", "--use-sim-time", "--episodes", str(LEARN_EPISODES),
                         "--seed", "0", "--out", str(out)], "learn")
    rc = _wait(learner, 600, ros, "ros learn")
    wall = time.perf_counter() - t0
    assert rc == 0, ros.output(learner)[-3000:]
    ros.stop(sim)
    records = json.loads((out / "records.json").read_text())
    sim_stats = json.loads((tmp_path / "sim.json").read_text())
    print(f"\nlearned {records['episodes']} episodes ({records['steps']} steps) over ROS in "
          f"{records['learning_time_s']:.1f} s ({wall:.1f} s with start-up); sim {sim_stats}; "
          "node " + str({k: records.get(k) for k in ("frames", "not_ready", "stale_skipped",
                                                       "watchdog_stops", "clock_jumps")}))
    assert records["episodes"] == LEARN_EPISODES and not records["interrupted"]
    assert records["malformed"] == 0 and records["reset_failures"] == 0
    for f in ("q_table.npy", "q_table.txt", "episodes.csv", "config.json"):
        assert (out / f).is_file()
    table = QTable.load(out / "q_table.npy")
    rep = drive(race_city, QTablePolicy(table), laps=3)
    print(rep.summary())
    assert rep.laps_completed == 3
    # Lock-step: every frame answered exactly once (the start-up too), so the run is deterministic.
    # (the frame published after the learner's last answer waits out its timeout when stopping
    # the sim takes longer than that on a loaded machine: at most that one)
    assert sim_stats["lockstep_timeouts"] <= 1
    assert sim_stats["commands"] >= sim_stats["frames"] - 1
    ref = train_qlearning(race_city, QLearningConfig(episodes=LEARN_EPISODES), seed=0)
    assert _read_csv(out / "episodes.csv")["ret"].tolist() == [e.ret for e in ref.episodes]
    assert np.array_equal(table.q, ref.table.q)
    assert records["steps"] == ref.steps


def _feed(ros, tmp_path, args, node_args, name, timeout=300):
    stats = tmp_path / f"{name}-node.json"
    node = ros.spawn(["ros", "drive", *node_args, "--reset", "none", "--stats", str(stats)],
                     f"{name}-node")
    out = tmp_path / f"{name}.json"
    feeder = ros.spawn(["feed", *args, "--out", str(out)], f"{name}-feed",
                       python_module="linefollow.ros.latency")
    rc = _wait(feeder, timeout, ros, "feeder")
    assert rc == 0, ros.output(feeder)[-2000:] + ros.output(node)[-2000:]
    assert node.poll() is None, "the node died: " + ros.output(node)[-3000:]
    ros.stop(node)
    return json.loads(out.read_text()), json.loads(stats.read_text()), ros.output(node)


@needs_ros
@pytest.mark.ros
@pytest.mark.shared
@pytest.mark.slow
@pytest.mark.parametrize("subdir,encoding,stride", [("row-50x1-mono", "mono8", 1),
                                                    ("full-round-640x480-rgb", "rgb8", 1),
                                                    ("full-round-640x480-rgb", "bgr8", 5)])
def test_drive_answers_every_gazebo_frame(ros, tmp_path, subdir, encoding, stride):
    """Real Gazebo frames as sensor_msgs/Image: for every frame the Twist of the policy's action
    for that frame's line state; malformed images are skipped; the watchdog stops the robot."""
    from linefollow.config import ActionConfig
    from linefollow.ros.latency import distinct_table
    from linefollow.world.actions import wheel_table

    frames_dir = need_shared(FRAMES / subdir)
    table = tmp_path / "q.npy"
    distinct_table().save(table)
    res, stats, log = _feed(ros, tmp_path, ["--dir", str(frames_dir), "--stride", str(stride),
                                            "--rate", "0", "--encoding", encoding,
                                            "--malformed-every", "97", "--idle", "1.0"],
                            ["--q-table", str(table), "--watchdog", "0.5"], "gazebo")
    wheels = wheel_table(ActionConfig())
    frames = res["frames"]
    n = len(sorted(frames_dir.iterdir())[::stride])
    assert len(frames) == n
    states = np.array([f["state"] for f in frames])
    assert len(set(states)) >= 5, np.bincount(states)           # sensible, varied states
    for f in frames:
        assert f["twist"] is not None, f
        want = wheels[distinct_table().greedy(np.array([f["state"]]))[0]]
        assert f["twist"] == pytest.approx([want[0], want[1], 0.0], abs=0), f
    assert res["malformed_sent"] > 0 and res["malformed_answered"] == 0
    assert stats["malformed"] == res["malformed_sent"]
    # every frame answered once: the feeder's warm-up (some while the node was starting) + ours
    assert stats["frames"] + stats["not_ready"] == n + res["warmup_answered"]
    assert log.count("skipping malformed image") == min(4, res["malformed_sent"]), log  # once per kind
    assert [0.0, 0.0, 0.0] in [list(t) for t in res["idle_twists"]]   # watchdog stop
    assert stats["watchdog_stops"] >= 1


@needs_ros
@pytest.mark.ros
def test_drive_diff_drive_convention_and_latency_figures(ros, tmp_path):
    from linefollow.ros.convert import TwistConvention
    from linefollow.ros.latency import _expected_ok, distinct_table

    table = tmp_path / "q.npy"
    distinct_table().save(table)
    res, stats, _ = _feed(ros, tmp_path, ["--synthetic", "--frames", "80", "--rate", "200"],
                          ["--q-table", str(table), "--twist", "diff-drive"], "dd")
    conv = TwistConvention("diff-drive")
    for f in res["frames"]:
        right, left = conv.to_wheels(*f["twist"])
        assert _expected_ok(f["state"], (right, left, 0.0)), f
    lat = np.array([f["latency_ms"] for f in res["frames"]])
    assert len(lat) == 80 and np.all(np.isfinite(lat)) and np.all(lat > 0)   # timing: make bench


@needs_ros
@pytest.mark.ros
def test_latency_run():
    from linefollow.ros.latency import run

    r = run(frames=120, rate_hz=60)
    print(f"\nlatency at 60 Hz: {r}")
    assert r["answered"] == 120 and r["correct"] == 120
    assert 0 < r["median_ms"] <= r["p99_ms"] <= r["max_ms"]   # the figures: make bench


_CLIENT = r"""
import json, sys, time, threading
import rospy
from geometry_msgs.msg import Pose, Twist
from nav_msgs.msg import Odometry
from sensor_msgs.msg import Image
from std_srvs.srv import Empty
from linefollow.ros.gazebo_msgs.msg import ModelState
from linefollow.ros.gazebo_msgs.srv import SetModelState
rospy.init_node("client", disable_signals=True)
odom, imgs = [], []
rospy.Subscriber("/odom", Odometry, lambda m: odom.append(m), queue_size=None)
rospy.Subscriber("/camera/image_raw", Image, lambda m: imgs.append(m), queue_size=None)
pub = rospy.Publisher("/cmd_vel", Twist, queue_size=None)
rospy.wait_for_service("/gazebo/set_model_state", 20)
set_state = rospy.ServiceProxy("/gazebo/set_model_state", SetModelState)
out = {}
p = Pose(); p.position.x, p.position.y, p.position.z = 1.0, 2.0, -0.0298790967155
p.orientation.w = 1.0
out["wrong_model"] = set_state(ModelState(model_name="nope", pose=p, twist=Twist(), reference_frame="world")).success
r = set_state(ModelState(model_name="three_pi", pose=p, twist=Twist(), reference_frame="world"))
out["set"] = [r.success, r.status_message]
time.sleep(0.5)
out["after_set"] = [odom[-1].pose.pose.position.x, odom[-1].pose.pose.position.y]
t = Twist(); t.linear.x, t.linear.y = 15.0, 15.0
while pub.get_num_connections() < 1: time.sleep(0.01)
pub.publish(t)
time.sleep(1.0)
out["after_drive"] = [odom[-1].pose.pose.position.x, odom[-1].pose.pose.position.y, odom[-1].twist.twist.linear.x]
pub.publish(Twist())   # the command is held (plugin semantics): stop first
time.sleep(0.2)
rospy.ServiceProxy("/gazebo/reset_world", Empty)()
time.sleep(0.5)
out["after_reset_world"] = [odom[-1].pose.pose.position.x, odom[-1].pose.pose.position.y]
stamps = [m.header.stamp.to_sec() for m in imgs]
out["rate"] = (len(stamps) - 1) / (stamps[-1] - stamps[0])
out["image"] = [imgs[-1].encoding, imgs[-1].width, imgs[-1].height, imgs[-1].step, len(imgs[-1].data)]
print(json.dumps(out))
"""


@needs_ros
@pytest.mark.ros
def test_sim_node_services_odometry_and_record_replay(ros, tmp_path, race_city):
    """The sim in real time: set_model_state / reset_world / odom / camera rate; a bag recorded
    with `linefollow ros record` replays offline."""
    sim = ros.spawn(["ros", "sim"], "sim-rt")
    bag = tmp_path / "run.bag"
    rec = ros.spawn(["ros", "record", "--out", str(bag), "--duration", "4"], "record")
    out = subprocess.run([sys.executable, "-c", _CLIENT], env=ros.env, capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0, out.stderr[-3000:]
    r = json.loads(out.stdout.strip().splitlines()[-1])
    assert r["wrong_model"] is False
    assert r["set"] == [True, "SetModelState: set model state done"]
    assert r["after_set"] == pytest.approx([1.0, 2.0])
    assert r["after_drive"][0] > 1.2 and r["after_drive"][1] == pytest.approx(2.0, abs=1e-6)
    assert r["after_drive"][2] == pytest.approx(0.6)
    start = race_city.start_poses[0]
    assert r["after_reset_world"] == pytest.approx([start.x, start.y])
    assert r["rate"] == pytest.approx(14.0, rel=0.1)
    assert r["image"] == ["rgb8", 50, 1, 150, 150]
    _wait(rec, 30, ros, "ros record")
    ros.stop(sim)
    assert bag.is_file(), ros.output(rec)
    from linefollow.cli.app import main

    assert main(["replay", str(bag), "--limit", "20"]) == 0


_ECHO = r"""
import rospy
from geometry_msgs.msg import Twist
rospy.init_node("echo", anonymous=True, disable_signals=True)
def cb(m):
    print("twist,%r,%r,%r,%r,%r,%r" % (m.linear.x, m.linear.y, m.linear.z, m.angular.x,
                                       m.angular.y, m.angular.z), flush=True)
rospy.Subscriber("/cmd_vel", Twist, cb, queue_size=None)
rospy.spin()
"""


@needs_ros
@pytest.mark.ros
def test_ctrl_c_saves_and_stops(ros, tmp_path):
    """Ctrl-C while learning: the table is saved, the robot gets a zero Twist."""
    sim = ros.spawn(["ros", "sim", "--use-sim-time"], "sim")
    out = tmp_path / "run"
    learner = ros.spawn(["ros", "learn", "--use-sim-time", "--episodes", "100000", "--out",
                         str(out), "--log-every", "50"], "learn")
    deadline = time.monotonic() + 60
    while "episode 50/" not in ros.output(learner) and time.monotonic() < deadline:
        assert learner.poll() is None, ros.output(learner)
        time.sleep(0.1)
    # The echo writes to a file: a pipe read only at the end fills up (64 KiB) and blocks it.
    echo_log = open(tmp_path / "echo.txt", "w")
    echo = subprocess.Popen([sys.executable, "-c", _ECHO], env=ros.env,
                            stdout=echo_log, stderr=subprocess.DEVNULL, text=True,
                            start_new_session=True, preexec_fn=default_sigint)
    try:
        time.sleep(1.5)
        ros.stop(sim)          # sim time stands still: no watchdog stop, the shutdown's stop
        time.sleep(1.0)
        rc = RosMaster.stop(learner)
        time.sleep(0.5)
    finally:
        RosMaster.stop(echo)
        echo_log.close()
    lines = [ln for ln in (tmp_path / "echo.txt").read_text().splitlines()
             if ln.startswith("twist,")]
    assert rc == 130, ros.output(learner)[-3000:]
    records = json.loads((out / "records.json").read_text())
    assert records["interrupted"] and records["episodes"] >= 50
    assert np.load(out / "q_table.npy").any()
    # under sim time the watchdog counts the simulator's seconds: a stopped simulator moves
    # nothing, and a stop on the wall clock would be an unasked-for Twist in lock-step
    assert records["watchdog_stops"] == 0
    last = [float(v) for v in lines[-1].split(",")[1:7]]
    assert last == [0.0] * 6, (lines[-5:], len(lines), ros.output(learner)[-1500:])


@needs_ros
@pytest.mark.ros
def test_roslaunch_learn(ros, tmp_path):
    """The launch file starts the sim and the learner; roslaunch ends when the learner is done."""
    env = dict(ros.env, ROS_PACKAGE_PATH=str(REPO / "src" / "linefollow" / "ros"),
               LINEFOLLOW_PYTHON=sys.executable)
    out = tmp_path / "run"
    p = subprocess.Popen(["roslaunch", "--wait", "linefollow", "learn.launch", "episodes:=30",
                          f"out:={out}", "output:=log"], env=env, stdout=subprocess.PIPE,
                         stderr=subprocess.STDOUT, text=True, start_new_session=True,
                         preexec_fn=default_sigint)
    try:
        text, _ = p.communicate(timeout=120)
    except subprocess.TimeoutExpired:
        ros.dump_stacks()     # the nodes' stderr is roslaunch's: their stacks come in `text`
        RosMaster.stop(p)
        text, _ = p.communicate()
        pytest.fail("roslaunch did not end:\n" + text[-8000:])
    assert (out / "q_table.npy").is_file(), text[-3000:]
    assert json.loads((out / "records.json").read_text())["episodes"] == 30


@needs_ros
@pytest.mark.ros
def test_learn_against_a_free_running_world(ros, tmp_path):
    """Like Gazebo: the world does not wait for the agent (sim time at 8x real time); resets,
    stale frames and the step limit still work."""
    sim = ros.spawn(["ros", "sim", "--use-sim-time", "--no-lockstep", "--real-time-factor", "8"],
                    "sim-free")
    out = tmp_path / "run"
    learner = ros.spawn(["ros", "learn", "--use-sim-time", "--episodes", "25", "--max-steps", "40",
                         "--out", str(out), "--settle-frames", "1"], "learn-free")
    rc = _wait(learner, 120, ros, "ros learn")
    ros.stop(sim)
    assert rc == 0, ros.output(learner)[-3000:]
    rec = json.loads((out / "records.json").read_text())
    assert rec["episodes"] == 25 and rec["reset_failures"] == 0
    assert rec["stale_skipped"] >= 25            # at least the settle frame after every reset
    rows = [line.split(",") for line in (out / "episodes.csv").read_text().splitlines()[1:]]
    steps = {int(r[2]) for r in rows if r[6] == "truncated"}
    assert steps == {40}, rows                   # the step limit ended some, each at 40 steps
    assert max(int(r[2]) for r in rows) <= 40    # and none ran longer


def test_synthetic_rows_show_each_line_state_or_refuse_the_width():
    from linefollow.common.errors import LinefollowError
    from linefollow.ros.latency import synthetic_images
    from linefollow.world.perception import line_state

    assert [line_state(r) for r in synthetic_images(50)] == list(range(8))
    with pytest.raises(LinefollowError, match="--width 20: too narrow"):
        synthetic_images(20)


def _cem_reference(model: Path, frames: int, sim_cfg, encoders: bool, starting: int = 0):
    """The final pose of ``frames`` frames of ``model`` driven in-process as ``ros drive
    --reset none`` drives it (a stop on the lost state), with or without encoder readings;
    the first ``starting`` frames came while the node was starting and got a stop."""
    from linefollow.engines.core.simulator import Simulator
    from linefollow.world.perception import LOST
    from linefollow.world.track import race_city

    policy = policies.model_policy(model, sim_cfg)
    sim = Simulator(race_city(), 1, sim_cfg, max_steps=None)
    frame = sim.reset()
    for _ in range(starting):
        frame = sim.step_wheels(np.zeros((1, 2)))
    for _ in range(frames - 1 - starting):
        if not encoders:
            frame.wheel_speeds = None
        cmd = np.asarray(policy.wheels(frame), dtype=np.float64).reshape(1, 2)
        frame = sim.step_wheels(np.zeros((1, 2)) if frame.state[0] == LOST else cmd)
    return [float(sim.x[0]), float(sim.y[0]), float(sim.yaw[0])]


@needs_ros
@pytest.mark.ros
@pytest.mark.slow
def test_drive_gives_the_race_model_the_encoders_of_each_frame(ros, tmp_path):
    """`ros sim` publishes sensor_msgs/JointState before each frame; `ros drive --model` hands
    a model that reads encoders the reading of that frame: in lock-step the robot ends exactly
    where the in-process drive with encoders ends it (with the friction circle, where encoders
    and commands differ most), not where a drive on its commands alone does."""
    pytest.importorskip("torch")
    from linefollow.cli.app import main
    from linefollow.config import PhysicsConfig, SimConfig

    run = tmp_path / "race"
    assert main(["train", "--preset", "race", "--seed", "0", "--out", str(run), "--quiet",
                 "--cem-generations", "3", "--cem-population", "8", "--cem-tracks", "race_city",
                 "--cem-horizon-s", "3", "--cem-circle-horizon-s", "3", "--cem-select", "0"]) == 0
    frames = 120
    stats = tmp_path / "sim.json"
    sim = ros.spawn(["ros", "sim", "--use-sim-time", "--friction-circle", "--max-frames",
                     str(frames), "--stats", str(stats)], "sim-enc")
    node_stats = tmp_path / "node.json"
    node = ros.spawn(["ros", "drive", "--use-sim-time", "--model", str(run / "model.pt"),
                      "--friction-circle", "--reset", "none", "--stats", str(node_stats)],
                     "drive-enc")
    assert _wait(sim, 120, ros, "ros sim") == 0, ros.output(sim)[-3000:]
    ros.stop(node)
    s, n = json.loads(stats.read_text()), json.loads(node_stats.read_text())
    assert s["lockstep_timeouts"] == 0 and s["frames"] == frames, s
    assert n["joint_states"] >= frames - 1 and n["malformed_joint_states"] == 0, n
    sim_cfg = SimConfig(physics=PhysicsConfig(friction_circle=True))
    # frames that came before the node was ready were answered with a stop (node.py)
    starting = n["not_ready"]
    with_enc = _cem_reference(run / "model.pt", frames, sim_cfg, True, starting)
    without = _cem_reference(run / "model.pt", frames, sim_cfg, False, starting)
    assert s["final_pose"] == with_enc
    assert with_enc != without


def test_encoders_wait_for_a_frame_s_own_reading_once_stamps_match():
    """node.Encoders: a reading stamped like its frame -- even one that comes after the frame
    -- makes later frames wait for theirs; readings on their own clock are never waited for."""
    import threading

    from linefollow.ros.node import Encoders

    enc = Encoders(wait_s=5.0)
    first = threading.Timer(0.05, enc.update, (np.array([1.0, 1.0]), 0.0))
    first.start()
    assert enc.at(0.0).tolist() == [1.0, 1.0]      # the first frame waited for its reading
    later = threading.Timer(0.05, enc.update, (np.array([2.0, 2.0]), 0.1))
    later.start()
    assert enc.at(0.1).tolist() == [2.0, 2.0]      # waited for frame 1's own reading
    other = Encoders(wait_s=5.0)
    other.update(np.array([3.0, 3.0]), 0.013)      # its own clock
    t0 = time.perf_counter()
    assert other.at(0.1).tolist() == [3.0, 3.0] and other.at(0.2).tolist() == [3.0, 3.0]
    assert time.perf_counter() - t0 < 1.0          # never waited its 5 s
    starting = Encoders(wait_s=5.0)
    starting.update(np.array([4.0, 4.0]), 0.0)
    starting.note(0.0)                             # a frame answered while the node started
    later = threading.Timer(0.05, starting.update, (np.array([5.0, 5.0]), 0.1))
    later.start()
    assert starting.at(0.1).tolist() == [5.0, 5.0]  # the first decided frame waits for its own


class _Link:
    """rospy's Publisher or Subscriber as the node sees it: a connection count, and messages
    that reach nobody while there is no connection."""

    def __init__(self, name, *args, **kwargs):
        self.resolved_name, self.connections, self.sent = name, 0, []

    def get_num_connections(self):
        return self.connections

    def publish(self, msg):
        if self.connections:
            self.sent.append(msg)


@needs_ros
def test_a_frame_that_came_before_the_command_link_is_answered_once_it_is_up():
    """The simulator's end of /cmd_vel counts the connection a moment before the agent's end:
    the stop that answered a frame in between went to nobody, and the lock-step simulator
    waited 120 s for it (roslaunch tests that timed out). start() answers it when linked."""
    import types

    from sensor_msgs.msg import Image

    from linefollow.ros.node import AgentNode, GreedyBrain, NodeOptions

    links = []
    fake = types.SimpleNamespace(Publisher=lambda *a, **k: links.append(_Link(*a)) or links[-1],
                                 Subscriber=_Link, logwarn=print, loginfo=print,
                                 is_shutdown=lambda: False)
    node = AgentNode(fake, NodeOptions(reset="none"), GreedyBrain(None, np.zeros((5, 2))))
    frame = Image(height=1, width=50, encoding="mono8", step=50, data=bytes(50))
    node._on_image(frame)             # while starting, before the agent's end is linked
    cmd = links[0]
    assert cmd.sent == []
    cmd.connections = 1
    node.start()
    assert len(cmd.sent) == 1         # the owed answer, once
    node.ready = False
    node._on_image(frame)
    assert len(cmd.sent) == 2         # linked: answered at once


@needs_ros
@pytest.mark.ros
def test_a_learner_whose_command_link_comes_late_still_learns(ros, tmp_path):
    """The race above, made wide with real nodes: the learner's publisher counts the simulator's
    connection 1 s late (tests/ros_faults). Before the fix the lock-step simulator waited its
    120 s patience for the lost answer to frame 0."""
    env = with_faults(ros.env, pub_link_delay="1.0")
    sim = ros.spawn(["ros", "sim", "--use-sim-time"], "sim-late")
    out = tmp_path / "run"
    learner = ros.spawn(["ros", "learn", "--use-sim-time", "--episodes", "20", "--out", str(out)],
                        "learn-late", env=env)
    rc = _wait(learner, 60, ros, "ros learn")
    ros.stop(sim)
    assert rc == 0, ros.output(learner)[-3000:]
    assert json.loads((out / "records.json").read_text())["episodes"] == 20


@needs_ros
@pytest.mark.ros
@pytest.mark.slow
def test_learn_over_ros_against_the_mujoco_engine(ros, race_city, tmp_path):
    """`ros sim --engine mujoco` serves the same topics and services in lock-step: a short
    learning run over ROS learns exactly what the same learner learns in-process against
    MuJoCo robots (every frame answered once, so nothing depends on timing)."""
    from linefollow.common.errors import LinefollowError
    from linefollow.config import QLearningConfig
    from linefollow.engines.mujoco.gl import mujoco_module
    from linefollow.engines.mujoco.simulator import MujocoSimulator
    from linefollow.learners.online import OnlineLearner
    from linefollow.learners.qtable import QTable

    try:
        mujoco_module()      # (it chooses the GL backend before mujoco is imported)
    except LinefollowError as exc:
        pytest.skip(str(exc))
    episodes, max_steps = 12, 200
    out = tmp_path / "run"
    sim = ros.spawn(["ros", "sim", "--engine", "mujoco", "--use-sim-time", "--stats",
                     str(tmp_path / "sim.json")], "sim-mujoco")
    learner = ros.spawn(["ros", "learn", "--use-sim-time", "--episodes", str(episodes),
                         "--max-steps", str(max_steps), "--seed", "3", "--out", str(out)],
                        "learn-mujoco")
    rc = _wait(learner, 300, ros, "ros learn")
    assert rc == 0, ros.output(learner)[-3000:] + ros.output(sim)[-3000:]
    ros.stop(sim)
    records = json.loads((out / "records.json").read_text())
    sim_stats = json.loads((tmp_path / "sim.json").read_text())
    assert records["episodes"] == episodes and records["reset_failures"] == 0
    assert sim_stats["lockstep_timeouts"] <= 1
    assert sim_stats["commands"] >= sim_stats["frames"] - 1
    ref = OnlineLearner(QLearningConfig(episodes=episodes, max_steps=max_steps), seed=3)
    mj = MujocoSimulator(race_city, 1, max_steps=None)
    frame = mj.reset()
    while not ref.done:
        d = ref.step(int(frame.state[0]))
        frame = mj.reset() if d.end else mj.step(np.array([d.action]))
    assert np.array_equal(QTable.load(out / "q_table.npy").q, ref.table.q)
    assert records["steps"] == sum(e.steps for e in ref.episodes)


def test_stopping_a_roscore_at_once_leaves_no_master_behind():
    """roslaunch starts rosmaster and rosout in sessions of their own: a roscore killed before
    it had stopped them (a loaded machine, a stop's timeout spent) left both running."""
    if ROS_WHY:
        pytest.skip(ROS_WHY)
    from linefollow.ros.harness import _descendants, _started

    m = RosMaster()
    with m:
        deadline = time.monotonic() + 60
        while len(_descendants(m.master.pid)) < 2 and time.monotonic() < deadline:
            time.sleep(0.1)            # rosout comes up after the master answers
        below = _descendants(m.master.pid)
        assert len(below) >= 2, below
        RosMaster.stop(m.master, timeout=0.0)     # no time to shut down: the SIGKILL path
        gone = time.monotonic() + 10
        while any(_started(p) == s for p, s in below) and time.monotonic() < gone:
            time.sleep(0.05)
        assert not [p for p, s in below if _started(p) == s]
    m.cleanup()


@needs_ros
def test_closing_a_master_leaves_no_process_of_its_ros_home():
    """roslaunch starts its nodes (and roscore its rosout) in sessions of their own: a rosout
    started just after the master answered, by a test skipped at once, kept running. The
    master waits for rosout, and closing it kills whatever still has its ROS_HOME."""
    import signal
    import xmlrpc.client

    m = RosMaster()
    with m:
        _, _, (_, subs, _) = xmlrpc.client.ServerProxy(m.uri).getSystemState("/test")
        assert "/rosout" in {t for t, _ in subs}      # up once the fixture has it
        stray = subprocess.Popen(["sleep", "60"], env=m.env, start_new_session=True)
    try:
        assert stray.wait(10) == -signal.SIGKILL
        assert m._processes() == []
    finally:
        if stray.poll() is None:
            stray.kill()
        m.cleanup()


@needs_ros
@pytest.mark.parametrize("signals,lost", [(("SIGTERM",), False), (("SIGTERM", "SIGHUP"), False),
                                          (("SIGINT",), True)])
def test_a_sigterm_to_ros_record_closes_the_bag(ros, tmp_path, signals, lost):
    """SIGTERM (or Ctrl-C) to `ros record` hands rosbag a SIGINT, and rosbag closes the bag;
    killed (subprocess.call's way) it left only an unindexed .bag.active. A second signal
    right after the first (a supervisor's, a closing terminal's) does not cut the closing short.
    ``lost``: the Ctrl-C's KeyboardInterrupt is lost (tests/ros_faults), the bag closed all the
    same."""
    import signal

    bag = tmp_path / "stopped.bag"
    env = with_faults(ros.env, lose_interrupt="1") if lost else ros.env
    rec = ros.spawn(["ros", "record", "--out", str(bag)], "record", env=env)
    active = Path(str(bag) + ".active")
    deadline = time.monotonic() + 120
    while not active.exists() and rec.poll() is None and time.monotonic() < deadline:
        time.sleep(0.1)
    assert active.exists(), ros.output(rec)[-2000:]
    for name in signals:                       # to linefollow alone, not to its group
        rec.send_signal(getattr(signal, name))
    assert _wait(rec, 60, ros, "ros record") == 0
    assert bag.exists() and not active.exists()
