"""``linefollow calibrate``: fit the simulator's physics to the original's Gazebo lap times.

The only real figures of the original's Gazebo world are the lap times of its hand controller at
four speed sets, and that it left the line at a fifth (``agents.hand.RECORDED``). Calibration
drives the hand controller one lap of ``race_city`` from the default start at every set, for
every candidate of a grid over the fitted parameters, and keeps the candidate with the smallest
objective::

    objective = RMS of the four relative lap-time errors [%] + 10 per wrong outcome

where an outcome is wrong when a recorded lap leaves the line, or the fifth set does not. The
parameters not fitted are taken from the facts (plugin 30 Hz, 6 N m on 10 kg) or from the base
configuration (any PhysicsConfig option given on the command line).

Fitted by default: ``wheel_slip`` (the mean speed), ``lateral_friction`` (the corner speed at
which the robot can no longer hold the line), on a few values of ``latency`` up to half a
frame. Longer latencies also fit the lap times, but tabular Q-learning at 15 rad/s then fails
for some seeds while the original's learned in Gazebo, so they are not searched by default (see
docs/fidelity.md for the measurements).

The original's Q-learning worked in Gazebo, so that is a constraint too: candidates are taken
in order of their objective, and the first whose 2000-episode Q-learning on race_city drives 3
laps without losing the line for every seed 0 .. ``--qlearning-seeds`` - 1 wins.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
import time
from dataclasses import dataclass

import numpy as np

from linefollow.argtypes import int_in
from linefollow.config import PhysicsConfig, SimConfig
from linefollow.world.perception import middle_rows

FITTED = ("latency", "wheel_slip", "lateral_friction")
DEFAULT_GRID = {
    "latency": "0:0.036:0.009",
    "wheel_slip": "0.05:0.09:0.005",
    "lateral_friction": "0.07:0.1:0.0025",
}
WRONG_OUTCOME_PENALTY = 10.0


@dataclass
class SetResult:
    speeds: tuple
    recorded_s: float | None       # None: the original left the line
    lap_s: float | None            # None: ours left the line before completing the lap
    lost: bool

    @property
    def error_pct(self) -> float | None:
        if self.recorded_s is None or self.lap_s is None:
            return None
        return 100.0 * (self.lap_s / self.recorded_s - 1.0)

    @property
    def outcome_ok(self) -> bool:
        return (self.recorded_s is None) == self.lost


def objective(results: list[SetResult]) -> float:
    errs = [r.error_pct for r in results if r.error_pct is not None]
    rms = math.sqrt(sum(e * e for e in errs) / len(errs)) if errs else 100.0
    return rms + WRONG_OUTCOME_PENALTY * sum(not r.outcome_ok for r in results)


def hand_sets(sim_cfg: SimConfig, max_time_s: float = 120.0, track=None, engine: str = "core",
              mujoco=None) -> list[SetResult]:
    """One lap of race_city per recorded speed set, all sets as robots of one simulator (of the
    engine ``engine``; ``mujoco``: the MuJoCo engine's MujocoConfig).

    Robot i is driven exactly as ``driving.drive(track, HandPolicy(...), laps=1)`` would drive it
    until its first lap or line loss (robots do not interact and each robot's arithmetic does
    not depend on the others), so the result equals those single drives.
    """
    from linefollow.driving.hand import RECORDED, HandController
    from linefollow.engines import simulator
    from linefollow.world.track import race_city

    track = track or race_city()
    n = len(RECORDED)
    sim = simulator(track, n, sim_cfg, max_steps=None, engine=engine, mujoco=mujoco)
    ctrls = [HandController(sp) for sp, _ in RECORDED]
    frame = sim.reset()
    lap = [None] * n
    lost = [False] * n
    done = np.zeros(n, dtype=bool)
    wheels = np.zeros((n, 2))
    for step in range(int(math.ceil(max_time_s / sim.dt))):
        rows = middle_rows(frame.image)
        for i, c in enumerate(ctrls):
            wheels[i] = c.wheels(rows[i:i + 1])[0] if not done[i] else 0.0
        frame = sim.step_wheels(wheels)
        t = (step + 1) * sim.dt
        laps = sim.laps
        for i in range(n):
            if done[i]:
                continue
            if laps[i] >= 1:
                lap[i], done[i] = t, True
            elif frame.lost[i]:
                lost[i], done[i] = True, True
        if done.all():
            break
    return [SetResult(tuple(dataclasses.astuple(sp)), rec, lap[i], lost[i])
            for i, (sp, rec) in enumerate(RECORDED)]


# A grid may have at most this many values per parameter (each candidate drives five laps).
MAX_GRID_VALUES = 1000
MAX_CANDIDATES = 100_000   # about a day of fitting at 1 s a candidate


def parse_grid(text: str) -> list[float]:
    """``a,b,c`` or ``start:stop:step`` (stop included); raises ValueError with the reason."""
    text = text.strip()
    if ":" in text:
        parts = text.split(":")
        if len(parts) != 3:
            raise ValueError(f"{text!r}: give start:stop:step")
        a, b, step = (float(v) for v in parts)
        if not all(map(math.isfinite, (a, b, step))) or step <= 0 or b < a:
            raise ValueError(f"{text!r}: start <= stop and a positive step, all finite")
        count = int(math.floor((b - a) / step + 1e-9)) + 1
        if count > MAX_GRID_VALUES:
            raise ValueError(f"{text!r}: {count} values, more than {MAX_GRID_VALUES}")
        return [round(a + k * step, 10) for k in range(count)]
    values = [float(v) for v in text.split(",") if v.strip()]
    if not values or not all(map(math.isfinite, values)):
        raise ValueError(f"{text!r}: give finite values a,b,c")
    if len(values) > MAX_GRID_VALUES:
        raise ValueError(f"{text!r}: more than {MAX_GRID_VALUES} values")
    return values


def fit(base: SimConfig, grid: dict[str, list[float]], on_candidate=None):
    """The best candidate of the grid: (objective, physics, results), and all evaluated."""
    names = list(grid)
    best = None
    evaluated = []
    for values in itertools.product(*(grid[k] for k in names)):
        phys = dataclasses.replace(base.physics, **dict(zip(names, values)))
        res = hand_sets(dataclasses.replace(base, physics=phys))
        obj = objective(res)
        evaluated.append((obj, dict(zip(names, values))))
        if on_candidate is not None:
            on_candidate(len(evaluated), obj, phys)
        if best is None or obj < best[0]:
            best = (obj, phys, res)
    return best, evaluated


def qlearning_ok(sim_cfg: SimConfig, seeds: int, on_seed=None) -> list[tuple[int, int, int]]:
    """(seed, laps, line losses) of 3-lap drives after the documented Q-learning on race_city;
    ``on_seed(seed)`` before each seed's learning."""
    from linefollow.driving.drive import drive
    from linefollow.learners.qlearning import train_qlearning
    from linefollow.policies import QTablePolicy
    from linefollow.world.track import race_city

    tr = race_city()
    out = []
    for s in range(seeds):
        if on_seed is not None:
            on_seed(s)
        table = train_qlearning(tr, sim_cfg=sim_cfg, seed=s).table
        rep = drive(tr, QTablePolicy(table, sim_cfg), laps=3, sim_cfg=sim_cfg)
        out.append((s, rep.laps_completed, rep.line_lost))
        if rep.laps_completed < 3 or rep.line_lost:
            break
    return out


def table(results: list[SetResult]) -> str:
    lines = ["| speed set (biggest/big/middle/small/smallest, rad/s) | Gazebo (recorded) | ours | error |",
             "|---|---|---|---|"]
    for r in results:
        sp = "/".join(f"{v:g}" for v in r.speeds)
        rec = f"{r.recorded_s:.2f} s" if r.recorded_s is not None else "left the line"
        ours = f"{r.lap_s:.2f} s" if r.lap_s is not None else "left the line"
        if r.error_pct is not None:
            err = f"{r.error_pct:+.1f} %"
        else:
            err = "same outcome" if r.outcome_ok else "WRONG outcome"
        lines.append(f"| {sp} | {rec} | {ours} | {err} |")
    return "\n".join(lines)


def reproduce_command(phys: PhysicsConfig, grid_args: dict[str, str]) -> str:
    opts = " ".join(f"--grid-{k.replace('_', '-')} {v}" for k, v in grid_args.items())
    return f"linefollow calibrate {opts}"


# -- command line ------------------------------------------------------------------------------


def add_parser(sub, name: str, help_text: str):
    """The command's parser (returned: ``cli/commands/calibrate`` adds the MuJoCo engine's)."""
    from linefollow.options import add_config_options

    p = sub.add_parser(name, help=help_text, description=__doc__.split("\n\n")[0])
    for k in FITTED:
        p.add_argument(f"--grid-{k.replace('_', '-')}", default=DEFAULT_GRID[k], metavar="G",
                       help=f"values of {k} to try: a,b,c or start:stop:step "
                            f"(default: {DEFAULT_GRID[k]}); one value fixes it (engine core)")
    p.add_argument("--qlearning-seeds", type=int_in(0, 1000), default=5, metavar="S",
                   help="the winner's Q-learning must drive 3 laps for seeds 0..S-1 "
                        "(default: 5; 0 = no such check)")
    p.add_argument("--json", action="store_true", help="print the fit as JSON")
    add_config_options(p, PhysicsConfig, skip=FITTED + ("sensor_noise", "noise_seed"))
    p.set_defaults(run=run)
    return p


def run(args) -> int:
    from linefollow.common.errors import LinefollowError
    from linefollow.options import config_from_options

    base = SimConfig(physics=config_from_options(args, PhysicsConfig, "", PhysicsConfig()))
    grid_args = {k: getattr(args, "grid_" + k) for k in FITTED}
    try:
        grid = {k: parse_grid(v) for k, v in grid_args.items()}
        if math.prod(len(v) for v in grid.values()) > MAX_CANDIDATES:
            raise ValueError(f"more than {MAX_CANDIDATES:,} candidates")
        for values in itertools.product(*grid.values()):   # every candidate is a valid config
            dataclasses.replace(base.physics, **dict(zip(grid, values)))
    except ValueError as exc:   # ConfigError is a ValueError too
        raise LinefollowError(f"bad grid: {exc}") from None
    if args.qlearning_seeds < 0:
        raise LinefollowError("--qlearning-seeds must be 0 or more")
    from linefollow.common.progress import Progress

    t0 = time.perf_counter()
    bar = Progress(math.prod(len(v) for v in grid.values()), "calibrate: lap-time fit",
                   text="the hand controller's laps")
    try:
        _, evaluated = fit(base, grid, on_candidate=lambda k, obj, _: bar.update(
            k, f"candidate {k}: objective {obj:.3f}"))
    finally:
        bar.close()
    obj, values, checks, passed = _first_that_learns(sorted(evaluated, key=lambda e: e[0]), base,
                                                     args.qlearning_seeds, not args.json)
    phys = dataclasses.replace(base.physics, **values)
    res = hand_sets(dataclasses.replace(base, physics=phys))
    fit_info = {"fitted": {k: getattr(phys, k) for k in FITTED}, "objective": round(obj, 4),
                "candidates": math.prod(len(v) for v in grid.values()),
                "wall_time_s": round(time.perf_counter() - t0, 2), "passed": passed,
                "command": _command(args, phys, grid_args)}
    ideal = hand_sets(dataclasses.replace(base, physics=PhysicsConfig.ideal()))
    if args.json:
        print(json.dumps({
            **fit_info, "physics": dataclasses.asdict(phys),
            "sets": [dataclasses.asdict(r) | {"error_pct": r.error_pct} for r in res],
            "ideal": [dataclasses.asdict(r) | {"error_pct": r.error_pct} for r in ideal],
            "qlearning_checks": [{"candidate": v, "seeds": q} for v, q in checks]}, indent=2))
    else:
        _print_fit(fit_info, phys, res, ideal)
    return 0 if passed else 1


def _learns(q: list, seeds: int) -> bool:
    return len(q) == seeds and q[-1][1] == 3 and not q[-1][2]


def _first_that_learns(ranked, base: SimConfig, seeds: int, verbose: bool):
    """The best candidate whose Q-learning drives 3 laps for every seed: (objective, values,
    checks, True); when none does, the best by lap times alone with False."""
    from linefollow.common.progress import Progress

    checks = []
    for k, (obj, values) in enumerate(ranked, 1):
        if seeds <= 0:
            return obj, values, checks, True
        if obj >= WRONG_OUTCOME_PENALTY:
            break
        cand = dataclasses.replace(base, physics=dataclasses.replace(base.physics, **values))
        # one line per candidate checked: its seeds' learning and drives take seconds each
        bar = Progress(seeds, f"calibrate: Q-learning check of candidate {k} by objective "
                              f"({obj:.3f})")
        try:
            q = qlearning_ok(cand, seeds, on_seed=lambda s, bar=bar: bar.update(
                s, f"seed {s}: the documented Q-learning, then 3 laps"))
            bar.update(len(q), "done")
        finally:
            bar.close()
        checks.append((values, q))
        if verbose:
            verdict = "ok" if _learns(q, seeds) else \
                f"seed {q[-1][0]}: {q[-1][1]} laps, lost {q[-1][2]}x"
            print(f"candidate {values} (objective {obj:.3f}): Q-learning {verdict}", flush=True)
        if _learns(q, seeds):
            return obj, values, checks, True
    obj, values = ranked[0]
    return obj, values, checks, False


def _command(args, phys: PhysicsConfig, grid_args: dict[str, str]) -> str:
    extra = sorted(k for k in vars(args) if k in {f.name for f in dataclasses.fields(PhysicsConfig)}
                   and getattr(args, k) is not None)
    return reproduce_command(phys, grid_args) + f" --qlearning-seeds {args.qlearning_seeds}" + \
        "".join(f" --{k.replace('_', '-')} {getattr(args, k)}" for k in extra)


def _print_fit(info: dict, phys: PhysicsConfig, res, ideal) -> None:
    fitted = ", ".join(f"{k} = {v:g}" for k, v in info["fitted"].items())
    what = "fitted" if info["passed"] else \
        "NO candidate's Q-learning drives 3 laps; best by lap times alone:"
    print(f"{what} {fitted} (objective {info['objective']:.3f}: RMS lap-time error [%] + "
          f"{WRONG_OUTCOME_PENALTY:g} per wrong outcome; of {info['candidates']} candidates, "
          f"{info['wall_time_s']:.1f} s)")
    print(f"fixed: plugin_rate {phys.plugin_rate:g} Hz, motor_torque {phys.motor_torque:g} N m, "
          f"mass {phys.mass:g} kg, motor_time_constant {phys.motor_time_constant:g} s, "
          f"substep_rate {phys.substep_rate:g} Hz")
    print("\ncalibrated:")
    print(table(res))
    print("\nkinematic (--ideal), for comparison:")
    print(table(ideal))
    print(f"\nreproduce: {info['command']}")
