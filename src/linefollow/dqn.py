"""Deep Q-learning (DQN and Double DQN) from stacked camera rows, in PyTorch, CleanRL style.

One algorithm, top to bottom, in ``train_dqn``; every hyperparameter is a field of
``config.DQNConfig`` (``linefollow train --help`` lists them with their help text).

* Experience: N robots in one batched simulator (``env.LineFollowVectorEnv``, autoreset
  NEXT_STEP; the step that resets a robot is not a transition and is not stored).
* Input: the last k camera rows (grey, column 0 = the robot's left), divided by 255 into [0, 1];
  or one row, or the line state one-hot.
* Reward: the documented table (0 / -1 / -2 / -3, -1000 lost) times ``reward_scale`` (0.01: the
  lost reward becomes -10, within the Huber loss's linear range of the Q-values).
* Targets: ``r + gamma (1 - lost) Q_target(s', a')`` with a' = argmax of the **online** net for
  Double DQN (van Hasselt et al. 2016), of the target net for DQN. Losing the line is terminal
  (no bootstrap); the step limit is a truncation, so it *is* bootstrapped.
* Replay memory (uniform), target network (copied every ``target_update`` steps, or Polyak with
  ``tau`` < 1), Huber loss, Adam, gradient-norm clipping, linear or exponential epsilon.

torch is optional (``pip install -e '.[dqn]'`` from the clone): it is imported only inside
functions, so ``import linefollow.dqn`` works without it and ``_torch`` says how to install it.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from . import __version__, config, modes
from .actions import NUM_ACTIONS
from .config import DQNConfig, SimConfig
from .errors import LinefollowError
from .extras import install_hint
from .metrics import EpisodeRow, Metrics, csv_text
from .track import Track

INSTALL_HINT = ("DQN needs PyTorch: pip install torch, then " + install_hint("dqn")
                + " (torch first: on a machine without a GPU, pip install torch==2.13.0 picks "
                "the CPU build)")
MODEL_FORMAT = "linefollow-dqn-1"


def _torch():
    try:
        import torch
    except ImportError:
        raise LinefollowError(INSTALL_HINT) from None
    return torch


# -- network and input ---------------------------------------------------------------------------


def discrete_actions(sim_cfg: SimConfig) -> None:
    """LinefollowError unless the action mode is discrete (a Q-network scores each action)."""
    if sim_cfg.actions.actions == "wheels":
        raise LinefollowError("--actions wheels is continuous: a Q-network needs discrete actions "
                              "(steer or steer-speed; --algo cem learns wheel speeds)")


def build_qnet(n_in: int, hidden: tuple[int, ...], n_out: int = NUM_ACTIONS):
    """MLP n_in -> hidden... -> n_out, ReLU; the input is expected in [0, 1]."""
    nn = _torch().nn
    layers, last = [], n_in
    for h in hidden:
        layers += [nn.Linear(last, h), nn.ReLU()]
        last = h
    layers.append(nn.Linear(last, n_out))
    return nn.Sequential(*layers)


def td_targets(q_net, target_net, next_obs, reward, lost, gamma: float, double: bool):
    """``r + gamma (1 - lost) Q_target(s', a')``: a' by the online net (Double DQN, van Hasselt
    et al. 2016) or by the target net itself (DQN). Lost is terminal: no bootstrap."""
    torch = _torch()
    with torch.no_grad():
        q_next_target = target_net(next_obs)
        if double:
            a2 = q_net(next_obs).argmax(dim=1, keepdim=True)
            q_next = q_next_target.gather(1, a2).squeeze(1)
        else:
            q_next = q_next_target.max(dim=1).values
        return reward + gamma * (1.0 - lost) * q_next


# -- results -------------------------------------------------------------------------------------


# One episode: the episodes.csv row every learner writes (loss: mean TD loss of the episode's
# gradient steps, nan before any; mean_max_q in scaled rewards).
EpisodeLog = EpisodeRow


@dataclass
class DQNResult:
    model: dict                        # what model.pt holds (weights + config)
    episodes: list[EpisodeLog] = field(default_factory=list)
    steps: int = 0
    gradient_steps: int = 0
    wall_time_s: float = 0.0
    interrupted: bool = False

    def records(self) -> dict:
        last = self.episodes[-10:]
        return {
            "learning_time_s": round(self.wall_time_s, 3),
            "steps": self.steps,
            "gradient_steps": self.gradient_steps,
            "episodes": len(self.episodes),
            "steps_per_second": round(self.steps / self.wall_time_s) if self.wall_time_s else 0,
            "last10_mean_return": round(float(np.mean([e.ret for e in last])), 2) if last else None,
            "last10_mean_laps": round(float(np.mean([e.laps for e in last])), 2) if last else None,
            "interrupted": self.interrupted,
        }

    def episodes_csv(self) -> str:
        return csv_text(self.episodes)


# -- the algorithm -------------------------------------------------------------------------------


def train_dqn(track: Track, cfg: DQNConfig = DQNConfig(), sim_cfg: SimConfig | None = None,
              seed: int = 0, on_episode=None, on_progress=None, backend: str | None = None,
              metrics: Metrics | None = None) -> DQNResult:
    """Learn a Q-network; Ctrl-C (KeyboardInterrupt, also from a callback) ends learning early
    and returns what was learned so far.

    ``on_episode(log, result)`` after every finished episode; ``on_progress(step, result)``
    about every 1000 steps; ``metrics`` logs episodes, TD loss and SPS.
    """
    torch = _torch()
    from .env import LineFollowVectorEnv

    sim_cfg = sim_cfg or SimConfig()
    discrete_actions(sim_cfg)
    torch.set_num_threads(cfg.threads)
    torch.manual_seed(seed)
    rng = np.random.default_rng([seed, 1])               # exploration and replay sampling
    n = cfg.num_envs
    envs = LineFollowVectorEnv(n, track, obs=cfg.obs, k=cfg.k, max_steps=cfg.max_steps,
                               random_start=cfg.random_start, start_lateral=cfg.start_lateral,
                               start_yaw=cfg.start_yaw, sim_cfg=sim_cfg, backend=backend)
    width = envs.sim.camera.shape[1]
    seen = envs._fleet.obs
    n_in, n_out = seen.input_size, envs._fleet.act.size
    hidden = cfg.hidden_sizes()
    q_net = build_qnet(n_in, hidden, n_out)
    target_net = build_qnet(n_in, hidden, n_out)
    target_net.load_state_dict(q_net.state_dict())
    optimizer = torch.optim.Adam(q_net.parameters(), lr=cfg.learning_rate)
    loss_fn = torch.nn.functional.smooth_l1_loss if cfg.huber else torch.nn.functional.mse_loss
    scale = 1.0 / 255.0

    # replay memory: inputs as uint8 grey levels
    cap = cfg.buffer_size
    mem_obs = np.zeros((cap, n_in), np.uint8)
    mem_next = np.zeros((cap, n_in), np.uint8)
    mem_act = np.zeros(cap, np.int64)
    mem_rew = np.zeros(cap, np.float32)
    mem_lost = np.zeros(cap, np.float32)
    mem_pos = mem_size = 0

    writer = metrics if metrics is not None else Metrics(None)   # a CSV-only one: no events
    result = DQNResult(model={})
    obs, _ = envs.reset(seed=seed)
    x = seen.encode(obs)
    resetting = np.zeros(n, dtype=bool)                  # this step only resets (NEXT_STEP)
    ep_ret = np.zeros(n)
    ep_len = np.zeros(n, dtype=np.int64)
    ep_q = np.zeros(n)
    ep_loss = np.zeros(n)
    ep_loss_n = np.zeros(n, dtype=np.int64)
    step = 0
    updates_done = 0
    targets_done = 0
    next_progress = 1000
    t0 = time.perf_counter()
    try:
        while step < cfg.steps:
            # act: epsilon-greedy on the online network
            epsilon = cfg.epsilon(step)
            with torch.no_grad():
                qv = q_net(torch.from_numpy(x).float().mul_(scale))
                best_q, greedy = qv.max(dim=1)
            explore = rng.random(n) < epsilon
            random_a = rng.integers(0, n_out, size=n)
            actions = np.where(explore, random_a, greedy.numpy())
            obs, reward, terminated, truncated, info = envs.step(actions)
            x_next = seen.encode(obs)

            # remember the transitions (not the reset steps of NEXT_STEP autoreset)
            real = ~resetting
            m = int(real.sum())
            pos = (mem_pos + np.arange(m)) % cap
            mem_obs[pos] = x[real]
            mem_next[pos] = x_next[real]
            mem_act[pos] = actions[real]
            mem_rew[pos] = reward[real] * cfg.reward_scale
            mem_lost[pos] = terminated[real]             # truncation is not terminal
            mem_pos = (mem_pos + m) % cap
            mem_size = min(mem_size + m, cap)
            step += m
            ep_ret[real] += reward[real]
            ep_len[real] += 1
            ep_q[real] += best_q.numpy()[real]

            # learn: one gradient step per train_frequency environment steps
            due = (step - cfg.learning_starts) // cfg.train_frequency if step >= cfg.learning_starts else 0
            while updates_done < due and mem_size >= cfg.batch_size:
                idx = rng.integers(0, mem_size, size=cfg.batch_size)
                o = torch.from_numpy(mem_obs[idx]).float().mul_(scale)
                o2 = torch.from_numpy(mem_next[idx]).float().mul_(scale)
                a = torch.from_numpy(mem_act[idx])
                r = torch.from_numpy(mem_rew[idx])
                lost = torch.from_numpy(mem_lost[idx])
                y = td_targets(q_net, target_net, o2, r, lost, cfg.gamma, cfg.double)
                q_sa = q_net(o).gather(1, a.unsqueeze(1)).squeeze(1)
                loss = loss_fn(q_sa, y)
                optimizer.zero_grad(set_to_none=True)
                loss.backward()
                if cfg.grad_clip > 0:
                    torch.nn.utils.clip_grad_norm_(q_net.parameters(), cfg.grad_clip)
                optimizer.step()
                updates_done += 1
                lv = loss.detach().item()
                ep_loss += lv
                ep_loss_n += 1
                if updates_done % 100 == 0:
                    writer.scalar("losses/td_loss", lv, step)
            result.gradient_steps = updates_done

            # target network
            if step // cfg.target_update > targets_done:
                targets_done = step // cfg.target_update
                with torch.no_grad():
                    for p_t, p in zip(target_net.parameters(), q_net.parameters()):
                        p_t.mul_(1.0 - cfg.tau).add_(p, alpha=cfg.tau)

            # episodes that ended: log them
            done = terminated | truncated
            if done.any():
                for i in np.flatnonzero(done):
                    log = EpisodeLog(
                        len(result.episodes), epsilon, int(ep_len[i]), float(ep_ret[i]),
                        float(info["progress"][i]), int(info["laps"][i]),
                        "lost" if terminated[i] else "truncated", env=int(i), step=step,
                        loss=float(ep_loss[i] / ep_loss_n[i]) if ep_loss_n[i] else math.nan,
                        mean_max_q=float(ep_q[i] / max(ep_len[i], 1)))
                    result.episodes.append(log)
                    ep_ret[i] = ep_len[i] = ep_q[i] = ep_loss[i] = ep_loss_n[i] = 0
                    writer.episode(log)
                    result.steps = step
                    if on_episode is not None:
                        on_episode(log, result)
            resetting = done
            x = x_next
            if step >= next_progress:
                next_progress += 1000
                result.steps = step
                result.wall_time_s = time.perf_counter() - t0
                writer.scalar("charts/SPS", step / result.wall_time_s, step)
                if on_progress is not None:
                    on_progress(step, result)
    except KeyboardInterrupt:
        result.interrupted = True
    result.steps = step
    result.gradient_steps = updates_done
    result.wall_time_s = time.perf_counter() - t0
    writer.flush()
    envs.close()
    result.model = {
        "format": MODEL_FORMAT, "version": __version__,
        "algo": "double-dqn" if cfg.double else "dqn",
        "state_dict": {k: v.detach().clone() for k, v in q_net.state_dict().items()},
        "n_inputs": n_in, "n_outputs": n_out, "hidden": list(hidden), "obs": cfg.obs, "k": cfg.k,
        "width": width,
        "track": track.name, "seed": seed, "dqn": asdict(cfg), "sim": asdict(sim_cfg),
    }
    return result


# -- driving a trained model ---------------------------------------------------------------------


class DQNPolicy:
    """Greedy driving from a Q-network; sees what the env's observation mode shows (modes.py).

    ``reset()`` (called by ``driving.drive`` after every reset of the robot) starts the
    observation afresh from the next frame, as the environment does after a reset.
    """

    def __init__(self, net, obs: str, k: int, sim_cfg: SimConfig, name: str = "dqn"):
        self.net = net.eval()
        self.obs_mode = obs
        self.k = k if obs == "rows" else 1
        self.name = name
        self.sim_cfg = sim_cfg
        self.act = modes.action_mode(sim_cfg, 1)
        self._seen: modes.Observation | None = None
        self._last = np.zeros((1, 2))

    def reset(self) -> None:
        self._seen = None

    def inputs(self, frame) -> np.ndarray:
        """The (N, D) uint8 network input of this frame (and the commands before it)."""
        n = len(frame.state)
        if self._seen is None or self._seen.n != n:
            self._seen = modes.observation(self.obs_mode, n, frame.image.shape[2], self.k,
                                           self.act.max if self.act.learns_speed else None)
            self.act = modes.action_mode(self.sim_cfg, n)
            self._seen.reset(np.arange(n), frame)
        else:
            self._seen.step(frame, self._last)
        return self._seen.encode(self._seen.batch())

    def actions(self, frame) -> np.ndarray:
        torch = _torch()
        x = self.inputs(frame)
        with torch.no_grad():
            q = self.net(torch.from_numpy(np.ascontiguousarray(x)).float().mul_(1.0 / 255.0))
        return q.argmax(dim=1).numpy()

    def wheels(self, frame) -> np.ndarray:
        self._last = self.act.wheels(self.actions(frame))
        return self._last


def save_model(model: dict, path: str | Path) -> None:
    _torch().save(model, str(path))


def load_model(path: str | Path) -> dict:
    torch = _torch()
    path = Path(path)
    if not path.is_file():
        raise LinefollowError(f"{path}: no such model file")
    try:
        model = torch.load(str(path), map_location="cpu", weights_only=True)
    except Exception as exc:  # corrupt or not a torch file
        raise LinefollowError(f"{path}: not a readable DQN model ({type(exc).__name__})") from None
    from .cem import MODEL_FORMAT as CEM_FORMAT

    if not isinstance(model, dict) or model.get("format") not in (MODEL_FORMAT, CEM_FORMAT):
        raise LinefollowError(f"{path}: not a linefollow DQN model or CEM driver (train one "
                              "with --algo dqn or --preset race)")
    return model


def policy_from_model(model: dict, sim_cfg: SimConfig | None = None):
    """The driving policy of a loaded model: a DQN's greedy one or the CEM driver."""
    sim_cfg = _model_actions(model, sim_cfg or SimConfig())
    if model.get("algo") == "cem":
        from . import cem

        return cem.policy_from_model(model, sim_cfg)
    _check_meta(model)
    if model["obs"] != "state" and sim_cfg.camera.width != model["width"]:
        raise LinefollowError(f"the model was trained on a {model['width']}-pixel camera row, "
                              f"not {sim_cfg.camera.width}")
    _torch().set_num_threads(1)   # one small forward per frame: more threads only wait
    net = build_qnet(model["n_inputs"], tuple(model["hidden"]), model.get("n_outputs", NUM_ACTIONS))
    try:
        net.load_state_dict(model["state_dict"])
    except (RuntimeError, KeyError, TypeError) as exc:
        first = " ".join(str(exc).split())[:200]   # torch's message spans lines: one line here
        raise LinefollowError(f"model weights do not fit its network: {first}") from None
    return DQNPolicy(net, model["obs"], model["k"], sim_cfg, name=model.get("algo", "dqn"))


def _whole(v, lo: int, hi: int) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and lo <= v <= hi


def _check_meta(model: dict) -> None:
    """A model.pt's description of its network, checked before anything is built from it."""
    hidden = model.get("hidden")
    problems = [
        (model.get("obs") in modes.OBS_MODES, f"obs {model.get('obs')!r} is not one of "
                                               f"{', '.join(modes.OBS_MODES)}"),
        (_whole(model.get("k"), 1, 64), f"k = {model.get('k')!r} is not a whole number in [1, 64]"),
        (isinstance(hidden, (list, tuple)) and 0 < len(hidden) <= 16
         and all(_whole(h, 1, 65536) for h in hidden), f"hidden = {hidden!r} is not a list of "
                                                       "layer sizes"),
        (_whole(model.get("n_inputs"), 1, 10**6), f"n_inputs = {model.get('n_inputs')!r}"),
        (_whole(model.get("n_outputs", NUM_ACTIONS), 1, 10**4),
         f"n_outputs = {model.get('n_outputs')!r}"),
        (model.get("obs") == "state" or _whole(model.get("width"), 1, 4096),
         f"width = {model.get('width')!r}"),
        (isinstance(model.get("state_dict"), dict), "it has no weights (state_dict)"),
    ]
    bad = [what for ok, what in problems if not ok]
    if bad:
        raise LinefollowError(f"the model's metadata is wrong: {'; '.join(bad)}")


def _model_actions(model: dict, sim_cfg: SimConfig) -> SimConfig:
    """``sim_cfg`` with the action mode the model's outputs mean (its training config's)."""
    mode = model.get("sim", {}).get("actions", {}).get("actions", "steer")
    return config.replace(sim_cfg, actions=config.replace(sim_cfg.actions, actions=mode))


def load_policy(path: str | Path, sim_cfg: SimConfig | None = None):
    """The greedy policy of a ``model.pt`` written by ``linefollow train --algo dqn``."""
    return policy_from_model(load_model(path), sim_cfg)

