"""The plan of a sweep: its configurations, (seed, track) trials and batches, checked before Ray.

A sweep varies ``train`` options: ``--grid NAME=V1,V2`` (every value), ``--sample NAME=DIST``
(``--num-samples`` draws from a seeded numpy Generator, so the same ``--sample-seed`` gives the
same configurations), over ``--seeds`` and ``--tracks``. Every name and value is checked against
the train options and the typed config here, so a bad one is one error line before Ray starts.
"""

from __future__ import annotations

import argparse
import itertools
import math
import re
from pathlib import Path

import numpy as np

from linefollow.common.errors import LinefollowError
from linefollow.config import MAX_SWEEP_TRACKS, split_tracks
from linefollow.sweeps.trials import (
    TABULAR,  # learners whose trials take a second: batched, reporting once
)

# Options a sweep sets per trial itself (``--seeds``, ``--tracks``, the trial folder).
_FIXED = {"seed", "seeds", "jobs", "out", "quiet", "track", "run"}
_ALIASES = {"lr": "dqn-learning-rate"}
_DISTS = ("uniform", "loguniform", "randint", "choice")


def train_parser() -> argparse.ArgumentParser:
    """A fresh copy of the ``linefollow train`` parser (its options are what a sweep can vary)."""
    from linefollow.options import Parser
    from linefollow.tools.train import add_options

    parser = Parser(prog="linefollow train")
    add_options(parser)
    return parser


def train_dests(parser: argparse.ArgumentParser) -> list[str]:
    return [a.dest for a in parser._actions if a.dest not in ("help",) and a.option_strings]


def find_option(parser: argparse.ArgumentParser, name: str, flag: str) -> argparse.Action:
    """The train option NAME (``alpha``, ``epsilon-decay``, ``dqn-learning-rate`` or ``lr``)."""
    name = _ALIASES.get(name, name).replace("_", "-")
    opts = parser._option_string_actions
    action = opts.get("--" + name) or opts.get("--dqn-" + name)
    if action is None or action.dest in ("help",):
        raise LinefollowError(f"{flag} {name}: not a train option (see linefollow train --help)")
    if action.dest in _FIXED:
        raise LinefollowError(f"{flag} {name}: set by the sweep itself; use --seeds and --tracks")
    if action.nargs == 0:
        raise LinefollowError(f"{flag} {name}: a switch without a value cannot be varied")
    return action


def convert(action: argparse.Action, text: str, flag: str):
    """One value of an option as ``train`` would parse it (type and choices)."""
    text = text.strip()
    if isinstance(action, argparse.BooleanOptionalAction):
        if text.lower() in ("true", "yes", "1", "on"):
            return True
        if text.lower() in ("false", "no", "0", "off"):
            return False
        raise LinefollowError(f"{flag}: {text!r} is not true or false")
    try:
        value = (action.type or str)(text)
    except (TypeError, ValueError, argparse.ArgumentTypeError):
        raise LinefollowError(f"{flag}: {text!r} is not a valid value") from None
    if action.choices is not None and value not in action.choices:
        raise LinefollowError(f"{flag}: {text!r} is not one of {', '.join(map(str, action.choices))}")
    if isinstance(value, float) and not math.isfinite(value):
        raise LinefollowError(f"{flag}: {text!r} is not a finite number")
    return value


def split_assign(text: str, flag: str) -> tuple[str, str]:
    name, sep, rhs = text.partition("=")
    if not sep or not name.strip():
        raise LinefollowError(f"{flag} {text!r}: write NAME=VALUES")
    return name.strip(), rhs


def split_values(rhs: str) -> list[str]:
    """``a,b,c``; values that hold commas (``dqn-hidden``) are separated by ``;`` instead."""
    return [v for v in rhs.split(";" if ";" in rhs else ",")]


def parse_grid(parser, texts: list[str]) -> list[tuple[str, str, list]]:
    """``--grid`` items -> [(name, dest, values)], each value converted and unique."""
    out, seen = [], set()
    for text in texts:
        flag = f"--grid {text}"
        name, rhs = split_assign(text, "--grid")
        action = find_option(parser, name, "--grid")
        raw = [v for v in split_values(rhs) if v.strip()]
        if not raw:
            raise LinefollowError(f"{flag}: the list of values is empty")
        values = [convert(action, v, flag) for v in raw]
        if len(set(map(repr, values))) != len(values):
            raise LinefollowError(f"{flag}: a value is listed twice")
        if action.dest in seen:
            raise LinefollowError(f"{flag}: {name} is varied twice")
        seen.add(action.dest)
        out.append((name, action.dest, values))
    return out


def parse_sample(parser, texts: list[str], taken: set[str]) -> list[tuple[str, str, str, list]]:
    """``--sample`` items -> [(name, dest, dist, args)], e.g. ``lr=loguniform:1e-4,1e-2``."""
    out = []
    for text in texts:
        flag = f"--sample {text}"
        name, rhs = split_assign(text, "--sample")
        action = find_option(parser, name, "--sample")
        if action.dest in taken:
            raise LinefollowError(f"{flag}: {name} is varied twice")
        taken.add(action.dest)
        dist, sep, spec = rhs.partition(":")
        if dist not in _DISTS or not sep:
            raise LinefollowError(f"{flag}: write {name}=DIST:ARGS, DIST one of {', '.join(_DISTS)}")
        raw = [v for v in split_values(spec) if v.strip()]
        vals = [convert(action, v, flag) for v in raw]
        if dist == "choice":
            if not vals:
                raise LinefollowError(f"{flag}: the list of choices is empty")
        else:
            _check_bounds(action, dist, vals, flag)
        out.append((name, action.dest, dist, vals))
    return out


def _check_bounds(action, dist: str, vals: list, flag: str) -> None:
    numeric = int if dist == "randint" else float
    if action.type is not numeric:
        kind = "an integer option" if dist == "randint" else "a float option (randint for integers)"
        raise LinefollowError(f"{flag}: {dist} needs {kind}")
    if len(vals) != 2 or not vals[0] < vals[1]:
        raise LinefollowError(f"{flag}: give two bounds LO,HI with LO < HI")
    if dist == "loguniform" and vals[0] <= 0:
        raise LinefollowError(f"{flag}: loguniform needs LO > 0")


def draw(samples, k: int, rng: np.random.Generator) -> list[dict]:
    """``k`` draws of every ``--sample``: [{dest: value}]."""
    draws = []
    for _ in range(k):
        one = {}
        for _name, dest, dist, vals in samples:
            if dist == "choice":
                one[dest] = vals[int(rng.integers(len(vals)))]
            elif dist == "randint":
                one[dest] = int(rng.integers(vals[0], vals[1] + 1))
            elif dist == "uniform":
                one[dest] = float(rng.uniform(vals[0], vals[1]))
            else:
                one[dest] = float(math.exp(rng.uniform(math.log(vals[0]), math.log(vals[1]))))
        draws.append(one)
    return draws


def parse_tracks(text: str, scale: float | None) -> list[str]:
    """``race_city,race_city_inner,random:1..20`` -> the track specs, checked."""
    from linefollow.world.track import BUILTIN, load_track

    specs: list[str] = []
    for part in split_tracks(text, "--tracks"):
        if isinstance(part, range):
            if len(specs) + len(part) > MAX_SWEEP_TRACKS:
                raise LinefollowError(f"--tracks random:{part.start}..{part.stop - 1} makes "
                                      f"more than {MAX_SWEEP_TRACKS:,} tracks: split the sweep")
            specs.extend(f"random:{i}" for i in part)
        elif part in BUILTIN or re.fullmatch(r"random:\d+", part):
            specs.append(part)
        else:
            load_track(part, scale)  # a drawing: raises one clear error when it cannot be read
            specs.append(str(Path(part).resolve()))   # workers may run in another folder
    if not specs:
        raise LinefollowError("--tracks needs at least one track")
    if len(set(specs)) != len(specs):
        raise LinefollowError("--tracks lists a track twice")
    return specs




def trial_args(base: dict, overrides: dict, seed: int, track: str, folder: Path) -> argparse.Namespace:
    """The ``train`` options of one trial."""
    ns = argparse.Namespace(**base)
    for k, v in overrides.items():
        setattr(ns, k, v)
    ns.seed, ns.track, ns.out, ns.quiet, ns.seeds, ns.jobs = seed, track, Path(folder), True, None, None
    from linefollow import presets

    presets.apply(ns)   # as train does: a preset (also a gridded one) fills in what is not given
    ns.algo = ns.algo or "qlearning"
    return ns


def check_trial_config(ns: argparse.Namespace, what: str) -> None:
    """Build every config the trial would build, so an out-of-range value fails here."""
    from linefollow.config import QLearningConfig
    from linefollow.options import config_from_options, sim_config_from_options

    try:
        if ns.algo in TABULAR:
            config_from_options(ns, QLearningConfig)
        else:
            from linefollow.tools.train import dqn_config

            dqn_config(ns)
        sim_config_from_options(ns)
    except LinefollowError as exc:
        raise LinefollowError(f"{what}: {exc}") from None


def configurations(grid, samples, k: int, rng) -> list[dict]:
    """Every grid combination, times ``k`` sampled draws when there are samples: [{dest: value}]."""
    combos = [dict(zip([g[1] for g in grid], vals)) for vals in
              itertools.product(*[g[2] for g in grid])]
    if not samples:
        return combos
    return [{**c, **d} for c in combos for d in draw(samples, k, rng)]


def check_values(base: dict, grid, samples) -> None:
    """Every grid value and every sample bound or choice, one at a time, against the config."""
    for name, dest, values in grid:
        for v in values:
            check_trial_config(trial_args(base, {dest: v}, 0, "race_city", Path(".")),
                               f"--grid {name}={v}")
    for name, dest, dist, vals in samples:
        for v in vals:
            check_trial_config(trial_args(base, {dest: v}, 0, "race_city", Path(".")),
                               f"--sample {name} ({dist} value {v})")


def batches(plan: dict, slots: int) -> list[list[dict]]:
    """The trials cut into Ray Tune trials: DQN one each; Q-learning in batches that shrink
    towards the end (``_guided_sizes``), or ``--batch`` each."""
    trials = plan["trials"]
    if plan["batch"] is not None:
        sizes = [plan["batch"]] * math.ceil(len(trials) / plan["batch"])
    elif plan["algo"] not in TABULAR:
        sizes = [1] * len(trials)
    else:
        sizes = _guided_sizes(len(trials), slots)
    out, start = [], 0
    for size in sizes:
        out.append(trials[start:start + size])
        start += size
    return [b for b in out if b]


def _guided_sizes(n: int, slots: int) -> list[int]:
    """Batch sizes for n trials on ``slots`` CPU slots: each a third of what is left per slot,
    but at least n / (16 slots). Big batches first spread Ray's cost per Tune trial; small ones
    last keep the slots busy to the end (equal batches left one node idle while the other ran
    the last batch: 12.6 % overhead on two nodes)."""
    floor = max(1, math.ceil(n / (16 * slots)))
    sizes, left = [], n
    while left > 0:
        size = min(left, max(floor, math.ceil(left / (3 * slots))))
        sizes.append(size)
        left -= size
    return sizes


# -- a saved plan (sweep.json), read back for --resume ------------------------------------------

_TRIAL_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.+-]*")   # a folder of DIR/trials, never a path
_SCHEDULERS = ("fifo", "asha")


def _is_int(v, lo: int = 0, hi: int = 2**63) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and lo <= v <= hi


def _is_number(v, lo: float, hi: float) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) \
        and lo <= v <= hi


def check_plan(data) -> dict:
    """A plan read back from ``sweep.json``: every key there with its type, every value a
    train option accepts; else one ``LinefollowError`` naming the first fault. Options the
    plan lacks (a plan of an older linefollow) get train's defaults."""
    if not isinstance(data, dict):
        raise LinefollowError("not a sweep plan (not a JSON object)")
    kinds = {"algo": str, "base": dict, "seeds": list, "tracks": list, "eval_laps": int,
             "scheduler": str, "configs": list, "trials": list}
    for key, kind in kinds.items():
        if key not in data:
            raise LinefollowError(f"the plan has no {key!r}")
        if not isinstance(data[key], kind) or isinstance(data[key], bool):
            raise LinefollowError(f"the plan's {key!r} is not a {kind.__name__}")
    checks = [
        (_is_int(data["eval_laps"], 1, 10_000), "eval_laps is not a whole number in [1, 10000]"),
        (data.get("batch") is None or _is_int(data["batch"], 1, 10**6),
         "batch is not a whole number in [1, 1000000]"),
        (data["scheduler"] in _SCHEDULERS, f"scheduler is not one of {', '.join(_SCHEDULERS)}"),
        (_is_number(data.get("cpus_per_trial"), 0.01, 1024.0),
         "cpus_per_trial is not a number in [0.01, 1024]"),
        (all(_is_int(v, 0, 2**32 - 1) for v in data["seeds"]), "a seed is not a whole number"),
        (all(isinstance(v, str) and v for v in data["tracks"]), "a track is not a name"),
    ]
    bad = [what for ok, what in checks if not ok]
    if bad:
        raise LinefollowError(f"the plan's {bad[0]}")
    parser = train_parser()
    base = _checked_options(parser, data["base"], "base")
    for i, c in enumerate(data["configs"]):
        if not (isinstance(c, dict) and c.get("index") == i and isinstance(c.get("params"), dict)):
            raise LinefollowError(f"the plan's configuration {i} is not {{index: {i}, params, overrides}}")
        c["overrides"] = _checked_options(parser, c.get("overrides"), f"configuration {i}")
        check_trial_config(trial_args(base, c["overrides"], 0, "race_city", Path(".")),
                           f"the plan's configuration {i}")
    _check_trials(data["trials"], len(data["configs"]), data["tracks"])
    return {**data, "base": base, "batch": data.get("batch")}


def _checked_options(parser, options, what: str) -> dict:
    """Train options by destination, each a value the option accepts (its type and range)."""
    if not isinstance(options, dict):
        raise LinefollowError(f"the plan's {what} is not a set of train options")
    actions = {a.dest: a for a in parser._actions if a.option_strings}
    known = set(train_dests(parser))
    defaults = vars(parser.parse_args([]))
    out = {d: defaults.get(d) for d in known} if what == "base" else {}
    for dest, value in options.items():
        if dest not in known:
            raise LinefollowError(f"the plan's {what} holds {dest!r}, not a train option")
        _check_value(actions[dest], value, f"the plan's {what}: {dest} = {value!r}")
        out[dest] = value
    return out


def _check_value(action: argparse.Action, value, flag: str) -> None:
    if value is None or isinstance(value, (list, dict)):   # (a list's items: the config checks)
        return
    if action.nargs == 0 and not isinstance(action, argparse.BooleanOptionalAction):
        if not isinstance(value, bool):
            raise LinefollowError(f"{flag}: not true or false")
        return
    if not isinstance(value, (str, int, float)):
        raise LinefollowError(f"{flag}: not a value")
    back = convert(action, str(value), flag)
    back = str(back) if isinstance(back, Path) else back
    if type(back) is not type(value) and not (type(back) is float and type(value) is int):
        raise LinefollowError(f"{flag}: not a {type(back).__name__}")


def _check_trials(trials: list, n_configs: int, tracks: list) -> None:
    names = set()
    for t in trials:
        ok = isinstance(t, dict) and isinstance(t.get("trial"), str) \
            and _TRIAL_NAME.fullmatch(t["trial"]) is not None \
            and _is_int(t.get("config"), 0, n_configs - 1) and _is_int(t.get("seed"), 0, 2**32 - 1) \
            and t.get("track") in tracks
        if not ok:
            raise LinefollowError(f"the plan's trial {str(t)[:80]} is not {{trial: a folder name, "
                                  f"config: 0..{n_configs - 1}, seed, track: one of its tracks}}")
        if t["trial"] in names:
            raise LinefollowError(f"the plan lists trial {t['trial']} twice")
        names.add(t["trial"])
