"""The agent as a ROS 1 node: ``linefollow ros learn`` and ``linefollow ros drive``.

A thin adapter over the core. Per new camera frame (``sensor_msgs/Image``, subscriber callback,
``queue_size=1``, ``tcp_nodelay``): ``convert.image_row`` + ``perception`` give the line state,
the brain (``agents.online.OnlineLearner`` when learning, ``QTable.greedy`` or a DQN policy when
driving) the action, ``actions.wheel_table`` its wheel speeds, and one ``geometry_msgs/Twist`` is
published in the configured convention. A model that reads the wheel encoders (the racing
driver) gets the last ``sensor_msgs/JointState`` on ``joint_states`` (``Encoders``: the reading of
that very frame when the simulator stamps both alike; without any, its own commands stand in, as
in-process). Exactly one Twist answers each well-formed frame (a
stop while the node is still starting or already done), so a lock-step simulator
(``linefollow ros sim``) can step on it.

Learning starts with a reset too, as the answer to the first frame after start-up. When an
episode ends (line lost, or the step limit while learning) the robot is reset through
``/gazebo/set_model_state`` (model ``three_pi``, the start pose, z = -0.0298790967155, yaw 0) and
*then* stopped (the zero Twist is the answer to the frame that ended the episode: no frame of the
old pose can be in flight after it). Frames stamped no later than the reset are stale and are
answered with a stop; the next episode starts from the first fresh frame. With ``--reset none``
(a real robot) the robot is only stopped and the next episode starts when the line is seen again.

A watchdog stops the robot when no valid frame has arrived for ``--watchdog`` seconds (0: off):
wall seconds, or under sim time seconds of the simulator's clock (a simulated robot moves only
while that clock runs; a stop sent on the wall clock while a lock-step simulator was slow to
send its next frame was taken for that frame's answer, and the run went another way); the node stops the robot on every exit; Ctrl-C, SIGTERM or SIGHUP while learning
saves the table learned so far. Every published wheel speed is finite and within
``--max-wheel-speed`` (a non-finite one becomes a stop); a frame the model cannot drive (one it
raises on) is answered with a stop and one warning. Camera stamps that jump back (the simulator
restarted) end the running episode instead of making every later frame stale; a restarted ROS
master gets the node's registrations again (``master.MasterWatch``).
"""

from __future__ import annotations

import json
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from linefollow.common import signals
from linefollow.ros.convert import (
    MalformedImage,
    MalformedJointState,
    TwistConvention,
    image_row,
    row_grey,
    row_state,
    wheel_velocities,
    yaw_to_quaternion,
)
from linefollow.ros.params import AGENT_PARAMS, LOCKSTEP_PATIENCE_S, WHEEL_JOINTS, AgentNumbers
from linefollow.world.perception import LOST

RESET_Z = -0.0298790967155   # the original's reset height (body resting on its caster)


_NAMES, _NUMBERS = AGENT_PARAMS, AgentNumbers()   # the defaults, declared once in params.py
# How long a frame waits for the encoder reading stamped like it: on the wall clock a short wait
# (a late reading costs real time), under sim time as long as a lock-step simulator waits for a
# connected agent's command (a busy machine delays the reading's connection as much).
ENCODER_WAIT_S = 0.05
# While waiting for the simulator at start-up, a line this often.
WAIT_REPORT_S = 10.0
# How long start-up waits for a subscriber to the commands before publishing anyway.
SUBSCRIBER_WAIT_S = 10.0
# Sim time that goes back by more than this is a restarted simulator, not a late copy of /clock.
CLOCK_RESTART_S = 5.0
ENCODER_WAIT_SIM_S = LOCKSTEP_PATIENCE_S


@dataclass
class NodeOptions:
    image_topic: str = _NAMES["image_topic"]     # relative: resolved in the node's namespace
    cmd_topic: str = _NAMES["cmd_topic"]
    set_model_state: str = _NAMES["set_model_state"]
    model_name: str = _NAMES["model_name"]
    reference_frame: str = _NAMES["reference_frame"]
    convention: TwistConvention = field(default_factory=TwistConvention)
    reset: str = _NAMES["reset"]                 # "service" or "none"
    joint_states_topic: str = _NAMES["joint_states_topic"]
    reset_pose: tuple[float, float, float] = (-0.9032014349, -6.22487658223, 0.0)  # race_city's
    reset_z: float = RESET_Z
    watchdog: float = _NUMBERS.watchdog          # s without a valid frame -> stop
    settle_frames: int = _NUMBERS.settle_frames  # extra frames skipped after a reset
    service_timeout: float = _NUMBERS.service_timeout
    reset_at_start: bool = True            # learning: start the first episode from the start pose
    log_every: int = 0                     # learning: a progress line every N episodes (0: none)
    max_wheel_speed: float = _NUMBERS.max_wheel_speed   # |wheel speed| published at most [rad/s]
    # under sim time the simulator waits for our answer (lock-step), so a frame may wait for its
    # encoder reading as long (ENCODER_WAIT_SIM_S): a fixed 50 ms made a busy machine's frames
    # decided on the reading before
    encoder_wait: float = ENCODER_WAIT_S
    watchdog_clock: str = "wall"          # "sim" under /use_sim_time: the frames' own clock


# -- brains: line state (and row) -> action, wheel speeds, end of episode ------------------------


class LearnBrain:
    mode = "learn"

    def __init__(self, learner, wheels: np.ndarray):
        self.learner = learner
        self.wheels = wheels

    def decide(self, state: int, row: np.ndarray, encoders=None):
        d = self.learner.step(state)
        return d.action, self.wheels[d.action], d.end, d.waiting

    @property
    def done(self) -> bool:
        return self.learner.done


class GreedyBrain:
    mode = "drive"
    done = False

    def __init__(self, table, wheels: np.ndarray):
        self.table = table
        self.wheels = wheels

    def decide(self, state: int, row: np.ndarray, encoders=None):
        a = int(self.table.greedy(np.array([state]))[0])
        return a, self.wheels[a], ("lost" if state == LOST else None), False


class CannotDrive(Exception):
    """The model raised on a frame (one it cannot read: another width, say): the node answers
    it with a stop and warns once."""


class PolicyBrain:
    """Any ``driving.Policy`` (e.g. a DQN from ``dqn.load_policy``): it sees a one-robot Frame,
    with the wheel encoders' last reading (``encoders``, (right, left) rad/s) when there is one.
    A frame of another width than the last starts the policy over (its rows are of one width);
    a frame it raises on is ``CannotDrive``, and the policy starts over at the next."""

    mode = "drive"
    done = False
    reads_encoders = True

    def __init__(self, policy):
        self.policy = policy
        self.width = None

    def decide(self, state: int, row: np.ndarray, encoders=None):
        from linefollow.engines.frame import Frame

        grey = row_grey(row)
        frame = Frame(grey[None, None, :], np.array([state]), np.zeros(1),
                      np.array([state == LOST]), np.array([False]),
                      None if encoders is None else np.asarray(encoders, np.float64)[None])
        if self.width is not None and len(grey) != self.width:
            self._start_over()
        try:
            w = np.asarray(self.policy.wheels(frame), dtype=np.float64).reshape(2)
        except Exception as exc:  # a model's error must not cost the frame its answer
            self._start_over()
            raise CannotDrive(f"the model cannot drive a {len(grey)}-pixel frame: "
                              f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}") from None
        self.width = len(grey)
        return -1, w, ("lost" if state == LOST else None), False

    def _start_over(self) -> None:
        self.width = None
        reset = getattr(self.policy, "reset", None)
        if callable(reset):
            reset()


class Encoders:
    """The wheel speeds the encoders last reported (``sensor_msgs/JointState``).

    A simulator that stamps them like the camera frames (``ros sim``, which sends them just
    before each frame) is waited for, up to ``wait_s``, so that a frame is decided on its own
    reading, as in-process (``Frame.wheel_speeds``): once a reading has come with the stamp of
    a frame (before or after that frame), later frames wait for theirs. Frames the node does
    not decide (while it starts) are ``note``d, so that the first one it decides already knows;
    a first frame with no reading at all waits too: the two topics are two connections, and on
    a busy machine the frame can come before its reading. Encoders on their own
    clock (a real robot, Gazebo's publisher at its own rate) are not waited for: the last
    reading is used.
    """

    def __init__(self, wait_s: float = 0.05):
        self.cond = threading.Condition()
        self.wait_s = wait_s
        self.speeds: np.ndarray | None = None
        self.stamp = -1.0
        self.frame_stamp = None   # the stamp of the last frame that asked
        self.synced = False

    def update(self, speeds: np.ndarray, stamp: float) -> None:
        with self.cond:
            self.speeds, self.stamp = speeds, stamp
            self.synced = self.synced or stamp == self.frame_stamp
            self.cond.notify_all()

    def at(self, stamp: float, publishing: bool = True) -> np.ndarray | None:
        """The reading for the frame stamped ``stamp`` (None before the first one). Before the
        first reading a frame waits the full ``wait_s`` only while someone ``publishing``
        encoder readings is connected (a simulator without encoders costs no wait)."""
        with self.cond:
            self.frame_stamp = stamp
            if (self.synced or self.speeds is None) and self.stamp < stamp:
                wait = self.wait_s if self.synced or publishing else min(self.wait_s, ENCODER_WAIT_S)
                self.cond.wait_for(lambda: self.stamp >= stamp, timeout=wait)
            self.synced = self.stamp == stamp
            return None if self.speeds is None else self.speeds.copy()

    def note(self, stamp: float) -> None:
        """A frame that is answered without a decision: whether its reading matches it."""
        with self.cond:
            self.frame_stamp = stamp
            self.synced = self.stamp == stamp


# -- the node --------------------------------------------------------------------------------------


class AgentNode:
    def __init__(self, rospy, opts: NodeOptions, brain, stats_path=None):
        from geometry_msgs.msg import Twist
        from sensor_msgs.msg import Image, JointState

        self.rospy = rospy
        self.opts = opts
        self.brain = brain
        self.stats_path = stats_path
        self.Twist = Twist
        self.lock = threading.Lock()
        self.done = threading.Event()
        self.ready = False
        self._answer_owed = False   # a frame came before our command publisher was connected
        self.counts = {"frames": 0, "not_ready": 0, "stale_skipped": 0, "malformed": 0,
                       "resets": 0, "reset_failures": 0, "watchdog_stops": 0, "episodes_ended": 0,
                       "clock_jumps": 0, "clamped": 0, "joint_states": 0,
                       "malformed_joint_states": 0, "undrivable": 0}
        self.latency_us: list[float] = []
        self._logged: set[str] = set()
        self._last_valid = time.monotonic()
        self._last_valid_sim: float | None = None   # the last valid frame's time, sim clock
        self._stopped_by_watchdog = False
        self._need_reset = False
        self._stale_after = None          # frames stamped <= this are stale (after a reset)
        self._settle = 0
        self._last_stamp = 0.0
        self._proxy = None
        self.t0_wall = time.perf_counter()
        self.t0_ros = None
        self.pub = rospy.Publisher(opts.cmd_topic, Twist, queue_size=None, tcp_nodelay=True)
        self.encoders = Encoders(opts.encoder_wait)
        self.sub = rospy.Subscriber(opts.image_topic, Image, self._on_image, queue_size=1,
                                    tcp_nodelay=True, buff_size=2 ** 24)
        self.joint_sub = rospy.Subscriber(opts.joint_states_topic, JointState, self._on_joints,
                                          queue_size=1, tcp_nodelay=True)

    # -- startup -----------------------------------------------------------------------------

    def start(self) -> None:
        rospy, o = self.rospy, self.opts
        if o.reset == "service":
            self._connect_service(required=self.brain.mode == "learn")
        # the simulator offers its services once its subscribers exist: this wait is short
        deadline = time.monotonic() + min(o.service_timeout, SUBSCRIBER_WAIT_S)
        while self.pub.get_num_connections() < 1 and time.monotonic() < deadline \
                and not rospy.is_shutdown():
            time.sleep(0.005)
        if self.pub.get_num_connections() < 1:
            rospy.logwarn(f"nobody subscribes to {self.pub.resolved_name} yet; publishing anyway")
        with self.lock:
            if self._answer_owed:   # its stop went to nobody: a lock-step simulator still waits
                self._answer_owed = False
                self._try_stop()
            self._last_valid = time.monotonic()
            # The reset is the answer to the next frame, not an extra Twist sent now: a lock-step
            # simulator steps once per Twist, so an unasked-for one would put it a frame ahead.
            self._need_reset = (self.brain.mode == "learn" and o.reset == "service"
                                and o.reset_at_start)
            self.ready = True
        rospy.loginfo(f"linefollow {self.brain.mode}: {self.sub.resolved_name} -> "
                      f"{self.pub.resolved_name} ({o.convention.name} Twist), reset: {o.reset}")

    def _connect_service(self, required: bool) -> None:
        rospy, o = self.rospy, self.opts
        from linefollow.ros.gazebo_msgs.srv import SetModelState

        try:
            self._wait_for_service()
        except rospy.ROSException:
            msg = (f"service {o.set_model_state} is not available after {o.service_timeout:g} s "
                   "(start the simulator, or use --reset none on a real robot)")
            if required:
                from linefollow.common.errors import LinefollowError

                raise LinefollowError(msg) from None
            rospy.logwarn(msg)
        self._proxy = rospy.ServiceProxy(o.set_model_state, SetModelState, persistent=True)

    def _wait_for_service(self) -> None:
        """rospy's wait, in slices that each log a line: a simulator's first start on a fresh
        install compiles its kernels before it offers its services, and a silent half minute
        looks like a hang. ROSException after ``--service-timeout`` seconds in all."""
        from linefollow.engines.core._kernels import FIRST_COMPILE_S

        rospy, o = self.rospy, self.opts
        deadline = time.monotonic() + o.service_timeout
        while True:
            left = deadline - time.monotonic()
            try:
                rospy.wait_for_service(o.set_model_state, timeout=max(min(left, WAIT_REPORT_S),
                                                                        1e-3))
                return
            except rospy.ROSException:
                if deadline - time.monotonic() <= 0 or rospy.is_shutdown():
                    raise
                rospy.loginfo(f"waiting for service {o.set_model_state} (a simulator's first "
                              f"start compiles its kernels, about {FIRST_COMPILE_S} s)")

    # -- per frame -----------------------------------------------------------------------------

    def _log_once(self, key: str, text: str) -> None:
        if key not in self._logged:
            self._logged.add(key)
            self.rospy.logwarn(text + " (logged once)")

    def _on_joints(self, msg) -> None:
        try:
            speeds = wheel_velocities(msg, WHEEL_JOINTS)
            stamp = msg.header.stamp.to_sec()
        except (MalformedJointState, AttributeError, TypeError, ValueError) as exc:
            self.counts["malformed_joint_states"] += 1
            self._log_once("joint_states", f"skipping malformed joint states on "
                           f"{self.opts.joint_states_topic}: {exc}")
            return
        self.counts["joint_states"] += 1
        self.encoders.update(speeds, stamp)

    def _encoders(self, stamp: float) -> np.ndarray | None:
        """The encoders' reading for this frame, for a brain that reads them."""
        if not getattr(self.brain, "reads_encoders", False):
            return None
        connections = getattr(self.joint_sub, "get_num_connections", None)
        return self.encoders.at(stamp, publishing=bool(connections and connections() > 0))

    def _note_frame(self, msg) -> None:
        try:
            self.encoders.note(float(msg.header.stamp.to_sec()))
        except (AttributeError, TypeError, ValueError):
            pass    # a frame without a usable stamp says nothing of the encoders' clock

    def _on_image(self, msg) -> None:
        t_in = time.perf_counter()
        try:
            row = image_row(msg)
        except MalformedImage as exc:
            self.counts["malformed"] += 1
            self._log_once("malformed:" + exc.kind, f"skipping malformed image on "
                           f"{self.opts.image_topic}: {exc}")
            return
        except Exception as exc:  # never let a message kill the node
            self.counts["malformed"] += 1
            self._log_once("error:" + type(exc).__name__, f"skipping unreadable image: {exc!r}")
            return
        with self.lock:
            if not self.ready:   # starting or finished: still one answer (a stop) per frame
                self.counts["not_ready"] += 1
                self._note_frame(msg)
                # The simulator's end of /cmd_vel can count our connection a moment before our
                # end does, and a Twist published before ours counts it reaches nobody: such a
                # frame is answered once start() sees the connection.
                if self.pub.get_num_connections() < 1:
                    self._answer_owed = True
                else:
                    self._try_stop()
                return
            self._last_valid = time.monotonic()
            if self._stopped_by_watchdog:
                self._stopped_by_watchdog = False
                self.rospy.loginfo("camera frames are back")
            self.counts["frames"] += 1
            stamp = msg.header.stamp.to_sec()
            if self.opts.watchdog_clock == "sim":
                # the frame's own stamp: the node's copy of /clock comes on another connection,
                # and on a busy machine it lagged frames behind, then jumped ahead of them
                self._last_valid_sim = stamp if stamp > 0 else self.rospy.get_time()
            self._check_clock_jump(stamp)
            if self.t0_ros is None:
                self.t0_ros = stamp
            if self.done.is_set():
                self._publish_stop()
                return
            if self._need_reset:
                self._need_reset = False
                self._last_stamp = max(self._last_stamp, stamp)   # this frame is stale too
                self._end_episode_reset()
                return
            if self._is_stale(stamp):
                self.counts["stale_skipped"] += 1
                self._publish_stop()
                return
            self._last_stamp = max(self._last_stamp, stamp)
            self._decide(row, stamp)
            self.latency_us.append((time.perf_counter() - t_in) * 1e6)

    def _decide(self, row: np.ndarray, stamp: float) -> None:
        """The brain's answer to a fresh frame: its wheels, or a stop (and a reset) at an end."""
        state = row_state(row)
        try:
            action, wheels, end, waiting = self.brain.decide(state, row, self._encoders(stamp))
        except CannotDrive as exc:
            self.counts["undrivable"] += 1
            self._log_once("undrivable", f"{exc}: answered with a stop")
            self._publish_stop()
            return
        if end is None and not waiting:
            self._publish(wheels)
            return
        if end is not None:
            self.counts["episodes_ended"] += 1
            self._after_episode()
        if self.brain.done:
            self._publish_stop()
            self.done.set()
        elif self.opts.reset == "service":
            if waiting:
                self._log_once("waiting", "the line is not visible at the reset pose")
            self._end_episode_reset()
        else:
            self._publish_stop()

    def _check_clock_jump(self, stamp: float) -> None:
        """Stamps that go back mean the camera's clock restarted (e.g. the simulator): the old
        stamps say nothing any more; a learning episode in progress is ended and reset."""
        if stamp >= self._last_stamp:
            return
        self.counts["clock_jumps"] += 1
        self.rospy.logwarn(f"camera stamps jumped back from {self._last_stamp:.3f} s to "
                           f"{stamp:.3f} s (the simulator restarted?): starting over")
        self._last_stamp = 0.0
        self._stale_after = None
        learner = getattr(self.brain, "learner", None)
        if learner is not None and learner.running:
            learner.abort("stalled")
        self._need_reset = self._need_reset or (learner is not None and self.opts.reset == "service")

    def _is_stale(self, stamp: float) -> bool:
        if self._stale_after is None:
            return False
        if stamp == 0.0:   # an unstamped camera: skip a fixed number of frames instead
            self._stale_after = None
            self._settle = max(self._settle, 1)
        elif stamp <= self._stale_after:
            return True
        else:
            self._stale_after = None
        if self._settle > 0:
            self._settle -= 1
            return True
        return False

    def _after_episode(self) -> None:
        learner = getattr(self.brain, "learner", None)
        every = self.opts.log_every
        if learner is not None and every and len(learner.episodes) % every == 0:
            recent = learner.episodes[-every:]
            self.rospy.loginfo(
                f"episode {len(learner.episodes)}/{learner.cfg.episodes}: epsilon "
                f"{learner.episodes[-1].epsilon:.3f}, mean steps {np.mean([e.steps for e in recent]):.0f}"
                f", {learner.total_steps} steps, {time.perf_counter() - self.t0_wall:.1f} s")

    # -- reset and stop -------------------------------------------------------------------------

    def _end_episode_reset(self) -> None:
        """Reset the robot to the start pose, then stop it; later frames up to now are stale."""
        self._reset_robot()
        self._publish_stop()

    def _reset_robot(self) -> None:
        o, rospy = self.opts, self.rospy
        if o.reset != "service":
            return
        from geometry_msgs.msg import Pose, Twist

        from linefollow.ros.gazebo_msgs.msg import ModelState

        x, y, yaw = o.reset_pose
        pose = Pose()
        pose.position.x, pose.position.y, pose.position.z = x, y, o.reset_z
        (pose.orientation.x, pose.orientation.y, pose.orientation.z,
         pose.orientation.w) = yaw_to_quaternion(yaw)
        state = ModelState(model_name=o.model_name, pose=pose, twist=Twist(),
                           reference_frame=o.reference_frame)
        self.counts["resets"] += 1
        try:
            if self._proxy is None:
                self._connect_service(required=False)
            resp = self._proxy(state)
            if not resp.success:
                self.counts["reset_failures"] += 1
                self._log_once("reset-refused", f"{o.set_model_state} refused: "
                               f"{resp.status_message}")
        except Exception as exc:  # service gone: keep the robot stopped, try again next time
            self.counts["reset_failures"] += 1
            self._log_once("reset-error", f"{o.set_model_state} failed: {exc}")
            self._proxy = None
        now = rospy.Time.now().to_sec()
        # Frames stamped up to now show the old pose. A camera on another clock than ours
        # (e.g. Gazebo's sim time while this node runs on wall time) is judged by its own stamps.
        threshold = self._last_stamp
        if now > 0 and abs(now - self._last_stamp) < 5.0:
            threshold = max(threshold, now)
        self._stale_after = threshold
        self._settle = o.settle_frames

    def _twist(self, right: float, left: float):
        t = self.Twist()
        t.linear.x, t.linear.y, t.angular.z = self.opts.convention.to_twist(right, left)
        return t

    def _publish(self, wheels) -> None:
        right, left = float(wheels[0]), float(wheels[1])
        if not (np.isfinite(right) and np.isfinite(left)):
            self.counts["clamped"] += 1
            self._log_once("non-finite", f"non-finite wheel speeds ({right}, {left}): stopped")
            right = left = 0.0
        lim = self.opts.max_wheel_speed
        if abs(right) > lim or abs(left) > lim:
            self.counts["clamped"] += 1
            self._log_once("clamped", f"wheel speeds ({right:.3g}, {left:.3g}) clamped to "
                           f"+-{lim:g} rad/s")
            right, left = min(max(right, -lim), lim), min(max(left, -lim), lim)
        self.pub.publish(self._twist(right, left))

    def _publish_stop(self) -> None:
        self.pub.publish(self.Twist())

    # -- main thread -------------------------------------------------------------------------------

    def run(self) -> bool:
        """start() then spin(); True when interrupted (Ctrl-C, SIGTERM, SIGHUP), even during
        start(). The robot gets a stop whichever way this ends (an error too)."""
        try:
            self.start()
            return self.spin()
        except KeyboardInterrupt:
            return True
        finally:
            self._final_stop()

    def _final_stop(self) -> None:
        with self.lock:
            self.ready = False
            self._try_stop()

    def _try_stop(self) -> None:
        try:
            self._publish_stop()
        except Exception:  # publisher already closed at shutdown
            pass

    def spin(self) -> bool:
        """Until learning is done or shutdown; runs the watchdog. True when interrupted (Ctrl-C)."""
        from linefollow.ros.master import MasterWatch

        rospy = self.rospy
        watch = MasterWatch(rospy)
        wait = min(0.05, self.opts.watchdog / 4) if self.opts.watchdog > 0 else 0.05
        interrupted = False
        try:
            while not rospy.is_shutdown() and not self.done.is_set():
                self.done.wait(max(wait, 0.001))
                signals.raise_if_stopped()    # a signal whose KeyboardInterrupt was lost
                self._watchdog()
                watch.check()
        except KeyboardInterrupt:
            interrupted = True
        finally:
            self._final_stop()
        return interrupted

    def _watchdog(self) -> None:
        if self.opts.watchdog <= 0:
            return
        with self.lock:
            if self._stopped_by_watchdog or not self.ready:
                return
            idle = self._idle()
            if idle < self.opts.watchdog:
                return
            self._stopped_by_watchdog = True
            self.counts["watchdog_stops"] += 1
            self._publish_stop()
            learner = getattr(self.brain, "learner", None)
            if learner is not None and learner.running:
                learner.abort("stalled")
                self._need_reset = self.opts.reset == "service"
            clock = " of sim time" if self.opts.watchdog_clock == "sim" else ""
            self.rospy.logwarn(f"no camera frame for {idle:.2f} s{clock}: stopped the robot")

    def _idle(self) -> float:
        """Seconds since the last valid frame (or the start), on the watchdog's clock."""
        if self.opts.watchdog_clock != "sim":
            return time.monotonic() - self._last_valid
        now = self.rospy.get_time()
        # no frame yet, or the clock went back further than a lagging copy of it does: restarted
        if self._last_valid_sim is None or now < self._last_valid_sim - CLOCK_RESTART_S:
            self._last_valid_sim = now
        return now - self._last_valid_sim

    def stats(self) -> dict:
        lat = np.array(self.latency_us) / 1000.0
        d = dict(self.counts)
        if len(lat):
            d.update(node_median_ms=float(np.median(lat)), node_p99_ms=float(np.percentile(lat, 99)),
                     node_max_ms=float(lat.max()), node_samples=int(len(lat)))
        return d

    def write_stats(self) -> None:
        if self.stats_path:
            with open(self.stats_path, "w") as fh:
                json.dump(self.stats(), fh, indent=2)
