"""Command-line options built from the typed config, and the option readers every command shares.

Every command module (``commands/``, ``compare``, ``calibrate``, ``limit``, ``sweep``, ``bench``,
``ros/cli``) builds its options with these and reads them back through them, so an option means
the same in every command. This module imports only ``config``, ``track``, ``errors`` and
``argtypes``: commands import it, never the other way round.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

from linefollow.common.errors import LinefollowError
from linefollow.config import (
    MAX_SEED,
    ActionConfig,
    CameraConfig,
    ConfigError,
    MujocoConfig,
    PhysicsConfig,
    RewardConfig,
    SimConfig,
    SpeedQConfig,
    from_dict,
)

# Bounds of options that are not config fields: robots in one simulator (memory grows with it), laps
# of one drive, seeds in one --seeds list.
MAX_ROBOTS = 65536
MAX_LAPS = 10_000
MAX_SEEDS = 100_000


class Parser(argparse.ArgumentParser):
    """argparse that reports a bad option as one line (no usage dump) and exits 2."""

    def error(self, message: str):  # noqa: D401 - argparse API
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


# -- config <-> options ------------------------------------------------------------------------


def add_config_options(parser: argparse.ArgumentParser, cls, prefix: str = "",
                       skip: tuple[str, ...] = ()) -> None:
    """One option per field of a config dataclass, with its help text and default."""
    group = parser.add_argument_group(f"{cls.__name__} ({cls.__doc__.splitlines()[0]})")
    for f in dataclasses.fields(cls):
        if f.name in skip or not f.metadata.get("help"):
            continue
        opt = "--" + prefix + f.name.replace("_", "-")
        dest = prefix.replace("-", "_") + f.name
        default = f.default
        if isinstance(default, bool):
            group.add_argument(opt, dest=dest, action=argparse.BooleanOptionalAction, default=None,
                               help=f"{f.metadata['help']} (default: {default})")
        else:
            group.add_argument(opt, dest=dest, type=type(default), default=None, metavar="X",
                               help=f"{f.metadata['help']} (default: {default:g})"
                               if isinstance(default, float) else f"{f.metadata['help']} (default: {default})")


def config_from_options(args: argparse.Namespace, cls, prefix: str = "", base=None):
    """The config of ``cls`` with every option the user gave applied over ``base``."""
    base = base if base is not None else cls()
    changes = {}
    for f in dataclasses.fields(cls):
        v = getattr(args, prefix.replace("-", "_") + f.name, None)
        if v is not None:
            changes[f.name] = v
    return replace_options(base, changes, prefix)


def replace_options(base, changes: dict, prefix: str = ""):
    """``dataclasses.replace(base, **changes)`` for values the user gave as options
    ``--PREFIX-FIELD``: a value the config rejects is named as that option."""
    try:
        return dataclasses.replace(base, **changes)
    except ConfigError as exc:
        raise _as_option(exc, changes, prefix) from None


def _as_option(exc: ConfigError, changes: dict, prefix: str) -> ConfigError:
    """A config's error about a value the user gave, named as the option they typed: "--ppo-gamma
    2.0 is outside [0.0, 1.0]" where the config says "gamma = 2.0 is outside ..." (a user of
    ``train`` knows no field ``gamma``). Any other error as it is."""
    msg = str(exc)
    for name in changes:
        field = name.replace("_", "-")
        if msg.startswith(field + " = "):
            return ConfigError(f"--{prefix}{field} {msg[len(field) + 3:]}")
    return exc


def sim_config_from_options(args, base: SimConfig | None = None) -> SimConfig:
    base = base or SimConfig()
    physics = PhysicsConfig.ideal() if getattr(args, "ideal", False) else base.physics
    return dataclasses.replace(
        base,
        camera=config_from_options(args, CameraConfig, "camera-", base.camera),
        actions=config_from_options(args, ActionConfig, "", base.actions),
        physics=config_from_options(args, PhysicsConfig, "", physics),
        reward=config_from_options(args, RewardConfig, "", base.reward),
    )


def add_sim_options(parser) -> None:
    add_config_options(parser, ActionConfig)
    add_config_options(parser, CameraConfig, prefix="camera-")
    parser.add_argument("--ideal", action="store_true",
                        help="purely kinematic simulator: every PhysicsConfig effect off "
                             "(options below still apply on top)")
    add_config_options(parser, PhysicsConfig)
    add_config_options(parser, RewardConfig)


def add_engine_option(parser) -> None:
    """``--engine`` and the MuJoCo engine's own options (``--mujoco-*``, MujocoConfig)."""
    from linefollow.config import ENGINES

    parser.add_argument("--engine", choices=list(ENGINES), default="core",
                        help="simulation engine: core (the batched simulator, calibrated to "
                             "Gazebo's laps) or mujoco (the MuJoCo rigid-body engine, extra "
                             "mujoco) (default: core)")
    parser.add_argument("--mujoco-original", action="store_true",
                        help="the MuJoCo engine with the original's contact values "
                             "(MujocoConfig.original(); --mujoco-* options apply on top)")
    add_config_options(parser, MujocoConfig, prefix="mujoco-")


def mujoco_config_from_options(args) -> MujocoConfig:
    """The MuJoCo engine's config the options give (the calibrated one by default)."""
    base = MujocoConfig.original() if getattr(args, "mujoco_original", False) else MujocoConfig()
    return config_from_options(args, MujocoConfig, "mujoco-", base)


# -- tracks --------------------------------------------------------------------------------------


def add_track_options(parser, default: str | None = "race_city") -> None:
    parser.add_argument("--track", default=default, metavar="T",
                        help="race_city, race_city_inner, random:SEED or a PNG drawing "
                             f"(default: {default or 'the one the table was trained on, else race_city'})")
    parser.add_argument("--scale", type=_metres_per_pixel, default=None, metavar="M",
                        help="metres per pixel of a PNG drawing given as --track")


def _metres_per_pixel(text: str) -> float:
    """--scale: a finite number above 0 (NaN would reach config.json)."""
    import math

    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number of metres above 0")
    return value


def load_track_from(args, fallback: str = "race_city"):
    from linefollow.world.track import (
        load_track,  # numpy and the drawings: only when a command runs
    )

    if args.track is not None and not str(args.track).strip():
        raise LinefollowError("--track is empty: give race_city, race_city_inner, random:SEED "
                              "or a PNG drawing")
    return load_track(fallback if args.track is None else args.track, args.scale)


def safe_name(name: str) -> str:
    """``name`` as a folder name: anything but letters, digits and ``-_.`` becomes ``-``."""
    return "".join(c if c.isalnum() or c in "-_." else "-" for c in name)


def parse_seeds(text: str) -> list[int]:
    """``"1..4"`` -> [1, 2, 3, 4]; ``"1,2,5"``; both mixed (``"1..3,7"``)."""
    seeds: list[int] = []
    for part in str(text).split(","):
        lo, hi = _seed_range(part.strip())
        if lo is None:
            continue
        if len(seeds) + hi - lo + 1 > MAX_SEEDS:
            raise LinefollowError(f"--seeds lists more than {MAX_SEEDS:,} seeds")
        seeds.extend(range(lo, hi + 1))
    if not seeds:
        raise LinefollowError("--seeds needs at least one seed, each 0 or more")
    if len(set(seeds)) != len(seeds):
        raise LinefollowError("--seeds lists a seed twice")
    return seeds


def _seed_range(part: str) -> tuple[int | None, int | None]:
    """One item of a --seeds list: (first, last), or (None, None) for an empty item."""
    try:
        if ".." in part:
            lo, hi = (int(v) for v in part.split(".."))
            if hi < lo:
                raise ValueError
        elif part:
            lo = hi = int(part)
        else:
            return None, None
    except ValueError:
        raise LinefollowError(f"--seeds: {part!r} is not a seed or a range A..B") from None
    if lo < 0 or hi > MAX_SEED:
        raise LinefollowError(f"--seeds: each seed must be in [0, {MAX_SEED}]")
    return lo, hi


# -- what a trained policy was trained with -----------------------------------------------------


def trained_config(path: Path | None) -> dict:
    """The config.json that train wrote beside a Q-table or model ({} when there is none), its
    settings read through the typed config (``config.from_dict``: types and ranges, as the
    command line's); one error line when it is there but unreadable or wrong (driving with other
    settings would be wrong)."""
    if path is None:
        return {}
    cfg = Path(path).parent / "config.json"
    if not cfg.is_file():
        return {}
    try:
        data = json.loads(cfg.read_text())
    except (OSError, ValueError, RecursionError) as exc:
        raise LinefollowError(f"{cfg}: not a readable config.json ({exc}); it says how the policy "
                              "was trained: fix it, or move it away to use the defaults") from None
    if not isinstance(data, dict):
        raise LinefollowError(f"{cfg}: not a linefollow config.json (not an object)")
    try:
        _check_trained(data)
    except ConfigError as exc:
        raise LinefollowError(f"{cfg}: {exc}; fix it, or move it away to use the "
                              "defaults") from None
    return data


def _check_trained(data: dict) -> None:
    """What drive and compare read of a config.json, checked: the track, its scale, the
    algorithm's name, the camera, the actions and the speed learner's settings."""
    import math

    track, scale = data.get("track"), data.get("scale")
    if track is not None and not (isinstance(track, str) and track.strip()):
        raise ConfigError(f"track = {json.dumps(track)[:60]} is not a track's name")
    if scale is not None and not (isinstance(scale, (int, float)) and not isinstance(scale, bool)
                                  and math.isfinite(scale) and scale > 0):
        raise ConfigError(f"scale = {json.dumps(scale)[:60]} is not a number of metres above 0")
    if not isinstance(data.get("algo", ""), str):
        raise ConfigError(f"algo = {json.dumps(data['algo'])[:60]} is not a learner's name")
    _trained_base(data)
    if "q_speed" in data:
        from_dict(SpeedQConfig, data["q_speed"], "q_speed")


def _trained_base(trained: dict) -> SimConfig:
    """The camera and actions a config.json's ``sim`` holds (the defaults without one)."""
    sim = trained.get("sim")
    if sim is None:
        return SimConfig()
    if not isinstance(sim, dict):
        raise ConfigError("sim is not an object of settings")
    return SimConfig(camera=from_dict(CameraConfig, sim.get("camera", {}), "sim.camera"),
                     actions=from_dict(ActionConfig, sim.get("actions", {}), "sim.actions"))


def trained_sim_config(args, trained: dict) -> SimConfig:
    """The options over the speed and camera the policy was trained with (its config.json)."""
    try:
        base = _trained_base(trained)
    except ConfigError as exc:
        raise LinefollowError(f"the config.json beside the policy has sim settings that are "
                              f"not linefollow's ({exc})") from None
    return sim_config_from_options(args, base)
