"""A gradient racing driver: Stable-Baselines3 PPO on the native vector env (the ``sb3`` extra).

The driver sees what the CEM racing driver sees (``cem.features``): where the line is and how
wide it looks in each of the last k camera rows, the two wheel speeds its encoders read and the
grip it has found, never its map pose; it commands both wheel speeds in [-1, 1]
(``actions="wheels-normalised"``: -1 stopped, 1 the cap). Its reward is the CEM's
(``reward="progress"``: metres along the line, ``lost_penalty`` when the line is lost, which
ends the episode).

``RaceVecEnv`` is ``sb3.make_vec``'s adapter with these inputs and the CEM's training starts:
every episode starts at a random point of the training track, heading along the line; with the
friction circle half of them roll at a random wheel speed (the CEM's ``_rolling_speeds``: a
driver that only ever started from rest never learns to brake from speeds it reaches later).
Episodes end when the line is lost (terminal) or after ``horizon_s`` (bootstrapped by SB3).

``model.zip`` is SB3's, with a ``linefollow.json`` entry saying which inputs the network reads,
written with fixed timestamps and without SB3's clock readings, so that the same seed gives
the same bytes; ``sb3.load_model`` reads it without unpickling anything.
"""

from __future__ import annotations

import io
import json
import re
import time
import zipfile
from collections import deque
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from linefollow import __version__
from linefollow.common.errors import LinefollowError
from linefollow.config import PPO_ACTION_BASES, PPOConfig, SimConfig
from linefollow.learners import cem, sb3
from linefollow.world.track import Pose, load_track

META_ENTRY = sb3.META_ENTRY         # the zip entry that says what the network reads
MODEL_FORMAT = "linefollow-ppo-1"
ACTIONS = "wheels-normalised"
# SB3's data fields that hold clock readings or rolling buffers with them: left out of the zip
# (SB3's own load does without them), so that the same seed writes the same bytes
_CLOCK_FIELDS = ("start_time", "ep_info_buffer", "ep_success_buffer")
_ZIP_TIME = (1980, 1, 1, 0, 0, 0)  # the earliest a zip can say
_ADDRESS = re.compile(rb" at 0x[0-9a-f]+>")


def n_inputs(k: int) -> int:
    return cem.n_inputs(k, speed_input=True)


def to_wheels(action: np.ndarray, basis: str) -> np.ndarray:
    """The normalised wheel speeds (N, 2: right, left) of N actions in ``basis``
    (``PPOConfig.action_basis``): ``wheels`` as they are, ``speed-turn`` (s, t) as (s + t, s - t)."""
    a = np.asarray(action, dtype=np.float64).reshape(-1, 2)
    if basis == "speed-turn":
        return np.stack([a[:, 0] + a[:, 1], a[:, 0] - a[:, 1]], axis=1)
    return a


class RaceVecEnv(sb3.LineFollowVecEnv):
    """SB3's ``VecEnv`` of N racing robots: ``cem.features`` in, normalised wheel speeds out,
    starts at random points of the line (rolling under the friction circle)."""

    def __init__(self, cfg: PPOConfig, sim_cfg: SimConfig, seed: int, backend=None,
                 stream: tuple[int, ...] = ()):
        from gymnasium import spaces

        from linefollow.env.gym_env import LineFollowVectorEnv

        check_sim(sim_cfg)
        self.cfg = cfg
        # one torch thread from the first forward pass on (as make_vec): a sum over two threads
        # adds in another order, and the same seed would not give the same weights
        sb3.keep_threads(1)
        horizon = max(1, int(round(cfg.horizon_s * sim_cfg.camera.rate)))
        envs = LineFollowVectorEnv(cfg.num_envs, track=load_track(cfg.track), obs="rows",
                                   k=cfg.k, max_steps=horizon, sim_cfg=sim_cfg, backend=backend)
        envs.sim._threads_ok = False      # as make_vec: numba's threads and torch's fight
        super().__init__(envs, threads=1)
        self.observation_space = spaces.Box(-np.inf, np.inf, (n_inputs(cfg.k),), np.float32)
        self.rng = np.random.default_rng([seed, 25, *stream])
        self.fleet = envs._fleet
        self.wheel_max = sim_cfg.physics.max_wheel_speed
        self.rolls = sim_cfg.physics.friction_circle
        self.returns = np.zeros(cfg.num_envs)
        self.lengths = np.zeros(cfg.num_envs, dtype=np.int64)
        # each finished episode: (return, lost, metres along the line, steps, whole laps)
        self.finished: list[tuple[float, bool, float, int, int]] = []

    def features(self) -> np.ndarray:
        return cem.features(self.fleet.obs, self.wheel_max, self.cfg.grip_scale).astype(np.float32)

    def _start(self, idx: np.ndarray) -> None:
        """Robots ``idx`` to random points of the line, from rest or rolling."""
        track = self.fleet.track
        poses = []
        for s in self.rng.uniform(0.0, track.length, size=len(idx)):
            xy, yaw = track.line.point_at(float(s))
            poses.append(Pose(float(xy[0]), float(xy[1]), float(yaw), "random"))
        speeds = None
        if self.rolls:
            rolling = self.rng.random(len(idx)) < 0.5
            speeds = np.where(rolling, self.rng.uniform(0.0, self.cfg.rolling, len(idx)), 0.0)
            speeds = speeds * self.wheel_max
        fleet = self.fleet
        frame = fleet.sim.reset(idx, poses, speeds)
        fleet.act.reset(idx)
        fleet.rew.reset(idx, fleet.sim)
        fleet.obs.reset(idx, frame)
        self.envs._frame = frame
        self.returns[idx] = 0.0
        self.lengths[idx] = 0

    def reset(self):
        super().reset()
        self._start(np.arange(self.num_envs))
        return self.features()

    def step_async(self, actions: np.ndarray) -> None:
        super().step_async(to_wheels(actions, self.cfg.action_basis))

    def step_wait(self):
        _, reward, terminated, truncated, info = self.envs.step(self._actions)
        sb3.keep_threads(self.threads)
        done = terminated | truncated
        self.returns += reward
        self.lengths += 1
        x = self.features()
        infos: list[dict] = [sb3.GOING_ON] * self.num_envs
        if done.any():
            idx = np.flatnonzero(done)
            for i in idx.tolist():
                infos[i] = {"TimeLimit.truncated": bool(truncated[i] and not terminated[i]),
                            "terminal_observation": x[i].copy()}
                self.finished.append((float(self.returns[i]), bool(terminated[i]),
                                      float(info["progress"][i]), int(self.lengths[i]),
                                      int(info["laps"][i])))
            self.envs.restart(done)      # the env's own bookkeeping, then our starts
            self._start(idx)
            x[idx] = self.features()[idx]
        return x, reward.astype(np.float32), done, infos


class BothPhysicsVecEnv(sb3.VecEnv):
    """``PPOConfig.both_physics``: a ``RaceVecEnv`` of half the robots with the friction circle
    beside one of the other half without it, seen by SB3 as one ``VecEnv`` (the first half
    with the circle). Each half draws its own starts; the seeds are those one env of all the
    robots would get."""

    def __init__(self, cfg: PPOConfig, sim_cfg: SimConfig, seed: int, backend=None):
        if cfg.num_envs % 2:
            raise LinefollowError(f"--ppo-both-physics splits the robots in two halves: "
                                  f"--num-envs {cfg.num_envs} is odd")
        half = replace(cfg, num_envs=cfg.num_envs // 2)
        self.parts = [RaceVecEnv(half, cem.with_circle(sim_cfg, on), seed, backend, stream=(i,))
                      for i, on in enumerate((True, False))]
        first = self.parts[0]
        super().__init__(cfg.num_envs, first.observation_space, first.action_space)

    @property
    def finished(self) -> list[tuple[float, bool, float, int, int]]:
        return self.parts[0].finished + self.parts[1].finished

    @finished.setter
    def finished(self, value: list) -> None:   # (the curve's callback empties it each rollout)
        self.parts[0].finished, self.parts[1].finished = list(value), []

    def seed(self, seed: int | None = None):
        first = self.parts[0].seed(seed)
        return first + self.parts[1].seed(first[0] + len(first))

    def reset(self):
        return np.concatenate([part.reset() for part in self.parts])

    def step_async(self, actions: np.ndarray) -> None:
        half = self.num_envs // 2
        self.parts[0].step_async(actions[:half])
        self.parts[1].step_async(actions[half:])

    def step_wait(self):
        steps = [part.step_wait() for part in self.parts]
        x, reward, done = (np.concatenate([s[j] for s in steps]) for j in range(3))
        return x, reward, done, steps[0][3] + steps[1][3]

    def close(self) -> None:
        for part in self.parts:
            part.close()

    # the attribute calls of VecEnv, answered as sb3.LineFollowVecEnv answers them, by the
    # first half's env for all the robots (set_attr: both halves')
    @property
    def envs(self):
        return self.parts[0].envs

    get_attr = sb3.LineFollowVecEnv.get_attr
    env_method = sb3.LineFollowVecEnv.env_method
    env_is_wrapped = sb3.LineFollowVecEnv.env_is_wrapped

    def set_attr(self, attr_name: str, value, indices=None) -> None:
        for part in self.parts:
            part.set_attr(attr_name, value)


def check_sim(sim_cfg: SimConfig) -> None:
    if sim_cfg.actions.actions != ACTIONS:
        raise LinefollowError(f"--algo ppo commands normalised wheel speeds: use --actions {ACTIONS}"
                              " (as --preset race-ppo)")
    if sim_cfg.reward.reward != "progress":
        raise LinefollowError("--algo ppo maximises the progress reward: use --reward progress")


# -- learning ------------------------------------------------------------------------------------


@dataclass
class CurvePoint:
    """One rollout: when it ended and how its finished episodes went."""

    wall_s: float
    cpu_s: float
    steps: int
    episodes: int
    mean_return: float     # metres along the line, minus the penalty when lost
    lost: float            # fraction of the episodes that lost the line
    progress_m: float      # mean metres along the line of an episode
    length: float = 0.0    # mean steps of an episode
    laps: int = 0          # the most whole laps of an episode
    std: float = 0.0       # the Gaussian actions' mean standard deviation afterwards


@dataclass
class PPOResult:
    model: object                      # SB3's PPO
    curve: list[CurvePoint] = field(default_factory=list)
    steps: int = 0
    wall_time_s: float = 0.0
    cpu_time_s: float = 0.0
    interrupted: bool = False
    # (steps, the policy's parameters) at the end of each of the last rollouts: what drove it
    checkpoints: deque = field(default_factory=deque)

    def records(self) -> dict:
        last = self.curve[-1] if self.curve else None
        return {"learning_time_s": round(self.wall_time_s, 3),
                "cpu_time_s": round(self.cpu_time_s, 3), "steps": self.steps,
                "rollouts": len(self.curve),
                "last_mean_return": round(last.mean_return, 3) if last else None,
                "last_lost_fraction": round(last.lost, 4) if last else None,
                "interrupted": self.interrupted}

    def episodes_csv(self) -> str:
        """The shared ``episodes.csv`` schema (metrics.py), one row per rollout, as the CEM
        writes one per generation: its finished episodes' mean (return, steps, progress), the
        most laps of one, ``end`` lost when most of them lost the line, ``epsilon`` the
        actions' standard deviation (PPO's exploration), ``step`` the steps learned so far."""
        from linefollow.records.metrics import EpisodeRow, csv_text

        return csv_text([EpisodeRow(i, p.std, int(round(p.length)), p.mean_return, p.progress_m,
                                    p.laps, "lost" if p.lost > 0.5 else "truncated", 0, p.steps)
                         for i, p in enumerate(self.curve)])

    def curve_csv(self) -> str:
        """``curve.csv``: one row per rollout, with its wall and CPU time (not the same bytes
        from run to run: the times are the machine's)."""
        rows = ["wall_s,cpu_s,steps,episodes,mean_return,lost,progress_m"]
        rows += [f"{p.wall_s:.3f},{p.cpu_s:.3f},{p.steps},{p.episodes},{p.mean_return:.4f},"
                 f"{p.lost:.4f},{p.progress_m:.4f}" for p in self.curve]
        return "\n".join(rows) + "\n"


def _point(done: list, wall_s: float, cpu_s: float, steps: int, model) -> CurvePoint:
    """The curve's point of a rollout whose finished episodes are ``done``."""
    import torch

    cols = np.array(done, dtype=np.float64).reshape(-1, 5)
    mean = cols.mean(axis=0) if len(cols) else np.full(5, np.nan)
    with torch.no_grad():
        std = float(torch.exp(model.policy.log_std).mean())
    return CurvePoint(wall_s, cpu_s, steps, len(cols), float(mean[0]), float(mean[1]),
                      float(mean[2]), float(mean[3]), int(cols[:, 4].max()) if len(cols) else 0,
                      std)


def _curve_callback(env: RaceVecEnv, result: PPOResult, on_rollout):
    from stable_baselines3.common.callbacks import BaseCallback

    t0, c0 = time.perf_counter(), time.process_time()

    class Curve(BaseCallback):
        def _on_step(self) -> bool:
            return True

        def _on_rollout_end(self) -> None:
            done, env.finished = env.finished, []
            result.curve.append(_point(done, time.perf_counter() - t0, time.process_time() - c0,
                                       int(self.num_timesteps), self.model))
            result.steps = int(self.num_timesteps)
            if result.checkpoints.maxlen:
                result.checkpoints.append((result.steps, _parameters(self.model)))
            if on_rollout is not None:
                on_rollout(result.curve[-1], result)

    return Curve()


def _parameters(model) -> dict[str, np.ndarray]:
    """A copy of the policy's parameters (its state dict), by name."""
    return {k: v.detach().cpu().numpy().copy() for k, v in model.policy.state_dict().items()}


def checkpoints_npz(result: PPOResult) -> bytes:
    """``last_policies.npz``: ``steps`` and each kept policy's parameters as ``I/NAME`` (numpy's
    zip of plain arrays: read back without unpickling, ``load_checkpoints``)."""
    arrays = {"steps": np.array([s for s, _ in result.checkpoints], dtype=np.int64)}
    for i, (_, params) in enumerate(result.checkpoints):
        arrays.update({f"{i}/{name}": value for name, value in params.items()})
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def load_checkpoints(path: str | Path, policy: PPORacePolicy) -> list[tuple[int, dict]]:
    """(steps, parameters) of each policy in ``last_policies.npz``, checked against the
    network of ``policy`` (names and shapes); LinefollowError for anything else."""
    own = {k: tuple(v.shape) for k, v in policy.model.policy.state_dict().items()}
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile) as e:
        raise LinefollowError(f"{path}: not a PPO run's last_policies.npz ({e})") from None
    steps = arrays.pop("steps", None)
    if steps is None or steps.ndim != 1 or steps.dtype.kind != "i":
        raise LinefollowError(f"{path}: no steps array: not a PPO run's last_policies.npz")
    out = []
    for i, s in enumerate(steps.tolist()):
        params = {k: arrays.get(f"{i}/{k}") for k in own}
        if any(v is None or v.shape != own[k] or not np.isfinite(v).all()
               for k, v in params.items()):
            raise LinefollowError(f"{path}: policy {i} does not fit the network of its model.zip")
        out.append((int(s), params))
    return out


def use_parameters(policy: PPORacePolicy, params: dict[str, np.ndarray]) -> None:
    """Drive ``policy`` with ``params`` (from ``load_checkpoints``) from now on."""
    import torch

    policy.model.policy.load_state_dict({k: torch.from_numpy(v) for k, v in params.items()})
    policy.reset()


@dataclass(frozen=True)
class LateDecay:
    """A learning-rate schedule for SB3 (called with the fraction of the budget left): ``rate``
    until ``start`` of the budget is spent, then linearly down to 0 at its end."""

    rate: float
    start: float

    def __call__(self, remaining: float) -> float:
        return self.rate * min(1.0, remaining / (1.0 - self.start))


def ppo_kwargs(cfg: PPOConfig) -> dict:
    """SB3 PPO's arguments of the config."""
    import torch
    from stable_baselines3.common.utils import LinearSchedule

    rate = cfg.learning_rate
    if cfg.anneal_lr:
        rate = (LateDecay(rate, cfg.anneal_from) if cfg.anneal_from
                else LinearSchedule(rate, 0.0, 1.0))
    return {"n_steps": cfg.n_steps, "batch_size": min(cfg.batch_size, cfg.n_steps * cfg.num_envs),
            "n_epochs": cfg.epochs, "learning_rate": rate, "gamma": cfg.gamma,
            "gae_lambda": cfg.gae_lambda, "clip_range": cfg.clip_range, "ent_coef": cfg.ent_coef,
            "use_sde": cfg.sde, "sde_sample_freq": cfg.sde_sample_freq,
            "policy_kwargs": {"net_arch": {"pi": [cfg.hidden] * 2, "vf": [cfg.hidden] * 2},
                              "activation_fn": torch.nn.Tanh, "log_std_init": cfg.log_std_init}}


def train_ppo(cfg: PPOConfig | None = None, sim_cfg: SimConfig | None = None, seed: int = 0,
              on_rollout=None, backend: str | None = None) -> PPOResult:
    """Learn a driver with PPO; Ctrl-C (also from ``on_rollout(point, result)``) keeps what was
    learned."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.logger import Logger

    cfg, sim_cfg = cfg or PPOConfig(), sim_cfg or SimConfig()
    env = (BothPhysicsVecEnv if cfg.both_physics else RaceVecEnv)(cfg, sim_cfg, seed, backend)
    model = PPO("MlpPolicy", env, seed=seed, verbose=0, device="cpu", **ppo_kwargs(cfg))
    model.set_logger(Logger(None, []))   # SB3's default makes a /tmp/SB3-<time> folder
    if cfg.initial_action:
        import torch

        # both wheels at the initial action: in the speed-turn basis, the speed alone
        bias = [cfg.initial_action, cfg.initial_action if cfg.action_basis == "wheels" else 0.0]
        with torch.no_grad():
            model.policy.action_net.bias.copy_(torch.tensor(bias))
    result = PPOResult(model, checkpoints=deque(maxlen=cfg.checkpoints))
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        model.learn(cfg.steps, callback=_curve_callback(env, result, on_rollout))
    except KeyboardInterrupt:
        result.interrupted = True
    result.steps = int(model.num_timesteps)
    result.wall_time_s = time.perf_counter() - t0
    result.cpu_time_s = time.process_time() - c0
    env.close()
    return result


# -- the model file ------------------------------------------------------------------------------


def meta(cfg: PPOConfig, sim_cfg: SimConfig, seed: int) -> dict:
    """``linefollow.json`` of the zip: what the network reads and commands."""
    return {"format": MODEL_FORMAT, "version": __version__, "algo": "ppo", "inputs": "line",
            "k": cfg.k, "grip_scale": cfg.grip_scale, "actions": ACTIONS, "basis": cfg.action_basis,
            "max_wheel_speed": sim_cfg.physics.max_wheel_speed, "seed": seed, "ppo": asdict(cfg),
            "sim": asdict(sim_cfg)}


def save_model(model, path: str | Path, info: dict) -> None:
    """SB3's zip of ``model`` with ``info`` as ``linefollow.json``, the same bytes for the same
    weights: fixed timestamps, in a fixed order, without SB3's clock readings."""
    raw = io.BytesIO()
    model.save(raw, exclude=list(_CLOCK_FIELDS))
    out = io.BytesIO()
    with zipfile.ZipFile(io.BytesIO(raw.getvalue())) as src, \
            zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as dst:
        for name in sorted(src.namelist()):
            if name == "system_info.txt":     # the machine's and library versions: not the model's
                continue
            raw_entry = src.read(name)
            if name == "data":     # SB3 writes str() of its classes' functions: memory addresses
                raw_entry = _ADDRESS.sub(b">", raw_entry)
            dst.writestr(zipfile.ZipInfo(name, _ZIP_TIME), raw_entry, zipfile.ZIP_DEFLATED)
        dst.writestr(zipfile.ZipInfo(META_ENTRY, _ZIP_TIME), json.dumps(info, sort_keys=True),
                     zipfile.ZIP_DEFLATED)
    Path(path).write_bytes(out.getvalue())


# -- driving -------------------------------------------------------------------------------------


class PPORacePolicy(cem.RowsPolicy):
    """Drives with a PPO racing driver: its own rows, wheel speeds and grip
    (``cem.RowsPolicy``); the network's mean action, clipped to [-1, 1], as wheel speeds."""

    name = "ppo"

    def __init__(self, model: sb3.SB3Model, info: dict, sim_cfg: SimConfig):
        self.model, self.sim_cfg = model, sim_cfg
        self.k, self.grip_scale = int(info["k"]), float(info["grip_scale"])
        self.basis = info.get("basis", "wheels")      # zips before the speed-turn basis: wheels
        # the network's scale is the cap it learned with; the simulator's own cap clamps on top
        self.scale = float(info["max_wheel_speed"])
        self.reset()

    def wheels(self, frame) -> np.ndarray:
        n = len(frame.state)
        x = self._inputs(frame).astype(np.float32)
        action, _ = self.model.predict(x, deterministic=True)
        # clipped as SB3 clips what it samples before the env sees it, then to wheel speeds
        normalised = np.clip(to_wheels(np.clip(action, -1.0, 1.0), self.basis).reshape(n, 2),
                             -1.0, 1.0)
        wheels = (normalised + 1.0) * (0.5 * self.scale)
        self._last = np.clip(wheels, 0.0, self.sim_cfg.physics.max_wheel_speed)
        return self._last


def check_meta(info: dict, model: sb3.SB3Model, path) -> None:
    """A racing zip's ``linefollow.json``, checked against its network before driving."""
    k = info.get("k")
    ok = (info.get("format") == MODEL_FORMAT and info.get("actions") == ACTIONS
          and info.get("basis", "wheels") in PPO_ACTION_BASES
          and cem._whole(k, 1, 64) and cem._positive(info.get("grip_scale"), 1.0)
          and cem._positive(info.get("max_wheel_speed"), 1e4))
    if not ok:
        raise LinefollowError(f"{path}: its {META_ENTRY} is not a linefollow PPO driver's")
    shape = getattr(model.observation_space, "shape", None)
    if shape != (n_inputs(k),) or getattr(model.action_space, "shape", None) != (2,):
        raise LinefollowError(f"{path}: its network ({shape} inputs) does not read the "
                              f"{n_inputs(k)} inputs of {k} rows its {META_ENTRY} says")


def load_policy(path: str | Path, sim_cfg: SimConfig | None = None) -> PPORacePolicy:
    """The greedy policy of a PPO racing driver's zip (``sb3.load_model`` reads it safely)."""
    model = sb3.load_model(path)
    if model.meta is None:
        raise LinefollowError(f"{path}: no {META_ENTRY}: not a linefollow PPO driver")
    check_meta(model.meta, model, path)
    return PPORacePolicy(model, model.meta, sim_cfg or SimConfig())
