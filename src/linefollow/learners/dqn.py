"""Deep Q-learning (DQN and Double DQN) from stacked camera rows, in PyTorch, CleanRL style.

One algorithm, top to bottom, in ``train_dqn``, over named pieces: ``ReplayMemory``,
``QLearner`` (``act``, ``update``, ``sync_target``), ``Adam``, ``EpisodeLogger``, ``WallClock``.
Every hyperparameter is a field of ``config.DQNConfig`` (``linefollow train --help`` lists them
with their help text); its defaults were chosen by measurement (docs/env-and-dqn.md).

* Experience: N robots in one batched simulator (``env.LineFollowVectorEnv``, autoreset
  NEXT_STEP; the step that resets a robot is not a transition and is not stored), one batched
  forward pass choosing all N actions.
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
functions, so ``import linefollow.learners.dqn`` works without it and ``_torch`` says how to install it.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from linefollow import __version__, config
from linefollow.common.errors import LinefollowError
from linefollow.common.extras import install_hint
from linefollow.config import DQNConfig, SimConfig
from linefollow.records.metrics import EpisodeRow, Metrics, csv_text
from linefollow.world import modes
from linefollow.world.actions import NUM_ACTIONS
from linefollow.world.track import Track

INSTALL_HINT = ("DQN needs PyTorch: pip install torch, then " + install_hint("dqn")
                + " (torch first: on a machine without a GPU, pip install torch==2.13.0 picks "
                "the CPU build)")
MODEL_FORMAT = "linefollow-dqn-1"
PROGRESS_EVERY = 1000     # environment steps between two progress reports (and wall-curve points)
TD_LOSS_EVERY = 10        # gradient steps between two losses/td_loss points (1,500 in a run)


def _torch():
    try:
        import torch
    except ImportError:
        raise LinefollowError(INSTALL_HINT) from None
    return torch


# -- network and input ---------------------------------------------------------------------------


def discrete_actions(sim_cfg: SimConfig) -> None:
    """LinefollowError unless the action mode is discrete (a Q-network scores each action)."""
    if sim_cfg.actions.actions.startswith("wheels"):
        raise LinefollowError(f"--actions {sim_cfg.actions.actions} is continuous: a Q-network "
                              "needs discrete actions "
                              "(steer or steer-speed; --algo cem learns wheel speeds)")


# The largest Q-network built (weights and biases): 128 MiB of float32; training holds about five
# times that (the target net, Adam's two moments, the gradients). `--dqn-hidden 100000,100000`
# asked for 10^10 and got a 40 GB allocation traceback; the largest input (k = 64 rows of a
# 4096-pixel camera) with the default 64,64 layers has 16.8 M.
MAX_QNET_PARAMETERS = 2**25


def qnet_parameters(n_in: int, hidden: tuple[int, ...], n_out: int = NUM_ACTIONS) -> int:
    """How many weights and biases ``build_qnet`` makes."""
    sizes = (n_in, *hidden, n_out)
    return sum((a + 1) * b for a, b in zip(sizes[:-1], sizes[1:]))


def build_qnet(n_in: int, hidden: tuple[int, ...], n_out: int = NUM_ACTIONS):
    """MLP n_in -> hidden... -> n_out, ReLU; the input is expected in [0, 1]. Refused with one
    line before anything is allocated when it would have more than MAX_QNET_PARAMETERS."""
    count = qnet_parameters(n_in, hidden, n_out)
    if count > MAX_QNET_PARAMETERS:
        layers = ",".join(map(str, hidden))
        raise LinefollowError(f"a Q-network of {n_in} inputs, hidden layers "
                              f"{layers if len(layers) <= 40 else layers[:36] + ',...'} and "
                              f"{n_out} outputs has {count:,} parameters, more than the "
                              f"{MAX_QNET_PARAMETERS:,} linefollow builds (smaller --dqn-hidden "
                              "layers; a model.pt that claims more is not one of ours)")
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
    wall_curve: list[tuple[int, float]] = field(default_factory=list)   # (steps, wall s)
    q_net: object = None               # the online network while it learns (for callbacks)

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
            "wall_curve": [list(p) for p in self.wall_curve],
        }

    def episodes_csv(self) -> str:
        return csv_text(self.episodes)


# -- the algorithm's pieces ----------------------------------------------------------------------


class ReplayMemory:
    """Uniform replay of (s, a, r, s', lost): preallocated arrays, network inputs as uint8 grey
    levels (a quarter of float32's memory), a ring overwriting the oldest transitions."""

    def __init__(self, capacity: int, n_in: int):
        self.capacity = capacity
        self.obs = np.zeros((capacity, n_in), np.uint8)
        self.next_obs = np.zeros((capacity, n_in), np.uint8)
        self.actions = np.zeros(capacity, np.int64)
        self.rewards = np.zeros(capacity, np.float32)
        self.lost = np.zeros(capacity, np.float32)
        self.pos = 0
        self.size = 0

    def add(self, obs, next_obs, actions, rewards, lost) -> None:
        """Store m transitions at once (m rows in each argument)."""
        m = len(actions)
        at = (self.pos + np.arange(m)) % self.capacity
        self.obs[at] = obs
        self.next_obs[at] = next_obs
        self.actions[at] = actions
        self.rewards[at] = rewards
        self.lost[at] = lost
        self.pos = (self.pos + m) % self.capacity
        self.size = min(self.size + m, self.capacity)

    def sample(self, rng: np.random.Generator, batch: int):
        """``batch`` transitions drawn uniformly with replacement, as torch tensors (inputs
        scaled to [0, 1])."""
        torch = _torch()
        idx = rng.integers(0, self.size, size=batch)
        return (_inputs(self.obs[idx]), torch.from_numpy(self.actions[idx]),
                torch.from_numpy(self.rewards[idx]), _inputs(self.next_obs[idx]),
                torch.from_numpy(self.lost[idx]))


def _inputs(x: np.ndarray):
    """uint8 grey levels (N, D) -> the network's float input in [0, 1]."""
    return _torch().from_numpy(x).float().mul_(1.0 / 255.0)


class Adam:
    """Adam (Kingma and Ba 2015) with torch's defaults (betas 0.9, 0.999, eps 1e-8), written out
    because ``torch.optim`` imports ``torch._dynamo`` on first use: a second of CPU at start
    for a learner whose whole budget is a few seconds."""

    def __init__(self, params, lr: float, betas=(0.9, 0.999), eps: float = 1e-8):
        torch = _torch()
        self.params = list(params)
        self.lr, self.betas, self.eps = lr, betas, eps
        self.m = [torch.zeros_like(p) for p in self.params]     # first moments
        self.v = [torch.zeros_like(p) for p in self.params]     # second moments
        self.t = 0

    def zero_grad(self) -> None:
        for p in self.params:
            p.grad = None

    def step(self) -> None:
        b1, b2 = self.betas
        self.t += 1
        step_size = self.lr / (1.0 - b1 ** self.t)
        root_bias2 = math.sqrt(1.0 - b2 ** self.t)
        with _torch().no_grad():
            for p, m, v in zip(self.params, self.m, self.v):
                g = p.grad
                m.mul_(b1).add_(g, alpha=1.0 - b1)
                v.mul_(b2).addcmul_(g, g, value=1.0 - b2)
                denom = v.sqrt().div_(root_bias2).add_(self.eps)
                p.addcdiv_(m, denom, value=-step_size)


class QLearner:
    """The online and target networks, the optimizer and the loss: what a gradient step needs."""

    def __init__(self, n_in: int, n_out: int, cfg: DQNConfig):
        torch = _torch()
        self.cfg = cfg
        self.q_net = build_qnet(n_in, cfg.hidden_sizes(), n_out)
        self.target_net = build_qnet(n_in, cfg.hidden_sizes(), n_out)
        self.target_net.load_state_dict(self.q_net.state_dict())
        self.optimizer = Adam(self.q_net.parameters(), lr=cfg.learning_rate)
        F = torch.nn.functional
        self.loss_fn = F.smooth_l1_loss if cfg.huber else F.mse_loss
        self.updates = 0              # gradient steps done
        self.targets = 0              # target network updates done

    def act(self, x: np.ndarray, epsilon: float, rng: np.random.Generator):
        """Epsilon-greedy actions of N robots from one batched forward pass; and max_a Q."""
        with _torch().no_grad():
            best_q, greedy = self.q_net(_inputs(x)).max(dim=1)
        n = len(x)
        explore = rng.random(n) < epsilon
        random_a = rng.integers(0, self.q_net[-1].out_features, size=n)
        return np.where(explore, random_a, greedy.numpy()), best_q.numpy()

    def update(self, batch) -> float:
        """One gradient step on a batch (o, a, r, o2, lost); returns its TD loss."""
        torch = _torch()
        o, a, r, o2, lost = batch
        cfg = self.cfg
        y = td_targets(self.q_net, self.target_net, o2, r, lost, cfg.gamma, cfg.double)
        q_sa = self.q_net(o).gather(1, a.unsqueeze(1)).squeeze(1)
        loss = self.loss_fn(q_sa, y)
        self.optimizer.zero_grad()
        loss.backward()
        if cfg.grad_clip > 0:
            torch.nn.utils.clip_grad_norm_(self.q_net.parameters(), cfg.grad_clip)
        self.optimizer.step()
        self.updates += 1
        return loss.detach().item()

    def updates_due(self, step: int) -> int:
        """Gradient steps owed after ``step`` environment steps: one per ``train_frequency``
        steps once ``learning_starts`` steps of experience are in."""
        cfg = self.cfg
        if step < cfg.learning_starts:
            return 0
        return (step - cfg.learning_starts) // cfg.train_frequency - self.updates

    def sync_target(self, step: int) -> None:
        """Every ``target_update`` environment steps: target = tau online + (1 - tau) target."""
        if step // self.cfg.target_update <= self.targets:
            return
        self.targets = step // self.cfg.target_update
        tau = self.cfg.tau
        with _torch().no_grad():
            for p_t, p in zip(self.target_net.parameters(), self.q_net.parameters()):
                p_t.mul_(1.0 - tau).add_(p, alpha=tau)


class EpisodeLogger:
    """Per-robot sums of the running episodes; each finished one becomes an ``EpisodeLog`` in
    the result and in ``metrics`` (episodes.csv, TensorBoard), then goes to ``on_episode``."""

    def __init__(self, n: int, result: DQNResult, metrics: Metrics, on_episode=None):
        self.result, self.metrics, self.on_episode = result, metrics, on_episode
        self.ret = np.zeros(n)
        self.length = np.zeros(n, dtype=np.int64)
        self.q = np.zeros(n)
        self.loss = np.zeros(n)
        self.loss_n = np.zeros(n, dtype=np.int64)

    def steps(self, real: np.ndarray, reward: np.ndarray, best_q: np.ndarray) -> None:
        """The robots ``real`` made a step (not a reset) with this reward and max Q."""
        self.ret[real] += reward[real]
        self.length[real] += 1
        self.q[real] += best_q[real]

    def td_loss(self, loss: float, step: int, updates: int) -> None:
        """A gradient step's loss counts for every running episode (TensorBoard: every
        ``TD_LOSS_EVERY``-th)."""
        self.loss += loss
        self.loss_n += 1
        if updates % TD_LOSS_EVERY == 0:
            self.metrics.scalar("losses/td_loss", loss, step)

    def ended(self, terminated, truncated, info, epsilon: float, step: int) -> None:
        """Log the robots whose episodes ended in this step."""
        res = self.result
        for i in np.flatnonzero(terminated | truncated):
            log = EpisodeLog(
                len(res.episodes), epsilon, int(self.length[i]), float(self.ret[i]),
                float(info["progress"][i]), int(info["laps"][i]),
                "lost" if terminated[i] else "truncated", env=int(i), step=step,
                loss=float(self.loss[i] / self.loss_n[i]) if self.loss_n[i] else math.nan,
                mean_max_q=float(self.q[i] / max(self.length[i], 1)))
            res.episodes.append(log)
            self.ret[i] = self.length[i] = self.q[i] = self.loss[i] = self.loss_n[i] = 0
            self.metrics.episode(log)
            res.steps = step
            if self.on_episode is not None:
                self.on_episode(log, res)


class WallClock:
    """Learning wall time: ``charts/SPS`` and ``on_progress`` about every 1000 steps, and the
    (step, seconds) points of the learning curve against wall time (records.json)."""

    def __init__(self, result: DQNResult, metrics: Metrics, on_progress=None):
        self.result, self.metrics, self.on_progress = result, metrics, on_progress
        self.t0 = time.perf_counter()
        self.next = PROGRESS_EVERY
        result.wall_curve.append((0, 0.0))

    def tick(self, step: int) -> None:
        if step < self.next:
            return
        self.next = (step // PROGRESS_EVERY + 1) * PROGRESS_EVERY   # N robots: steps of N
        res = self.result
        res.steps = step
        res.wall_time_s = time.perf_counter() - self.t0
        res.wall_curve.append((step, round(res.wall_time_s, 3)))
        self.metrics.scalar("charts/SPS", step / res.wall_time_s, step)
        if self.on_progress is not None:
            self.on_progress(step, res)

    def stop(self, step: int) -> None:
        res = self.result
        res.steps = step
        res.wall_time_s = time.perf_counter() - self.t0
        if res.wall_curve[-1][0] == step:            # the last tick was at this very step
            res.wall_curve.pop()
        res.wall_curve.append((step, round(res.wall_time_s, 3)))


def _vector_env(track: Track, cfg: DQNConfig, sim_cfg: SimConfig, backend: str | None):
    from linefollow.env.gym_env import LineFollowVectorEnv

    return LineFollowVectorEnv(cfg.num_envs, track, obs=cfg.obs, k=cfg.k,
                               max_steps=cfg.max_steps, random_start=cfg.random_start,
                               start_lateral=cfg.start_lateral, start_yaw=cfg.start_yaw,
                               sim_cfg=sim_cfg, backend=backend)


def _model(learner: QLearner, envs, track: Track, cfg: DQNConfig, sim_cfg: SimConfig,
           seed: int) -> dict:
    """What model.pt holds: the online net's weights and every setting that made it."""
    net = learner.q_net
    return {
        "format": MODEL_FORMAT, "version": __version__,
        "algo": "double-dqn" if cfg.double else "dqn",
        "state_dict": {k: v.detach().clone() for k, v in net.state_dict().items()},
        "n_inputs": net[0].in_features, "n_outputs": net[-1].out_features,
        "hidden": list(cfg.hidden_sizes()), "obs": cfg.obs, "k": cfg.k,
        "width": envs.sim.camera.shape[1],
        "track": track.name, "seed": seed, "dqn": asdict(cfg), "sim": asdict(sim_cfg),
    }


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
    sim_cfg = sim_cfg or SimConfig()
    discrete_actions(sim_cfg)
    torch.set_num_threads(cfg.threads)
    torch.manual_seed(seed)
    rng = np.random.default_rng([seed, 1])               # exploration and replay sampling
    envs = _vector_env(track, cfg, sim_cfg, backend)
    seen = envs._fleet.obs
    learner = QLearner(seen.input_size, envs._fleet.act.size, cfg)
    memory = ReplayMemory(cfg.buffer_size, seen.input_size)
    result = DQNResult(model={}, q_net=learner.q_net)
    metrics = metrics if metrics is not None else Metrics(None)   # a CSV-only one: no events
    episodes = EpisodeLogger(cfg.num_envs, result, metrics, on_episode)
    clock = WallClock(result, metrics, on_progress)
    obs, _ = envs.reset(seed=seed)
    x = seen.encode(obs)
    resetting = np.zeros(cfg.num_envs, dtype=bool)       # this step only resets (NEXT_STEP)
    step = 0
    try:
        while step < cfg.steps:
            epsilon = cfg.epsilon(step)
            actions, best_q = learner.act(x, epsilon, rng)
            obs, reward, terminated, truncated, info = envs.step(actions)
            x_next = seen.encode(obs)
            real = ~resetting                            # a reset step is not a transition
            memory.add(x[real], x_next[real], actions[real], reward[real] * cfg.reward_scale,
                       terminated[real])                 # truncation is not terminal
            step += int(real.sum())
            episodes.steps(real, reward, best_q)
            for _ in range(learner.updates_due(step) if memory.size >= cfg.batch_size else 0):
                loss = learner.update(memory.sample(rng, cfg.batch_size))
                result.gradient_steps = learner.updates
                episodes.td_loss(loss, step, learner.updates)
            learner.sync_target(step)
            episodes.ended(terminated, truncated, info, epsilon, step)
            resetting = terminated | truncated
            x = x_next
            clock.tick(step)
    except KeyboardInterrupt:
        result.interrupted = True
    clock.stop(step)
    result.gradient_steps = learner.updates
    metrics.flush()
    envs.close()
    result.model = _model(learner, envs, track, cfg, sim_cfg, seed)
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
    try:
        _torch().save(model, str(path))
    except RuntimeError:
        # torch's zip writer reports a failed write (a full disk) as a RuntimeError of its own,
        # a traceback; written again through Python, such a write raises OSError (ENOSPC, one
        # error line). (torch names the zip's folder after the file only when it writes to a
        # path, so that stays the first try: same bytes as before.)
        import io

        buf = io.BytesIO()
        _torch().save(model, buf)
        Path(path).write_bytes(buf.getvalue())


def policy_from_model(model: dict, sim_cfg: SimConfig | None = None):
    """The greedy driving policy of a loaded DQN model (``policies.load_model``)."""
    sim_cfg = model_actions(model, sim_cfg or SimConfig())
    _check_meta(model)
    if model["obs"] != "state" and sim_cfg.camera.width != model["width"]:
        raise LinefollowError(f"the model was trained on a {model['width']}-pixel camera row, "
                              f"not {sim_cfg.camera.width}")
    _check_sizes(model, sim_cfg)
    problem = weights_problem(model["state_dict"].values())
    if problem:
        raise LinefollowError(problem)
    _torch().set_num_threads(1)   # one small forward per frame: more threads only wait
    net = build_qnet(model["n_inputs"], tuple(model["hidden"]), model.get("n_outputs", NUM_ACTIONS))
    try:
        net.load_state_dict(model["state_dict"])
    except (RuntimeError, KeyError, TypeError) as exc:
        first = " ".join(str(exc).split())[:200]   # torch's message spans lines: one line here
        raise LinefollowError(f"model weights do not fit its network: {first}") from None
    return DQNPolicy(net, model["obs"], model["k"], sim_cfg, name=model.get("algo", "dqn"))


def weights_problem(tensors) -> str | None:
    """Why these weights cannot drive, in words, or None: complex numbers (torch copies them
    into a real network with only a warning, dropping the imaginary parts) or NaN or inf.
    Entries that are not tensors are left to ``load_state_dict``, which names them."""
    torch = _torch()
    tensors = [v for v in tensors if isinstance(v, torch.Tensor)]
    if any(v.is_complex() for v in tensors):
        return "the model's weights are complex numbers: a network's weights are real"
    if not all(bool(torch.isfinite(v).all()) for v in tensors if v.is_floating_point()):
        return "the model's weights are not all finite (NaN or inf)"
    return None


def _check_sizes(model: dict, sim_cfg: SimConfig) -> None:
    """The network's input and output counts against what its description implies: the
    observation's inputs (k rows of the camera, or the line state; the wheel speeds when the
    actions set the speed) and the action mode's actions. A model.pt whose numbers disagree
    (a k, obs or action mode changed) was a shape error at the first frame, a traceback."""
    mode = sim_cfg.actions.actions
    act = modes.action_mode(sim_cfg, 1)
    if not act.discrete:
        raise LinefollowError(f"the model's metadata is wrong: its action mode {mode} is "
                              "continuous, a Q-network's actions are discrete (steer or "
                              "steer-speed)")
    seen = modes.observation(model["obs"], 1, sim_cfg.camera.width, model["k"],
                             act.max if act.learns_speed else None)
    n_in, n_out = model["n_inputs"], model.get("n_outputs", NUM_ACTIONS)
    problems = [
        (n_in == seen.input_size, f"n_inputs = {n_in}, but obs {model['obs']} (k = {seen.k}, "
                                  f"a {sim_cfg.camera.width}-pixel camera) and actions {mode} "
                                  f"give {seen.input_size} inputs"),
        (n_out == act.size, f"n_outputs = {n_out}, but actions {mode} has {act.size}"),
    ]
    bad = [what for ok, what in problems if not ok]
    if bad:
        raise LinefollowError(f"the model's metadata is wrong: {'; '.join(bad)}")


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


def model_actions(model: dict, sim_cfg: SimConfig) -> SimConfig:
    """``sim_cfg`` with the action mode the model's outputs mean (its training config's)."""
    sim = model.get("sim", {})
    actions = sim.get("actions", {}) if isinstance(sim, dict) else None
    if not isinstance(actions, dict) or not isinstance(actions.get("actions", "steer"), str):
        raise LinefollowError("the model's metadata is wrong: sim is not its settings")
    mode = actions.get("actions", "steer")
    return config.replace(sim_cfg, actions=config.replace(sim_cfg.actions, actions=mode))
