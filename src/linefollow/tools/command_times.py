"""How long the commands take from the shell, beside a bare Python that imports numpy and
gymnasium, and the CPU they ran on (``make bench``'s "commands" row and machine line).

Each command runs as a user runs it (a new process, warm caches: one run first that is not
counted), in turn with the bare Python it is compared with, best of ``repeats`` wall times
each. What a command costs beyond its work is mostly start-up: Python and numpy, and where the
kernels are not built ahead of time (engines/core/aot.py), numba's import and the first kernel
it loads from its cache (docs/benchmarks.md, "Commands").
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

BARE = "import numpy, gymnasium"          # the yardstick of train, drive and compare
BARE_NUMPY = "import numpy"               # the yardstick of --help
REPEATS = 3
TIMEOUT_S = 600


def cpu() -> dict:
    """The CPU's model name and whether it has AVX-512 (``/proc/cpuinfo``; Linux only)."""
    model, flags = "", set()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            if key.strip() == "model name" and not model:
                model = value.strip()
            elif key.strip() == "flags" and not flags:
                flags = set(value.split())
    except OSError:
        return {"model": "", "avx512": None, "avx2": None}
    return {"model": model, "avx512": "avx512f" in flags, "avx2": "avx2" in flags}


def _wall(argv: list[str], cwd: str) -> float:
    """Wall seconds of one run of ``argv``; a failed run is an error."""
    start = time.perf_counter()
    done = subprocess.run(argv, cwd=cwd, capture_output=True, text=True, timeout=TIMEOUT_S)
    wall = time.perf_counter() - start
    if done.returncode != 0:
        tail = (done.stderr.strip().splitlines() or ["no message"])[-1]
        raise RuntimeError(f"{' '.join(argv[1:])} failed: {tail}")
    return wall


def _best_pair(argv: list[str], bare: list[str], repeats: int, cwd: str) -> tuple[float, float]:
    """Best wall times of ``argv`` and of ``bare``, run in turn ``repeats`` times after one
    uncounted run of each (which warms the caches): on a busy host both see the same load."""
    best_cmd = best_bare = float("inf")
    for i in range(repeats + 1):
        b, c = _wall(bare, cwd), _wall(argv, cwd)
        if i:
            best_bare, best_cmd = min(best_bare, b), min(best_cmd, c)
    return best_cmd, best_bare


def command_times(repeats: int = REPEATS) -> dict:
    """Wall seconds of ``train --seed 0``, ``drive`` 3 laps of its Q-table, ``compare`` and
    ``--help``, each beside the bare imports it is compared with, run in turn."""
    py = sys.executable
    with tempfile.TemporaryDirectory(prefix="linefollow-commands-") as tmp:
        cli = [py, "-m", "linefollow"]
        run = str(Path(tmp) / "run")
        commands = {
            "train --seed 0": cli + ["train", "--seed", "0", "--out", run],
            "drive --laps 3": cli + ["drive", "--q-table", str(Path(run) / "q_table.npy"),
                                     "--laps", "3"],
            "compare": cli + ["compare"],
            "--help": cli + ["--help"],
        }
        rows = []
        for name, argv in commands.items():
            base = BARE_NUMPY if name == "--help" else BARE
            wall, bare = _best_pair(argv, [py, "-c", base], repeats, tmp)
            rows.append({"command": f"linefollow {name}", "wall_s": round(wall, 3),
                         "versus": base, "bare_s": round(bare, 3),
                         "ratio": round(wall / bare, 2)})
    return {"repeats": repeats, "rows": rows}


def lines(res: dict) -> str:
    """The Markdown line of ``make bench``'s table for the commands."""
    parts = [f"`{r['command']}` {r['wall_s']:.2f} s ({r['ratio']:.1f} x {r['bare_s']:.2f} s)"
             for r in res["rows"]]
    return (f"- commands, best of {res['repeats']} wall times, warm caches, each run in turn with "
            f"a bare `python -c \"{BARE}\"` (for --help `python -c \"{BARE_NUMPY}\"`): "
            + ", ".join(parts) + "\n")
