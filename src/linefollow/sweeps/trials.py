"""One trial: a ``linefollow train`` run written into its own folder, then its evaluation drive.

``train --seeds`` and ``sweep`` both train through ``train_trial``, so a trial's folder holds the
same files, written by the same code, as ``linefollow train --out FOLDER`` with the same options
(and the same Q-table bytes: training is seeded and shares no state between trials).
"""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

from linefollow.common.errors import LinefollowError

# The tabular learners of ``train --algo``: a q_table.npy, driven by ``driving.table_policy``.
TABULAR = ("qlearning", "q-speed")


def train_trial(args) -> tuple[int, str]:
    """``linefollow train`` with ``args`` (its ``--out`` is the folder): (exit code, its output)."""
    from linefollow.tools.train import train as run_train

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        try:
            rc = run_train(args)
        except LinefollowError as exc:
            print(f"error: {exc}")
            rc = 2
    return int(rc or 0), buf.getvalue()


def policy_of(args, folder: Path, sim_cfg):
    """The greedy policy that ``train`` saved in ``folder`` (Q-table or network)."""
    from linefollow.policies import model_policy, table_policy

    if args.algo in TABULAR:   # a q-speed table: its speed states too
        return table_policy(folder / "q_table.npy", read_json(folder / "config.json"), sim_cfg)
    return model_policy(folder / "model.pt", sim_cfg)


def evaluate_trial(args, folder: Path, laps: int) -> dict:
    """Drive the trained policy on the trial's track as ``linefollow drive`` does: its report."""
    from linefollow.driving.drive import drive
    from linefollow.options import load_track_from, sim_config_from_options

    sim_cfg = sim_config_from_options(args)
    rep = drive(load_track_from(args), policy_of(args, folder, sim_cfg), laps=laps, sim_cfg=sim_cfg)
    return rep.to_dict()


def read_json(path: Path) -> dict:
    """A JSON file a trial wrote, or {} when it is missing or cut short (a killed writer)."""
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}
