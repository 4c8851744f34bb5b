"""``linefollow plot``: PNG plots of a run folder (needs the plot extra)."""

from __future__ import annotations

from pathlib import Path


def add_parser(sub, name: str, help_text: str) -> None:
    p = sub.add_parser(name, help=help_text)
    p.add_argument("run_dir", type=Path, metavar="DIR")
    p.set_defaults(run=run)


def run(args) -> int:
    from linefollow.tools.plotting import plot_run

    for path in plot_run(args.run_dir, progress=True):
        print(f"wrote {path}")
    return 0
