"""``linefollow ros learn|drive|sim|record|launch``: the agent and the simulator as ROS 1 nodes.

Importing this module imports neither rospy nor numpy-heavy code: only running a command does.
Every ROS name, the model name and the Twist convention are options; an option not given is read
from the node's private parameter of the same name (``_image_topic:=...`` on the command line,
``<param name="image_topic" .../>`` in a launch file), else the original's default. ROS
remappings (``/camera/image_raw:=/camera/rgb/image_raw``) are accepted at the end too. Topic and
service names are relative, resolved in the node's namespace (``ROS_NAMESPACE=robot1``, a
launch file's ``<group ns=...>``); in the root namespace they are the original's absolute names.
"""

from __future__ import annotations

import argparse
import dataclasses
import signal
import sys
import time
from pathlib import Path

from linefollow import argtypes
from linefollow.common import signals
from linefollow.common.errors import LinefollowError
from linefollow.ros.params import (  # the names' defaults; numbers typed there too
    AGENT_PARAMS,
    SIM_PARAMS,
)


def _pose(text: str) -> tuple[float, float, float]:
    try:
        vals = tuple(float(v) for v in text.split(","))
    except ValueError:
        vals = ()
    if len(vals) not in (2, 3):
        raise argparse.ArgumentTypeError(f"expected X,Y[,YAW] in metres and radians, got {text!r}")
    return vals if len(vals) == 3 else (*vals, 0.0)


def _add_ros_names(p, names: dict, numbers) -> None:
    from linefollow.config import PhysicsConfig
    from linefollow.ros.params import fields

    g = p.add_argument_group("ROS names and conventions (also private parameters ~NAME)")
    helps = {
        "image_topic": "camera topic, sensor_msgs/Image rgb8/bgr8/mono8 of any size",
        "cmd_topic": "geometry_msgs/Twist command topic",
        "odom_topic": "nav_msgs/Odometry ground-truth pose topic",
        "joint_states_topic": "sensor_msgs/JointState topic of the wheel encoders (velocities of "
                              "right_wheel_joint and left_wheel_joint, rad/s): the sim publishes "
                              "it before each frame; drive gives it to models that read encoders",
        "set_model_state": "gazebo_msgs/SetModelState service that resets the robot",
        "reset_world": "std_srvs/Empty service: back to the spawn pose",
        "model_name": "Gazebo model name of the robot",
        "reference_frame": "reference frame of the reset pose",
        "twist": "Twist convention: 'wheels' = the original plugin's (linear.x right wheel, "
                 "linear.y left wheel, rad/s); 'diff-drive' = linear.x m/s, angular.z rad/s",
        "encoding": "image encoding published: rgb8 (the original's R8G8B8) or mono8",
        "reset": "'service': reset through set_model_state; 'none': only stop (a real robot: "
                 "put it back on the line, the next episode starts when it sees the line)",
    }
    for name, default in names.items():
        kw = {}
        if name == "twist":
            kw["choices"] = ["wheels", "diff-drive"]
        if name == "reset":
            kw["choices"] = ["service", "none"]
        if name == "encoding":
            kw["choices"] = ["rgb8", "mono8"]
        g.add_argument("--" + name.replace("_", "-"), dest=name, default=None,
                       metavar=None if "choices" in kw else "X",
                       help=f"{helps[name]} (default: {default})", **kw)
    sim_options = {f.name for f in fields(PhysicsConfig)}
    for f in fields(numbers):   # checked (finite, in range) with the parameters, in params.py
        if f.name in sim_options:   # --max-wheel-speed: the simulator option, read as this too
            continue
        g.add_argument("--" + f.name.replace("_", "-"), dest=f.name, default=None, metavar="X",
                       help=f"{f.metadata['help']} (default: {f.default:g})")


def _common(p) -> None:
    p.add_argument("--node-name", default=None, help="ROS node name")
    p.add_argument("--use-sim-time", action="store_true",
                   help="set /use_sim_time (if not set yet) before starting: follow /clock")
    p.add_argument("--stats", type=Path, default=None, metavar="FILE",
                   help="write the node's counters (and latencies) as JSON here at exit")
    p.add_argument("remap", nargs="*", metavar="NAME:=VALUE",
                   help="ROS remappings and private parameters (as rosrun/roslaunch pass them)")


# How long `ros record` waits for rosbag to close its bag after an interruption.
RECORD_CLOSE_S = 60.0
# How often `ros record` looks up from waiting for rosbag: a blocking wait sees a stop signal
# only when the main thread receives it, and another thread (numpy's, once imported) may.
RECORD_POLL_S = 0.2
# ``ros --help``'s text: plain words (the module docstring above is reST for the API docs).
DESCRIPTION = ("linefollow ros learn|drive|sim|record|launch: the agent and the simulator as ROS 1 "
               "nodes (learn a Q-table, drive a learned policy, the simulator in place of "
               "Gazebo, record a bag, roslaunch learn.launch or drive.launch). Names and "
               "conventions are options, else the node's private parameters, else the "
               "original's defaults; ROS remappings (from:=to) are accepted at the end.")


def add_parser(sub, name: str, help_text: str) -> None:
    from linefollow.options import Parser

    p = sub.add_parser(name, help=help_text, description=DESCRIPTION)
    rsub = p.add_subparsers(dest="ros_command", required=True, metavar="COMMAND",
                            parser_class=Parser)
    _add_learn(rsub)
    _add_drive(rsub)
    _add_sim(rsub)
    _add_record(rsub)
    from linefollow.ros.launcher import add_launch_parser

    add_launch_parser(rsub)


def _add_learn(rsub) -> None:
    from linefollow.config import QLearningConfig
    from linefollow.options import add_config_options, add_sim_options

    lp = rsub.add_parser("learn", help="learn a Q-table on the robot (or the simulator) over ROS",
                         description="Q-learning exactly as `linefollow train`, one step per "
                                     "camera frame of a ROS topic.")
    lp.add_argument("--seed", type=argtypes.seed, default=0,
                    help="random seed of the exploration (default: 0)")
    lp.add_argument("--out", type=Path, default=None, metavar="DIR",
                    help="run folder: q_table.npy/txt, records.json, episodes.csv, config.json "
                         "(default: runs/ros-qlearning-seed<S>)")
    lp.add_argument("--log-every", type=argtypes.int_in(0, 10**9), default=100, metavar="N",
                    help="a progress line every N episodes (default: 100; 0: none)")
    lp.add_argument("--tensorboard", action="store_true",
                    help="also write TensorBoard events to DIR/tb/ after learning (about 1 s per "
                         "1000 episodes, while the lock-step simulator waits; default: CSV only)")
    add_config_options(lp, QLearningConfig, skip=("random_start",))
    _agent_options(lp)
    add_sim_options(lp)
    lp.set_defaults(run=_run_learn)


def _add_drive(rsub) -> None:
    from linefollow.options import add_sim_options

    dp = rsub.add_parser("drive", help="drive greedily from a Q-table (or a model) over ROS")
    src = dp.add_mutually_exclusive_group(required=True)
    src.add_argument("--q-table", type=Path, metavar="FILE", help="a q_table.npy")
    src.add_argument("--model", type=Path, metavar="FILE", help="a model.pt from train --algo dqn")
    _agent_options(dp)
    add_sim_options(dp)
    dp.set_defaults(run=_run_drive)


def _add_sim(rsub) -> None:
    from linefollow.options import add_engine_option, add_sim_options, add_track_options

    sp = rsub.add_parser("sim", help="the simulator as a ROS node in place of the Gazebo world")
    add_track_options(sp)
    sp.add_argument("--spawn", type=_pose, default=None, metavar="X,Y[,YAW]",
                    help="spawn pose (default: the track's first start pose)")
    sp.add_argument("--no-lockstep", dest="lockstep", action="store_false", default=None,
                    help="do not wait for a command after each frame (default: lock-step with "
                         "sim time, free-running in real time without)")
    sp.add_argument("--lockstep", dest="lockstep", action="store_true",
                    help="wait for the command answering each frame")
    sp.add_argument("--max-frames", type=argtypes.int_in(0, 10**12), default=0, metavar="N",
                    help="stop after N frames (default: 0, never)")
    _add_ros_names(sp, SIM_PARAMS, _numbers("sim"))
    _common(sp)
    add_sim_options(sp)
    add_engine_option(sp)
    sp.set_defaults(run=_run_sim)


def _add_record(rsub) -> None:
    rp = rsub.add_parser("record", help="record camera, commands and odometry with rosbag")
    rp.add_argument("--out", "-O", type=Path, default=Path("linefollow.bag"), metavar="BAG",
                    help="bag file (default: linefollow.bag)")
    rp.add_argument("--duration", type=argtypes.float_in(0.0, 1e7, lo_open=True), default=None, metavar="S",
                    help="stop after S seconds (default: until Ctrl-C)")
    rp.add_argument("topics", nargs="*", default=None, metavar="TOPIC",
                    help="topics (default: camera/image_raw cmd_vel odom in this namespace, "
                         "/tf /tf_static)")
    rp.set_defaults(run=_run_record)


def _agent_options(p) -> None:
    from linefollow.options import add_track_options

    add_track_options(p)
    p.add_argument("--reset-pose", type=_pose, default=None, metavar="X,Y[,YAW]",
                   help="pose the robot is reset to (default: the track's first start pose; "
                        "race_city: -0.9032014349,-6.22487658223,0 as the original)")
    p.add_argument("--reset-z", type=argtypes.float_in(-10.0, 10.0), default=None, metavar="Z",
                   help="reset height (default: -0.0298790967155, the original's)")
    p.add_argument("--markers", action="store_true", default=None,
                   help="publish the track line and the driven path (from odom) as "
                        "visualization_msgs markers on `markers` (rviz; also ~markers)")
    _add_ros_names(p, AGENT_PARAMS, _numbers("agent"))
    _common(p)


def _numbers(which: str):
    from linefollow.ros.params import AgentNumbers, SimNumbers

    return AgentNumbers if which == "agent" else SimNumbers


# -- running -------------------------------------------------------------------------------------


def _ros_argv(args):
    """Remappings for rospy: those given on our command line (rospy also reads sys.argv)."""
    bad = [a for a in (args.remap or []) if ":=" not in a]
    if bad:
        raise LinefollowError(f"unexpected argument(s) {bad} (remappings look like NAME:=VALUE)")
    from linefollow.ros.params import AgentNumbers, SimNumbers, check_given

    for cls in (AgentNumbers, SimNumbers):   # a NaN --twist-scale: one line before connecting
        check_given(cls, args)


def _convention(rospy, args, robot_cfg, scale: float):
    from linefollow.ros.convert import TwistConvention
    from linefollow.ros.rosutil import param

    name = param(rospy, "twist", args.twist, "wheels")
    if name not in ("wheels", "diff-drive"):
        raise LinefollowError(f"twist convention must be wheels or diff-drive, not {name!r}")
    return TwistConvention(name, robot_cfg, scale)


def _node_options(rospy, args, track, robot_cfg):
    from linefollow.ros.node import ENCODER_WAIT_S, ENCODER_WAIT_SIM_S, RESET_Z, NodeOptions
    from linefollow.ros.params import as_number, numbers
    from linefollow.ros.rosutil import param

    nums = numbers(_numbers("agent"), rospy, args)
    sim_time = bool(rospy.get_param("/use_sim_time", False))
    start = track.start_poses[0]
    pose = args.reset_pose or rospy.get_param("~reset_pose", (start.x, start.y, start.yaw))
    if not isinstance(pose, (list, tuple)) or len(pose) != 3:
        raise LinefollowError(f"~reset_pose: expected [x, y, yaw], got {pose!r}")
    names = {k: param(rospy, k, getattr(args, k), d) for k, d in AGENT_PARAMS.items()
             if k != "twist"}
    opts = NodeOptions(
        **{k: names[k] for k in ("image_topic", "cmd_topic", "set_model_state", "model_name",
                                 "reference_frame", "reset", "joint_states_topic")},
        convention=_convention(rospy, args, robot_cfg, nums.twist_scale),
        reset_pose=tuple(as_number("reset_pose", v, float) for v in pose),
        reset_z=as_number("reset_z", param(rospy, "reset_z", args.reset_z, RESET_Z), float),
        watchdog=nums.watchdog, settle_frames=nums.settle_frames,
        service_timeout=nums.service_timeout, max_wheel_speed=nums.max_wheel_speed,
        log_every=getattr(args, "log_every", 0) or 0,
        encoder_wait=ENCODER_WAIT_SIM_S if sim_time else ENCODER_WAIT_S,
        watchdog_clock="sim" if sim_time else "wall",
    )
    if opts.reset not in ("service", "none"):
        raise LinefollowError(f"reset must be service or none, not {opts.reset!r}")
    return opts


def _markers(rospy, args, track):
    """The marker publisher when --markers (or ~markers) asks for it, else None."""
    from linefollow.ros.markers import MarkerPublisher
    from linefollow.ros.rosutil import frame_prefix, param

    if not param(rospy, "markers", args.markers, False):
        return None
    return MarkerPublisher(rospy, track, frame_prefix(rospy))


def _run_learn(args) -> int:
    _ros_argv(args)
    out = args.out or Path("runs") / f"ros-qlearning-seed{args.seed}"
    from linefollow.records.trainrun import TrainingRun

    # checked, staged and locked before any learning (rundir.py's policy); its config at the end
    run = TrainingRun(out, {}, tensorboard=False)
    from linefollow.ros.rosutil import init_node, shut_down

    rospy = init_node(args.node_name or "linefollow_learner", use_sim_time=args.use_sim_time)
    after: list = []   # what is done once the node is down
    try:
        return _learn(rospy, args, run, after)
    except KeyboardInterrupt:   # a signal before learning started (node.run handles later ones)
        print(f"interrupted before learning: {out} left as it was", file=sys.stderr)
        return signals.exit_code(True)
    finally:
        run.abort()   # when nothing was saved; after a commit there is nothing left to abort
        shut_down(rospy)
        for job in after:
            job()


def _learn(rospy, args, run, after: list) -> int:
    out = run.out
    from linefollow.config import QLearningConfig
    from linefollow.learners.online import OnlineLearner
    from linefollow.options import config_from_options, load_track_from, sim_config_from_options
    from linefollow.ros.node import AgentNode, LearnBrain
    from linefollow.world.actions import wheel_table

    cfg = config_from_options(args, QLearningConfig)
    sim_cfg = sim_config_from_options(args)
    track = load_track_from(args)
    opts = _node_options(rospy, args, track, sim_cfg.robot)
    learner = OnlineLearner(cfg, seed=args.seed, reward=sim_cfg.reward)
    node = AgentNode(rospy, opts, LearnBrain(learner, wheel_table(sim_cfg.actions)), args.stats)
    markers = _markers(rospy, args, track)   # noqa: F841 (publishes from its own callbacks)
    t0 = time.perf_counter()
    interrupted = True   # until run() returns
    try:
        interrupted = node.run()
    finally:
        wall = time.perf_counter() - t0
        node.write_stats()
        records = _save_learned(rospy, args, run, learner, node, track, (cfg, sim_cfg, opts), wall,
                                interrupted)
    if records is None:
        print(f"nothing learned (no step taken): {out} left as it was", file=sys.stderr)
        return signals.exit_code(True) if interrupted else 1
    if getattr(args, "tensorboard", False):   # written after the node is down (_run_learn)
        after.append(lambda: _write_tensorboard(out, learner.episodes, {
            "algo": "qlearning", "transport": "ros", "seed": args.seed,
            **dataclasses.asdict(cfg)}))
    note = " (interrupted: saved what was learned)" if records["interrupted"] else ""
    print(f"learned {records['episodes']} episodes, {records['steps']} steps over ROS in "
          f"{records['learning_time_s']:.1f} s{note}")
    print(learner.table.to_text(), end="")
    print(run.saved())
    return signals.exit_code(records["interrupted"])


def _save_learned(rospy, args, run, learner, node, track, cfgs, wall, interrupted):
    """The run folder of what was learned; None (and nothing written) when no step was taken,
    so a failed or interrupted start never replaces an earlier run with a zero table."""
    from linefollow import __version__
    from linefollow.records.metrics import csv_text

    if learner.total_steps == 0:
        return None
    cfg, sim_cfg, opts = cfgs
    ros_t = rospy.Time.now().to_sec()
    t_ros = (ros_t - node.t0_ros) if node.t0_ros is not None and ros_t > 0 else 0.0
    records = {"track": track.name, "seed": args.seed, "algo": "qlearning",
               "transport": "ros", "learning_time_s": round(wall, 3),
               "episodes": len(learner.episodes), "steps": learner.total_steps,
               "ros_time_s": round(t_ros, 3),
               "steps_per_second": round(learner.total_steps / wall) if wall else 0,
               "interrupted": bool(interrupted or not learner.done), **node.counts}
    with run:
        learner.table.save(run.path("q_table.npy"))
        run.write_text("q_table.txt", learner.table.to_text())
        run.save(records, csv_text(learner.episodes), config={
            "algo": "qlearning", "transport": "ros", "track": args.track, "scale": args.scale,
            "seed": args.seed, "qlearning": dataclasses.asdict(cfg),
            "sim": dataclasses.asdict(sim_cfg), "ros": {
                k: getattr(opts, k) for k in ("image_topic", "cmd_topic", "set_model_state",
                                              "model_name", "reset", "reset_pose")},
            "version": __version__})
    return records


def _write_tensorboard(out: Path, episodes: list, hparams: dict) -> None:
    """TensorBoard events of a saved run, added to its folder. Only when asked and after the
    node is down: tensorboard's writer takes about 1 s per 1000 episodes (a pure-Python CRC per
    event), which a lock-step simulator would count as a stall."""
    from linefollow.records.metrics import TB_DIR, Metrics
    from linefollow.records.rundir import RunFolder

    with RunFolder(out, keep_others=True) as run:
        metrics = Metrics(run.path(TB_DIR), hparams)
        for e in episodes:
            metrics.episode(e)
        metrics.close()


def _drive_brain(args):
    from linefollow.options import trained_config, trained_sim_config

    sim_cfg = trained_sim_config(args, trained_config(args.q_table or args.model))
    if args.q_table is not None:
        from linefollow.learners.qtable import QTable
        from linefollow.ros.node import GreedyBrain
        from linefollow.world.actions import wheel_table

        return GreedyBrain(QTable.load(args.q_table), wheel_table(sim_cfg.actions)), sim_cfg
    from linefollow.policies import model_policy
    from linefollow.ros.node import PolicyBrain

    return PolicyBrain(model_policy(args.model, sim_cfg)), sim_cfg


def _run_drive(args) -> int:
    _ros_argv(args)
    from linefollow.options import load_track_from
    from linefollow.ros.rosutil import import_rospy, init_node, shut_down

    import_rospy()
    brain, sim_cfg = _drive_brain(args)
    track = load_track_from(args)
    from linefollow.ros.node import AgentNode

    rospy = init_node(args.node_name or "linefollow_driver", use_sim_time=args.use_sim_time)
    interrupted = True   # until run() returns
    try:
        node = AgentNode(rospy, _node_options(rospy, args, track, sim_cfg.robot), brain, args.stats)
        markers = _markers(rospy, args, track)   # noqa: F841 (publishes from its own callbacks)
        try:
            interrupted = node.run()
        finally:
            node.write_stats()
    except KeyboardInterrupt:   # before the node ran: it has published nothing
        return signals.exit_code(True)
    finally:
        shut_down(rospy)
    print(f"drove {node.counts['frames']} frames, line lost {node.counts['episodes_ended']}x, "
          f"{node.counts['malformed']} malformed images skipped")
    return signals.exit_code(interrupted)


def _sim_options(rospy, args, sim_cfg):
    from linefollow.options import mujoco_config_from_options
    from linefollow.ros.params import numbers
    from linefollow.ros.rosutil import frame_prefix, param
    from linefollow.ros.simnode import SimOptions
    from linefollow.world.track import Pose

    nums = numbers(_numbers("sim"), rospy, args)
    sim_time = bool(rospy.get_param("/use_sim_time", False))
    lockstep = args.lockstep if args.lockstep is not None else \
        bool(rospy.get_param("~lockstep", sim_time))
    names = {k: param(rospy, k, getattr(args, k), d) for k, d in SIM_PARAMS.items()
             if k != "twist"}
    if names["encoding"] not in ("rgb8", "mono8"):
        raise LinefollowError(f"encoding must be rgb8 or mono8, not {names['encoding']!r}")
    return SimOptions(
        **{k: names[k] for k in ("image_topic", "cmd_topic", "odom_topic", "set_model_state",
                                 "reset_world", "model_name", "encoding", "joint_states_topic")},
        convention=_convention(rospy, args, sim_cfg.robot, nums.twist_scale),
        sim_time=sim_time, real_time_factor=nums.real_time_factor,
        lockstep=lockstep, lockstep_timeout=nums.lockstep_timeout, frame_prefix=frame_prefix(rospy),
        max_frames=args.max_frames, spawn=Pose(*args.spawn) if args.spawn else None,
        engine=args.engine, mujoco=mujoco_config_from_options(args))


def _run_sim(args) -> int:
    _ros_argv(args)
    from linefollow.options import load_track_from, sim_config_from_options
    from linefollow.ros.rosutil import init_node, shut_down

    sim_cfg = sim_config_from_options(args)
    track = load_track_from(args)
    rospy = init_node(args.node_name or "linefollow_sim", use_sim_time=args.use_sim_time)
    from linefollow.ros.simnode import SimNode

    interrupted = True
    try:
        node = SimNode(rospy, track, sim_cfg, _sim_options(rospy, args, sim_cfg), args.stats)
        try:
            interrupted = node.run()
        finally:
            node.write_stats()
    except KeyboardInterrupt:
        interrupted = True
    finally:
        shut_down(rospy)
    return signals.exit_code(interrupted)


def _recorder() -> str:
    """The path of rosbag's ``record`` binary. Not the ``rosbag`` script: on Ctrl-C that script
    forwards the SIGINT and exits at once, while ``record`` is still closing the bag."""
    try:
        import roslib.packages

        found = roslib.packages.find_node("rosbag", "record")
    except Exception:        # roslib missing or no ROS package path: say how to install
        found = None
    if not found:
        from linefollow.ros.rosutil import INSTALL_HINT

        raise LinefollowError(INSTALL_HINT + " (rosbag's record not found)")
    return found[0]


def _run_record(args) -> int:
    import subprocess

    from linefollow.records.rundir import check_file

    check_file(args.out)    # before rosbag starts: it would fail only once recording began
    # relative names: rosbag resolves them in ROS_NAMESPACE, like the nodes do
    topics = args.topics or ["camera/image_raw", "cmd_vel", "odom", "/tf", "/tf_static"]
    cmd = [_recorder(), "-O", str(args.out), "--tcpnodelay"]
    if args.duration:
        cmd += [f"--duration={args.duration}"]
    print("running: " + " ".join(cmd + topics), file=sys.stderr)

    # app.main leaves a `ros` command's signals to the command: record takes the nodes' handler,
    # so that a second signal does not cut the closing of the bag short
    signals.stop_like_ctrl_c()
    proc = subprocess.Popen(cmd + topics)
    try:
        while not signals.stop_requested():     # (a lost KeyboardInterrupt ends it too)
            try:
                return proc.wait(RECORD_POLL_S)
            except subprocess.TimeoutExpired:
                pass
        return _close_recording(proc, args.out)
    except KeyboardInterrupt:
        return _close_recording(proc, args.out)


def _close_recording(proc, out: Path) -> int:
    """After Ctrl-C, SIGTERM or SIGHUP: rosbag closes the bag on SIGINT; killed instead
    (subprocess.call's way) it leaves only an unindexed .bag.active."""
    import subprocess

    proc.send_signal(signal.SIGINT)
    try:
        code = proc.wait(RECORD_CLOSE_S)
    except subprocess.TimeoutExpired:
        proc.kill()
        code = proc.wait()
    active = Path(str(out) + ".active")
    if active.exists():    # killed, or the signal came before rosbag could handle it
        print(f"rosbag did not close the bag (exit {code}): {active} is unindexed; "
              "`rosbag reindex` repairs it", file=sys.stderr)
        return 1
    return 0
