"""Issue 12, ROS conventions, against a real roscore each: namespaces, TF, markers, the launch
wrapper, the catkin build, replay of every model type with pairing by receive time."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
import xmlrpc.client
from pathlib import Path

import numpy as np
import pytest

from linefollow.ros.harness import RosMaster, default_sigint

from .test_ros import _wait, _write_bag, needs_ros, ros  # noqa: F401 (the ros fixture)

pytestmark = [needs_ros, pytest.mark.ros]


def _topics(m) -> tuple[set, set, set]:
    code, _, (pubs, subs, srvs) = xmlrpc.client.ServerProxy(m.uri).getSystemState("/test")
    return {t for t, _ in pubs}, {t for t, _ in subs}, {s for s, _ in srvs}


# The waits below bound how long a node may take to show progress; they return as soon as it
# does. On a loaded machine (make test's two workers beside two busy processes) 100 episodes
# over ROS took more than 120 s, so each bound is stretched: only a hang reaches it.
WAIT_PATIENCE = 5.0


def _wait_for(cond, timeout, what):
    deadline = time.monotonic() + timeout * WAIT_PATIENCE
    while time.monotonic() < deadline:
        if cond():
            return
        time.sleep(0.1)
    pytest.fail(f"timed out waiting for {what}")


def test_two_robots_in_two_namespaces_learn_at_once(ros, tmp_path):
    """Relative names: two sims and two learners, /robot1/... and /robot2/..., one master."""
    procs = {}
    for r in ("robot1", "robot2"):
        env = dict(ros.env, ROS_NAMESPACE=r)
        procs[r] = (
            ros.spawn(["ros", "sim", "--lockstep", "--stats", str(tmp_path / f"{r}-sim.json")],
                      f"{r}-sim", env=env),
            ros.spawn(["ros", "learn", "--episodes", "3", "--max-steps", "15", "--out",
                       str(tmp_path / r)], f"{r}-learn", env=env))
    _wait_for(lambda: all("linefollow learn:" in ros.output(p[1]) for p in procs.values()), 60,
              "both learners")
    pubs, subs, srvs = _topics(ros)
    for r in procs:
        assert f"/{r}/camera/image_raw" in pubs and f"/{r}/cmd_vel" in pubs
        assert f"/{r}/camera/image_raw" in subs and f"/{r}/odom" in pubs
        assert {f"/{r}/gazebo/set_model_state", f"/{r}/gazebo/reset_world"} <= srvs
    assert "/camera/image_raw" not in pubs and "/cmd_vel" not in pubs
    for r, (sim, learner) in procs.items():
        assert _wait(learner, 120, ros, f"{r} learn") == 0, ros.output(learner)[-2000:]
        ros.stop(sim)
        rec = json.loads((tmp_path / r / "records.json").read_text())
        assert rec["episodes"] == 3 and rec["reset_failures"] == 0 and rec["resets"] >= 3
        assert json.loads((tmp_path / f"{r}-sim.json").read_text())["resets"] == rec["resets"]


_TF_CLIENT = r"""
import json, time
import rospy
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import MarkerArray
rospy.init_node("tfclient", disable_signals=True)
tf, static, odom, markers = [], [], [], []
rospy.Subscriber("/tf", TFMessage, lambda m: tf.extend(m.transforms), queue_size=None)
rospy.Subscriber("/tf_static", TFMessage, lambda m: static.extend(m.transforms), queue_size=None)
rospy.Subscriber("/odom", Odometry, lambda m: odom.append(m), queue_size=None)
rospy.Subscriber("/markers", MarkerArray, lambda m: markers.append(m), queue_size=None)
deadline = time.time() + 45   # the nodes may still be starting on a loaded machine
while time.time() < deadline and not (static and len(odom) >= 40 and any(
        k.ns == "path" for m in markers for k in m.markers)):
    time.sleep(0.1)
def xyzq(p, q):
    return [p.x, p.y, p.z, q.x, q.y, q.z, q.w]
by_stamp = {t.header.stamp.to_nsec(): t for t in tf}
pairs = [(xyzq(o.pose.pose.position, o.pose.pose.orientation),
          xyzq(by_stamp[o.header.stamp.to_nsec()].transform.translation,
               by_stamp[o.header.stamp.to_nsec()].transform.rotation))
         for o in odom if o.header.stamp.to_nsec() in by_stamp]
s = static[0]
m = markers[-1].markers
print(json.dumps({
    "static": [s.header.frame_id, s.child_frame_id] + xyzq(s.transform.translation, s.transform.rotation),
    "tf_frames": sorted({(t.header.frame_id, t.child_frame_id) for t in tf}),
    "odom_frames": sorted({(o.header.frame_id, o.child_frame_id) for o in odom}),
    "pairs": pairs, "n_odom": len(odom),
    "moved": abs(odom[-1].pose.pose.position.x - odom[0].pose.pose.position.x),
    "markers": [[k.ns, k.type, k.header.frame_id, len(k.points)] for k in m],
}))
"""


def test_tf_frames_consistent_with_odom_and_markers(ros, tmp_path, race_city):
    """/tf odom->base_link equals /odom at every stamp; /tf_static places the camera as
    CameraConfig says; the driver's markers show the track and the driven path."""
    from linefollow.config import CameraConfig
    from linefollow.ros.latency import distinct_table
    from linefollow.ros.tfmsgs import camera_offset

    table = tmp_path / "q.npy"
    distinct_table().save(table)
    ros.spawn(["ros", "sim"], "sim")
    ros.spawn(["ros", "drive", "--q-table", str(table), "--markers", "--reset", "none"], "drive")
    out = subprocess.run([sys.executable, "-c", _TF_CLIENT], env=ros.env, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-3000:]
    r = json.loads(out.stdout.strip().splitlines()[-1])
    cam = CameraConfig()
    (tx, ty, tz), q = camera_offset(cam)
    assert r["static"] == ["base_link", "camera", tx, ty, tz, *q]
    assert (tx, ty, tz) == (cam.forward_of_axle, 0.0, cam.height_above_ground)
    # the camera's x axis (optical axis) points forward and down by the pitch
    qx, qy, qz, qw = q
    axis = (1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy + qw * qz), 2 * (qx * qz - qw * qy))
    assert axis == pytest.approx((np.cos(cam.pitch), 0.0, -np.sin(cam.pitch)))
    assert r["tf_frames"] == [["odom", "base_link"]]
    assert r["odom_frames"] == [["odom", "base_link"]]
    assert r["n_odom"] >= 20 and len(r["pairs"]) >= r["n_odom"] - 2
    for o, t in r["pairs"]:
        assert o == t
    assert r["moved"] > 0.1                                  # the driver drove
    kinds = {k[0]: k for k in r["markers"]}
    assert kinds["track"][1:] == [4, "odom", len(race_city.line.points[::5]) + 1]  # LINE_STRIP
    assert kinds["path"][1:3] == [4, "odom"] and kinds["path"][3] >= 2


def _launch(ros, args, log: Path):
    env = dict(ros.env)
    env.pop("ROS_PACKAGE_PATH", None)
    env.pop("LINEFOLLOW_PYTHON", None)
    env["PATH"] = os.pathsep.join(p for p in env["PATH"].split(os.pathsep)
                                  if Path(p).resolve() != Path(sys.executable).parent.resolve())
    fh = open(log, "w")
    p = subprocess.Popen([sys.executable, "-m", "linefollow", "ros", "launch", *args], env=env,
                         stdout=fh, stderr=subprocess.STDOUT, start_new_session=True,
                         preexec_fn=default_sigint)
    fh.close()
    return p


def _has_param(m, name) -> bool:
    return xmlrpc.client.ServerProxy(m.uri).hasParam("/test", name)[2]


def test_launch_wrapper_learns_and_resets_use_sim_time(ros, tmp_path):
    """`linefollow ros launch learn` with no ROS_PACKAGE_PATH / LINEFOLLOW_PYTHON set."""
    out = tmp_path / "run"
    p = _launch(ros, ["learn", "episodes:=30", f"out:={out}", "output:=log"], tmp_path / "l.log")
    try:
        rc = p.wait(120)
    except subprocess.TimeoutExpired:
        ros.dump_stacks()     # into the nodes' logs, which the failure shows
        RosMaster.stop(p)
        pytest.fail("ros launch did not end:\n" + (tmp_path / "l.log").read_text()[-3000:])
    assert rc == 0, (tmp_path / "l.log").read_text()[-3000:]
    assert json.loads((out / "records.json").read_text())["episodes"] == 30
    assert not _has_param(ros, "/use_sim_time")


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_launch_wrapper_stops_cleanly(ros, tmp_path, sig):
    """A signal to the wrapper: the learner saves, every node ends, /use_sim_time is put back."""
    xmlrpc.client.ServerProxy(ros.uri).setParam("/test", "/use_sim_time", False)
    out = tmp_path / "run"
    log = tmp_path / "l.log"
    p = _launch(ros, ["learn", "episodes:=100000", f"out:={out}"], log)
    try:
        _wait_for(lambda: "episode 100/" in log.read_text() or p.poll() is not None, 120,
                  "100 episodes")
        os.kill(p.pid, sig)
        rc = p.wait(60)
    finally:
        RosMaster.stop(p)
    text = log.read_text()
    assert rc is not None, text[-3000:]
    rec = json.loads((out / "records.json").read_text())
    assert rec["interrupted"] and rec["episodes"] >= 100
    assert np.load(out / "q_table.npy").any()
    assert xmlrpc.client.ServerProxy(ros.uri).getParam("/test", "/use_sim_time")[2] is False
    pubs, _, _ = _topics(ros)
    assert not {"/camera/image_raw", "/cmd_vel", "/clock"} & pubs, pubs


@pytest.mark.skipif(shutil.which("catkin_make") is None, reason="catkin is not installed (apt "
                    "install catkin)")
def test_the_package_builds_in_a_catkin_workspace(tmp_path):
    from linefollow.ros.launcher import PACKAGE_DIR

    ws = tmp_path / "ws"
    (ws / "src").mkdir(parents=True)
    (ws / "src" / "linefollow").symlink_to(PACKAGE_DIR)
    # catkin_make takes the workspace from $PWD (not the working directory): -C; Debian's
    # catkin_pkg is for Debian's Python.
    env = dict(os.environ, ROS_HOME=str(tmp_path / "home"), PWD=str(ws))
    py = ["-DPYTHON_EXECUTABLE=/usr/bin/python3"]
    for cmd in (["catkin_make", "-C", str(ws), *py], ["catkin_make", "-C", str(ws), "install", *py]):
        out = subprocess.run(cmd, cwd=ws, env=env, capture_output=True, text=True, timeout=300)
        assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    share = ws / "install" / "share" / "linefollow"
    for f in ("package.xml", "launch/learn.launch", "launch/drive.launch", "rviz/linefollow.rviz"):
        assert (share / f).is_file(), f
    assert os.access(ws / "install" / "lib" / "linefollow" / "linefollow_ros", os.X_OK)


def test_drive_launch_takes_a_q_table_or_a_model(tmp_path):
    """drive.launch's `model` argument: the driver's command line (roslaunch --args)."""
    from linefollow.ros.launcher import launch_env

    env = launch_env(dict(os.environ, ROS_HOME=str(tmp_path)))
    for arg, want in [("model:=/x/model.pt", "drive --model /x/model.pt --track race_city"),
                      ("q_table:=/x/q.npy", "drive --q-table /x/q.npy --track race_city")]:
        out = subprocess.run(["roslaunch", "--args", "/driver", "linefollow", "drive.launch", arg],
                             env=env, capture_output=True, text=True, timeout=60)
        assert out.returncode == 0, out.stderr
        assert want in out.stdout, out.stdout


def test_launch_wrapper_drives_with_markers(ros, tmp_path):
    from linefollow.ros.latency import distinct_table

    table = tmp_path / "q.npy"
    distinct_table().save(table)
    log = tmp_path / "d.log"
    p = _launch(ros, ["drive", f"q_table:={table}", "sim:=true", "markers:=true"], log)
    try:
        _wait_for(lambda: {"/markers", "/cmd_vel", "/tf"} <= _topics(ros)[0], 60,
                  "the driver's topics: " + log.read_text()[-2000:])
        os.kill(p.pid, signal.SIGINT)
        rc = p.wait(60)
    finally:
        RosMaster.stop(p)
    assert rc == 0, log.read_text()[-3000:]
    _, _, (pubs, _, _) = xmlrpc.client.ServerProxy(ros.uri).getSystemState("/test")
    left = {t: nodes for t, nodes in pubs if t in {"/markers", "/cmd_vel", "/tf"}}
    assert not left, (left, log.read_text()[-3000:])     # every node unregistered at its exit
