"""Tabular Q-learning over the 8 line states and 7 steering actions (the original's Bot_4.py).

Differences from the original, on purpose (its defects, see README):

* the lost state is terminal: its transition is updated with the reward alone, never
  bootstrapped from ``max Q[7]``, and nothing is learned from the lost state itself;
* there is no update before the first action of an episode (the original wrote ``Q[-1, -1]``);
* episodes are also truncated at a step limit (a good driver's episode ended never in the
  original); a truncated transition is bootstrapped as usual, since the robot is still on the line.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from linefollow.common.errors import LinefollowError, not_a
from linefollow.common.npyfile import read_npy
from linefollow.world.actions import ACTION_NAMES, NUM_ACTIONS, STOP
from linefollow.world.perception import LOST, NUM_STATES, STATE_NAMES

# A Q-table file is read only if its header claims no more entries than this: the header of a
# hostile or broken .npy can claim any shape, and numpy would try to allocate it.
MAX_TABLE_ELEMENTS = 1_000_000
# What a .npy of another kind than numbers holds, in the refusal's words (numpy's dtype.kind)
_KINDS = {"b": "true/false values", "U": "text", "S": "bytes", "M": "dates", "m": "time spans",
          "V": "records"}


class QTableError(LinefollowError):
    """A Q-table file that is missing, unreadable or of the wrong shape."""


class QTable:
    """An 8 x 7 action-value table with the documented update and epsilon-greedy choice."""

    shape = (NUM_STATES, NUM_ACTIONS)

    def __init__(self, q: np.ndarray | None = None, alpha: float = 0.8, gamma: float = 0.95):
        self.q = np.zeros(self.shape) if q is None else self._checked(np.asarray(q), "table")
        self.alpha = alpha
        self.gamma = gamma

    @classmethod
    def _checked(cls, q: np.ndarray, what: str) -> np.ndarray:
        if q.shape != cls.shape:
            raise QTableError(f"{what}: expected a Q-table of shape {cls.shape}, got {q.shape}")
        if np.iscomplexobj(q):   # astype(float64) would drop the imaginary parts silently
            raise QTableError(f"{what}: a Q-table holds real numbers, not complex ones")
        if not np.issubdtype(q.dtype, np.number):
            kind = _KINDS.get(q.dtype.kind, f"{q.dtype.name} values")
            raise QTableError(f"{what}: a Q-table holds numbers, not {kind}")
        if not np.all(np.isfinite(q)):
            raise QTableError(f"{what}: a Q-table must hold finite numbers")
        return q.astype(np.float64)

    def greedy(self, states: np.ndarray) -> np.ndarray:
        """The best learned action of each state; stop when the line is lost."""
        states = np.asarray(states)
        best = np.argmax(self.q[np.minimum(states, LOST - 1)], axis=-1)
        return np.where(states == LOST, STOP, best)

    def update(self, s: np.ndarray, a: np.ndarray, r: np.ndarray, s2: np.ndarray,
               terminal: np.ndarray) -> None:
        """Q[s,a] = (1 - alpha) Q[s,a] + alpha (r + gamma max Q[s']), max Q[s'] = 0 if terminal.

        Arrays over robots; robots are updated one after another, in order, so N = 1 is exactly
        the sequential algorithm.
        """
        for i in range(np.size(s)):
            si, ai, s2i = int(np.ravel(s)[i]), int(np.ravel(a)[i]), int(np.ravel(s2)[i])
            target = float(np.ravel(r)[i])
            if not np.ravel(terminal)[i]:
                target += self.gamma * self.q[s2i].max()
            self.q[si, ai] = (1.0 - self.alpha) * self.q[si, ai] + self.alpha * target

    # -- files -------------------------------------------------------------------------------

    def save(self, path: str | Path) -> None:
        path = Path(path)
        tmp = path.with_name(path.name + ".tmp")
        with open(tmp, "wb") as fh:
            np.save(fh, self.q)
        tmp.replace(path)

    @classmethod
    def load(cls, path: str | Path, **kw) -> "QTable":
        path = Path(path)
        if not path.is_file():
            raise QTableError(not_a(path, "Q-table file"))
        q = read_npy(path, max_elements=MAX_TABLE_ELEMENTS, error=QTableError)
        return cls(cls._checked(q, str(path)), **kw)

    def to_text(self) -> str:
        """The matrix for a person: states as rows, actions as columns, row maximum marked *."""
        w = 15
        head = "state \\ action".ljust(18) + "".join(n.rjust(w) for n in ACTION_NAMES[:NUM_ACTIONS])
        lines = [head]
        for s in range(NUM_STATES):
            best = int(np.argmax(self.q[s])) if s != LOST else -1
            cells = []
            for a in range(NUM_ACTIONS):
                mark = "*" if a == best else " "
                cells.append(f"{self.q[s, a]:.3f}{mark}".rjust(w))
            lines.append(f"{s} {STATE_NAMES[s]}".ljust(18) + "".join(cells))
        lines.append("* = greedy action of the state; in state 7 (lost) the robot stops and is reset.")
        return "\n".join(lines) + "\n"
