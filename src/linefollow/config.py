"""Every tunable number in one typed place.

Defaults are the original ReinforcementMatrix values (see README, "Mapping to the original").
Each field's ``metadata["help"]`` is the text the command line shows for it.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from typing import Any

from linefollow.common.errors import LinefollowError

# The largest seed (numpy's and torch's generators take 64-bit seeds; torch's signed).
MAX_SEED = 2**63 - 1
# The step limit of an episode (about three laps at 15 rad/s): the learners' --max-steps, the
# simulator's and the Gymnasium env's default, declared once here.
STEP_LIMIT = 3500
# The longest drive [simulated s] --max-time may ask for (about 2.8 M frames at 14 frames/s).
MAX_DRIVE_TIME_S = 2e5


# The camera's renderers (CameraConfig.renderer): camera.Camera.render and analytic.render.
RENDERERS = ("texture", "analytic")
# Where the step's sines and cosines come from (PhysicsConfig.trig): trig.py.
TRIG = ("libm", "portable")


def _f(default: Any, help: str, lo: float | None = None, hi: float | None = None,
       choices: tuple[str, ...] | None = None) -> Any:
    """A config field with its help text and the closed range of valid values (or, for a
    string, the names it may take)."""
    return field(default=default, metadata={"help": help, "lo": lo, "hi": hi, "choices": choices})


class ConfigError(LinefollowError):
    """An option value out of its valid range. A message about one field starts "FIELD = VALUE"
    (the field's name with dashes): ``options.replace_options`` names it as the option typed."""


# The names of the observation, action and reward modes: what a config may choose. Each is one
# class in world/modes.py, whose tables implement exactly these (checked when it is imported).
OBS_MODES = ("state", "row", "rows")
ACTION_MODES = ("steer", "steer-speed", "wheels", "wheels-normalised")
REWARD_MODES = ("table", "progress")
# The simulation engines a robot can be driven in (engines/): the batched core (our 2-D model,
# calibrated to Gazebo's laps) and MuJoCo (a rigid-body engine, extra `mujoco`).
ENGINES = ("core", "mujoco")
# The two numbers a PPO racing driver's Gaussian samples (learners/ppo.py, to_wheels): the two
# normalised wheel speeds, or a speed and a turn (right = speed + turn, left = speed - turn).
PPO_ACTION_BASES = ("wheels", "speed-turn")


def _one_of(name: str, value: str, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise ConfigError(f"{name} = {value!r}: choose {', '.join(choices)}")


class _Checked:
    """Rejects out-of-range values at construction, naming the field and its range."""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            choices = f.metadata.get("choices")
            if choices is not None and v not in choices:
                raise ConfigError(f"{f.name.replace('_', '-')} = {v!r}: choose {', '.join(choices)}")
            lo, hi = f.metadata.get("lo"), f.metadata.get("hi")
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                continue
            if not math.isfinite(v) or (lo is not None and v < lo) or (hi is not None and v > hi):
                rng = f"[{'-inf' if lo is None else lo}, {'inf' if hi is None else hi}]"
                raise ConfigError(f"{f.name.replace('_', '-')} = {v} is outside {rng}")


@dataclass(frozen=True)
class RobotConfig(_Checked):
    """The three_pi robot: geometry of the original URDF."""

    wheel_radius: float = _f(0.040, "wheel radius [m]", 1e-3, 1.0)
    wheel_separation: float = _f(0.168, "distance between the wheels [m]", 1e-3, 2.0)


@dataclass(frozen=True)
class CameraConfig(_Checked):
    """The one-row camera of the original world (pinhole, pitched at the floor)."""

    width: int = _f(50, "pixels in the row", 1, 4096)
    height: int = _f(1, "rows in the image", 1, 4096)
    hfov: float = _f(1.085595, "horizontal field of view [rad]", 0.01, 3.0)
    # pi/7 from the URDF plus the 3.4 deg nose-down rest tilt of the body on its caster.
    pitch: float = _f(math.pi / 7 + math.radians(3.4), "downward pitch of the optical axis [rad]", 0.01,
                      math.pi / 2)
    height_above_ground: float = _f(0.135, "optical centre above the floor [m]", 1e-3, 10.0)
    # Mount x = 0.08 m on the chassis, shifted forward by the body tilt: 0.087 m ahead of the axle.
    forward_of_axle: float = _f(0.087, "optical centre ahead of the wheel axle [m]", -1.0, 1.0)
    clip_near: float = _f(0.1, "near clip distance [m]", 0.0, 100.0)
    clip_far: float = _f(1.0, "far clip distance [m]", 0.0, 100.0)
    rate: float = _f(14.0, "frames per second; one control step per frame (Gazebo measured 12-14 Hz)",
                     0.1, 10000.0)
    renderer: str = _f("texture", "how the camera sees the floor: texture (the floor's texels; "
                       "every track, the reference) or analytic (from the line's geometry; "
                       "built-in and random tracks, faster: docs/benchmarks.md; analytic.py)",
                       choices=RENDERERS)

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.clip_near < self.clip_far:   # else every ray is clipped: the camera sees nothing
            raise ConfigError(f"clip-near = {self.clip_near} must be less than clip-far = "
                              f"{self.clip_far}")


@dataclass(frozen=True)
class ActionConfig(_Checked):
    """Wheel speeds of the seven steering actions (the original's motor plugin, rad/s)."""

    speed: float = _f(15.0, "base wheel speed [rad/s] (15 rad/s = 0.6 m/s)", 0.0, 1000.0)
    sharp_divisor: float = _f(7.0, "sharp turn offset = speed / this", 1e-3, 1e6)
    middle_divisor: float = _f(8.5, "turn offset = speed / this", 1e-3, 1e6)
    slight_divisor: float = _f(10.0, "slight turn offset = speed / this", 1e-3, 1e6)
    actions: str = _f("steer", "what a learner commands (modes.py): steer (the 7 steering actions "
                      "at the base speed), steer-speed (7 steering x slower/keep/faster) or wheels "
                      "(both wheel speeds, continuous)")
    speed_step: float = _f(5.0, "steer-speed: base speed change of slower / faster [rad/s]", 0.0,
                           1000.0)

    def __post_init__(self) -> None:
        super().__post_init__()
        _one_of("actions", self.actions, ACTION_MODES)


# The largest line reward in size (RewardConfig.line_rewards; the original's largest is 1000). An
# update moves a Q-value by at most a reward's size (alpha, gamma <= 1), so even 1e9 episodes of
# 1e9 steps keep a table below 1e24, far inside float64's range (1e308 learned a table of inf).
MAX_LINE_REWARD = 1e6


@dataclass(frozen=True)
class RewardConfig(_Checked):
    """What a learner is rewarded for (modes.py)."""

    reward: str = _f("table", "table (the original's reward of each line state) or progress "
                     "(metres along the line per step, a penalty for losing the line)")
    progress_per_metre: float = _f(1.0, "progress: reward per metre along the line", 0.0, 1e9)
    lost_penalty: float = _f(10.0, "progress: penalty for losing the line", 0.0, 1e9)
    # The original's line rewards (reinf_matrix_4.py): 0 for the middle, -1/-2/-3 further out,
    # -1000 for the lost line (state 7).
    line_rewards: str = _f("-3,-2,-1,0,-1,-2,-3,-1000", "table: the reward of each line state "
                           "0-7 (7 = line lost), comma-separated")

    def __post_init__(self) -> None:
        super().__post_init__()
        _one_of("reward", self.reward, REWARD_MODES)
        self.table()

    def table(self):
        """The line rewards as the (8,) array the simulator and the learners index by state."""
        import numpy as np

        try:
            values = np.array([float(v) for v in self.line_rewards.split(",")])
        except ValueError:
            values = np.zeros(0)
        if values.shape != (8,) or not (np.abs(values) <= MAX_LINE_REWARD).all():
            raise ConfigError(f"line-rewards = {self.line_rewards!r}: give 8 numbers in "
                              f"[-{MAX_LINE_REWARD:g}, {MAX_LINE_REWARD:g}], comma-separated "
                              "(line states 0-7)")
        return values


@dataclass(frozen=True)
class QLearningConfig(_Checked):
    """Tabular Q-learning as documented by the original (reinf_matrix_4.py)."""

    episodes: int = _f(2000, "learning episodes", 1, 10**9)
    alpha: float = _f(0.8, "learning rate alpha", 0.0, 1.0)
    gamma: float = _f(0.95, "discount factor gamma", 0.0, 1.0)
    epsilon_min: float = _f(0.01, "epsilon = min + (1 - min) * exp(-decay * episode)", 0.0, 1.0)
    epsilon_decay: float = _f(0.001, "per-episode decay rate of epsilon", 0.0, 100.0)
    # The original had no step limit, so a good driver's episode never ended. About three laps of
    # race_city at 15 rad/s (49 m at 0.6 m/s and 14 frames/s = 1143 steps per lap).
    max_steps: int = _f(STEP_LIMIT, "steps after which an episode is truncated", 1, 10**9)
    random_start: bool = _f(False, "start each episode at a random one of the original's poses on the line")

    def epsilon(self, episode: int) -> float:
        return self.epsilon_min + (1.0 - self.epsilon_min) * math.exp(-self.epsilon_decay * episode)


@dataclass(frozen=True)
class SpeedQConfig(_Checked):
    """The original's speed learner (Speed_4: reinf_matrix_2.py + Bot_2.py), train --algo q-speed."""

    low: float = _f(20.0, "lowest driving wheel speed [rad/s]; each episode starts at it", 1e-3,
                    1000.0)
    high: float = _f(40.0, "highest driving wheel speed [rad/s] (4 speed bins over [low, high])",
                     1e-3, 1000.0)
    change: float = _f(0.05, "slower / faster change both wheels by this fraction", 1e-4, 0.9)
    line_weight: float = _f(2.0, "reward = line weight x the line state's reward + ...", 0.0, 1e6)
    speed_weight: float = _f(1.0, "... + speed weight x the speed reward (bin 0-3: 0-3)", 0.0, 1e6)
    stopped_reward: float = _f(-3.0, "speed reward while stopped (state 29, speed 0)", -1e6, 1e6)
    # Speed_4's episodes: at most 100 steps (7 s); the default of --max-steps for q-speed.
    max_steps: int = _f(100, "steps after which an episode is truncated", 1, 10**9)

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.low < self.high:
            raise ConfigError(f"q-speed-low = {self.low} must be below q-speed-high = {self.high}")


@dataclass(frozen=True)
class SimConfig(_Checked):
    """What the embedded simulator needs besides the track."""

    robot: RobotConfig = field(default_factory=RobotConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    actions: ActionConfig = field(default_factory=ActionConfig)
    physics: "PhysicsConfig" = field(default_factory=lambda: PhysicsConfig())
    reward: RewardConfig = field(default_factory=RewardConfig)


def to_dict(cfg: Any) -> dict[str, Any]:
    return dataclasses.asdict(cfg)


def to_json(cfg: Any) -> str:
    return json.dumps(to_dict(cfg), indent=2, sort_keys=True)


def _field_value(f: dataclasses.Field, value: Any, where: str) -> Any:
    """``value`` read from JSON for the field ``f``, of the type of its default (a whole number
    for an int, a number for a float, true/false for a bool, text for a str, an object for a
    nested config); ConfigError naming ``where`` otherwise."""
    default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
    if dataclasses.is_dataclass(default):
        return from_dict(type(default), value, where)
    if isinstance(default, bool):
        ok, kind = isinstance(value, bool), "true or false"
    elif isinstance(default, int):
        ok, kind = isinstance(value, int) and not isinstance(value, bool), "a whole number"
    elif isinstance(default, float):
        ok, kind = isinstance(value, (int, float)) and not isinstance(value, bool), "a number"
        if ok and abs(value) > 1e300:   # float(10**400) would raise OverflowError
            ok, kind = False, "a number of this setting's range"
        value = float(value) if ok else value
    else:
        ok, kind = isinstance(value, str), "text"
    if not ok:
        raise ConfigError(f"{where} = {json.dumps(value)[:60]} is not {kind}")
    return value


def from_dict(cls: type, data: Any, where: str = "") -> Any:
    """The config ``cls`` from its JSON form (a run's ``config.json``): each key one of its
    fields, each value of the field's type and in its range, missing ones at their defaults.
    Anything else is one ConfigError that names the key (``where`` prefixes it)."""
    if not isinstance(data, dict):
        raise ConfigError(f"{where or cls.__name__} is not an object of settings")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(str(k) for k in data if k not in fields)
    if unknown:
        raise ConfigError(f"{where or cls.__name__}: {', '.join(unknown)[:80]} is not a "
                          f"setting of {cls.__name__}")
    values = {k: _field_value(fields[k], v, f"{where}.{k}" if where else k)
              for k, v in data.items()}
    try:
        return cls(**values)
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}" if where else str(exc)) from None


def replace(cfg: Any, **changes: Any) -> Any:
    """``dataclasses.replace`` that names the valid fields when given a wrong one."""
    names = {f.name for f in dataclasses.fields(cfg)}
    unknown = sorted(set(changes) - names)
    if unknown:
        raise ValueError(f"unknown {type(cfg).__name__} field(s) {unknown}; valid: {sorted(names)}")
    return dataclasses.replace(cfg, **changes)


@dataclass(frozen=True)
class PhysicsConfig(_Checked):
    """What Gazebo adds to the kinematics: motor response, latency, slip, noise.

    The defaults are fitted by ``linefollow calibrate`` to the original's recorded Gazebo lap
    times of its hand controller (docs/fidelity.md); ``PhysicsConfig.ideal()`` (``--ideal``)
    switches every effect off, which gives the purely kinematic simulator bit for bit.
    """

    # -- calibrated to Gazebo (``linefollow calibrate``, docs/fidelity.md) ---------------------
    # latency, wheel_slip, lateral_friction: fitted; plugin_rate, motor_torque, mass: the
    # original's plugin and URDF; motor_time_constant 0: ODE's joint motor reaches the target
    # speed within one physics step whenever the torque limit allows (it is the binding limit).
    latency: float = _f(0.0, "delay from a camera frame to its wheel command reaching the motor "
                        "plugin [s] (image transport, perception, ROS messages)", 0.0, 1.0)
    plugin_rate: float = _f(30.0, "rate at which the motor plugin re-applies the latest command "
                            "[Hz] (the original's plugin: <= 30 Hz); 0 = continuously", 0.0, 10000.0)
    motor_time_constant: float = _f(0.0, "first-order time constant of the wheel-speed response to "
                                    "the applied command [s] (joint velocity controller)", 0.0, 10.0)
    motor_torque: float = _f(6.0, "max wheel torque [N m] (limits wheel acceleration); 0 = unlimited",
                             0.0, 1e6)
    mass: float = _f(10.0, "robot mass [kg] (each wheel accelerates half of it)", 0.01, 1e6)
    wheel_slip: float = _f(0.075, "fraction of the wheels' surface speed lost to slip and tyre "
                           "compression (ground speed = (1 - slip) r w)", 0.0, 0.9)
    lateral_friction: float = _f(0.08, "friction coefficient limiting centripetal acceleration to "
                                 "mu g (the path curvature saturates); 0 = unlimited", 0.0, 100.0)
    max_wheel_speed: float = _f(60.0, "motor saturation: commanded wheel speeds are clamped to "
                                "[-this, this] [rad/s]", 1e-3, 1e4)
    friction_circle: bool = _f(False, "limit longitudinal and lateral ground acceleration together "
                               "to lateral-friction g (no braking harder than the tyres allow)")
    substep_rate: float = _f(210.0, "integration sub-steps per second (within each camera frame)",
                             1.0, 100000.0)
    # -- robustness settings for evaluation (neutral by default) ------------------------------
    sensor_noise: float = _f(0.0, "std of Gaussian grey-level noise added to every camera pixel", 0.0,
                             255.0)
    motor_gain: float = _f(1.0, "factor on both commanded wheel speeds (weak or strong motors)", 0.0,
                           10.0)
    motor_imbalance: float = _f(0.0, "right wheel speed x (1 + this), left x (1 - this)", -0.5, 0.5)
    noise_seed: int = _f(0, "seed of the simulator's sensor-noise generator", 0, MAX_SEED)
    # -- arithmetic ------------------------------------------------------------------------
    trig: str = _f("portable", "sines and cosines of headings: portable (linefollow's own: the "
                   "same bits on every machine and in both backends, faster; trig.py) or libm "
                   "(numpy's and the platform's maths library)", choices=TRIG)

    @classmethod
    def ideal(cls) -> "PhysicsConfig":
        """Every effect off: the purely kinematic simulator."""
        return cls(latency=0.0, plugin_rate=0.0, motor_time_constant=0.0, motor_torque=0.0,
                   wheel_slip=0.0, lateral_friction=0.0, sensor_noise=0.0, motor_gain=1.0,
                   motor_imbalance=0.0)

    @property
    def dynamic(self) -> bool:
        """Whether any effect on the motion is on (else the exact kinematic step is used)."""
        return bool(self.latency > 0 or self.plugin_rate > 0 or self.motor_time_constant > 0
                    or self.motor_torque > 0 or self.wheel_slip > 0 or self.lateral_friction > 0
                    or self.motor_gain != 1.0 or self.motor_imbalance != 0.0)



# MuJoCo's integrators and the wheel's contact shapes (MujocoConfig); the floor texture's sampling.
MUJOCO_INTEGRATORS = ("implicitfast", "implicit", "Euler", "RK4")
WHEEL_CONTACTS = ("sphere", "cylinder")
# "linear": bilinear without mipmaps (line edges one pixel wide, as in the recorded Gazebo
# frames); "nearest": the core's texel lookup; "mipmap": MuJoCo's own trilinear sampling, which
# blurs a 50 x 1 row's line edges over 4-5 pixels.
TEXTURE_FILTERS = ("linear", "nearest", "mipmap")


@dataclass(frozen=True)
class MujocoConfig(_Checked):
    """What the original's Gazebo world leaves open in the MuJoCo engine (engines/mujoco).

    The defaults are the calibrated fit (``linefollow calibrate --engine mujoco``, the best of
    its default grid by the core's objective, docs/fidelity.md): a gentle servo with a viscous
    loss in the wheel joints, the contact as rigid as MuJoCo's recommended stiffest, and a low
    wheel grip with which the fifth recorded speed set leaves the line as in Gazebo. ``MujocoConfig.original()`` has the original's
    contact values (mu 1, rigid, a stiff servo). The PhysicsConfig options the MuJoCo engine reads
    are the facts (plugin_rate, motor_torque, mass, latency) and the robustness settings; its
    slip and grip come from the contact below, not from wheel_slip or lateral_friction.
    """

    friction: float = _f(0.098, "wheel-floor sliding friction coefficient (the caster has none; "
                         "the original's is 1)", 0.0, 10.0)
    servo_gain: float = _f(1.0, "wheel velocity servo gain [N m per rad/s] (under motor_torque)",
                           1e-6, 1e4)
    wheel_damping: float = _f(0.08, "viscous loss in each wheel joint [N m s/rad]: the wheel turns "
                              "at servo-gain / (servo-gain + this) of its target", 0.0, 1e3)
    armature: float = _f(0.0, "rotor inertia added to each wheel joint [kg m^2]", 0.0, 10.0)
    contact_time_constant: float = _f(0.002, "contact time constant (solref) [s]; MuJoCo's stiffest "
                                      "recommended is two 1 ms steps", 1e-4, 1.0)
    contact_damping_ratio: float = _f(1.0, "contact damping ratio (solref)", 0.0, 100.0)
    contact_dmin: float = _f(0.9, "contact impedance at zero penetration (solimp)", 1e-4, 0.9999)
    contact_dmax: float = _f(0.95, "contact impedance at full penetration (solimp)", 1e-4, 0.9999)
    contact_width: float = _f(0.001, "penetration over which the impedance goes from dmin to dmax "
                              "[m] (solimp)", 0.0, 1.0)
    impratio: float = _f(1.0, "friction-to-normal impedance ratio (elliptic cone)", 1e-3, 1e3)
    integrator: str = _f("implicitfast", "MuJoCo integrator (implicit in the servo's velocity "
                         "term: stable at any gain)", choices=MUJOCO_INTEGRATORS)
    wheel_contact: str = _f("sphere", "the wheel's contact shape: sphere (one point under the "
                            "axle) or cylinder (the true shape: two rim points)",
                            choices=WHEEL_CONTACTS)
    texture_filter: str = _f("linear", "sampling of the floor texture by the camera: linear, "
                             "nearest (the core's) or mipmap (MuJoCo's default)",
                             choices=TEXTURE_FILTERS)

    @classmethod
    def original(cls) -> "MujocoConfig":
        """The original's contact values: mu 1, rigid contact, a stiff servo, no joint loss."""
        return cls(friction=1.0, servo_gain=10.0, wheel_damping=0.0)


@dataclass(frozen=True)
class DQNConfig(_Checked):
    """Deep Q-learning from camera rows (DQN / Double DQN, PyTorch; the [dqn] extra)."""

    steps: int = _f(50_000, "learning budget in environment steps (summed over all robots)", 1,
                    10**10)
    obs: str = _f("rows", "network input: rows (last k camera rows), row (one row) or state "
                  "(one-hot line state)")
    k: int = _f(4, "camera rows stacked in the input (obs rows)", 1, 64)
    num_envs: int = _f(32, "robots collecting experience in one batched simulator", 1, 4096)
    max_steps: int = _f(STEP_LIMIT, "steps after which an episode is truncated (not terminal: bootstrapped)",
                        1, 10**9)
    random_start: bool = _f(False, "start each episode at a random one of the track's start poses")
    start_lateral: float = _f(0.03, "start up to this far left or right of the start pose [m]", 0.0,
                              1.0)
    start_yaw: float = _f(0.1, "start turned by up to this angle [rad]", 0.0, math.pi)
    double: bool = _f(True, "Double DQN: the online net picks the next action, the target net "
                      "scores it (set by --algo)")
    hidden: str = _f("64,64", "hidden layer sizes of the Q-network MLP, comma-separated")
    learning_rate: float = _f(1e-3, "Adam learning rate", 0.0, 1.0)
    buffer_size: int = _f(100_000, "replay memory size [transitions]", 1, 10**8)
    batch_size: int = _f(512, "transitions per gradient step", 1, 65536)
    gamma: float = _f(0.98, "discount factor", 0.0, 1.0)
    reward_scale: float = _f(0.01, "factor on the rewards the network learns (-1000 lost -> -10)",
                             1e-9, 1e9)
    learning_starts: int = _f(2_000, "environment steps of experience before learning starts", 0,
                              10**10)
    train_frequency: int = _f(32, "environment steps per gradient step (summed over all robots: "
                              "with 32 robots, 32 is one gradient step per batched step)", 1, 10**6)
    target_update: int = _f(1_000, "environment steps between target network updates", 1, 10**9)
    tau: float = _f(1.0, "target update: target = tau * online + (1 - tau) * target (1 = copy)",
                    0.0, 1.0)
    huber: bool = _f(True, "Huber (smooth L1) loss; --no-dqn-huber for squared error")
    grad_clip: float = _f(10.0, "max gradient norm (0 = no clipping)", 0.0, 1e9)
    epsilon_schedule: str = _f("linear", "exploration schedule: linear or exp")
    epsilon_start: float = _f(1.0, "epsilon at the first step", 0.0, 1.0)
    epsilon_end: float = _f(0.02, "final epsilon", 0.0, 1.0)
    epsilon_fraction: float = _f(0.2, "linear: fraction of the budget over which epsilon falls "
                                 "from start to end", 1e-9, 1.0)
    epsilon_decay: float = _f(1e-4, "exp: epsilon = end + (start - end) exp(-decay * step)", 0.0, 1.0)
    threads: int = _f(1, "torch CPU threads", 1, 256)

    def epsilon(self, step: int) -> float:
        if self.epsilon_schedule == "exp":
            return self.epsilon_end + (self.epsilon_start - self.epsilon_end) * math.exp(
                -self.epsilon_decay * step)
        frac = min(1.0, step / (self.epsilon_fraction * self.steps))
        return self.epsilon_start + frac * (self.epsilon_end - self.epsilon_start)

    def hidden_sizes(self) -> tuple[int, ...]:
        try:   # an empty size ("64,,64", "64,") is refused, not skipped: it is a typo
            sizes = tuple(int(h) for h in self.hidden.split(","))
        except ValueError:
            sizes = (0,)
        if not sizes or min(sizes) < 1:
            raise ConfigError(f"hidden = {self.hidden!r}: give layer sizes like 64,64 (whole "
                              "numbers, each at least 1)")
        return sizes

    def __post_init__(self) -> None:
        super().__post_init__()
        _one_of("obs", self.obs, OBS_MODES)
        if self.epsilon_schedule not in ("linear", "exp"):
            raise ConfigError(f"epsilon-schedule = {self.epsilon_schedule!r}: choose linear or exp")
        if self.batch_size > self.buffer_size:   # else no batch is ever drawn: nothing learned
            raise ConfigError(f"batch-size = {self.batch_size} is more than buffer-size = "
                              f"{self.buffer_size}: the replay memory never holds one batch")
        self.hidden_sizes()


@dataclass(frozen=True)
class CEMConfig(_Checked):
    """The learned racing driver: cross-entropy method on a small network (cem.py)."""

    generations: int = _f(100, "generations (each: every candidate drives every training track)", 1,
                          10**6)
    population: int = _f(48, "candidate networks per generation (even: mirrored pairs)", 2, 10**5)
    elite_fraction: float = _f(0.25, "fraction of the population the next Gaussian is fitted to",
                               1e-6, 1.0)
    sigma_init: float = _f(0.5, "initial standard deviation of every weight", 0.0, 100.0)
    sigma_keep: float = _f(0.1, "share of the old standard deviation kept at each refit", 0.0, 1.0)
    sigma_floor: float = _f(1e-3, "added to every standard deviation at each refit", 0.0, 100.0)
    hidden: int = _f(16, "hidden units of the network (one tanh layer)", 1, 4096)
    k: int = _f(4, "camera rows the network sees (the last k frames)", 1, 64)
    # Random tracks with seeds well away from the held-out random:9000-9019 of the README.
    tracks: str = _f("race_city,random:1001..1012", "training tracks, comma-separated, random:A..B "
                     "for a range (every generation drives from random points of each)")
    starts: int = _f(2, "random starting points per track and generation", 1, 10**4)
    rolling: float = _f(0.8, "with the friction circle, the second half of the starts begin "
                        "rolling straight ahead at a random wheel speed up to this fraction of "
                        "the cap (0: all from rest)", 0.0, 1.0)
    horizon_s: float = _f(20.0, "simulated seconds of each episode", 0.1, 1e5)
    # Under the circle a driver's speed can creep up over laps: longer episodes show where to.
    circle_horizon_s: float = _f(80.0, "simulated seconds of each episode with the friction "
                                 "circle (returns weighed per --cem-horizon-s, so both physics "
                                 "count alike)", 0.1, 1e5)
    # One network for both physics: it can tell them apart only if it has driven in both.
    both_physics: bool = _f(True, "every candidate drives each start twice, without and with the "
                            "friction circle, scored on the mean of both (else only in the "
                            "physics of the simulator options)")
    grip_scale: float = _f(0.1, "the network's grip input is min(1, peak / this): peak the largest "
                           "change of the mean wheel speed its encoders saw between two frames, a "
                           "fraction of the cap (the circle allows about 0.025)", 1e-6, 1.0)
    speed_input: bool = _f(True, "the network sees the encoders' wheel speeds (else only the "
                           "grip they found)")
    # A generation's mean can lose the line once where its neighbours do not; a check drive of
    # the first training track picks among the last means (held-out tracks stay unseen).
    select: int = _f(10, "the last K generations' means each drive 3 laps of the first training "
                     "track in every physics of the training; the model is the fastest of those "
                     "that lap with no line lost in all of them (0 or none clean: the last mean)",
                     0, 10**6)

    def __post_init__(self) -> None:
        super().__post_init__()
        count_tracks(self.tracks)


# The training tracks of one racing driver at the most: each is a floor texture of about 3 MB
# loaded before the first generation (0.1-0.2 s each; random:0..100000 ran on for minutes), and
# every generation drives them all. The default trains on 13.
MAX_CEM_TRACKS = 100
# A sweep's --tracks list, counted before it is expanded (random:0..10**12 would fill the memory
# listing them); 20 x 20 is the documented sweep, so this leaves room for any real one.
MAX_SWEEP_TRACKS = 10_000


def split_tracks(text: str, what: str = "cem-tracks") -> list[str | range]:
    """A comma-separated list of tracks (``race_city,random:1001..1012``), each ``random:A..B``
    kept as the range of its seeds: not listed, for a range may be huge. ConfigError, naming
    ``what``, for a range that is not A..B with A <= B."""
    parts: list[str | range] = []
    for part in (p.strip() for p in str(text).split(",")):
        if part.startswith("random:") and ".." in part:
            try:
                lo, hi = (int(v) for v in part[len("random:"):].split(".."))
            except ValueError:
                raise ConfigError(f"{what}: {part!r} is not random:A..B") from None
            if hi < lo:
                raise ConfigError(f"{what}: {part!r} is an empty range (B is below A)")
            parts.append(range(lo, hi + 1))
        elif part:
            parts.append(part)
    return parts


def count_tracks(text: str) -> int:
    """How many tracks a ``--cem-tracks`` list names (``race_city,random:1001..1012``: 13),
    counted without listing them; ConfigError for a bad range or a list of more than
    MAX_CEM_TRACKS."""
    n = sum(len(p) if isinstance(p, range) else 1 for p in split_tracks(text))
    if n == 0 or n > MAX_CEM_TRACKS:
        raise ConfigError(f"cem-tracks = {text[:60]!r} names {n:,} tracks: give 1 to "
                          f"{MAX_CEM_TRACKS}")
    return n


@dataclass(frozen=True)
class PPOConfig(_Checked):
    """The gradient racing driver: Stable-Baselines3 PPO on the racing driver's inputs (ppo.py)."""

    steps: int = _f(3_000_000, "learning budget in environment steps (summed over all robots)", 1,
                    10**10)
    num_envs: int = _f(64, "robots collecting experience in one batched simulator", 1, 4096)
    n_steps: int = _f(128, "steps of each robot per rollout (a rollout is num-envs x this)", 1,
                      10**6)
    batch_size: int = _f(2048, "transitions per gradient step", 2, 10**7)
    epochs: int = _f(10, "passes over each rollout", 1, 1000)
    learning_rate: float = _f(3e-4, "Adam learning rate", 0.0, 1.0)
    anneal_lr: bool = _f(False, "decay the learning rate linearly to 0 over the budget (as "
                         "CleanRL's PPO does)")
    # the last policies of a constant rate differ from update to update (some lose the line,
    # docs/racing.md); decaying only late keeps most of the budget at the full rate
    anneal_from: float = _f(0.0, "with --ppo-anneal-lr, the fraction of the budget spent at the "
                            "full rate before the linear decay to 0 begins", 0.0, 0.99)
    gamma: float = _f(0.99, "discount factor per frame (0.99: about 7 s at 14 frames/s)", 0.0, 1.0)
    gae_lambda: float = _f(0.95, "GAE lambda", 0.0, 1.0)
    clip_range: float = _f(0.2, "PPO's clip range of the probability ratio", 1e-6, 10.0)
    ent_coef: float = _f(0.0, "entropy bonus", 0.0, 10.0)
    # std 0.37 of the normalised wheel speeds (11 rad/s): std 1 (SB3's default) loses the line
    # within a few frames from every start, so early rollouts would hold nothing but penalties
    log_std_init: float = _f(-1.0, "initial log standard deviation of the Gaussian actions", -20.0,
                             2.0)
    # under the friction circle the wheels gain at most about 1.5 rad/s a frame, so noise drawn
    # anew every frame may average out before the robot's speed follows it; gSDE's noise is a
    # function of the state, redrawn every sde-sample-freq frames (docs/racing.md: what it gave)
    sde: bool = _f(False, "state-dependent exploration (gSDE, SB3's use_sde) instead of noise "
                   "drawn anew every frame")
    sde_sample_freq: int = _f(16, "with --ppo-sde, frames between two draws of the exploration "
                              "(-1: once a rollout)", -1, 10**6)
    # the untrained network's mean action is 0: half the cap on both wheels, 1.11 m/s, just below
    # race_city's corner speed under the circle (1.145 m/s); docs/racing.md has what starting
    # above it (0.2: 1.33 m/s) gave
    initial_action: float = _f(0.0, "the untrained policy's mean action on both wheels (-1 "
                               "stopped, 0 half the cap, 1 the cap; with --ppo-action-basis "
                               "speed-turn its speed, the turn 0)", -1.0, 1.0)
    # a speed and a turn each get their own learned std, meant to let the speed's noise outlast
    # the steering's, which must be precise to keep the line; on seeds 1 and 2 it did not
    # (docs/racing.md, "Four more changes")
    action_basis: str = _f("wheels", "what the Gaussian policy samples: the two wheel speeds, or "
                           "a speed and a turn (right = speed + turn, left = speed - turn, each "
                           "normalised)", choices=PPO_ACTION_BASES)
    hidden: int = _f(64, "units of each of the two tanh layers (policy and value apart)", 1, 4096)
    k: int = _f(4, "camera rows the network sees (the last k frames)", 1, 64)
    horizon_s: float = _f(30.0, "simulated seconds after which an episode is truncated "
                          "(bootstrapped, not terminal)", 0.1, 1e5)
    rolling: float = _f(0.8, "with the friction circle, half the starts begin rolling straight "
                        "ahead at a random wheel speed up to this fraction of the cap", 0.0, 1.0)
    grip_scale: float = _f(0.1, "the grip input is min(1, peak / this) (as --cem-grip-scale)",
                           1e-6, 1.0)
    track: str = _f("race_city", "training track (every episode starts at a random point of it)")
    # the circle-only driver learns speeds it holds only where grip is shared, and loses the
    # line without the circle (docs/racing.md); the CEM's race preset drives both for this too
    both_physics: bool = _f(False, "half the robots drive with the friction circle and half "
                            "without it, whatever --friction-circle says, so that one driver "
                            "learns both (an even --num-envs)")
    checkpoints: int = _f(10, "policies of the last rollouts kept (last_policies.npz), each "
                          "driven 10 laps by scripts/race_results.py --means", 0, 1000)
