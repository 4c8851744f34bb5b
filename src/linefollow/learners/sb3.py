"""Stable-Baselines3 on the batched core: a ``VecEnv`` adapter, a row features extractor, and
driving a saved SB3 model (the ``sb3`` extra).

``make_vec`` gives SB3 the native vector env (``env.LineFollowVectorEnv``: N robots in one
simulator) as an SB3 ``VecEnv``, so ``PPO("MlpPolicy", linefollow.learners.sb3.make_vec(num_envs=16))``
learns without DummyVecEnv's one-env-at-a-time loop. SB3's conventions hold: a finished
sub-env is reset in the same step, its last observation is ``info["terminal_observation"]``,
``info["TimeLimit.truncated"]`` marks a step-limit end; ``BatchMonitor`` (SB3's ``VecMonitor``
on arrays) adds ``info["episode"]`` (SB3's ``rollout/ep_rew_mean``). ``make_vec`` also sets
torch to one thread (``threads=``): on a small MLP more threads only wait for each other, and
on a busy machine they cost many times over.

Camera rows for a CNN: ``RowsExtractor`` is a features extractor that reads the ``obs="rows"``
observation as k grey rows (k channels of a 1-D image 50 pixels wide) through two 1-D
convolutions; ``policy_kwargs=rows_policy_kwargs(k)`` plugs it into ``"MlpPolicy"``.

Loading a ``.zip``: SB3 zips hold pickles, and ``load_model`` unpickles none of them. It reads
the JSON SB3 writes beside each pickle (the spaces' shapes, the policy class's name, the
layers, the features extractor's name among a short list), builds the policy itself and reads
its weights with ``torch.load(weights_only=True)``; whatever it cannot read so is refused with
one line. Every entry's size is checked before it is read (a zip bomb is refused).
"""

from __future__ import annotations

import copy
import io
import json
import time
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from linefollow.common.errors import LinefollowError, not_a
from linefollow.common.extras import install_hint

try:
    import torch
    from gymnasium import spaces
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, FlattenExtractor
    from stable_baselines3.common.vec_env import VecEnv, VecMonitor
except ImportError as _exc:   # one line from the CLI; a clear ImportError for `import linefollow.learners.sb3`
    raise LinefollowError("Stable-Baselines3 support needs torch and stable-baselines3: "
                          "pip install torch, then " + install_hint("sb3")) from _exc

from linefollow.env.gym_env import LineFollowVectorEnv
from linefollow.learners.dqn import DQNPolicy, weights_problem


class ProgressLine(BaseCallback):
    """``model.learn(N, callback=ProgressLine(N))``: linefollow's progress line (steps done,
    steps per second, time left, on stderr) instead of silence at ``verbose=0``; SB3's own
    ``progress_bar=True`` needs tqdm and rich, which the sb3 extra does not install."""

    def __init__(self, total_timesteps: int, label: str = "learn"):
        super().__init__()
        self.total, self.label = int(total_timesteps), label
        self.bar = None

    def _on_training_start(self) -> None:
        from linefollow.common.progress import Progress

        self.start = self.num_timesteps            # learn() may go on from an earlier call
        self.bar = Progress(self.total, self.label)

    def _on_step(self) -> bool:
        done = self.num_timesteps - self.start
        rate = done / max(time.perf_counter() - self.bar.t0, 1e-9)
        self.bar.update(done, f"{rate:.0f} steps/s")
        return True

    def _on_training_end(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _pick(obs, i: int):
    """Robot i's observation (a Dict observation, when speed is learned, is a dict of arrays)."""
    return {k: v[i].copy() for k, v in obs.items()} if isinstance(obs, dict) else obs[i].copy()


def _merge(obs, new, mask: np.ndarray):
    """``obs`` with the masked robots' entries from ``new``."""
    if isinstance(obs, dict):
        return {k: np.where(mask.reshape(-1, *[1] * (v.ndim - 1)), new[k], v) for k, v in obs.items()}
    obs[mask] = new[mask]
    return obs


class _ReadOnlyInfo(dict):
    """A dict that refuses changes: the one info shared by every robot whose episode goes on
    (``copy()`` gives a plain dict to change)."""

    def _refuse(self, *args, **kwargs):
        raise TypeError("this info is shared by every running robot and read-only: copy() it")

    __setitem__ = __delitem__ = update = setdefault = pop = popitem = clear = _refuse
    __ior__ = _refuse

    def __reduce__(self):     # copy, deepcopy and pickle give a plain dict
        return dict, (dict(self),)


_GOING_ON = _ReadOnlyInfo({"TimeLimit.truncated": False})
GOING_ON = _GOING_ON     # for the adapters built on LineFollowVecEnv (learners.ppo)


def keep_threads(threads: int | None) -> None:
    """torch back to ``threads`` CPU threads after a simulator step, when it is not."""
    if threads is not None and torch.get_num_threads() != threads:
        # numba's parallel step (OpenMP, the same runtime as torch's) resets the thread
        # count: two torch threads on a busy 2-core machine made PPO 5 x slower here
        torch.set_num_threads(threads)


class LineFollowVecEnv(VecEnv):
    """SB3's ``VecEnv`` over ``LineFollowVectorEnv`` (autoreset in the same step, SB3 style).
    ``infos[i]`` holds ``TimeLimit.truncated`` every step and, when robot i's episode ended,
    its last ``progress``, ``laps``, ``cross_track`` and ``terminal_observation``; every
    robot's values of the last step are the native env's arrays in ``step_info``."""

    def __init__(self, envs: LineFollowVectorEnv, threads: int | None = None):
        self.envs = envs          # before VecEnv.__init__, which asks get_attr("render_mode")
        self.threads = threads
        self.step_info: dict[str, np.ndarray] = {}
        super().__init__(envs.num_envs, envs.single_observation_space, envs.single_action_space)
        space = envs.single_action_space
        self._discrete = isinstance(space, spaces.Discrete)
        self._action_shape = () if self._discrete else space.shape
        self._actions = np.zeros((envs.num_envs, *self._action_shape),
                                 dtype=np.int64 if self._discrete else np.float32)

    def reset(self):
        seeds = self._seeds if any(s is not None for s in self._seeds) else None
        options = self._options[0] if self._options[0] else None
        obs, info = self.envs.reset(seed=seeds, options=options)
        self.reset_infos = self._infos(info)
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=self._actions.dtype).reshape(
            self.num_envs, *self._action_shape)   # Discrete: (N,); Box (wheels): (N, 2)

    def step_wait(self):
        obs, reward, terminated, truncated, info = self.envs.step(self._actions)
        keep_threads(self.threads)
        done = terminated | truncated
        self.step_info = info
        # SB3 reads TimeLimit.truncated every step (DummyVecEnv sets it for every env) and the
        # rest only at an episode's end: per-step dicts of every key made the bench's PPO round
        # 14 % slower (0.306 s against 0.268 s, docs/toolchain.md); a robot whose episode goes
        # on gets the one read-only dict that says so
        infos: list[dict[str, Any]] = [_GOING_ON] * self.num_envs
        if done.any():
            time_limit = truncated & ~terminated
            for i in np.flatnonzero(done).tolist():
                infos[i] = {"TimeLimit.truncated": bool(time_limit[i]),
                            "progress": float(info["progress"][i]), "laps": int(info["laps"][i]),
                            "cross_track": float(info["cross_track"][i]),
                            "terminal_observation": _pick(obs, i)}
            self.envs.restart(done)
            obs = _merge(obs, self.envs._fleet.observations(), done)
        return obs, reward.astype(np.float32), done, infos

    @staticmethod
    def _infos(info: dict) -> list[dict[str, Any]]:
        """One dict per robot (SB3's layout) of the native info's keys (``env._Fleet.infos``)."""
        cols = (info["progress"].tolist(), info["laps"].tolist(), info["cross_track"].tolist())
        return [{"progress": p, "laps": n, "cross_track": c} for p, n, c in zip(*cols)]

    def close(self) -> None:
        self.envs.close()

    def get_images(self):
        return list(self.envs.render() or [])

    # the attribute calls of VecEnv, answered by the one underlying env
    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        value = getattr(self.envs, attr_name)
        return [value for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self.envs, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs):
        result = getattr(self.envs, method_name)(*method_args, **method_kwargs)
        return [result for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]


class BatchMonitor(VecMonitor):
    """SB3's ``VecMonitor`` with its per-step work on arrays: the same ``info["episode"]``
    (``r``, ``l``, ``t``), the same copies, its log file, but a Python loop only over the robots
    that finished (VecMonitor visits all N robots every step)."""

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        self.episode_returns += rewards
        self.episode_lengths += 1
        done = np.flatnonzero(dones)
        if not len(done):
            return obs, rewards, dones, infos
        new_infos = list(infos)
        t = round(time.time() - self.t_start, 6)
        for i in done.tolist():
            info = infos[i].copy()
            episode = {"r": self.episode_returns[i], "l": self.episode_lengths[i], "t": t}
            for key in self.info_keywords:
                episode[key] = info[key]
            info["episode"] = episode
            if self.results_writer:
                self.results_writer.write_row(episode)
            new_infos[i] = info
        self.episode_count += len(done)
        self.episode_returns[done] = 0
        self.episode_lengths[done] = 0
        return obs, rewards, dones, new_infos


def make_vec(num_envs: int = 8, monitor: bool = True, threads: int | None = 1,
             **env_kwargs) -> VecEnv:
    """An SB3 ``VecEnv`` of ``num_envs`` robots on the batched core (``BatchMonitor``, a
    ``VecMonitor``, around it unless ``monitor=False``); ``env_kwargs`` are ``LineFollowEnv``'s
    (track, obs, k, ...).
    ``threads``: torch's CPU threads (default 1; None leaves torch's setting alone)."""
    if threads is not None:
        torch.set_num_threads(int(threads))
    envs = LineFollowVectorEnv(num_envs, **env_kwargs)
    if threads is not None:
        # numba's parallel step and torch share one OpenMP runtime: switching its thread count
        # between them each step made the threaded step 30 x slower than the plain loop here
        envs.sim._threads_ok = False
    venv: VecEnv = LineFollowVecEnv(envs, None if threads is None else int(threads))
    return BatchMonitor(venv) if monitor else venv


# -- camera rows into a CNN ------------------------------------------------------------------


class RowsExtractor(BaseFeaturesExtractor):
    """``obs="rows"`` (k x W x RGB bytes) -> k grey rows -> two 1-D convolutions -> features."""

    def __init__(self, observation_space: spaces.Box, k: int = 4, features_dim: int = 64):
        super().__init__(observation_space, features_dim)
        n = int(np.prod(observation_space.shape))
        if n % (3 * k):
            raise ValueError(f"an observation of {n} bytes is not {k} RGB rows")
        self.k, self.width = k, n // (3 * k)
        nn = torch.nn
        self.cnn = nn.Sequential(nn.Conv1d(k, 16, 5, stride=2), nn.ReLU(),
                                 nn.Conv1d(16, 32, 3, stride=2), nn.ReLU(), nn.Flatten())
        with torch.no_grad():
            flat = self.cnn(torch.zeros(1, k, self.width)).shape[1]
        self.linear = nn.Sequential(nn.Linear(flat, features_dim), nn.ReLU())

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        grey = obs.reshape(obs.shape[0], self.k, self.width, 3)[..., 0] / 255.0
        return self.linear(self.cnn(grey))


def rows_policy_kwargs(k: int = 4, features_dim: int = 64) -> dict:
    """``policy_kwargs`` for ``PPO("MlpPolicy", ..., policy_kwargs=...)`` on ``obs="rows"``."""
    return {"features_extractor_class": RowsExtractor,
            "features_extractor_kwargs": {"k": k, "features_dim": features_dim}}


# -- driving a saved model -------------------------------------------------------------------


# What a .zip may hold before we read it: SB3's ``data`` of these models is tens of KB and their
# weights a few MB; a zip entry that unpacks far beyond its packed size is a zip bomb.
MAX_DATA_BYTES = 8 * 2**20
MAX_WEIGHTS_BYTES = 256 * 2**20
MAX_UNPACK_RATIO = 200
MAX_LAYER = 65536
# linefollow's own entry in the zips its training writes (learners/ppo.py): what the network reads
META_ENTRY = "linefollow.json"
# The pieces of a policy we build ourselves, by the names SB3 writes into ``data``.
_ACTIVATIONS = ("Tanh", "ReLU", "LeakyReLU", "ELU", "SiLU", "GELU", "Sigmoid")
_EXTRACTORS = ("linefollow.learners.sb3.RowsExtractor",
               "stable_baselines3.common.torch_layers.FlattenExtractor")
_PLAIN_KWARGS = ("share_features_extractor", "ortho_init", "normalize_images")


def _policy_classes() -> dict:
    from stable_baselines3.common.policies import ActorCriticPolicy
    from stable_baselines3.dqn.policies import DQNPolicy as SB3DQNPolicy

    return {"ActorCriticPolicy": ActorCriticPolicy, "DQNPolicy": SB3DQNPolicy}


def _read_entry(z: zipfile.ZipFile, name: str, limit: int, path: Path) -> bytes:
    """One entry of the zip, refused before it is read when it is too big or packed too tightly
    (the header can lie: at most ``limit`` bytes are read whatever it says)."""
    try:
        info = z.getinfo(name)
    except KeyError:
        raise LinefollowError(f"{path}: not a Stable-Baselines3 model (no readable {name})") from None
    ratio = info.file_size / max(info.compress_size, 1)
    if info.file_size > limit or (info.file_size > 2**20 and ratio > MAX_UNPACK_RATIO):
        raise LinefollowError(f"{path}: its {name} ({info.file_size} bytes unpacked from "
                              f"{info.compress_size}) is too big for a linefollow model")
    with z.open(info) as f:
        raw = f.read(limit + 1)
    if len(raw) > limit:
        raise LinefollowError(f"{path}: its {name} is bigger than its zip header says")
    return raw


def _read_zip(path: Path, name: str, limit: int) -> bytes:
    """One entry of an SB3 zip as bytes, nothing deserialised."""
    if not path.is_file():
        raise LinefollowError(not_a(path, "model file"))
    if not zipfile.is_zipfile(path):
        raise LinefollowError(f"{path}: not a Stable-Baselines3 .zip")
    try:
        with zipfile.ZipFile(path) as z:
            return _read_entry(z, name, limit, path)
    except (zipfile.BadZipFile, OSError, EOFError, NotImplementedError, RuntimeError) as exc:
        raise LinefollowError(f"{path}: not a readable zip ({type(exc).__name__})") from None


def _read_data(path: Path) -> dict:
    """The ``data`` JSON of an SB3 zip (SB3 writes a JSON reading beside every pickle)."""
    raw = _read_zip(path, "data", MAX_DATA_BYTES)
    try:
        data = json.loads(raw)
    except (ValueError, RecursionError):
        data = None
    if not isinstance(data, dict) or not isinstance(data.get("policy_class"), dict):
        raise LinefollowError(f"{path}: not a Stable-Baselines3 model (no readable data)")
    return data


def _count(value: Any, lo: int, hi: int, what: str, path: Path) -> int:
    """A whole number SB3 wrote (as a number or as its str), checked to lie in [lo, hi]."""
    try:
        n = int(str(value)) if not isinstance(value, bool) else None
    except ValueError:
        n = None
    if n is None or not lo <= n <= hi:
        raise LinefollowError(f"{path}: its {what} ({str(value)[:40]}) is not a whole number "
                              f"in [{lo}, {hi}]")
    return n


def _bounds(text: Any, n: int, path: Path) -> np.ndarray:
    """A Box's low or high as SB3 writes it (numpy's str of the array, "[-1. -1.]")."""
    try:
        values = np.array([float(v) for v in str(text).strip("[]").split()], dtype=np.float32)
    except ValueError:
        values = np.zeros(0, np.float32)
    if values.shape != (n,) or np.isnan(values).any():
        raise LinefollowError(f"{path}: a Box bound ({str(text)[:40]}) is not {n} numbers")
    return values


def _space(desc: Any, path: Path):
    kind = str(desc.get(":type:", "")) if isinstance(desc, dict) else ""
    if kind == "<class 'gymnasium.spaces.discrete.Discrete'>":
        return spaces.Discrete(_count(desc.get("n"), 1, MAX_LAYER, "space size", path))
    shape = desc.get("_shape") if isinstance(desc, dict) else None
    if kind == "<class 'gymnasium.spaces.box.Box'>" and desc.get("dtype") == "uint8" \
            and isinstance(shape, list) and len(shape) == 1:
        return spaces.Box(0, 255, (_count(shape[0], 1, 3 * 4096 * 64, "row bytes", path),),
                          np.uint8)
    if kind == "<class 'gymnasium.spaces.box.Box'>" and desc.get("dtype") == "float32" \
            and isinstance(shape, list) and len(shape) == 1:
        # continuous: a racing driver's inputs, or its wheel speeds
        n = _count(shape[0], 1, MAX_LAYER, "Box size", path)
        low, high = _bounds(desc.get("low"), n, path), _bounds(desc.get("high"), n, path)
        if not (low <= high).all():
            raise LinefollowError(f"{path}: a Box's low bound is above its high bound")
        return spaces.Box(low, high, (n,), np.float32)
    raise LinefollowError(f"{path}: its observations are not linefollow's ({kind[:80] or 'unknown'})")


def _class_name(text: Any) -> str:
    """``a.b.C`` of SB3's ``"<class 'a.b.C'>"``, else ''."""
    s = str(text)
    return s[len("<class '"):-2] if s.startswith("<class '") and s.endswith("'>") else ""


def _net_arch(value: Any, path: Path):
    layers = value.get("pi", []) + value.get("vf", []) if isinstance(value, dict) \
        and set(value) <= {"pi", "vf", "qf"} and all(isinstance(v, list) for v in value.values()) \
        else value
    if not isinstance(layers, list) or not all(
            isinstance(n, int) and not isinstance(n, bool) and 1 <= n <= MAX_LAYER for n in layers):
        raise LinefollowError(f"{path}: its net_arch ({str(value)[:60]}) is not a list of layer sizes")
    return value


def _policy_kwargs(data: dict, path: Path) -> dict:
    """The policy's settings as read from the JSON SB3 writes beside its pickle (never the
    pickle): the layers, the activation, the features extractor among the ones we know."""
    given = data.get("policy_kwargs") or {}
    if not isinstance(given, dict):
        raise LinefollowError(f"{path}: its policy_kwargs are not readable")
    kwargs: dict[str, Any] = {}
    for key, value in given.items():
        if key in (":type:", ":serialized:", "optimizer_class", "optimizer_kwargs"):
            continue     # the optimizer does not drive
        if key == "net_arch":
            kwargs[key] = _net_arch(value, path)
        elif key == "activation_fn" and _class_name(value).rsplit(".", 1)[-1] in _ACTIVATIONS \
                and _class_name(value).startswith("torch.nn."):
            kwargs[key] = getattr(torch.nn, _class_name(value).rsplit(".", 1)[-1])
        elif key == "features_extractor_class" and _class_name(value) in _EXTRACTORS:
            kwargs[key] = RowsExtractor if _class_name(value) == _EXTRACTORS[0] else FlattenExtractor
        elif key == "features_extractor_kwargs" and isinstance(value, dict) and all(
                k in ("k", "features_dim") for k in value):
            kwargs[key] = {k: _count(v, 1, MAX_LAYER, k, path) for k, v in value.items()}
        elif key in _PLAIN_KWARGS and isinstance(value, bool):
            kwargs[key] = value
        elif key == "log_std_init" and isinstance(value, (int, float)) \
                and not isinstance(value, bool) and -20.0 <= value <= 2.0:
            kwargs[key] = float(value)
        else:
            raise LinefollowError(f"{path}: its policy setting {key} = {str(value)[:60]} is not "
                                  "one linefollow can read without running code from the file")
    return kwargs


class SB3Model:
    """What driving needs of a saved SB3 model: its policy network and spaces, built by us from
    the zip's JSON and weights (``load_model``), and its ``linefollow.json`` (``meta``, None
    when it has none: the models linefollow's own training writes have one)."""

    def __init__(self, algo: str, policy, observation_space, action_space=None,
                 meta: dict | None = None):
        self.algo, self.policy, self.observation_space = algo, policy, observation_space
        self.action_space, self.meta = action_space, meta

    def predict(self, obs, deterministic: bool = True):
        return self.policy.predict(obs, deterministic=deterministic)


def _algorithm(data: dict, path: Path) -> tuple[str, type]:
    init = str(data["policy_class"].get("__init__", ""))
    name = init.split("<function ", 1)[-1].split(".", 1)[0]
    classes = _policy_classes()
    if name not in classes:
        raise LinefollowError(f"{path}: policy {name[:40] or '?'} is not one linefollow drives "
                              f"({', '.join(classes)})")
    algo = "dqn" if name == "DQNPolicy" else "ppo" if "clip_range" in data else "a2c"
    return algo, classes[name]


def load_model(path: str | Path) -> SB3Model:
    """A saved SB3 model (PPO, A2C or DQN on this env), on the CPU, with one torch thread, read
    without unpickling anything from the file: the policy is built from the JSON fields of
    ``data`` and its weights read with ``weights_only``."""
    path = Path(path)
    data = _read_data(path)
    algo, policy_class = _algorithm(data, path)
    observation_space = _space(data.get("observation_space"), path)
    action_space = _space(data.get("action_space"), path)
    if isinstance(action_space, spaces.Box) and action_space.dtype != np.float32:
        raise LinefollowError(f"{path}: its actions are not linefollow's")
    kwargs = _policy_kwargs(data, path)
    if data.get("use_sde") is True:     # an algorithm setting that shapes the policy's weights
        kwargs["use_sde"] = True
    weights = _read_zip(path, "policy.pth", MAX_WEIGHTS_BYTES)
    torch.set_num_threads(1)
    try:
        policy = policy_class(observation_space, action_space, lambda _: 0.0, **kwargs)
        state = torch.load(io.BytesIO(weights), map_location="cpu", weights_only=True)
    except Exception as exc:  # a corrupt or foreign zip: torch raises many kinds
        raise _not_loadable(path, exc) from None
    # before they are copied in: a complex tensor would lose its imaginary part with only a
    # warning, and NaN weights were a traceback in the first frame's Gaussian
    problem = weights_problem(state.values()) if isinstance(state, dict) else None
    if problem:
        raise LinefollowError(f"{path}: {problem}")
    try:
        policy.load_state_dict(state)
    except Exception as exc:
        raise _not_loadable(path, exc) from None
    policy.set_training_mode(False)
    return SB3Model(algo, policy, observation_space, action_space, read_meta(path))


def _not_loadable(path: Path, exc: Exception) -> LinefollowError:
    first = " ".join(str(exc).split())[:120]
    return LinefollowError(f"{path}: not a loadable SB3 model ({type(exc).__name__}: {first})")


def read_meta(path: str | Path) -> dict | None:
    """The zip's ``linefollow.json`` (what linefollow's training wrote beside SB3's entries:
    which inputs the network reads), or None when it has none."""
    path = Path(path)
    if not path.is_file() or not zipfile.is_zipfile(path):
        return None              # load_model says what it is instead, in its words
    try:
        with zipfile.ZipFile(path) as z:
            if META_ENTRY not in z.namelist():
                return None
    except (zipfile.BadZipFile, OSError) as exc:
        raise LinefollowError(f"{path}: not a readable zip ({type(exc).__name__})") from None
    try:
        meta = json.loads(_read_zip(path, META_ENTRY, MAX_DATA_BYTES))
    except (ValueError, RecursionError):
        meta = None
    if not isinstance(meta, dict):
        raise LinefollowError(f"{path}: its {META_ENTRY} is not a JSON object")
    return meta


class SB3Policy(DQNPolicy):
    """Greedy driving from an SB3 model: the env's observation built from each frame."""

    def __init__(self, model, sim_cfg, name: str):
        space = model.observation_space
        width = sim_cfg.camera.width
        if not isinstance(model.action_space, spaces.Discrete):
            raise LinefollowError("this SB3 model commands continuous actions but has no "
                                  f"{META_ENTRY} saying what it reads: linefollow drives the "
                                  "continuous models of its own training (train --algo ppo)")
        if isinstance(space, spaces.Discrete):
            obs, k = "state", 1
        else:
            k, rest = divmod(int(space.shape[0]), 3 * width)
            if rest or k < 1:
                raise LinefollowError(f"the model's observations ({space.shape[0]} bytes) are not "
                                      f"rows of this {width}-pixel camera")
            obs = "row" if k == 1 else "rows"
        super().__init__(model.policy, obs, k, sim_cfg, name=name)
        self.model = model

    def actions(self, frame) -> np.ndarray:
        x = frame.state if self.obs_mode == "state" else np.repeat(self.inputs(frame), 3, axis=1)
        action, _ = self.model.predict(x, deterministic=True)
        return np.asarray(action, dtype=np.int64).reshape(-1)


def load_policy(path: str | Path, sim_cfg=None) -> SB3Policy:
    """The greedy policy of a saved SB3 model, for ``drive --model X.zip`` and ``compare``."""
    from linefollow.config import SimConfig

    model = load_model(path)
    return SB3Policy(model, sim_cfg or SimConfig(), name=f"sb3-{model.algo}")


# -- benchmark ---------------------------------------------------------------------------------

# One PPO for both rows, set up as for many parallel envs (docs/toolchain.md has the measures):
# a big rollout (N x 32 steps), four minibatches, 2 epochs, so few gradient steps per sample and
# hence a learning rate above SB3's 3e-4 (with it, 2 M steps left every action probability at
# 0.14-0.17, near uniform); and for obs="state", a one-hot of 8 line states, no hidden layers:
# a linear layer on a one-hot is a table of logits (and of values), which can hold any policy
# over the 8 states, as Q-learning's table does.
BENCH_PPO = {"n_steps": 32, "batch_size": 8192, "n_epochs": 2, "learning_rate": 0.01,
             "policy_kwargs": {"net_arch": []}}


def ppo_rates(num_envs: int = 1024, timesteps: int | None = None, seed: int = 0,
              rounds: int = 5, ppo: dict | None = None, **env_kwargs) -> dict:
    """Steps per second of the same PPO (``ppo``, default ``BENCH_PPO``; one torch thread)
    learning on this adapter and on SB3's DummyVecEnv of ``num_envs`` single envs for
    ``timesteps`` (default: two rollouts), in ``rounds`` alternating rounds (native, dummy,
    native, ...), so that a change of the machine's load hits both alike, after one untimed
    round of each; the medians and their ratio."""
    setup = copy.deepcopy(BENCH_PPO if ppo is None else ppo)
    timesteps = timesteps or 2 * setup["n_steps"] * num_envs
    import gymnasium as gym
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.logger import Logger

    import linefollow  # noqa: F401  (registers the env)

    kwargs = {"obs": "state", **env_kwargs}
    torch.set_num_threads(1)
    models = {}
    for name in ("native", "dummy"):
        venv = (make_vec(num_envs, **kwargs) if name == "native" else
                make_vec_env(lambda: gym.make("linefollow/LineFollow-v0", **kwargs),
                             n_envs=num_envs, seed=seed))
        models[name] = PPO("MlpPolicy", venv, seed=seed, verbose=0, **copy.deepcopy(setup))
        # SB3's default logger makes a folder /tmp/SB3-<time> even when it writes nothing
        models[name].set_logger(Logger(None, []))
        # an untimed round of each first: numba loads its kernels, torch makes its first
        # passes, SB3 allocates its buffers
        models[name].learn(timesteps)
    rates: dict[str, list[float]] = {"native": [], "dummy": []}
    for _ in range(max(1, rounds)):
        for name, model in models.items():
            torch.set_num_threads(1)
            t0 = time.perf_counter()
            model.learn(timesteps)
            rates[name].append(model.num_timesteps / (time.perf_counter() - t0))
    for model in models.values():
        model.get_env().close()
    out = {"num_envs": num_envs, "timesteps": timesteps, "rounds": max(1, rounds),
           "ppo": setup, "native_runs": [round(r) for r in rates["native"]],
           "dummy_runs": [round(r) for r in rates["dummy"]],
           "native_steps_per_s": float(np.median(rates["native"])),
           "dummy_steps_per_s": float(np.median(rates["dummy"]))}
    out["ratio"] = out["native_steps_per_s"] / out["dummy_steps_per_s"]
    # each round's pair ran back to back: its ratio holds when the machine's load drifts
    out["round_ratios"] = [n / d for n, d in zip(rates["native"], rates["dummy"])]
    return out
