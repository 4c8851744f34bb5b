"""``linefollow calibrate``: the core's fit (``tools/calibrate``) or, with ``--engine mujoco``, the
MuJoCo engine's (``tools/calibrate_mujoco``), one command."""

from __future__ import annotations

from linefollow.options import add_engine_option
from linefollow.tools import calibrate, calibrate_mujoco


def add_parser(sub, name: str, help_text: str) -> None:
    p = calibrate.add_parser(sub, name, help_text)
    calibrate_mujoco.add_grid_options(p)
    add_engine_option(p)
    p.set_defaults(run=run)


def run(args) -> int:
    if args.engine == "mujoco":
        return calibrate_mujoco.run(args)
    return calibrate.run(args)
