"""Wall times of commands with two checkouts and a bare Python, run in turn.

    .venv/bin/python scripts/ab_commands.py OLD_CHECKOUT [--rounds 3] [--q-table FILE]

Each round runs, in alternating order, ``python -c "import numpy, gymnasium"`` (``import numpy``
for ``--help``), ``linefollow CMD`` with OLD_CHECKOUT/src first on the path and with this
checkout's; the first round warms the caches and is not counted. Prints the best wall time of
each and its ratio to the bare Python. Commands: ``train --seed 0``, ``drive`` 3 laps of the
Q-table that train wrote, ``--help``.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parents[1] / "src"


def _wall(argv: list[str], src: Path | None = None) -> float:
    env = dict(os.environ)
    if src is not None:
        env["PYTHONPATH"] = str(src)
    start = time.perf_counter()
    done = subprocess.run(argv, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - start
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(argv)}: {done.stderr.strip().splitlines()[-1:]}")
    return wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("old", type=Path, help="another checkout of linefollow")
    ap.add_argument("--rounds", type=int, default=3)
    a = ap.parse_args()
    py = sys.executable
    with tempfile.TemporaryDirectory() as tmp:
        run = Path(tmp) / "run"
        commands = {"train --seed 0": ["train", "--seed", "0", "--out", str(run)],
                    "drive --laps 3": ["drive", "--q-table", str(run / "q_table.npy"),
                                       "--laps", "3"],
                    "--help": ["--help"]}
        for name, args in commands.items():
            bare = [py, "-c", "import numpy" if name == "--help" else "import numpy, gymnasium"]
            sides = {"bare": (bare, None),
                     "old": ([py, "-m", "linefollow", *args], a.old / "src"),
                     "new": ([py, "-m", "linefollow", *args], HERE)}
            best = dict.fromkeys(sides, float("inf"))
            for i in range(a.rounds + 1):
                for k in (list(sides) if i % 2 else list(sides)[::-1]):
                    w = _wall(*sides[k])
                    best[k] = min(best[k], w) if i else best[k]
            print(f"{name}: bare {best['bare']:.2f} s, old {best['old']:.2f} s "
                  f"({best['old'] / best['bare']:.1f} x), new {best['new']:.2f} s "
                  f"({best['new'] / best['bare']:.1f} x); load {os.getloadavg()[0]:.1f}",
                  flush=True)


if __name__ == "__main__":
    main()
