"""``linefollow compare``: every driver on the same tracks and starts, in one table.

Drivers: the original's hand controller (``--hand-speeds``, default its fastest recorded set),
the PID baseline (``--pid-speed``, default the Q-table's 15 rad/s), the greedy Q-table
(``--q-table FILE``; without one, the documented 2000-episode Q-learning on race_city with
``--q-seed`` is learned first, about a second), and a DQN model when ``--model FILE`` is given.

Per driver: laps completed (of those requested), mean lap time, RMS cross-track error [mm],
steering smoothness (mean |change of commanded turn rate| per step [rad/s]) and how often the
line was lost (each loss resets the robot to the start, as the original did). ``--suite N``
drives N seeded random tracks (seeds ``SUITE_SEED + k``) that no training or tuning uses.

Robustness settings (``--line-width``, ``--contrast``, and the simulator's ``--sensor-noise``,
``--motor-gain``, ``--latency``) change the evaluation world; they are off by default. ``--sweep`` runs every
one of them at a few levels and reports how each driver degrades.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from linefollow.argtypes import float_in, int_in, out_path, seed
from linefollow.common.errors import LinefollowError
from linefollow.config import PhysicsConfig, SimConfig
from linefollow.driving.hand import DEFAULT_SPEEDS

SUITE_SEED = 9000        # compare --suite N uses random:9000 .. random:9000+N-1
METRICS = ("laps", "mean_lap_s", "mean_ratio_to_limit", "mean_ratio_to_camera_limit",
           "rms_cross_track_mm", "smoothness", "line_lost")


@dataclass
class Robustness:
    """Changes of the evaluation world; the defaults change nothing."""

    line_width: float | None = None    # m (race_city: 0.069)
    contrast: float = 1.0              # line darkness relative to the road: 1 = black line
    noise: float = 0.0                 # grey-level std of pixel noise
    motor_gain: float = 1.0            # factor on both commanded wheel speeds
    latency: float | None = None       # s, replaces the calibrated latency

    def label(self) -> str:
        parts = []
        if self.line_width is not None:
            parts.append(f"line width {self.line_width * 1000:g} mm")
        if self.contrast != 1.0:
            parts.append(f"contrast {self.contrast:g}")
        if self.noise:
            parts.append(f"noise {self.noise:g}")
        if self.motor_gain != 1.0:
            parts.append(f"motor gain {self.motor_gain:g}")
        if self.latency is not None:
            parts.append(f"latency {self.latency * 1000:g} ms")
        return ", ".join(parts) or "nominal"

    def sim_config(self, base: SimConfig) -> SimConfig:
        phys = base.physics
        changes = {}
        if self.noise:
            changes["sensor_noise"] = self.noise
        if self.motor_gain != 1.0:
            changes["motor_gain"] = self.motor_gain
        if self.latency is not None:
            changes["latency"] = self.latency
        return dataclasses.replace(base, physics=dataclasses.replace(phys, **changes))

    def track(self, track):
        """The track with its floor re-drawn for line width and contrast (same line, starts)."""
        from linefollow.world.track import (
            BEYOND_ROAD,
            LINE_BLACK,
            RACE_CITY_LINE_GAP,
            RACE_CITY_ROAD_WIDTH,
            Floor,
            render_floor,
        )

        if self.line_width is None and self.contrast == 1.0:
            return track
        width = self.line_width if self.line_width is not None else track.line_width
        if self.line_width is not None:
            if track.name.startswith("race_city"):
                outer = track.line if track.name == "race_city" else track.line.offset(-RACE_CITY_LINE_GAP)
                inner = outer.offset(RACE_CITY_LINE_GAP)
                floor = render_floor([(outer, width), (inner, width)],
                                     outer.offset(RACE_CITY_LINE_GAP / 2), RACE_CITY_ROAD_WIDTH,
                                     track.floor.texel)
            else:
                floor = render_floor([(track.line, width)], track.line, RACE_CITY_ROAD_WIDTH,
                                     track.floor.texel)
        else:
            floor = track.floor
        img = floor.image
        if self.contrast != 1.0:
            road = float(np.median(img[img != BEYOND_ROAD]))
            line = img <= LINE_BLACK + 10
            img = img.copy()
            img[line] = np.uint8(round(road - self.contrast * (road - LINE_BLACK)))
            floor = Floor(img, floor.x_min, floor.y_max, floor.texel)
        return dataclasses.replace(track, floor=floor, line_width=width)


SWEEP = (
    Robustness(),
    Robustness(line_width=0.04), Robustness(line_width=0.10),
    Robustness(contrast=0.4),
    Robustness(noise=8.0), Robustness(noise=16.0),
    Robustness(contrast=0.5, noise=8.0),
    Robustness(motor_gain=0.8), Robustness(motor_gain=1.2),
    Robustness(latency=0.07), Robustness(latency=0.14),
)


@dataclass
class Row:
    driver: str
    tracks: int = 0
    laps_requested: int = 0
    laps: int = 0
    lap_times: list = field(default_factory=list)
    sq_sum: float = 0.0
    steps: int = 0
    smooth_sum: float = 0.0
    line_lost: int = 0
    ratios: list = field(default_factory=list)     # lap time / the track's limit, every lap
    camera_ratios: list = field(default_factory=list)   # / the camera-only limit, every lap

    def add(self, rep) -> None:
        self.tracks += 1
        self.laps_requested += rep.laps_requested
        self.laps += rep.laps_completed
        self.lap_times += rep.lap_times_s
        self.sq_sum += rep.rms_cross_track_mm ** 2 * rep.steps
        self.steps += rep.steps
        self.smooth_sum += rep.steering_smoothness * max(rep.steps - 1, 1)
        self.line_lost += rep.line_lost
        self.ratios += rep.lap_ratios
        self.camera_ratios += rep.camera_lap_ratios

    def metrics(self) -> dict:
        return {
            "driver": self.driver,
            "tracks": self.tracks,
            "laps": self.laps,
            "laps_requested": self.laps_requested,
            "mean_lap_s": round(float(np.mean(self.lap_times)), 2) if self.lap_times else None,
            "mean_ratio_to_limit": round(float(np.mean(self.ratios)), 3) if self.ratios else None,
            "mean_ratio_to_camera_limit": (round(float(np.mean(self.camera_ratios)), 3)
                                           if self.camera_ratios else None),
            "rms_cross_track_mm": round(math.sqrt(self.sq_sum / max(self.steps, 1)), 1),
            "smoothness": round(self.smooth_sum / max(self.steps - self.tracks, 1), 4),
            "line_lost": self.line_lost,
        }


# Every driver compare knows, in the order of its table.
DRIVERS = ("hand", "pid", "q-table", "dqn")
# --hand-speeds this: one hand driver per recorded Gazebo speed set (driving.hand.RECORDED).
RECORDED_SETS = "recorded"


def make_drivers(sim_cfg: SimConfig, hand_speeds: str = DEFAULT_SPEEDS,
                 pid_speed: float | None = None, q_table: Path | None = None, q_seed: int = 0,
                 model: Path | None = None, which=("hand", "pid", "q-table", "dqn")):
    """name -> a factory of a fresh policy (policies with memory start clean on each track)."""
    from linefollow.driving.drive import HandPolicy
    from linefollow.driving.hand import HandController, HandSpeeds
    from linefollow.driving.pid import PIDPolicy
    from linefollow.policies import QTablePolicy, model_policy, table_policy

    # the model files first: a bad one is refused before the Q-table below is learned
    models = [model] if isinstance(model, (str, Path)) else list(model or [])
    loaded = [(path, model_policy(path, sim_cfg)) for path in models] if "dqn" in which else []
    drivers = {}
    if "hand" in which and hand_speeds == RECORDED_SETS:
        from linefollow.driving.hand import RECORDED

        for speeds, _ in RECORDED:
            drivers[f"hand {speeds.text()}"] = (lambda s: lambda: HandPolicy(HandController(s)))(
                speeds)
    elif "hand" in which:
        speeds = HandSpeeds.parse(hand_speeds)
        drivers["hand"] = lambda: HandPolicy(HandController(speeds))
    if "pid" in which:
        drivers["pid"] = lambda: PIDPolicy(sim_cfg=sim_cfg, speed=pid_speed)
    tables = list(q_table) if isinstance(q_table, (list, tuple)) else []
    if "q-table" in which and len(tables) > 1:   # each named after its folder
        from linefollow.options import trained_config

        for path in tables:
            policy = table_policy(path, trained_config(path), sim_cfg)
            drivers[f"{policy.name} {Path(path).parent.name}"] = (lambda p: lambda: p)(policy)
    elif "q-table" in which:
        q_table = tables[0] if tables else q_table
        if q_table is not None:   # a q-speed table is driven with its own speed states
            from linefollow.options import trained_config

            table_driver = table_policy(q_table, trained_config(q_table), sim_cfg)
        else:
            from linefollow.learners.qlearning import train_qlearning
            from linefollow.world.track import race_city

            table = train_qlearning(race_city(), sim_cfg=sim_cfg, seed=q_seed).table
            table_driver = QTablePolicy(table, sim_cfg)
        # one instance serves every track: drive() resets a policy's memory before it starts
        drivers["q-speed" if table_driver.name == "q-speed" else "q-table"] = \
            (lambda p: lambda: p)(table_driver)
    for path, policy in loaded:
        name = policy.name if len(loaded) == 1 else f"{policy.name} {Path(path).parent.name}"
        drivers[name] = (lambda p: lambda: p)(policy)
    return drivers


def compare(tracks, drivers: dict, sim_cfg: SimConfig, laps: int = 1,
            robustness: Robustness | None = None, engine: str = "core",
            mujoco=None, on_drive=None) -> list[dict]:
    """Every driver on every track (same start) in the engine ``engine``, one row of metrics
    per driver; ``on_drive(driver, track)`` after each drive (a progress line)."""
    rows = _drive_rows(tracks, drivers, sim_cfg, laps, robustness or Robustness(), engine, mujoco,
                       on_drive)
    return [r.metrics() for r in rows.values()]


def _drive_rows(tracks, drivers: dict, sim_cfg: SimConfig, laps: int, robustness: Robustness,
                engine: str, mujoco, on_drive=None) -> dict:
    from linefollow.driving.drive import drive

    cfg = robustness.sim_config(sim_cfg)
    rows = {name: Row(name) for name in drivers}
    for tr in tracks:
        t = robustness.track(tr)
        for name, factory in drivers.items():
            # Lap budget: driving.default_budget_s (each lap at half the base speed, >= 60 s).
            rep = drive(t, factory(), laps=laps, sim_cfg=cfg, engine=engine, mujoco=mujoco)
            rows[name].add(rep)
            if on_drive is not None:
                on_drive(name, tr.name)
    return rows


def _run_settings(tracks, drivers: dict, sim_cfg: SimConfig, laps: int, settings, engine: str,
                  mujoco, on_drive=None):
    """[(setting, metrics rows)] in ``engine``, and its transfer table (None in the core)."""
    results, moved = [], None
    for rb in settings:
        rows = _drive_rows(tracks, drivers, sim_cfg, laps, rb, engine, mujoco, on_drive)
        results.append((rb, [r.metrics() for r in rows.values()]))
        if engine != "core" and rb.label() == "nominal":   # the same drives in the core
            core = _drive_rows(tracks, drivers, sim_cfg, laps, rb, "core", None, on_drive)
            moved = transfer_table(core, rows)
    return results, moved


def transfer_table(core: dict, other: dict) -> list[dict]:
    """Every driver's rows in the core and in another engine (``_drive_rows``): laps, lap times,
    line losses, and the engine's mean lap time as a ratio to the core's (the transfer table)."""
    out = []
    for name in core:
        c, o = core[name].metrics(), other[name].metrics()
        ratio = (o["mean_lap_s"] / c["mean_lap_s"]
                 if o["mean_lap_s"] is not None and c["mean_lap_s"] is not None else None)
        out.append({"driver": name, "laps_requested": c["laps_requested"],
                    "core_laps": c["laps"], "core_mean_lap_s": c["mean_lap_s"],
                    "core_line_lost": c["line_lost"], "laps": o["laps"],
                    "lap_times_s": [round(t, 2) for t in other[name].lap_times],
                    "line_lost": o["line_lost"], "rms_cross_track_mm": o["rms_cross_track_mm"],
                    "ratio_to_core": None if ratio is None else round(ratio, 3)})
    return out


def transfer_markdown(rows: list[dict], engine: str) -> str:
    lines = [f"| driver | core: laps, mean lap | {engine}: laps | {engine}: lap times [s] | "
             f"{engine}: line lost | RMS cross-track [mm] | ratio to core |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        core = f"{r['core_laps']}/{r['laps_requested']}, " + (
            f"{r['core_mean_lap_s']:.2f} s" if r["core_mean_lap_s"] is not None else "-")
        laps = ", ".join(f"{t:.2f}" for t in r["lap_times_s"]) or "-"
        ratio = f"{r['ratio_to_core']:.3f}" if r["ratio_to_core"] is not None else "-"
        lines.append(f"| {r['driver']} | {core} | {r['laps']}/{r['laps_requested']} | {laps} | "
                     f"{r['line_lost']} | {r['rms_cross_track_mm']:.1f} | {ratio} |")
    return "\n".join(lines)


def markdown(rows: list[dict], title: str | None = None) -> str:
    head = ("| driver | laps | mean lap [s] | x limit | x camera-only limit | RMS cross-track [mm] "
            "| smoothness [rad/s/step] | line lost |\n|---|---|---|---|---|---|---|---|")
    lines = [f"**{title}**\n"] if title else []
    lines.append(head)
    for r in rows:
        lap = f"{r['mean_lap_s']:.2f}" if r["mean_lap_s"] is not None else "-"
        ratio = r.get("mean_ratio_to_limit")
        lap += f" | {ratio:.3f}" if ratio is not None else " | -"
        cam = r.get("mean_ratio_to_camera_limit")
        lap += f" | {cam:.3f}" if cam is not None else " | -"
        lines.append(f"| {r['driver']} | {r['laps']}/{r['laps_requested']} | {lap} | "
                     f"{r['rms_cross_track_mm']:.1f} | {r['smoothness']:.3f} | {r['line_lost']} |")
    return "\n".join(lines)


def to_csv(rows: list[dict], extra: dict | None = None) -> str:
    buf = io.StringIO()
    cols = list(extra or {}) + list(rows[0])
    w = csv.DictWriter(buf, fieldnames=cols, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({**(extra or {}), **r})
    return buf.getvalue()


def chart_panels(rows: list[dict]) -> list[tuple[str, list, str]]:
    """compare.png's panels, the columns of compare.md: (title, a value per driver, unit)."""
    return [("laps completed", [r["laps"] / max(r["laps_requested"], 1) * 100 for r in rows], "%"),
            ("mean lap time", [r["mean_lap_s"] or 0 for r in rows], "s"),
            ("x limit", [r.get("mean_ratio_to_limit") or 0 for r in rows],
             "lap time / the track's limit"),
            ("RMS cross-track", [r["rms_cross_track_mm"] for r in rows], "mm"),
            ("smoothness", [r["smoothness"] for r in rows], "rad/s per step"),
            ("line lost", [r["line_lost"] for r in rows], "count")]


def chart(rows: list[dict], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [r["driver"] for r in rows]
    panels = chart_panels(rows)
    fig, axes = plt.subplots(1, len(panels), figsize=(3.0 * len(panels), 3.2))
    colours = ["#4C72B0", "#DD8452", "#55A868", "#C44E52", "#8172B3", "#937860"]
    for ax, (label, vals, unit) in zip(axes, panels):
        bars = ax.bar(names, vals, color=colours[:len(names)])
        ax.bar_label(bars, labels=[f"{v:.3g}" for v in vals], fontsize=8, padding=2)
        ax.margins(y=0.15)             # room for the values above the bars
        ax.set_ylim(bottom=0, top=max(max(vals, default=0) * 1.18, 1))
        ax.set_title(label, fontsize=10)
        ax.set_ylabel(unit, fontsize=8)
        ax.tick_params(axis="x", labelrotation=30, labelsize=8)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# -- command line ------------------------------------------------------------------------------


def add_parser(sub, name: str, help_text: str) -> None:
    from linefollow.options import add_engine_option, add_sim_options

    p = sub.add_parser(name, help=help_text, description=__doc__.split("\n\n")[0])
    where = p.add_mutually_exclusive_group()
    where.add_argument("--track", default=None, metavar="T",
                       help="one track: race_city, race_city_inner, random:SEED (default: race_city)")
    where.add_argument("--suite", type=int_in(1, 10_000), default=None, metavar="N",
                       help=f"N seeded random tracks never used in training (random:{SUITE_SEED}...)")
    p.add_argument("--laps", type=int_in(1, 10_000), default=None,
                   help="laps per track (default: 3 on one track, 1 per suite track)")
    p.add_argument("--hand-speeds", default=DEFAULT_SPEEDS, metavar="B,b,m,s,S",
                   help="hand controller speeds in rad/s (default: the fastest recorded set); "
                        f"{RECORDED_SETS}: one hand driver per recorded Gazebo set, all five")
    p.add_argument("--pid-speed", type=float_in(0.0, 1e4), default=None, metavar="W",
                   help="PID base wheel speed in rad/s (default: --speed, 15)")
    p.add_argument("--q-table", type=Path, action="append", default=None, metavar="FILE",
                   help="a q_table.npy (default: learn race_city, 2000 episodes, --q-seed); "
                        "give it again for more (each a driver named after its folder)")
    p.add_argument("--q-seed", type=seed, default=0, help="seed of that learning (default: 0)")
    p.add_argument("--model", type=Path, action="append", default=None, metavar="FILE",
                   help="a model.pt (train --algo dqn, or --preset race) or a Stable-Baselines3 "
                        ".zip; give it again for more (each a driver named after its algorithm "
                        "and folder); left out without one")
    p.add_argument("--drivers", default="hand,pid,q-table,dqn", metavar="LIST",
                   help="drivers to include (default: all available)")
    g = p.add_argument_group("robustness (off by default)")
    g.add_argument("--line-width", type=float_in(1e-3, 1.0), default=None, metavar="M", help="line width [m]")
    g.add_argument("--contrast", type=float_in(0.0, 1.0), default=1.0, metavar="C",
                   help="line darkness relative to the road, 1 = black (default: 1)")
    g.add_argument("--sweep", action="store_true",
                   help="run every robustness setting at a few levels: a degradation table")
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    p.add_argument("--out", type=out_path, default=None, metavar="DIR",
                   help="write compare.md, compare.csv and compare.png here")
    add_sim_options(p)
    add_engine_option(p)
    p.set_defaults(run=run, _parser=p)


def command_line(args) -> str:
    """The command that reproduces this comparison: every option that differs from its default,
    each value quoted for the shell (``--opt=-1`` for one that starts with a dash)."""
    import argparse

    parser = getattr(args, "_parser", None)
    parts = ["linefollow compare"]
    if parser is None:
        return parts[0]
    for action in parser._actions:
        dest = action.dest
        if dest == "help" or not action.option_strings:
            continue
        v = getattr(args, dest, None)
        if v is None or v == action.default:
            continue
        opt = action.option_strings[0]
        if isinstance(action, argparse.BooleanOptionalAction):   # --x / --no-x
            parts.append(opt if v else action.option_strings[1])
        elif v is True or v is False:    # store_true / store_false: the option itself
            parts.append(opt)
        else:
            parts += [_option(opt, x) for x in (v if isinstance(v, list) else [v])]
    return " ".join(parts)


def _option(opt: str, value) -> str:
    """``--opt value`` as the shell and argparse read it back."""
    import shlex

    text = str(value)
    return f"{opt}={shlex.quote(text)}" if text.startswith("-") else f"{opt} {shlex.quote(text)}"


def _drive_all(args, settings, tracks, which, sim_cfg, laps: int):
    """[(setting, rows)] of every robustness setting and the transfer table (``_run_settings``),
    with a progress line that counts the drives (and says so while the q-table driver is
    learned first)."""
    from linefollow.common.progress import Progress
    from linefollow.options import mujoco_config_from_options

    engines = 1 if args.engine == "core" else 2   # another engine is driven in the core too
    bar = Progress(engines * len(settings) * len(tracks) * max(len(which), 1), "compare")
    done = [0]

    def on_drive(driver: str, track: str) -> None:
        done[0] += 1
        bar.update(done[0], f"{driver} on {track}")

    try:
        if "q-table" in which and args.q_table is None:
            bar.update(0, f"learning the q-table driver first (race_city, --q-seed {args.q_seed})")
        drivers = make_drivers(sim_cfg, args.hand_speeds, args.pid_speed, args.q_table,
                               args.q_seed, args.model, which)
        bar.total = engines * len(settings) * len(tracks) * len(drivers)
        return _run_settings(tracks, drivers, sim_cfg, laps, settings, args.engine,
                             mujoco_config_from_options(args), on_drive)
    finally:
        bar.close()


def run(args) -> int:
    from linefollow.options import sim_config_from_options
    from linefollow.records import rundir
    from linefollow.world.track import load_track

    sim_cfg = sim_config_from_options(args)
    if args.suite is not None:   # --suite and --laps are range-checked by their argparse types
        names = [f"random:{SUITE_SEED + k}" for k in range(args.suite)]
        laps = args.laps or 1
    else:
        names = [args.track or "race_city"]
        laps = args.laps or 3
    tracks = [load_track(n) for n in names]
    which = tuple(w.strip() for w in args.drivers.split(",") if w.strip())
    unknown = [w for w in which if w not in DRIVERS]
    if unknown or not which:
        raise LinefollowError(f"--drivers {args.drivers!r}: choose from {', '.join(DRIVERS)}")
    # Noise, motor gain and latency are the simulator's --sensor-noise, --motor-gain, --latency.
    phys, calibrated = sim_cfg.physics, PhysicsConfig()
    settings = list(SWEEP) if args.sweep else [Robustness(
        args.line_width, args.contrast, phys.sensor_noise, phys.motor_gain,
        phys.latency if phys.latency != calibrated.latency and phys.dynamic else None)]
    # --out is opened (checked, locked) before the drives: a file or a foreign folder costs nothing
    with rundir.optional(args.out) as run_dir:
        results, moved = _drive_all(args, settings, tracks, which, sim_cfg, laps)
        _report(args, results, moved, names, laps, sim_cfg, run_dir)
    if args.out is not None and not args.json:
        print(f"wrote {args.out}/compare.md, compare.csv, compare.png")
    return 0


def _report(args, results, moved, names, laps: int, sim_cfg: SimConfig, run_dir) -> None:
    """The comparison printed (markdown, or JSON with --json) and staged in ``run_dir``."""
    where = names[0] if len(names) == 1 else f"{len(names)}-track suite (random:{SUITE_SEED}..)"
    sim_label = "kinematic (--ideal)" if not sim_cfg.physics.dynamic else "calibrated simulator"
    if args.engine != "core":
        sim_label = f"{args.engine} engine"
    if args.json:
        print(json.dumps({"tracks": names, "laps_per_track": laps, "sim": sim_label,
                          **({"engine": args.engine} if args.engine != "core" else {}),
                          "physics": dataclasses.asdict(sim_cfg.physics),
                          "results": [{"setting": rb.label(), "rows": rows}
                                      for rb, rows in results],
                          **({"transfer": moved} if moved is not None else {})}, indent=2))
    md = []
    for rb, rows in results:
        title = f"{where}, {laps} lap(s) per track, {sim_label}, {rb.label()}"
        md.append(markdown(rows, title))
    if moved is not None:
        md.append(f"**{where}, {laps} lap(s): trained in the core, driven in {args.engine}**\n\n"
                  + transfer_markdown(moved, args.engine))
    text = "\n\n".join(md) + f"\n\ncommand: `{command_line(args)}`\n"
    if not args.json:
        print(text, end="")
    if run_dir is not None:
        run_dir.write_text("compare.md", text)
        run_dir.write_text("compare.csv", "".join(
            to_csv(rows, {"setting": rb.label()}) if i == 0 else
            to_csv(rows, {"setting": rb.label()}).split("\n", 1)[1]
            for i, (rb, rows) in enumerate(results)))
        chart(results[0][1], run_dir.path("compare.png"),
              f"{where}, {sim_label}, {results[0][0].label()}")
