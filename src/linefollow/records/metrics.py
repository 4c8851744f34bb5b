"""One metrics logger for every learner: ``episodes.csv`` always, TensorBoard when installed.

Every learner (Q-learning, DQN, ``ros learn``) hands each finished episode to ``Metrics.episode``
and any other series to ``Metrics.scalar``; ``Metrics.close`` writes the hyperparameters with the
final figures. The CSV has one schema for all of them (``COLUMNS``): Q-learning's original
columns first, with the same values, then the columns other learners fill (a learner that has no
value writes ``nan``).

TensorBoard tags are the ones Stable-Baselines3 and CleanRL users already read:

| tag | what |
|---|---|
| ``charts/episodic_return``, ``charts/episodic_length`` | each episode (CleanRL) |
| ``charts/laps``, ``charts/epsilon`` | each episode: whole laps driven, exploration rate |
| ``rollout/ep_rew_mean``, ``rollout/ep_len_mean``, ``rollout/laps_mean`` | mean of the last 100 episodes (SB3) |
| ``charts/SPS`` | environment steps per second of learning wall time |
| ``losses/td_loss``, ``losses/q_values`` | DQN: TD loss, mean max Q of the episode |

The x axis is always environment steps. Events go into one folder per run (``DIR/tb/``, which a
new run into the same ``DIR`` replaces), one event file in it; the hyperparameters are in the same
file (TensorBoard's HPARAMS tab). tensorboard is optional (the ``tensorboard`` extra).
"""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass, fields
from pathlib import Path

from linefollow.common.extras import install_hint

TB_DIR = "tb"             # the run's TensorBoard folder, inside the run folder
WINDOW = 100              # episodes in the rolling means (as SB3's ep_info_buffer)
SPS_EVERY = 1000          # environment steps between two charts/SPS points
FLUSH_S = 2.0             # seconds between two writes of buffered events


@dataclass
class EpisodeRow:
    """One line of ``episodes.csv``: the same columns for every learner."""

    episode: int
    epsilon: float
    steps: int               # steps of this episode (one per camera frame)
    ret: float               # return: sum of the documented rewards
    progress_m: float        # metres along the line (nan where unknown, e.g. over ROS)
    laps: int
    end: str                 # "lost" or "truncated" (ROS: also "stalled")
    env: int = 0             # robot (sub-env) that ran it
    step: int = 0            # environment steps learned from when it ended (the TensorBoard x)
    loss: float = math.nan   # DQN: mean TD loss of the episode's gradient steps
    mean_max_q: float = math.nan  # DQN: mean over its steps of max_a Q(s, a)


COLUMNS = tuple(f.name for f in fields(EpisodeRow))
_FORMATS = {"epsilon": ".6f", "ret": ".1f", "progress_m": ".3f", "loss": ".6g",
            "mean_max_q": ".5g"}


def csv_text(rows: list[EpisodeRow]) -> str:
    """``episodes.csv``: header ``COLUMNS``, one line per episode."""
    fmts = [(c, _FORMATS.get(c)) for c in COLUMNS]
    lines = [",".join(COLUMNS)]
    for r in rows:   # getattr, not astuple: astuple deep-copies each field (0.1 s a 2000 rows)
        lines.append(",".join(format(getattr(r, c), f) if f else str(getattr(r, c))
                              for c, f in fmts))
    return "\n".join(lines) + "\n"


class _Writer:
    """Scalars and hyperparameters into one TensorBoard event file (``tfevents``)."""

    def __init__(self, folder: Path):
        from linefollow.records.tfevents import EventFile

        self._file = EventFile(folder)

    def scalars(self, events: list[tuple[str, float, int, float]]) -> None:
        from linefollow.records.tfevents import scalar_events

        self._file.write(scalar_events(events))

    def hparams(self, hparams: dict, metrics: list[str], start: float) -> None:
        from linefollow.records.tfevents import hparams_summaries

        values = {k: _hparam_value(v) for k, v in sorted(hparams.items())}
        self._file.summaries(hparams_summaries(values, metrics, start))

    def close(self) -> None:
        self._file.close()


def _hparam_value(v):
    """TensorBoard takes bool, int, float or str: anything else as its text."""
    return v if isinstance(v, (bool, int, float, str)) else str(v)


def flat_hparams(config: dict, prefix: str = "") -> dict:
    """``{"dqn": {"gamma": 0.99}}`` -> ``{"dqn.gamma": 0.99}`` (TensorBoard lists flat names)."""
    out: dict = {}
    for k, v in config.items():
        if isinstance(v, dict):
            out.update(flat_hparams(v, f"{prefix}{k}."))
        elif v is not None:
            out[f"{prefix}{k}"] = v
    return out


def tensorboard_available() -> bool:
    import importlib.util

    return importlib.util.find_spec("tensorboard") is not None


class Metrics:
    """The episodes and series of one learning run.

    ``tb_dir=None`` (or tensorboard not installed) keeps the CSV only; ``note`` then says so.
    Events are buffered and written at most every ``FLUSH_S`` seconds and at ``close``, so a
    fast learner (Q-learning: thousands of episodes a second) is not slowed by them.
    """

    def __init__(self, tb_dir: str | Path | None, hparams: dict | None = None):
        self.rows: list[EpisodeRow] = []
        self.hparams = flat_hparams(hparams or {})
        self.note = ""
        self._writer = None
        if tb_dir is not None:
            if tensorboard_available():
                self._writer = _Writer(Path(tb_dir))
            else:
                # optional: a note on what the extra would add, not an error
                self.note = ("TensorBoard events are optional (the tensorboard extra adds them: "
                             + install_hint("tensorboard") + ")")
        self._tb = self._writer is not None
        self._pending: list[tuple[str, float, int, float]] = []
        self._recent_ret: deque = deque(maxlen=WINDOW)
        self._recent_len: deque = deque(maxlen=WINDOW)
        self._recent_laps: deque = deque(maxlen=WINDOW)
        self._next_sps = SPS_EVERY
        self._last_flush = time.perf_counter()
        self._start = time.time()

    @property
    def tensorboard(self) -> bool:
        """Whether this run writes (or wrote) TensorBoard events."""
        return self._tb

    def mean_return(self) -> float:
        """Mean return of the last ``WINDOW`` episodes (nan before the first)."""
        r = self._recent_ret
        return sum(r) / len(r) if r else math.nan

    def episode(self, row: EpisodeRow, elapsed_s: float | None = None) -> None:
        """Log a finished episode; ``elapsed_s`` (learning wall time so far) adds charts/SPS."""
        self.rows.append(row)
        self._recent_ret.append(row.ret)
        self._recent_len.append(row.steps)
        self._recent_laps.append(row.laps)
        if self._writer is None:
            return
        n = len(self._recent_ret)
        s, wall = row.step, time.time()
        self._pending += [
            ("charts/episodic_return", row.ret, s, wall),
            ("charts/episodic_length", row.steps, s, wall),
            ("charts/laps", row.laps, s, wall),
            ("charts/epsilon", row.epsilon, s, wall),
            ("rollout/ep_rew_mean", sum(self._recent_ret) / n, s, wall),
            ("rollout/ep_len_mean", sum(self._recent_len) / n, s, wall),
            ("rollout/laps_mean", sum(self._recent_laps) / n, s, wall),
        ]
        if not math.isnan(row.mean_max_q):
            self._pending.append(("losses/q_values", row.mean_max_q, s, wall))
        if elapsed_s is not None and s >= self._next_sps and elapsed_s > 0:
            self._next_sps = (s // SPS_EVERY + 1) * SPS_EVERY
            self._pending.append(("charts/SPS", s / elapsed_s, s, wall))
        self._maybe_flush()

    def scalar(self, tag: str, value: float, step: int) -> None:
        if self._writer is not None:
            self._pending.append((tag, float(value), int(step), time.time()))
            self._maybe_flush()

    def _maybe_flush(self) -> None:
        now = time.perf_counter()
        if now - self._last_flush >= FLUSH_S:
            self._last_flush = now
            self.flush()

    def flush(self) -> None:
        if self._writer is not None and self._pending:
            self._writer.scalars(self._pending)
            self._pending = []

    def csv(self) -> str:
        return csv_text(self.rows)

    def close(self) -> None:
        """Write what is buffered and the hyperparameters; the event file is then complete."""
        if self._writer is None:
            return
        self.flush()
        self._writer.hparams(self.hparams, ["rollout/ep_rew_mean", "rollout/laps_mean",
                                            "charts/SPS"], self._start)
        self._writer.close()
        self._writer = None
