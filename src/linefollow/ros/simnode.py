"""``linefollow ros sim``: the embedded simulator as a ROS 1 node, standing in for the original
Gazebo world.

* publishes the camera on ``/camera/image_raw`` (``sensor_msgs/Image``, ``rgb8`` 50 x 1 like the
  original's R8G8B8 camera, or ``mono8``), one frame per ``1 / camera rate`` of simulated time;
* obeys ``/cmd_vel`` with the original motor plugin's semantics: ``linear.x`` = right wheel,
  ``linear.y`` = left wheel, rad/s, everything else ignored, the command held until changed
  (``--twist diff-drive``: ``linear.x`` m/s and ``angular.z`` rad/s instead);
* offers ``/gazebo/set_model_state`` (``gazebo_msgs/SetModelState``, model ``three_pi``) and
  ``/gazebo/reset_world`` (``std_srvs/Empty``: back to the spawn pose);
* publishes the ground-truth pose on ``/odom`` (``nav_msgs/Odometry``, frame ``odom`` = the
  track's frame, child ``base_link``) and as TF: ``odom -> base_link`` on ``/tf`` with every
  frame, ``base_link -> camera`` (the camera's pose and pitch from ``CameraConfig``) once on the
  latched ``/tf_static`` (``tfmsgs.py``); with ``--engine mujoco`` the camera's pose is the
  settled MuJoCo robot's and odom's twist is MuJoCo's body velocity (the core: the command's
  kinematics);
* publishes the wheel encoders on ``/joint_states`` (``sensor_msgs/JointState``, velocities of
  ``right_wheel_joint`` and ``left_wheel_joint`` in rad/s, ``Frame.wheel_speeds``) just before
  each frame, with the frame's stamp;
* every name is relative, so in a namespace (``ROS_NAMESPACE=robot1``) the topics and services are
  ``/robot1/camera/image_raw`` and so on, and the frames get the prefix ``robot1/``;
* with ``/use_sim_time`` (``--use-sim-time``, or set by the launch file) it publishes ``/clock``
  and runs as fast as the agent answers (``--real-time-factor 0``, the default then) or at a
  multiple of real time. Without it, it runs in real time on the wall clock.

Lock-step (the default with sim time): after publishing frame k the simulator waits for the
``/cmd_vel`` that answers it (``--lockstep-timeout`` wall seconds, and while the agent is still
connected up to ``params.LOCKSTEP_PATIENCE_S`` more: a busy machine's agent is slow, not gone;
then it goes on with the held command), so learning over ROS is deterministic and as fast as
the round trip.
The first frame waits until an agent subscribes to the camera and publishes on ``/cmd_vel``.
A reset takes effect at once; the next frame published is the view at the reset pose (the robot
stands still for that frame), as ``Simulator.reset`` gives it to the in-process trainer.
"""

from __future__ import annotations

import json
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from linefollow.common import signals
from linefollow.config import MujocoConfig
from linefollow.engines import simulator
from linefollow.engines.core import robot
from linefollow.ros.convert import TwistConvention, quaternion_to_yaw, yaw_to_quaternion
from linefollow.ros.params import LOCKSTEP_PATIENCE_S, SIM_PARAMS, WHEEL_JOINTS, SimNumbers
from linefollow.world.camera import to_rgb
from linefollow.world.track import Pose, Track

_NAMES, _NUMBERS = SIM_PARAMS, SimNumbers()   # the defaults, declared once in params.py


@dataclass
class SimOptions:
    image_topic: str = _NAMES["image_topic"]       # relative: resolved in the node's namespace
    cmd_topic: str = _NAMES["cmd_topic"]
    odom_topic: str = _NAMES["odom_topic"]
    joint_states_topic: str = _NAMES["joint_states_topic"]
    set_model_state: str = _NAMES["set_model_state"]
    reset_world: str = _NAMES["reset_world"]
    model_name: str = _NAMES["model_name"]
    frame_prefix: str = ""                      # "robot1/" in namespace /robot1
    camera_frame: str = "camera"
    world_frame: str = "odom"
    base_frame: str = "base_link"
    encoding: str = _NAMES["encoding"]
    convention: TwistConvention = field(default_factory=TwistConvention)
    sim_time: bool = False
    real_time_factor: float = _NUMBERS.real_time_factor   # with sim time: 0 = as fast as possible
    lockstep: bool = True
    lockstep_timeout: float = _NUMBERS.lockstep_timeout
    max_frames: int = 0                    # 0 = until shut down
    spawn: Pose | None = None
    engine: str = "core"                   # engines.ENGINES: the core or MuJoCo
    mujoco: MujocoConfig | None = None     # the MuJoCo engine's config (None: the calibrated)


class SimNode:
    def __init__(self, rospy, track: Track, sim_cfg, opts: SimOptions, stats_path=None):
        from geometry_msgs.msg import Twist
        from nav_msgs.msg import Odometry
        from sensor_msgs.msg import Image, JointState
        from std_srvs.srv import Empty, EmptyResponse

        from linefollow.ros.gazebo_msgs.srv import SetModelState

        if opts.encoding not in ("rgb8", "mono8"):
            raise ValueError("encoding must be rgb8 or mono8")
        self.rospy = rospy
        self.opts = opts
        self.stats_path = stats_path
        self.sim = simulator(track, 1, sim_cfg, max_steps=None, engine=opts.engine,
                             mujoco=opts.mujoco)
        self.robot_cfg = self.sim.cfg.robot
        self.spawn = opts.spawn or track.start_poses[0]
        self.lock = threading.Lock()
        self.cond = threading.Condition(self.lock)
        self.cmd = np.zeros((1, 2))
        self.cmd_count = 0
        self.reset_frame = None
        self.counts = {"frames": 0, "commands": 0, "lockstep_timeouts": 0, "lockstep_late": 0,
                       "resets": 0, "refused_resets": 0}
        self._Image, self._Odometry, self._EmptyResponse = Image, Odometry, EmptyResponse
        self._JointState = JointState
        self.frame = self.sim.reset(poses=[self.spawn])
        self.clock_pub = None
        if opts.sim_time:
            from rosgraph_msgs.msg import Clock

            self._Clock = Clock
            self.clock_pub = rospy.Publisher("/clock", Clock, queue_size=None, tcp_nodelay=True)
        self.image_pub = rospy.Publisher(opts.image_topic, Image, queue_size=None, tcp_nodelay=True)
        self.odom_pub = rospy.Publisher(opts.odom_topic, Odometry, queue_size=None, tcp_nodelay=True)
        self.joint_pub = rospy.Publisher(opts.joint_states_topic, JointState, queue_size=None,
                                         tcp_nodelay=True)
        from linefollow.ros.tfmsgs import TfPublisher

        # MuJoCo's settled robot gives the camera's pose (its rest tilt measured, not assumed).
        camera = getattr(self.sim, "camera_at_rest", lambda: sim_cfg.camera)()
        self.tf = TfPublisher(rospy, camera, opts.frame_prefix + opts.world_frame,
                              opts.frame_prefix + opts.base_frame,
                              opts.frame_prefix + opts.camera_frame)
        self.cmd_sub = rospy.Subscriber(opts.cmd_topic, Twist, self._on_cmd, tcp_nodelay=True)
        self.srv_set = rospy.Service(opts.set_model_state, SetModelState, self._on_set_model_state)
        self.srv_reset = rospy.Service(opts.reset_world, Empty, self._on_reset_world)

    # -- callbacks --------------------------------------------------------------------------------

    def _on_cmd(self, msg) -> None:
        right, left = self.opts.convention.to_wheels(msg.linear.x, msg.linear.y, msg.angular.z)
        with self.cond:
            self.cmd[0, 0], self.cmd[0, 1] = right, left
            self.cmd_count += 1
            self.counts["commands"] += 1
            self.cond.notify_all()

    def _reset_to(self, pose: Pose) -> None:
        with self.lock:
            self.reset_frame = self.sim.reset(poses=[pose])
            self.counts["resets"] += 1

    def _on_set_model_state(self, req):
        from linefollow.ros.gazebo_msgs.srv import SetModelStateResponse

        ms = req.model_state
        if ms.model_name != self.opts.model_name:
            self.counts["refused_resets"] += 1
            return SetModelStateResponse(False, f"SetModelState: model [{ms.model_name}] does not exist")
        if ms.reference_frame not in ("", "world", "map", self.opts.world_frame,
                                      self.opts.frame_prefix + self.opts.world_frame):
            self.counts["refused_resets"] += 1
            return SetModelStateResponse(False, f"SetModelState: reference frame "
                                         f"[{ms.reference_frame}] not found")
        q = ms.pose.orientation
        if q.x == q.y == q.z == q.w == 0.0:
            yaw = 0.0
        else:
            yaw = quaternion_to_yaw(q.x, q.y, q.z, q.w)
        self._reset_to(Pose(float(ms.pose.position.x), float(ms.pose.position.y), yaw))
        return SetModelStateResponse(True, "SetModelState: set model state done")

    def _on_reset_world(self, req):
        self._reset_to(self.spawn)
        return self._EmptyResponse()

    # -- messages ---------------------------------------------------------------------------------

    def _image_msg(self, frame, stamp, seq: int):
        grey = frame.image[0]
        h, w = grey.shape
        msg = self._Image()
        msg.header.seq, msg.header.stamp, msg.header.frame_id = seq, stamp, self.tf.camera
        msg.height, msg.width = h, w
        if self.opts.encoding == "rgb8":
            msg.encoding, msg.step = "rgb8", 3 * w
            msg.data = to_rgb(grey).tobytes()
        else:
            msg.encoding, msg.step = "mono8", w
            msg.data = grey.tobytes()
        return msg

    def _joint_msg(self, frame, stamp, seq: int):
        """The wheel encoders of ``frame`` (the commanded speeds when the drivetrain is ideal)."""
        wheels = frame.wheel_speeds[0] if frame.wheel_speeds is not None else self.cmd[0]
        msg = self._JointState()
        msg.header.seq, msg.header.stamp, msg.header.frame_id = seq, stamp, self.tf.base
        msg.name = list(WHEEL_JOINTS)
        msg.velocity = [float(wheels[0]), float(wheels[1])]
        return msg

    def _odom_msg(self, stamp, seq: int):
        sim = self.sim
        msg = self._Odometry()
        msg.header.seq, msg.header.stamp, msg.header.frame_id = seq, stamp, self.tf.odom
        msg.child_frame_id = self.tf.base
        p = msg.pose.pose
        p.position.x, p.position.y = float(sim.x[0]), float(sim.y[0])
        p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = \
            yaw_to_quaternion(float(sim.yaw[0]))
        msg.twist.twist.linear.x, msg.twist.twist.angular.z = self._twist()
        return msg

    def _twist(self) -> tuple[float, float]:
        """Forward speed and turn rate: MuJoCo's body state, else the command's kinematics."""
        if hasattr(self.sim, "body_state"):
            b = self.sim.body_state(0)
            return b["v"], b["yaw_rate"]
        v, omega = robot.body_velocity(self.robot_cfg, self.cmd[0, 0], self.cmd[0, 1])
        return float(v), float(omega)

    # -- the loop -----------------------------------------------------------------------------------

    def run(self) -> bool:
        """Publish, wait, step, until shutdown (or max_frames). True when interrupted (Ctrl-C)."""
        rospy, o = self.rospy, self.opts
        dt = self.sim.dt
        t = 0.0
        k = 0
        pace = (1.0 / o.real_time_factor) if (o.sim_time and o.real_time_factor > 0) else \
            (0.0 if o.sim_time else 1.0)
        wall0 = time.monotonic()
        from linefollow.ros.master import MasterWatch

        watch = MasterWatch(rospy)
        rospy.loginfo(f"linefollow sim: {self.sim.track.name}, {1 / dt:g} frames/s of "
                      f"{'sim' if o.sim_time else 'wall'} time, lock-step {o.lockstep}")
        try:
            if o.lockstep:
                self._wait_for_agent()
            while self._go_on():
                watch.check()   # a restarted master learns of our topics and services again
                if o.sim_time:
                    stamp = rospy.Time.from_sec(t)
                    self.clock_pub.publish(self._Clock(clock=stamp))
                else:
                    stamp = rospy.Time.now()
                with self.lock:
                    frame = self.frame
                    seen = self.cmd_count
                    odom = self._odom_msg(stamp, k)
                    joints = self._joint_msg(frame, stamp, k)
                self.tf.publish(odom)
                # the encoders before the frame: a node reading both has them when the frame comes
                self.joint_pub.publish(joints)
                self.image_pub.publish(self._image_msg(frame, stamp, k))
                self.odom_pub.publish(odom)
                self.counts["frames"] += 1
                k += 1
                if o.max_frames and k >= o.max_frames:
                    break
                if o.lockstep:
                    self._await_answer(seen)
                if pace > 0:
                    delay = wall0 + k * dt * pace - time.monotonic()
                    if delay > 0:
                        time.sleep(delay)
                    elif delay < -1.0:      # far behind (e.g. paused): do not race to catch up
                        wall0 = time.monotonic() - k * dt * pace
                with self.lock:
                    if self.reset_frame is not None:
                        self.frame, self.reset_frame = self.reset_frame, None
                    else:
                        self.frame = self.sim.step_wheels(self.cmd.copy())
                t += dt
        except KeyboardInterrupt:
            return True
        return False

    def _await_answer(self, seen: int) -> None:
        """Lock-step: until the command that answers the frame just sent. Past the timeout an
        agent that is still connected is slow, not gone (a timed-out frame's late answer
        would be taken for the next frame's, and the run would go another way)."""
        o, answered = self.opts, (lambda: self.cmd_count > seen)
        with self.cond:
            if self.cond.wait_for(answered, timeout=o.lockstep_timeout):
                return
        deadline = time.monotonic() + LOCKSTEP_PATIENCE_S
        while self._agent_connected() and time.monotonic() < deadline and self._go_on():
            with self.cond:
                if self.cond.wait_for(answered, timeout=0.05):
                    self.counts["lockstep_late"] += 1
                    return
        self.counts["lockstep_timeouts"] += 1

    def _go_on(self) -> bool:
        """Not shut down. A stop signal whose KeyboardInterrupt was lost raises it here."""
        signals.raise_if_stopped()
        return not self.rospy.is_shutdown()

    def _agent_connected(self) -> bool:
        return self.image_pub.get_num_connections() >= 1 and self.cmd_sub.get_num_connections() >= 1

    def _wait_for_agent(self) -> None:
        """Hold the first frame until someone subscribes to the camera and publishes commands:
        a frame sent before that is lost, and lock-step would wait a timeout for its answer."""
        rospy, o = self.rospy, self.opts
        logged = False
        while self._go_on() and (self.image_pub.get_num_connections() < 1
                                 or self.cmd_sub.get_num_connections() < 1):
            if not logged:
                rospy.loginfo(f"lock-step: waiting for an agent on {o.image_topic} and {o.cmd_topic}")
                logged = True
            time.sleep(0.01)

    def write_stats(self) -> None:
        if self.stats_path:
            pose = [float(self.sim.x[0]), float(self.sim.y[0]), float(self.sim.yaw[0])]
            with open(self.stats_path, "w") as fh:
                json.dump({**self.counts, "final_pose": pose}, fh, indent=2)
