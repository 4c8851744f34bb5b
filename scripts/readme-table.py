"""README's results table, from the drive reports that scripts/readme-figures.sh wrote.

Usage: python scripts/readme-table.py [FIGURES_DIR]   (default runs/figures)

Each row names the files whose `linefollow drive` / `compare` lines it summarises, one file per
physics column (core, core with the friction circle, MuJoCo). A cell is "laps, lap time, x
limit" over every report line in its file (a range where the lines differ), or "not measured"
where the file is missing. The table is printed as Markdown, ready to paste.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

# A drive's summary line: "<policy> on <track>[ (engine)]: 3/3 laps (lap times 88.31 s =
# 2.856 x, ...; limit 30.92 s), ..."
DRIVE = re.compile(r": (\d+)/(\d+) laps \(lap times (.*?); limit")
LAP = re.compile(r"([\d.]+) s = ([\d.]+) x")

# (driver, how it is made, file per column: core, --friction-circle, --engine mujoco)
ROWS = (
    ("hand controller, fastest recorded set", "the original's (`drive --policy hand`)",
     "hand-core.txt", "hand-circle.txt", "hand-mujoco.txt"),
    ("PID baseline", "`drive --policy pid`", "pid-core.txt", "pid-circle.txt", "pid-mujoco.txt"),
    ("Q-learning, seeds 0-4", "`train --seed S` (the original's, 2000 episodes)",
     "q-core.txt", "q-circle.txt", "q-mujoco.txt"),
    ("speed learner, seeds 0-4", "`train --algo q-speed --episodes 6000`",
     "qs-core.txt", "qs-circle.txt", "qs-mujoco.txt"),
    ("Double DQN from 4 camera rows, seeds 0-2", "`train --algo double-dqn --obs rows`",
     "dqn-core.txt", "dqn-circle.txt", "dqn-mujoco.txt"),
    ("racing driver, seeds 0-2", "`train --preset race`",
     "race-core.txt", "race-circle.txt", "race-mujoco.txt"),
)


def reports(path: Path) -> list[tuple[int, int, list[tuple[float, float]]]]:
    """(laps driven, laps asked, [(lap time, x limit)]) of every drive line in ``path``."""
    out = []
    for line in path.read_text().splitlines():
        m = DRIVE.search(line)
        if m:
            laps = [(float(t), float(r)) for t, r in LAP.findall(m.group(3))]
            out.append((int(m.group(1)), int(m.group(2)), laps))
    return out


def _span(values: list[float], fmt: str) -> str:
    lo, hi = min(values), max(values)
    return f"{lo:{fmt}}" if f"{lo:{fmt}}" == f"{hi:{fmt}}" else f"{lo:{fmt}}-{hi:{fmt}}"


def cell(path: Path) -> str:
    if not path.is_file():
        return "not measured"
    reps = reports(path)
    if not reps:
        return "not measured"
    clean = sum(1 for done, asked, _ in reps if done >= asked)
    laps = "/".join(sorted({f"{d}/{a}" for d, a, _ in reps}))
    head = f"{laps}" if len(reps) == 1 else f"{clean} of {len(reps)} laps all ({laps})"
    times = [t for _, _, ls in reps for t, _ in ls]
    ratios = [r for _, _, ls in reps for _, r in ls]
    if not times:
        return head
    return f"{head}, {_span(times, '.2f')} s, {_span(ratios, '.3f')} x"


def main(folder: Path) -> None:
    print("| driver | how it is made | core | core, `--friction-circle` | MuJoCo (`--engine mujoco`) |")
    print("|---|---|---|---|---|")
    for name, how, *files in ROWS:
        print(f"| {name} | {how} | " + " | ".join(cell(folder / f) for f in files) + " |")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("runs/figures"))
