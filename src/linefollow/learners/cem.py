"""A learned racing driver: the cross-entropy method on a small network, wheel speeds out.

The driver sees what the robot knows: the last k camera rows, the two wheel speeds its encoders
read and the grip it has found since it started (``modes.observation("rows", ..., wheel_max)``:
``wheels`` and ``peak``), never its map pose. A fixed first stage reads each row as perception
does (line pixels <= 50) and keeps where the line is (its centre, -1 left .. 1 right) and how
wide it looks; a tanh MLP turns these 2k + 3 numbers into a speed (a sigmoid of the wheel-speed
cap) and a turn (right = speed (1 + turn), left = speed (1 - turn), tanh), clamped to
[0, max_wheel_speed] by ``actions="wheels"``.

Why the grip input: the camera sees the line only about 0.33 m ahead. Without the friction
circle a driver can brake from 2 m/s in that distance; with it (mu g = 0.785 m/s^2) it cannot,
so it has to drive slowly everywhere. One network does both only if it knows which physics it
is in, and its encoders tell it: from rest the wheels reach a command within a frame at the
torque limit, but gain at most about 1.5 rad/s a frame under the circle (``modes.Observation``).

Learning (``train_cem``) is policy search by the cross-entropy method: each generation draws a
population of weight vectors around a Gaussian (mirrored pairs), drives every one of them from the
same random points of every training track for ``horizon_s`` simulated seconds (one batched
simulator per track and physics, all candidates at once; with ``both_physics`` each start is
driven without and with the friction circle; under the circle half of the starts roll at a
random speed and episodes last ``circle_horizon_s``, see ``_rolling_speeds``), scores each by
its return under ``reward="progress"`` (metres along the line, ``lost_penalty`` when the line
is lost, which ends its episode), and refits the Gaussian to the best ``elite_fraction``
(log-rank weights). The model is the fastest of the last ``select`` means that laps the first
training track clean in every physics (``_select``). Everything is drawn from one numpy
Generator seeded by ``seed``.
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from linefollow import __version__
from linefollow.common.errors import LinefollowError
from linefollow.config import CEMConfig, SimConfig, split_tracks
from linefollow.engines.core.simulator import Simulator
from linefollow.world import modes, perception
from linefollow.world.track import Pose, Track, load_track

MODEL_FORMAT = "linefollow-cem-2"    # 2: encoder wheel speeds and the grip input


# -- the network ---------------------------------------------------------------------------------


def features(obs: modes.RowsObservation, wheel_max: float, grip_scale: float,
             speed_input: bool = True) -> np.ndarray:
    """(N, 2k + 3), or (N, 2k + 1) without ``speed_input``: line centre (-1 .. 1, 0 when none)
    and width (x 4, fraction of the row) of each of the k rows (N, k, W), the encoders' wheel
    speeds / max, the grip found min(1, peak / grip_scale)."""
    stack = obs.stack
    width = stack.shape[-1]
    left, right = perception.edges(perception.segment(stack))
    seen = left < width
    centre = np.where(seen, (left + (width - right)) / width - 1.0, 0.0)
    wide = np.where(seen, (width - right - left) / width, 0.0) * 4.0
    grip = np.minimum(obs.peak / grip_scale, 1.0)[:, None]
    speed = obs.wheels / wheel_max if speed_input else np.zeros((len(grip), 0))
    return np.concatenate([centre, wide, speed, grip], axis=1)


def n_inputs(k: int, speed_input: bool = True) -> int:
    return 2 * k + (3 if speed_input else 1)


def shapes(n_in: int, hidden: int) -> list[tuple[int, ...]]:
    return [(n_in, hidden), (hidden,), (hidden, 2), (2,)]


def unpack(theta: np.ndarray, n_in: int, hidden: int) -> list[np.ndarray]:
    """(P, D) weight vectors -> the P networks' weight arrays, each with a leading P axis."""
    out, i = [], 0
    for s in shapes(n_in, hidden):
        n = int(np.prod(s))
        out.append(theta[:, i:i + n].reshape((len(theta),) + s))
        i += n
    return out


def n_weights(n_in: int, hidden: int) -> int:
    return sum(int(np.prod(s)) for s in shapes(n_in, hidden))


def wheel_command(net: list[np.ndarray], x: np.ndarray, wheel_max: float) -> np.ndarray:
    """P networks on inputs (P, M, D) -> wheel speeds (P, M, 2) (right, left), unclamped."""
    w1, b1, w2, b2 = net
    h = np.tanh(np.einsum("pmd,pdh->pmh", x, w1) + b1[:, None])
    o = np.einsum("pmh,pho->pmo", h, w2) + b2[:, None]
    speed = wheel_max / (1.0 + np.exp(-o[..., 0]))
    turn = np.tanh(o[..., 1])
    return np.stack([speed * (1.0 + turn), speed * (1.0 - turn)], axis=-1)


# -- learning ------------------------------------------------------------------------------------


@dataclass
class Generation:
    generation: int
    best: float            # best return of a candidate (mean over its episodes)
    mean: float
    elite: float           # mean return of the elite
    sigma: float           # mean standard deviation of the search distribution afterwards
    lost: float            # fraction of episodes that lost the line
    steps: float = 0.0     # mean steps of an episode (until the line was lost or the horizon)
    progress: float = 0.0  # mean metres along the line of an episode
    laps: int = 0          # the most whole laps of an episode
    robot_steps: int = 0   # robot steps simulated when the generation ended


@dataclass
class CEMResult:
    model: dict
    generations: list[Generation] = field(default_factory=list)
    steps: int = 0                 # robot steps simulated
    wall_time_s: float = 0.0
    cpu_time_s: float = 0.0
    interrupted: bool = False
    selection: dict | None = None  # which of the last means was kept (train_cem's _select)
    # the last cfg.select generations' means, (generation, weights): what the search holds at
    # its end, for checking each of them over long drives (``means_models``)
    last_means: list = field(default_factory=list)

    def records(self) -> dict:
        last = self.generations[-1] if self.generations else None
        return {"learning_time_s": round(self.wall_time_s, 3), "cpu_time_s": round(self.cpu_time_s, 3),
                "steps": self.steps, "generations": len(self.generations),
                "last_mean_return": round(last.mean, 3) if last else None,
                "last_best_return": round(last.best, 3) if last else None,
                "interrupted": self.interrupted, "selection": self.selection}

    def generations_csv(self) -> str:
        rows = ["generation,best,mean,elite,sigma,lost"]
        rows += [f"{g.generation},{g.best:.4f},{g.mean:.4f},{g.elite:.4f},{g.sigma:.5f},{g.lost:.4f}"
                 for g in self.generations]
        return "\n".join(rows) + "\n"

    def episodes_csv(self) -> str:
        """The shared ``episodes.csv`` schema (metrics.py), one row per generation: its episodes'
        mean (return, steps, progress), the most laps of one, ``end`` lost when most of them
        lost the line, ``epsilon`` the search's mean standard deviation (CEM's exploration),
        ``step`` the robot steps simulated so far."""
        from linefollow.records.metrics import EpisodeRow, csv_text

        return csv_text([EpisodeRow(g.generation, g.sigma, int(round(g.steps)), g.mean, g.progress,
                                    g.laps, "lost" if g.lost > 0.5 else "truncated", 0,
                                    g.robot_steps) for g in self.generations])


@dataclass
class _Outcome:
    """One course's episodes: each candidate's mean return, each episode's end."""

    score: np.ndarray      # (pop,)
    lost: np.ndarray       # (n,) bool
    steps: np.ndarray      # (n,) steps driven
    progress: np.ndarray   # (n,) metres along the line
    laps: np.ndarray       # (n,)


class _Course:
    """One training track: a batched simulator for all candidates x starts."""

    def __init__(self, track: Track, count: int, sim_cfg: SimConfig, cfg: CEMConfig, backend):
        self.track = track
        self.sim = Simulator(track, count, sim_cfg, max_steps=None, backend=backend)
        w = self.sim.camera.shape[1]
        self.grip_scale = cfg.grip_scale
        self.speed_input = cfg.speed_input
        self.obs = modes.observation("rows", count, w, cfg.k, sim_cfg.physics.max_wheel_speed)
        self.act = modes.action_mode(sim_cfg, count)
        self.reward = modes.reward_mode(sim_cfg.reward, count)
        # rolling starts, and longer episodes, only where the grip is limited (_rolling_speeds)
        self.rolls = sim_cfg.physics.friction_circle
        horizon = cfg.circle_horizon_s if self.rolls else cfg.horizon_s
        self.steps = max(1, int(round(horizon * sim_cfg.camera.rate)))
        # returns per simulated time of the base horizon: each physics weighs the same
        self.weight = max(1, int(round(cfg.horizon_s * sim_cfg.camera.rate))) / self.steps

    def poses(self, rng: np.random.Generator, starts: int) -> list[Pose]:
        """Random points of the line, heading along it."""
        out = []
        for s in rng.uniform(0.0, self.track.length, size=starts):
            xy, yaw = self.track.line.point_at(float(s))
            out.append(Pose(float(xy[0]), float(xy[1]), float(yaw), "random"))
        return out

    def returns(self, net, pop: int, poses: list[Pose], speeds: np.ndarray, n_in: int) -> _Outcome:
        """Every candidate driven from every pose, rolling at its speed (rad/s), for up to
        ``self.steps`` steps; the score is its mean return x ``self.weight``."""
        n = self.sim.n
        idx = np.arange(n)
        frame = self.sim.reset(idx, [poses[j % len(poses)] for j in range(n)],
                               speeds[idx % len(poses)] if self.rolls else None)
        self.act.reset(idx)
        self.reward.reset(idx, self.sim)
        self.obs.reset(idx, frame)
        wmax = self.act.max
        alive = np.ones(n, dtype=bool)
        ret, driven, progress = np.zeros(n), np.zeros(n, dtype=np.int64), np.zeros(n)
        for _ in range(self.steps):
            x = features(self.obs, wmax, self.grip_scale, self.speed_input).reshape(pop, -1, n_in)
            wheels = self.act.wheels(wheel_command(net, x, wmax).reshape(n, 2), ~alive)
            frame = self.sim.step_wheels(wheels)
            self.obs.step(frame, wheels)
            ret += np.where(alive, self.reward.rewards(frame, self.sim), 0.0)
            driven += alive
            progress = np.where(alive, self.sim.progress, progress)
            alive &= ~frame.lost
            if not alive.any():
                break
        laps = np.floor(np.maximum(progress, 0.0) / self.track.length)
        return _Outcome(ret.reshape(pop, -1).mean(axis=1) * self.weight, ~alive, driven, progress, laps)


def check_config(cfg: CEMConfig, sim_cfg: SimConfig, scale: float | None = None) -> list[Track]:
    """The training tracks (a drawing among them at ``--scale``), once the settings are checked."""
    if sim_cfg.actions.actions != "wheels":
        raise LinefollowError("--algo cem learns wheel speeds: use --actions wheels (as --preset race)")
    if sim_cfg.reward.reward != "progress":
        raise LinefollowError("--algo cem maximises the progress reward: use --reward progress")
    if cfg.population % 2:
        raise LinefollowError("--cem-population must be even (mirrored pairs)")
    return [load_track(t, scale) for t in track_names(cfg.tracks)]


def track_names(text: str) -> list[str]:
    """``"race_city,random:1001..1003"`` -> race_city, random:1001, random:1002, random:1003."""
    names: list[str] = []
    for part in split_tracks(text):
        names += [f"random:{s}" for s in part] if isinstance(part, range) else [part]
    return names


def with_circle(sim_cfg: SimConfig, on: bool) -> SimConfig:
    """``sim_cfg`` with the friction circle ``on`` or off."""
    return replace(sim_cfg, physics=replace(sim_cfg.physics, friction_circle=on))


def _physics(sim_cfg: SimConfig, both: bool) -> list[SimConfig]:
    """The simulator settings every start is driven in: the circle off and on, or as given."""
    if not both:
        return [sim_cfg]
    return [with_circle(sim_cfg, c) for c in (False, True)]


class _Search:
    """The Gaussian over weight vectors and its refit to the elite (log-rank weights)."""

    def __init__(self, cfg: CEMConfig, dim: int):
        self.cfg = cfg
        self.mean, self.sigma = np.zeros(dim), np.full(dim, cfg.sigma_init)
        self.n_elite = max(1, int(round(cfg.elite_fraction * cfg.population)))
        w = np.log(self.n_elite + 0.5) - np.log(np.arange(1, self.n_elite + 1))
        self.weights = w / w.sum()

    def sample(self, rng: np.random.Generator) -> np.ndarray:
        eps = rng.standard_normal((self.cfg.population // 2, len(self.mean)))
        return np.concatenate([self.mean + self.sigma * eps, self.mean - self.sigma * eps])

    def refit(self, theta: np.ndarray, score: np.ndarray) -> None:
        c = self.cfg
        elite = theta[np.argsort(-score, kind="stable")[:self.n_elite]]
        self.sigma = (np.sqrt(self.weights @ (elite - self.mean) ** 2) * (1 - c.sigma_keep)
                      + c.sigma_keep * self.sigma + c.sigma_floor)
        self.mean = self.weights @ elite


def _rolling_speeds(rng: np.random.Generator, cfg: CEMConfig, cap: float) -> np.ndarray:
    """The wheel speed (rad/s) each start begins with under the friction circle: the first half
    of the starts from rest, the others rolling at a uniform random fraction up to
    ``cfg.rolling`` of the cap.

    Why: under the circle the wheels gain speed slowly, so from rest a driver reaches in one
    episode only the speeds of its first seconds; a network that feeds its own wheel speeds
    back can creep faster over laps (seed 1 without rolling starts did, from 1.03 to 1.24 m/s
    on one straight by its second lap, and lost the line in the next corner). Rolling starts
    up to 80 % of the cap (1.78 m/s, where no corner can be taken) put it in those states, and
    only a driver that slows down from them keeps the line. Without the circle the wheels
    follow a command within a frame, so there is no such speed, and a rolling start there
    would hide the grip the first frames show."""
    rolling = np.arange(cfg.starts) >= (cfg.starts + 1) // 2
    draw = rng.uniform(0.0, cfg.rolling, size=cfg.starts) * cap
    return np.where(rolling, draw, 0.0)


def _generation(g: int, search: _Search, courses, rng, result: CEMResult,
                n_in: int) -> Generation:
    """Draw a population, drive it on every course (the same starts in each physics), refit."""
    cfg = search.cfg
    pop = cfg.population
    theta = search.sample(rng)
    net = unpack(theta, n_in, cfg.hidden)
    outs = []
    for same_track in courses:
        poses = same_track[0].poses(rng, cfg.starts)
        speeds = _rolling_speeds(rng, cfg, same_track[0].act.max)
        outs += [c.returns(net, pop, poses, speeds, n_in) for c in same_track]
        result.steps += sum(c.steps for c in same_track) * pop * cfg.starts
    score = np.mean([o.score for o in outs], axis=0)
    search.refit(theta, score)
    cat = {k: np.concatenate([getattr(o, k) for o in outs]) for k in ("lost", "steps",
                                                                     "progress", "laps")}
    return Generation(g, float(score.max()), float(score.mean()),
                      float(np.sort(score)[-search.n_elite:].mean()), float(search.sigma.mean()),
                      float(cat["lost"].mean()), float(cat["steps"].mean()),
                      float(cat["progress"].mean()), int(cat["laps"].max()), result.steps)


def train_cem(cfg: CEMConfig = CEMConfig(), sim_cfg: SimConfig | None = None, seed: int = 0,
              on_generation=None, backend: str | None = None,
              scale: float | None = None) -> CEMResult:
    """Learn a driver; Ctrl-C (also from ``on_generation(gen, result)``) keeps what was learned.
    ``scale``: metres per pixel of a drawing among the tracks."""
    sim_cfg = sim_cfg or SimConfig()
    tracks = check_config(cfg, sim_cfg, scale)
    if not tracks:
        raise LinefollowError("--cem-tracks names no track")
    rng = np.random.default_rng([seed, 7])
    n_in = n_inputs(cfg.k, cfg.speed_input)
    count = cfg.population * cfg.starts
    courses = [[_Course(t, count, p, cfg, backend) for p in _physics(sim_cfg, cfg.both_physics)]
               for t in tracks]
    search = _Search(cfg, n_weights(n_in, cfg.hidden))
    result = CEMResult(model={})
    t0, c0 = time.perf_counter(), time.process_time()
    means: deque = deque(maxlen=cfg.select)         # (generation, mean) of the last cfg.select
    try:
        for g in range(cfg.generations):
            result.generations.append(_generation(g, search, courses, rng, result, n_in))
            result.model = _model(search.mean, cfg, sim_cfg, seed, n_in)
            means.append((g, search.mean.copy()))
            if on_generation is not None:
                on_generation(result.generations[-1], result)
        if means:
            result.model, result.selection = _select(means, tracks[0], cfg, sim_cfg, seed, n_in)
    except KeyboardInterrupt:
        result.interrupted = True
    result.last_means = [(g, m.tolist()) for g, m in means]     # also when interrupted
    if not result.model:
        result.model = _model(search.mean, cfg, sim_cfg, seed, n_in)
    result.wall_time_s = time.perf_counter() - t0
    result.cpu_time_s = time.process_time() - c0
    return result


def _select(means, track: Track, cfg: CEMConfig, sim_cfg: SimConfig, seed: int, n_in: int):
    """(model, what was checked): the fastest of the last means that drives 3 clean laps of
    ``track`` in every training physics, its slowest lap counted; else the last mean."""
    from linefollow.driving.drive import drive

    checked, best = [], None
    for g, mean in means:
        model = _model(mean, cfg, sim_cfg, seed, n_in)   # after the loop: the last mean's
        laps = []
        for phys_cfg in _physics(sim_cfg, cfg.both_physics):
            rep = drive(track, policy_from_model(model, phys_cfg), laps=3, sim_cfg=phys_cfg)
            clean = rep.laps_completed == 3 and rep.line_lost == 0
            laps.append(max(rep.lap_times_s) if clean else None)
        checked.append({"generation": g, "slowest_lap_s": laps})
        if None not in laps and (best is None or laps[0] < best[0]):
            best = (laps[0], g, model)
    chosen, model = (best[1], best[2]) if best else (g, model)
    return model, {"track": track.name, "chosen_generation": chosen, "clean": best is not None,
                   "checked": checked}


def means_json(result: CEMResult) -> dict:
    """``last_means.json``: the last generations' means, each a weight vector of model.pt."""
    return {"generations": [g for g, _ in result.last_means],
            "weights": [w for _, w in result.last_means]}


def means_models(model: dict, last_means: dict) -> list[tuple[int, dict]]:
    """(generation, model) of each mean in ``last_means.json``, in the network of ``model``."""
    return [(g, {**model, "weights": w})
            for g, w in zip(last_means["generations"], last_means["weights"])]


def _model(mean: np.ndarray, cfg: CEMConfig, sim_cfg: SimConfig, seed: int, n_in: int) -> dict:
    return {"format": MODEL_FORMAT, "version": __version__, "algo": "cem",
            "weights": mean.tolist(), "n_inputs": n_in, "hidden": cfg.hidden, "k": cfg.k,
            "obs": "rows", "seed": seed, "cem": asdict(cfg), "sim": asdict(sim_cfg)}


# -- driving -------------------------------------------------------------------------------------


class RowsPolicy:
    """What a racing driver keeps between frames (``driving.Policy``): its last ``k`` camera
    rows, the wheel speeds it sent and the grip, as the network's inputs (``features``).
    Subclasses set ``k``, ``scale``, ``grip_scale`` and ``sim_cfg``, and turn the inputs into
    wheel speeds."""

    speed_input = True

    def reset(self) -> None:
        self._seen: modes.Observation | None = None
        self._last = np.zeros((1, 2))

    def _start(self, n: int) -> None:
        """Called before the first frame of ``n`` robots."""

    def _inputs(self, frame) -> np.ndarray:
        n = len(frame.state)
        if self._seen is None or self._seen.n != n:
            self._start(n)
            self._seen = modes.observation("rows", n, frame.image.shape[2], self.k, self.scale)
            self._seen.reset(np.arange(n), frame)
        else:
            self._seen.step(frame, self._last)
        return features(self._seen, self.scale, self.grip_scale, self.speed_input)


class CEMPolicy(RowsPolicy):
    """Drives with a learned network; its own rows and wheel speeds (``RowsPolicy``)."""

    def __init__(self, model: dict, sim_cfg: SimConfig, name: str = "cem"):
        self.name = name
        self.k, self.hidden, self.n_in = int(model["k"]), int(model["hidden"]), int(model["n_inputs"])
        theta = np.asarray(model["weights"], dtype=np.float64)
        self.grip_scale = float(model["cem"]["grip_scale"])
        self.speed_input = bool(model["cem"].get("speed_input", True))
        if theta.shape != (n_weights(self.n_in, self.hidden),) or \
                self.n_in != n_inputs(self.k, self.speed_input):
            raise LinefollowError("model weights do not fit its network")
        self.net = unpack(theta[None], self.n_in, self.hidden)
        self.sim_cfg = sim_cfg
        # the network's scale is the cap it learned with; the simulator's own cap clamps on top
        trained = model.get("sim", {}).get("physics", {})
        self.scale = float(trained.get("max_wheel_speed", sim_cfg.physics.max_wheel_speed))
        self.reset()

    def _start(self, n: int) -> None:
        self.act = modes.action_mode(self.sim_cfg, n)

    def wheels(self, frame) -> np.ndarray:
        x = self._inputs(frame)[None]
        self._last = self.act.wheels(wheel_command(self.net, x, self.scale)[0])
        return self._last


def _whole(v, lo: int, hi: int) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and lo <= v <= hi


def _positive(v, hi: float) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and 0 < v <= hi


def check_model(model: dict) -> None:
    """A racing driver's model.pt, checked before anything is built from it: whole numbers in
    their ranges (a row count of 10^9 would allocate tens of GiB), finite weights and scales,
    the wheel speeds it commands."""
    cem_part, sim = model.get("cem"), model.get("sim", {})
    physics = sim.get("physics", {}) if isinstance(sim, dict) else None
    actions = sim.get("actions", {}) if isinstance(sim, dict) else None
    mode = actions.get("actions") if isinstance(actions, dict) else None
    speed_input = cem_part.get("speed_input", True) if isinstance(cem_part, dict) else True
    weights = model.get("weights")
    problems = [
        (_whole(model.get("k"), 1, 64), f"k = {model.get('k')!r} is not a whole number in [1, 64]"),
        (_whole(model.get("hidden"), 1, 65536), f"hidden = {model.get('hidden')!r}"),
        (_whole(model.get("n_inputs"), 1, 10**6), f"n_inputs = {model.get('n_inputs')!r}"),
        (isinstance(cem_part, dict) and _positive(cem_part.get("grip_scale"), 1e6),
         "its grip scale is not a finite number above 0"),
        # bool("no") is True: a string would have turned the speed inputs on
        (isinstance(speed_input, bool), f"cem.speed_input = {str(speed_input)[:40]!r} is not "
                                        "true or false"),
        (isinstance(physics, dict) and _positive(physics.get("max_wheel_speed", 1.0), 1e4),
         "its wheel scale (sim.physics.max_wheel_speed) is not a number in (0, 1e4]"),
        # the network's outputs are wheel speeds in rad/s: another mode would read them as
        # action numbers (an IndexError) or as speeds in [-1, 1]
        (mode == "wheels", f"its action mode {str(mode)[:40]!r} is not wheels, the wheel speeds "
                           "a racing driver commands"),
        (hasattr(weights, "__len__") and len(weights) <= 10**8, "it has no weights"),
    ]
    bad = [what for ok, what in problems if not ok]
    if not bad:
        bad = _weights_problems(weights)
    if bad:
        raise LinefollowError(f"the model's metadata is wrong: {'; '.join(bad)}")


def _weights_problems(weights) -> list[str]:
    """What keeps ``weights`` from being one flat list of finite real numbers, in words
    (np.asarray(weights, float) raised on strings, ragged lists and dicts, a traceback, and
    dropped the imaginary parts of complex numbers with only a warning)."""
    try:
        theta = np.asarray(weights)
    except (ValueError, TypeError):            # ragged nested lists
        return ["its weights are not one list of real numbers"]
    if theta.ndim != 1 or theta.dtype.kind not in "iuf":
        kind = "complex numbers" if theta.dtype.kind == "c" else "not one list of real numbers"
        return [f"its weights are {kind}"]
    if not np.all(np.isfinite(theta)):
        return ["its weights are not all finite"]
    return []


def policy_from_model(model: dict, sim_cfg: SimConfig) -> CEMPolicy:
    check_model(model)
    return CEMPolicy(model, sim_cfg)


# -- metrics -----------------------------------------------------------------------------------


def log_generation(metrics, gen: Generation, steps: int, elapsed_s: float) -> None:
    """One generation in the tags SB3/CleanRL users know: a generation's mean return is the
    mean episodic return of its candidates, over the robot steps simulated so far."""
    for tag, value in (("rollout/ep_rew_mean", gen.mean), ("charts/best_return", gen.best),
                       ("charts/elite_return", gen.elite), ("charts/lost_fraction", gen.lost),
                       ("charts/sigma", gen.sigma),
                       ("charts/SPS", steps / elapsed_s if elapsed_s > 0 else 0.0)):
        metrics.scalar(tag, value, steps)

