"""``linefollow calibrate --engine mujoco``: the MuJoCo engine against the original's Gazebo laps.

First the original's own contact values (``MujocoConfig.original()``: mu 1, rigid contact, a stiff
servo) at the four recorded hand-controller sets and the fifth that left the line; then a grid over
what the original's world leaves open in MuJoCo's terms, with the core's objective (RMS lap-time
error [%] + 10 per wrong outcome, ``calibrate.objective``), printed beside the core's fit.

Fitted by default:

- ``wheel_damping``, the viscous loss in the wheel joints: with the original's values the robot
  laps 7-10 % faster than Gazebo (ODE's joint motor and contact lose speed MuJoCo's do not); the
  loss sets the mean speed, as the core's ``wheel_slip`` does, and leaves the contact rigid (the
  robot's rest tilt stays Gazebo's; a softer contact fits the laps too but sinks the wheels);
- ``friction``, the wheels' grip: with mu 1 nothing leaves the line; the grip decides at which
  set the robot slides out of the sharpest corner, as the core's ``lateral_friction`` does;
- ``servo_gain`` (one value by default, 1): with the original's stiff servo the 6 N m limit is
  hit at every command change and on a low grip the wheels spin.

``--mujoco-grid-latency`` adds the core's command latency (PhysicsConfig) to the grid. Q-learning
is not checked here (learning in MuJoCo takes hours): the transfer table checks the core's tables.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
import time

from linefollow.common.errors import LinefollowError
from linefollow.config import MujocoConfig, PhysicsConfig, SimConfig
from linefollow.tools import calibrate

# The MuJoCo fit's parameters: MujocoConfig fields and, for latency, PhysicsConfig's.
GRID = {
    "friction": "0.088:0.1:0.002",
    "wheel_damping": "0.08,0.085,0.09",
    "servo_gain": "1",
    "latency": "0",
}
PHYSICS_FIELDS = ("latency",)


def add_grid_options(p) -> None:
    for k, v in GRID.items():
        what = "PhysicsConfig" if k in PHYSICS_FIELDS else "MujocoConfig"
        p.add_argument(f"--mujoco-grid-{k.replace('_', '-')}", default=v, metavar="G",
                       help=f"engine mujoco: values of {what}.{k} to try: a,b,c or "
                            f"start:stop:step (default: {v})")


@dataclasses.dataclass(frozen=True)
class Candidate:
    mujoco: MujocoConfig
    physics: PhysicsConfig

    def values(self, names) -> dict[str, float]:
        return {k: getattr(self.physics if k in PHYSICS_FIELDS else self.mujoco, k) for k in names}


def _candidates(args, base_mj: MujocoConfig, base_phys: PhysicsConfig) -> list[Candidate]:
    try:
        grid = {k: calibrate.parse_grid(getattr(args, "mujoco_grid_" + k)) for k in GRID}
        if math.prod(len(v) for v in grid.values()) > calibrate.MAX_CANDIDATES:
            raise ValueError(f"more than {calibrate.MAX_CANDIDATES:,} candidates")
        out = []
        for values in itertools.product(*grid.values()):
            named = dict(zip(grid, values))
            phys = {k: v for k, v in named.items() if k in PHYSICS_FIELDS}
            mj = {k: v for k, v in named.items() if k not in PHYSICS_FIELDS}
            out.append(Candidate(dataclasses.replace(base_mj, **mj),
                                 dataclasses.replace(base_phys, **phys)))
        return out
    except ValueError as exc:   # ConfigError is a ValueError too
        raise LinefollowError(f"bad grid: {exc}") from None


def _evaluate(c: Candidate) -> tuple[float, list]:
    """The candidate's objective and set results (an unstable candidate: infinite)."""
    from linefollow.engines.mujoco.gl import MujocoWarning

    try:
        res = calibrate.hand_sets(SimConfig(physics=c.physics), engine="mujoco", mujoco=c.mujoco)
    except MujocoWarning:
        return math.inf, []
    return calibrate.objective(res), res


def run(args) -> int:
    from linefollow.options import config_from_options, mujoco_config_from_options

    t0 = time.perf_counter()
    base_phys = config_from_options(args, PhysicsConfig, "", PhysicsConfig())
    cands = _candidates(args, mujoco_config_from_options(args), base_phys)
    original, evaluated, core = _drive_all(base_phys, cands, not args.json)
    obj, best, res = min(evaluated, key=lambda e: (e[0], e[1]))
    info = {"engine": "mujoco", "fitted": cands[best].values(GRID), "objective": round(obj, 4),
            "candidates": len(cands), "wall_time_s": round(time.perf_counter() - t0, 2),
            "command": _command(args)}
    if args.json:
        sets = {"original": original, "fitted": res, "core": core}
        print(json.dumps({**info, "mujoco": dataclasses.asdict(cands[best].mujoco),
                          **{name: [dataclasses.asdict(r) | {"error_pct": r.error_pct} for r in rs]
                             for name, rs in sets.items()}}, indent=2))
    else:
        _print_fit(info, original, res, core)
    return 0 if obj < calibrate.WRONG_OUTCOME_PENALTY else 1


def _drive_all(base_phys: PhysicsConfig, cands: list[Candidate], verbose: bool):
    """The hand controller's sets with the original's values, with each candidate and in the
    core: (original, [(objective, index, results)], core), with a progress line of the stages
    (each takes seconds in MuJoCo) and, when ``verbose``, each result on stdout."""
    from linefollow.common.progress import Progress

    bar = Progress(len(cands) + 2, "calibrate --engine mujoco")
    try:
        bar.update(0, "the original's contact values")
        original = calibrate.hand_sets(SimConfig(physics=base_phys), engine="mujoco",
                                       mujoco=MujocoConfig.original())
        if verbose:
            bar.say(f"MuJoCo with the original's contact values (objective "
                    f"{calibrate.objective(original):.3f}):")
            bar.say(calibrate.table(original))
        evaluated = []
        for k, c in enumerate(cands, 1):
            bar.update(k, f"candidate {k}/{len(cands)}")
            obj, res = _evaluate(c)
            evaluated.append((obj, k - 1, res))
            if verbose:
                bar.say(f"candidate {k}/{len(cands)} {c.values(GRID)}: objective {obj:.3f}")
        bar.update(len(cands) + 1, "the core's calibrated fit, for comparison")
        core = calibrate.hand_sets(SimConfig())
        bar.update(len(cands) + 2, "done")
    finally:
        bar.close()
    return original, evaluated, core


def _command(args) -> str:
    grid = " ".join(f"--mujoco-grid-{k.replace('_', '-')} {getattr(args, 'mujoco_grid_' + k)}"
                    for k in GRID)
    return f"linefollow calibrate --engine mujoco {grid}"


def _print_fit(info: dict, original, fitted, core) -> None:
    values = ", ".join(f"{k} = {v:g}" for k, v in info["fitted"].items())
    print(f"\nfitted {values} (objective {info['objective']:.3f}: RMS lap-time error [%] + "
          f"{calibrate.WRONG_OUTCOME_PENALTY:g} per wrong outcome; of {info['candidates']} "
          f"candidates, {info['wall_time_s']:.1f} s)")
    print("\n" + side_by_side(original, fitted, core))
    print(f"\nreproduce: {info['command']}")


def _cell(r) -> str:
    if r.lap_s is None:
        return "left the line"
    return f"{r.lap_s:.2f} s ({r.error_pct:+.1f} %)" if r.error_pct is not None else f"{r.lap_s:.2f} s"


def side_by_side(original, fitted, core) -> str:
    """The three fits' laps per recorded set, with the objective of each."""
    lines = ["| speed set (rad/s) | Gazebo | MuJoCo, original's values | MuJoCo, fitted | core, "
             "calibrated |", "|---|---|---|---|---|"]
    for o, f, c in zip(original, fitted, core):
        rec = f"{o.recorded_s:.2f} s" if o.recorded_s is not None else "left the line"
        sp = "/".join(f"{v:g}" for v in o.speeds)
        lines.append(f"| {sp} | {rec} | {_cell(o)} | {_cell(f)} | {_cell(c)} |")
    objs = " | ".join(f"{calibrate.objective(rs):.3f}" for rs in (original, fitted, core))
    lines.append(f"| objective | | {objs} |")
    return "\n".join(lines)
