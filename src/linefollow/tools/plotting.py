"""PNG plots of a run folder: learning curve, Q-matrix heatmap, driven trajectory on the map."""

from __future__ import annotations

import contextlib
import csv
import json
import os
from pathlib import Path

import numpy as np

from linefollow.common.atomic import temp_beside
from linefollow.common.errors import LinefollowError, not_a
from linefollow.common.extras import install_hint
from linefollow.world.track import LINE_BLACK


def _pyplot():
    try:
        import matplotlib
    except ImportError as exc:
        raise LinefollowError("plotting needs matplotlib: " + install_hint("plot")) from exc
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _read_csv(path: Path) -> dict[str, np.ndarray]:
    """Column name -> values; {} when the file is missing or has no complete row."""
    if not path.is_file():
        return {}
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            # a row cut short (a run still writing, or killed while writing) is left out
            rows = [r for r in csv.DictReader(fh) if None not in r.values() and None not in r]
    except UnicodeDecodeError:
        raise LinefollowError(f"{path}: not a CSV file of linefollow's (not UTF-8 text)") from None
    if not rows:
        return {}
    out = {}
    for k in rows[0]:
        try:
            out[k] = np.array([float(r[k]) for r in rows])
        except ValueError:
            out[k] = np.array([r[k] for r in rows])
    return out


# Larger than any step count, return, distance or time a run writes; matplotlib's axes fail on
# inf and NaN, and its ticks near 1e308 (the span between two limits overflows).
MAX_VALUE = 1e15


def _numbers(table: dict[str, np.ndarray], path: Path, names) -> None:
    """Raise one line unless every column of ``names`` is in ``table`` and holds finite numbers
    of at most ``MAX_VALUE``."""
    for name in names:
        if name not in table:
            raise LinefollowError(f"{path}: no column {name!r} (it has: {', '.join(table)})")
        if table[name].dtype.kind != "f":
            text = str(next(v for v in table[name] if not _is_number(v)))
            raise LinefollowError(f"{path}: column {name!r} holds text ({text!r}), not numbers")
        bad = np.flatnonzero(~(np.abs(table[name]) <= MAX_VALUE))   # NaN compares False
        if bad.size:
            raise LinefollowError(f"{path}: column {name!r} holds {float(table[name][bad[0]])!r}"
                                  f", not a finite number of at most {MAX_VALUE:.0e}")


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _smooth(v: np.ndarray, k: int) -> np.ndarray:
    k = max(1, min(k, len(v)))
    return np.convolve(v, np.ones(k) / k, mode="valid")


NUMBER, NUMBERS = "a finite number", "a list of finite numbers"
# What plot reads of a run's JSON files (key paths), and what each must be when it is there.
JSON_FIELDS = {
    "records.json": {("algo",): str, ("steps",): NUMBER, ("greedy",): dict,
                     ("greedy", "laps_completed"): NUMBER, ("greedy", "laps_requested"): NUMBER,
                     ("greedy", "lap_times_s"): NUMBERS,
                     ("greedy", "lap_ratios_to_limit"): NUMBERS,
                     ("greedy", "mean_speed_m_per_s"): NUMBER},
    "config.json": {("algo",): str, ("track",): str, ("scale",): NUMBER, ("sim",): dict,
                    ("sim", "reward"): dict, ("sim", "reward", "reward"): str,
                    ("sim", "reward", "lost_penalty"): NUMBER, ("sim", "camera"): dict,
                    ("sim", "camera", "rate"): NUMBER},
    "drive_config.json": {("track",): str, ("policy",): str},
    "drive.json": {("lap_times_s",): NUMBERS, ("lap_ratios_to_limit",): NUMBERS,
                   ("mean_speed_m_per_s",): NUMBER},
}
_KIND_WORDS = {dict: "a JSON object", str: "a string"}


def _read_json(path: Path) -> dict:
    """A run's JSON file, what plot reads of it checked (``JSON_FIELDS``); {} when missing."""
    if not path.exists():
        return {}
    try:
        d = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise LinefollowError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    except ValueError as exc:   # not JSON, or not UTF-8 text
        raise LinefollowError(f"{path}: not a JSON file of linefollow's ({exc})") from None
    if not isinstance(d, dict):
        raise LinefollowError(f"{path}: holds {_shown(d)}, not a JSON object")
    for keys, kind in JSON_FIELDS.get(path.name, {}).items():
        _check_field(d, path, keys, kind)
    for laps, where in ((d, ""), (d.get("greedy"), "greedy.")):
        if isinstance(laps, dict) and len(laps.get("lap_ratios_to_limit") or []) \
                not in (0, len(laps.get("lap_times_s") or [])):
            raise LinefollowError(f"{path}: {where}lap_ratios_to_limit and {where}lap_times_s "
                                  "have different lengths")
    return d


def _check_field(d: dict, path: Path, keys: tuple, kind) -> None:
    """One line unless ``d[keys[0]][keys[1]]...`` is of ``kind``, or absent (or null); its
    parents come first in ``JSON_FIELDS``, so they are objects."""
    value = d
    for key in keys:
        if value.get(key) is None:
            return
        value = value[key]
    if kind == NUMBER:
        good = _finite(value)
    elif kind == NUMBERS:
        good = isinstance(value, list) and all(_finite(v) for v in value)
    else:
        good = isinstance(value, kind)
    if not good:
        raise LinefollowError(f"{path}: {'.'.join(keys)} is {_shown(value)}, not "
                              f"{_KIND_WORDS.get(kind, kind)}")


def _finite(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and abs(v) <= MAX_VALUE


def _shown(value) -> str:
    text = json.dumps(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _return_unit(config: dict) -> str:
    """The return axis's label: what a reward is in the run's reward mode."""
    reward = (config.get("sim") or {}).get("reward") or {}
    if reward.get("reward") == "progress":
        return ("return [m along the line, minus "
                f"{reward.get('lost_penalty', '?')} when the line is lost]")
    return "return [reward points: the original's table per line state, -1000 lost]"


def _steps_axis(ax, label: str) -> None:
    from matplotlib.ticker import FuncFormatter, MaxNLocator

    ax.xaxis.set_major_locator(MaxNLocator(5))        # 175,000,000: room for each label
    ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:,.0f}"))
    ax.set_xlabel(label)


def read_run(run_dir: Path) -> dict:
    """Every file of ``run_dir`` that plot reads, checked before anything is drawn (one error
    line naming the file and what is wrong); a missing file gives {} (the Q-table: None)."""
    from linefollow.learners.qtable import QTable

    files = {name.split(".")[0]: _read_json(run_dir / name) for name in JSON_FIELDS}
    files["episodes"] = ep = _read_csv(run_dir / "episodes.csv")
    if ep:
        cem = _algo(files) in RACING_POLICIES
        _numbers(ep, run_dir / "episodes.csv", ("ret", "step" if "step" in ep else "steps")
                 + (("progress_m", "steps") if cem else ("laps",))
                 + (("epsilon",) if "epsilon" in ep else ()))
    files["trajectory"] = tr = _read_csv(run_dir / "trajectory.csv")
    if tr:
        _numbers(tr, run_dir / "trajectory.csv", ("t", "x", "y", "yaw", "state"))
        if len(tr["t"]) < 2:
            raise LinefollowError(f"{run_dir / 'trajectory.csv'}: one row; a driven path has "
                                  "at least two")
        files["track"] = _run_track(run_dir, files)
    q_path = run_dir / "q_table.npy"
    files["q_table"] = QTable.load(q_path) if q_path.is_file() else None
    return files


def _algo(files: dict):
    return files["records"].get("algo") or files["config"].get("algo")


def _save(fig, path: Path, plt, staged: list | None = None) -> Path:
    """``fig`` as the PNG ``path``, written to a temporary file beside it and renamed over it, so
    that a full disk leaves the old file whole; one error line naming ``path`` on failure.
    ``staged``: the temporary is left there and listed as (temporary, path) for the caller to
    rename (``plot_run``: all of a run's plots or none)."""
    try:
        tmp = _png_beside(fig, path)
    finally:
        plt.close(fig)
    if staged is None:
        _rename(tmp, path)
    else:
        staged.append((tmp, path))
    return path


def _png_beside(fig, path: Path) -> Path:
    """A new temporary file beside ``path`` holding ``fig`` as a PNG (removed on failure)."""
    tmp = None
    try:
        tmp = temp_beside(path)
        fig.savefig(tmp, dpi=110, format="png")
    except BaseException as exc:
        if tmp is not None:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        if isinstance(exc, OSError):
            raise LinefollowError(f"cannot write {path}: {exc.strerror or exc}") from None
        raise
    return tmp


def _rename(tmp: Path, path: Path) -> None:
    try:
        os.replace(tmp, path)
    except OSError as exc:   # e.g. a folder of that name
        raise LinefollowError(f"cannot write {path}: {exc.strerror or exc}") from None


def plot_learning_curve(run_dir: Path, plt, files: dict | None = None,
                        staged: list | None = None) -> Path | None:
    """Return and laps per episode over environment steps (every learner's episodes.csv); for
    the racing driver (CEM) one row per generation: its candidates' mean return, distance and
    speed, and the search's standard deviation; the greedy drive after learning, when the run
    recorded one (records.json ``greedy``). ``files``: ``read_run``'s; ``staged``: ``_save``'s."""
    files = files or read_run(run_dir)
    ep = files["episodes"]
    if not ep:
        return None
    records, config = files["records"], files["config"]
    algo = _algo(files)
    cem = algo in RACING_POLICIES     # one row per generation (CEM) or rollout (PPO), not episode
    group = "rollout" if algo == "ppo" else "generation"
    # x: environment steps when the episode ended (older CSVs: the running sum of steps)
    x = ep["step"] if "step" in ep else np.cumsum(ep["steps"])
    k = int(min(100, max(1, len(x) // 10)))
    rows = 3 if cem else 2
    fig, axes = plt.subplots(rows, 1, figsize=(8, 2.6 * rows + 1), sharex=True,
                             gridspec_kw={"height_ratios": [3, 2, 2][:rows]})
    top = axes[0]
    what = ("an episode" if not cem else "a rollout's episodes, their mean" if algo == "ppo"
            else "a generation's mean over its candidates")
    top.plot(x, ep["ret"], ".", ms=2 if not cem else 4, alpha=0.25 if not cem else 0.6,
             color="tab:blue", label=f"return of {what}")
    top.plot(x[k - 1:], _smooth(ep["ret"], k), color="tab:blue", lw=2,
             label=f"mean of the last {k}")
    top.set_ylabel(_return_unit(config), fontsize=8)
    top.legend(loc="best", fontsize=8, framealpha=0.7)
    top.grid(alpha=0.3)
    if cem:
        _cem_panels(axes[1], axes[2], x, ep, config, algo)
    else:
        _laps_panel(axes[1], x, ep, k)
    _greedy_note(axes[-1], records, float(x[-1]), cem)
    _steps_axis(axes[-1], "robot steps simulated, every candidate's (one per camera frame)"
                if algo == "cem" else "environment steps, all robots' (one per camera frame)"
                if cem else "environment steps (one per camera frame)")
    unit = f"{group}s" if cem else "episodes"
    steps = int(records.get("steps") or x[-1])
    title = f"Learning curve: {run_dir.name} ({len(x):,} {unit}, {steps:,} steps)"
    if _wall_axis(top, records) is not None:
        title += ", top axis: learning wall time"
    top.set_title(title, fontsize=10)
    fig.tight_layout()
    return _save(fig, run_dir / "learning_curve.png", plt, staged)


def _laps_panel(ax, x, ep, k: int) -> None:
    """Laps per episode (its mean over ``k``) and the exploration epsilon on the right."""
    ax.plot(x[k - 1:], _smooth(ep["laps"], k), color="tab:green", lw=2,
            label=f"laps per episode (exploring), mean of {k}")
    ax.set_ylabel("laps per episode", color="tab:green")
    ax.set_ylim(bottom=0, top=max(1.0, float(ep["laps"].max()) * 1.15))
    ax.grid(alpha=0.3)
    if "epsilon" in ep:
        eps = ax.twinx()
        eps.plot(x, ep["epsilon"], color="tab:orange", lw=1)
        eps.set_ylabel("exploration epsilon", color="tab:orange")
        eps.set_ylim(0, 1.05)


def _cem_panels(dist, speed, x, ep, config: dict, algo: str = "cem") -> None:
    """The racing drivers' generations (CEM) or rollouts (PPO): mean distance along the line per
    episode with the search's (CEM) or the policy's (PPO) standard deviation on the right; the
    mean speed along the line."""
    dist.plot(x, ep["progress_m"], color="tab:green", lw=1.5,
              label="distance along the line per episode ("
              + ("episodes' mean" if algo == "ppo" else "candidates' mean") + ")")
    dist.set_ylabel("distance [m]", color="tab:green")
    dist.set_ylim(bottom=0)
    dist.grid(alpha=0.3)
    if "epsilon" in ep:          # CEM's episodes.csv keeps its search's sigma there, PPO its std
        sd = dist.twinx()
        sd.plot(x, ep["epsilon"], color="tab:orange", lw=1)
        sd.set_ylabel("action std. dev. (normalised wheels)" if algo == "ppo"
                      else "search std. dev. (mean over weights)", color="tab:orange", fontsize=8)
        sd.set_ylim(bottom=0)
    rate = float(((config.get("sim") or {}).get("camera") or {}).get("rate") or 14.0)
    v = ep["progress_m"] / np.maximum(ep["steps"] / rate, 1e-9)
    speed.plot(x, v, color="tab:red", lw=1.5, label="mean speed along the line per episode")
    speed.set_ylabel("speed [m/s]", color="tab:red")
    speed.set_ylim(bottom=0)
    speed.grid(alpha=0.3)


def _greedy_note(ax, records: dict, x_end: float, cem: bool) -> None:
    """The greedy drive after learning (records.json ``greedy``): a star at the last step (its
    laps on the laps panel, its mean speed on the racing driver's speed panel) and the panel's
    title."""
    g = records.get("greedy")
    if not isinstance(g, dict) or g.get("laps_completed") is None:
        return
    from linefollow.tools.greedy import curve_label

    y = g.get("mean_speed_m_per_s") or 0.0 if cem else g["laps_completed"]
    ax.plot([x_end], [y], "*", color="black", ms=14, zorder=6,
            label="greedy drive after learning")
    lo, hi = ax.get_ylim()
    ax.set_ylim(lo, max(hi, 1.15 * y))
    ax.legend(loc="lower right", fontsize=8, framealpha=0.7)
    ax.set_title(curve_label(g) + (f", {y:.3f} m/s" if cem else ""), fontsize=9, loc="left")


def _wall_axis(ax, records: dict):
    """A top x axis in seconds of learning wall time, from the (steps, wall s) points a DQN run
    keeps in records.json (``wall_curve``); None for runs without them (or unusable ones)."""
    try:
        steps, wall = np.asarray(records.get("wall_curve"), dtype=float).reshape(-1, 2).T
    except (TypeError, ValueError):
        return None
    if len(steps) < 2 or not (np.abs([steps, wall]) <= MAX_VALUE).all() \
            or (np.diff(steps) <= 0).any() or (np.diff(wall) < 0).any():
        return None
    sec = ax.secondary_xaxis("top", functions=(lambda s: np.interp(s, steps, wall),
                                               lambda w: np.interp(w, wall, steps)))
    sec.set_xlabel("learning wall time [s]")
    return sec


def plot_q_table(run_dir: Path, plt, files: dict | None = None,
                 staged: list | None = None) -> Path | None:
    from linefollow.world.actions import ACTION_NAMES, NUM_ACTIONS
    from linefollow.world.perception import STATE_NAMES

    table = (files or read_run(run_dir))["q_table"]
    if table is None:
        return None
    q = table.q
    fig, ax = plt.subplots(figsize=(8, 5))
    shown = np.sign(q) * np.log10(1 + np.abs(q))   # -1000 would drown the rest on a linear scale
    im = ax.imshow(shown, cmap="viridis", aspect="auto")
    ax.set_xticks(range(NUM_ACTIONS), ACTION_NAMES[:NUM_ACTIONS], rotation=30, ha="right")
    ax.set_yticks(range(len(STATE_NAMES)), [f"{i} {n}" for i, n in enumerate(STATE_NAMES)])
    for s in range(q.shape[0]):
        best = int(np.argmax(q[s])) if s < 7 else -1
        for a in range(q.shape[1]):
            ax.text(a, s, f"{q[s, a]:.1f}" + ("*" if a == best else ""), ha="center",
                    va="center", fontsize=7, color="white" if shown[s, a] < shown.mean() else "black")
    fig.colorbar(im, ax=ax, label="sign(Q) log10(1 + |Q|)")
    ax.set_title("Q-matrix (* = greedy action)")
    fig.tight_layout()
    return _save(fig, run_dir / "q_table.png", plt, staged)


def _draw_track(ax, track, plt, arrows: int = 12, every_start: bool = False) -> None:
    """The floor (faint), the line on top of it, arrows in the driving direction, the start
    (``every_start``: every start pose, numbered in the track's order)."""
    ax.imshow(track.floor.image, cmap="gray", vmin=0, vmax=255, extent=track.floor.extent,
              alpha=0.35)
    pts = track.line.points
    ax.plot(pts[:, 0], pts[:, 1], "-", color="black", lw=0.8, label="the line", zorder=3)
    s = np.linspace(0, track.length, arrows, endpoint=False) + track.length / (2 * arrows)
    xy, yaw = track.line.point_at(s)
    size = 0.04 * max(np.ptp(pts[:, 0]), np.ptp(pts[:, 1]))   # arrow length: 4 % of the map
    ax.quiver(xy[:, 0], xy[:, 1], np.cos(yaw), np.sin(yaw), angles="xy", scale_units="xy",
              scale=1 / size, color="tab:blue", width=0.006, headwidth=4, headlength=4,
              headaxislength=3.5, zorder=4)
    poses = track.start_poses if every_start else track.start_poses[:1]
    for i, p in enumerate(poses):
        first = i == 0
        colour = "tab:green" if first else "tab:olive"
        ax.plot([p.x], [p.y], "o", color=colour, ms=8 if first else 6, zorder=5,
                label="start" if first else ("other start poses (--random-start)" if i == 1
                                             else None))
        ax.annotate("", xy=(p.x + 1.5 * size * np.cos(p.yaw), p.y + 1.5 * size * np.sin(p.yaw)),
                    xytext=(p.x, p.y),
                    arrowprops={"arrowstyle": "->", "color": colour, "lw": 2}, zorder=5)
        if every_start:
            ax.annotate(str(i), (p.x, p.y), textcoords="offset points", xytext=(6, 6),
                        fontsize=8, color=colour, zorder=6)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal")


def _run_track(run_dir: Path, files: dict):
    """The track the run drove (drive_config.json), with the training's scale for a drawing;
    one line naming the file when it cannot be loaded."""
    from linefollow.world.track import load_track

    track_name, scale = files["drive_config"].get("track") or "race_city", None
    source = run_dir / "drive_config.json"
    c = files["config"]
    if c.get("track") and Path(c["track"]).name == track_name:
        track_name, scale, source = c["track"], c.get("scale"), run_dir / "config.json"
    try:
        return load_track(track_name, scale)
    except LinefollowError as exc:
        raise LinefollowError(f"{source}: its track: {exc}") from None


# Drivers whose path is coloured by speed (a racer is judged by its speed along the lap); the
# others by their cross-track error.
RACING_POLICIES = ("cem", "ppo")
RESET_JUMP_M = 0.5           # a step longer than this is a reset to the start, not driven


def _speeds(tr: dict) -> np.ndarray:
    """Speed [m/s] over each trajectory step (0 across a reset)."""
    d = np.hypot(np.diff(tr["x"]), np.diff(tr["y"]))
    dt = np.maximum(np.diff(tr["t"]), 1e-9)
    return np.where(d < RESET_JUMP_M, d / dt, 0.0)


def plot_trajectory(run_dir: Path, plt, files: dict | None = None,
                    staged: list | None = None) -> Path | None:
    """The driven path under the line, coloured by its cross-track error (a racing driver's: by
    its speed); beside it the error (the racer's speed) over time, with the lap times."""
    from matplotlib.collections import LineCollection

    from linefollow.driving.drive import along_line

    files = files or read_run(run_dir)
    tr = files["trajectory"]
    if not tr:
        return None
    track = files["track"]
    drive_cfg, report = files["drive_config"], files["drive"]
    racing = drive_cfg.get("policy") in RACING_POLICIES
    rows = list(zip(tr["t"], tr["x"], tr["y"], tr["yaw"], tr["state"]))
    cross, laps = along_line(track, rows)
    cross_mm = 1000 * cross
    fig, (ax, side) = plt.subplots(1, 2, figsize=(13, 6), gridspec_kw={"width_ratios": [1, 1]})
    _draw_track(ax, track, plt)
    xy = np.stack([tr["x"], tr["y"]], axis=1)
    segs = np.stack([xy[:-1], xy[1:]], axis=1)
    keep = np.hypot(*(segs[:, 1] - segs[:, 0]).T) < RESET_JUMP_M   # no stroke across a reset
    if racing:
        value, label, cmap = _speeds(tr), "speed [m/s]", "viridis"
        lo, hi = 0.0, max(float(value.max()), 0.1)
    else:
        value, label, cmap = np.abs(cross_mm[1:]), "|cross-track error| [mm]", "plasma"
        lo, hi = 0.0, max(float(np.percentile(np.abs(cross_mm), 99)), 5.0)
    lc = LineCollection(segs[keep], cmap=cmap, norm=plt.Normalize(lo, hi), lw=4, zorder=2,
                        alpha=0.9)
    lc.set_array(value[keep])
    ax.add_collection(lc)
    fig.colorbar(lc, ax=ax, shrink=0.7, label=label)
    lost = tr["state"] == 7
    if lost.any():
        ax.plot(tr["x"][lost], tr["y"][lost], "x", color="red", ms=8, zorder=6, label="line lost")
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title(f"Driven path on {track.name} (arrows: driving direction)")
    if racing:
        _speed_panel(side, tr, laps, report)
    else:
        _error_panel(side, tr, cross_mm, laps, report)
    fig.tight_layout()
    return _save(fig, run_dir / "trajectory.png", plt, staged)


def _lap_text(report: dict) -> str:
    """The drive's lap times (drive.json), e.g. "laps 31.20, 30.95 s (1.005 x limit)"."""
    times = report.get("lap_times_s") or []
    if not times:
        return "no whole lap"
    ratios = report.get("lap_ratios_to_limit") or []
    text = "laps " + ", ".join(f"{t:.2f}" for t in times) + " s"
    return text + (f" (mean {sum(ratios) / len(ratios):.3f} x limit)" if ratios else "")


def _lap_marks(ax, tr: dict, laps: np.ndarray) -> None:
    """Dashed lines where a lap ended (whole laps since the last reset went up)."""
    for t in tr["t"][1:][np.diff(laps) > 0]:
        ax.axvline(t, color="gray", ls="--", lw=0.8)


def _error_panel(ax, tr: dict, cross_mm: np.ndarray, laps: np.ndarray, report: dict) -> None:
    ax.plot(tr["t"], cross_mm, color="tab:purple", lw=0.8)
    ax.axhline(0, color="black", lw=0.8)
    _lap_marks(ax, tr, laps)
    ax.set_xlabel("time [s] (dashed: a lap ends)")
    ax.set_ylabel("cross-track error [mm] (left of the line > 0)")
    rms = float(np.sqrt(np.mean(cross_mm ** 2)))
    ax.set_title(f"Distance to the line: RMS {rms:.1f} mm, max {np.abs(cross_mm).max():.0f} mm; "
                 f"{_lap_text(report)}", fontsize=9)
    ax.grid(alpha=0.3)


def _speed_panel(ax, tr: dict, laps: np.ndarray, report: dict) -> None:
    v = _speeds(tr)
    ax.plot(tr["t"][1:], v, color="tab:green", lw=0.8)
    _lap_marks(ax, tr, laps)
    ax.set_xlabel("time [s] (dashed: a lap ends)")
    ax.set_ylabel("speed [m/s]")
    ax.set_ylim(bottom=0)
    mean = report.get("mean_speed_m_per_s")
    ax.set_title(f"Speed: mean {float(v.mean()) if mean is None else mean:.2f} m/s, "
                 f"max {v.max():.2f} m/s; {_lap_text(report)}", fontsize=9)
    ax.grid(alpha=0.3)


def other_line_note(track) -> str:
    """What the floor's second black line is, for a track whose floor has two (race_city)."""
    bands = track.bands
    lines = sum(1 for *_, grey in bands.bands if grey == LINE_BLACK) if bands is not None else 0
    if lines < 2:
        return ""
    other = "race_city_inner" if track.name == "race_city" else "race_city"
    return (f"the floor's other line (faint grey) is {other}'s: this track follows the black line "
            "drawn on top")


def plot_track(track, out: str | Path) -> Path:
    """A track as a map: axes in metres, the line, its direction and the start pose."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 8))
    _draw_track(ax, track, plt, every_start=True)
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title(f"{track.name}: line {track.length:.2f} m, {1000 * track.line_width:.0f} mm "
                 f"wide, {len(track.start_poses)} start pose(s) (arrows: driving direction)",
                 fontsize=10)
    note = other_line_note(track)
    if note:
        fig.text(0.5, 0.01, note, ha="center", fontsize=8, color="dimgray")
    fig.tight_layout(rect=(0, 0.025 if note else 0, 1, 1))
    return _save(fig, Path(out), plt)


# What ``plot_run`` draws, in order, with the words of its progress line.
RUN_PLOTS = (("learning curve", plot_learning_curve), ("Q-table", plot_q_table),
             ("trajectory", plot_trajectory))
RUN_FILES = ("episodes.csv", "q_table.npy", "trajectory.csv")   # what they read


def plot_run(run_dir: str | Path, progress: bool = False) -> list[Path]:
    """Every plot of ``run_dir`` that its files allow; ``progress``: a progress line on stderr
    (matplotlib's import and a trajectory's figure take seconds each)."""
    from linefollow.common.progress import Progress

    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise LinefollowError(not_a(run_dir, "run folder"))
    nothing = f"{run_dir}: nothing to plot (no {', '.join(RUN_FILES[:-1])} or {RUN_FILES[-1]})"
    if not any((run_dir / name).is_file() for name in RUN_FILES):
        raise LinefollowError(nothing)   # said before matplotlib's import and a progress line
    files = read_run(run_dir)   # every file checked before matplotlib's import and any figure
    bar = Progress(len(RUN_PLOTS), f"plot {run_dir}", text="loading matplotlib") \
        if progress else None
    written, staged = [], []
    try:
        plt = _pyplot()
        for k, (what, plot) in enumerate(RUN_PLOTS):
            if bar is not None:
                bar.update(k, what)
            written.append(plot(run_dir, plt, files, staged))
        for tmp, path in staged:     # all the new plots or, when one failed, none of them
            _rename(tmp, path)
        if bar is not None:
            bar.update(len(RUN_PLOTS), "done")
    finally:
        if bar is not None:
            bar.close()
        for tmp, _ in staged:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
    written = [p for p in written if p is not None]
    if not written:
        raise LinefollowError(nothing)
    return written


def limit_chart(prof, info: dict, path: Path) -> None:
    """The speed profile of ``limit --out`` (``driving.limit.Profile``) as a PNG."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(9, 3.4))
    ax.plot(prof.s, np.minimum(prof.v_max, prof.top_speed * 1.05), color="#bbbbbb", lw=1,
            label="corner limit sqrt(mu g / kappa), capped at the top speed")
    ax.plot(prof.s, prof.v, color="#C44E52", lw=1.6, label="speed profile")
    ax.set_xlabel("distance along the lap [m]")
    ax.set_ylabel("speed [m/s]")
    circle = ", friction circle" if info["friction_circle"] else ""
    ax.set_title(f"{info['track']}: limit {info['limit_lap_s']:.2f} s per lap at "
                 f"{info['max_wheel_speed']:g} rad/s{circle}", fontsize=10)
    ax.set_ylim(0, prof.top_speed * 1.15)
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
