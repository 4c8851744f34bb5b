"""Every trained driver as a policy: a Q-table (``q_table.npy``), a network (``model.pt``: a DQN
or the racing driver) or a Stable-Baselines3 ``.zip``.

This is the one module that knows every learner's file; the learners sit below it and never
import it. torch and SB3 are imported only when a model of theirs is read.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from linefollow.common.errors import LinefollowError, not_a
from linefollow.config import SimConfig
from linefollow.engines.frame import Frame
from linefollow.learners.qtable import QTable
from linefollow.world.actions import wheel_table


class QTablePolicy:
    """Greedy driving from a Q-table (as it is when the policy is made): the best action of the
    current line state."""

    name = "q-table"

    def __init__(self, table: QTable, sim_cfg: SimConfig | None = None):
        self.table = table
        self.table_wheels = wheel_table((sim_cfg or SimConfig()).actions)
        # each line state's wheel speeds, looked up once: a drive's step then costs one index
        greedy = table.greedy(np.arange(table.shape[0]))
        self._state_wheels = self.table_wheels[greedy]
        # what ``drive`` steps a state-driven policy by: each state's action, their wheel speeds
        self.by_state = ([int(a) for a in greedy], self.table_wheels)

    def actions(self, states: np.ndarray) -> np.ndarray:
        return self.table.greedy(states)

    def wheels(self, frame: Frame) -> np.ndarray:
        return self._state_wheels[frame.state]


def table_policy(path, trained: dict, sim_cfg: SimConfig):
    """The greedy policy of a saved Q-table: the speed learner's (its state machine rebuilt) when
    the run's config.json ``trained`` says q-speed, else the original's."""
    if trained.get("algo") == "q-speed":
        from linefollow.learners import qspeed

        return qspeed.load_policy(path, trained, sim_cfg)
    return QTablePolicy(QTable.load(path), sim_cfg)


def model_policy(path, sim_cfg: SimConfig | None = None):
    """The greedy policy of a saved network: a Stable-Baselines3 ``.zip``, else a ``model.pt``
    (DQN or the racing driver)."""
    if Path(path).suffix == ".zip":
        from linefollow.learners import sb3

        if sb3.read_meta(path) is not None:    # a racing driver of train --algo ppo
            from linefollow.learners import ppo

            return ppo.load_policy(path, sim_cfg)
        return sb3.load_policy(path, sim_cfg)
    model = load_model(path)
    try:
        return policy_from_model(model, sim_cfg)
    except LinefollowError as exc:   # the learners' checks know the model, not its file
        raise LinefollowError(f"{path}: {exc}") from None


def load_model(path: str | Path) -> dict:
    """A ``model.pt`` of the DQN or of the racing driver, read without running code from it
    (``weights_only``), with its format checked."""
    from linefollow.learners import cem, dqn

    torch = dqn._torch()
    path = Path(path)
    if not path.is_file():
        raise LinefollowError(not_a(path, "model file"))
    try:
        model = torch.load(str(path), map_location="cpu", weights_only=True)
    except Exception as exc:  # corrupt or not a torch file
        raise LinefollowError(f"{path}: not a readable DQN model ({type(exc).__name__})") from None
    if not isinstance(model, dict) or model.get("format") not in (dqn.MODEL_FORMAT,
                                                                   cem.MODEL_FORMAT):
        raise LinefollowError(f"{path}: not a linefollow DQN model or CEM driver (train one "
                              "with --algo dqn or --preset race)")
    return model


def policy_from_model(model: dict, sim_cfg: SimConfig | None = None):
    """The driving policy of a loaded ``model.pt``: a DQN's greedy one or the racing driver."""
    from linefollow.learners import cem, dqn

    sim_cfg = dqn.model_actions(model, sim_cfg or SimConfig())
    if model.get("algo") == "cem":
        return cem.policy_from_model(model, sim_cfg)
    return dqn.policy_from_model(model, sim_cfg)


def load_policy(path: str | Path, sim_cfg: SimConfig | None = None):
    """Any saved driver by its file: a ``q_table.npy`` (with the ``config.json`` beside it, when
    there is one), a ``model.pt`` or an SB3 ``.zip``."""
    if Path(path).suffix == ".npy":
        from linefollow.options import trained_config

        return table_policy(path, trained_config(Path(path)), sim_cfg or SimConfig())
    return model_policy(path, sim_cfg)
