"""What a sweep found: DIR/summary.json, summary.csv, summary.png and the printed best configuration.

Built from the trial folders alone (``trial.json``, ``drive.json``, ``records.json``), so a
resumed sweep summarises the trials of every session, and rerunning one trial checks its row.
"""

from __future__ import annotations

import csv
import io
import json
import statistics
from pathlib import Path

from linefollow.sweeps.trials import read_json


def _trial_row(folder: Path, t: dict, eval_laps: int) -> dict:
    d = folder / "trials" / t["trial"]
    info, drive = read_json(d / "trial.json"), read_json(d / "drive.json")
    status = "not run" if not info else ("finished" if info.get("exit") == 0 else "failed")
    return {"trial": t["trial"], "seed": t["seed"], "track": t["track"], "dir": str(d),
            "status": status, "exit": info.get("exit"), "error": info.get("error", ""),
            "laps": drive.get("laps_completed"), "laps_requested": eval_laps,
            "lap_times_s": drive.get("lap_times_s", []), "line_lost": drive.get("line_lost"),
            "rms_cross_track_mm": drive.get("rms_cross_track_mm"),
            "learning_time_s": info.get("learning_time_s"), "trial_time_s": info.get("trial_time_s"),
            "node_id": info.get("node_id"), "node_ip": info.get("node_ip"),
            "host": info.get("host"), "finished_at": info.get("finished_at")}


def _spread(values: list) -> dict:
    vals = [float(v) for v in values if v is not None]
    if not vals:
        return {"mean": None, "std": None, "min": None, "max": None}
    return {"mean": round(statistics.fmean(vals), 4),
            "std": round(statistics.pstdev(vals), 4) if len(vals) > 1 else 0.0,
            "min": round(min(vals), 4), "max": round(max(vals), 4)}


def _config_entry(cfg: dict, rows: list[dict], plan: dict) -> dict:
    done = [r for r in rows if r["status"] == "finished"]
    lap_times = [sum(r["lap_times_s"]) / len(r["lap_times_s"]) for r in done if r["lap_times_s"]]
    return {"index": cfg["index"], "params": cfg["params"], "seeds": plan["seeds"],
            "tracks": plan["tracks"], "trials": rows, "finished": len(done),
            "lap_fraction": round(sum(1 for r in done if r["laps"]) / len(done), 4) if done else None,
            "all_laps_fraction": round(sum(1 for r in done if r["laps"] == r["laps_requested"])
                                       / len(done), 4) if done else None,
            "laps": _spread([r["laps"] for r in done]), "lap_time_s": _spread(lap_times),
            "line_lost": _spread([r["line_lost"] for r in done]),
            "rms_cross_track_mm": _spread([r["rms_cross_track_mm"] for r in done]),
            "learning_time_s": _spread([r["learning_time_s"] for r in done])}


def best(configs: list[dict]) -> dict | None:
    """Most (seed, track) pairs that lap, then most laps, then the shortest mean lap."""
    scored = [c for c in configs if c["finished"]]
    if not scored:
        return None
    return max(scored, key=lambda c: (c["lap_fraction"], c["laps"]["mean"],
                                      -(c["lap_time_s"]["mean"] or 1e9)))


def ray_figures(rows: list[dict], stats: dict, started: float) -> dict:
    """Throughput and Ray's overhead per trial in this session: the slots' wall time not spent
    inside trials (training + evaluation), per trial run now."""
    now = [r for r in rows if r["finished_at"] and r["finished_at"] >= started]
    inside = sum(r["trial_time_s"] or 0.0 for r in now)
    wall, slots = stats["wall_time_s"], min(stats["slots"], max(stats["tune_trials"], 1))
    out = {**stats, "trials_run": len(now), "trial_time_sum_s": round(inside, 3),
           "trials_per_minute": round(60 * len(now) / wall, 2) if wall and now else None,
           "nodes_used": len({r["node_id"] for r in now})}
    if now:
        per = (wall * slots - inside) / len(now)
        out["overhead_per_trial_s"] = round(per, 4)
        out["overhead_fraction"] = round(per / (inside / len(now)), 4) if inside else None
    return out


def write(folder: Path, plan: dict, stats: dict, started: float) -> dict:
    rows = [_trial_row(folder, t, plan["eval_laps"]) for t in plan["trials"]]
    configs = [_config_entry(c, [r for r, t in zip(rows, plan["trials"]) if t["config"] == c["index"]],
                             plan) for c in plan["configs"]]
    top = best(configs)
    summary = {"algo": plan["algo"], "trials": len(rows),
               "finished": sum(r["status"] == "finished" for r in rows),
               "failed": sum(r["status"] == "failed" for r in rows),
               "best": None if top is None else {"index": top["index"], "params": top["params"]},
               "ray": ray_figures(rows, stats, started), "configs": configs}
    (folder / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    (folder / "summary.csv").write_text(_csv(configs))
    _plot(folder / "summary.png", configs, plan)
    return summary


def _csv(configs: list[dict]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["config", "params", "trial", "seed", "track", "status", "laps", "lap_times_s",
                "line_lost", "rms_cross_track_mm", "learning_time_s", "node_id", "node_ip"])
    for c in configs:
        params = " ".join(f"{k}={v}" for k, v in c["params"].items())
        for r in c["trials"]:
            w.writerow([c["index"], params, r["trial"], r["seed"], r["track"], r["status"], r["laps"],
                        " ".join(f"{t:.3f}" for t in r["lap_times_s"]), r["line_lost"],
                        r["rms_cross_track_mm"], r["learning_time_s"], r["node_id"], r["node_ip"]])
    return buf.getvalue()


def _plot(path: Path, configs: list[dict], plan: dict) -> None:
    """A heatmap of the lap fraction for a two-option grid, else one bar per configuration."""
    try:
        from linefollow.tools.plotting import _pyplot

        plt = _pyplot()
    except Exception:   # matplotlib is an extra: the JSON and CSV are the results
        return
    import numpy as np

    names = list(configs[0]["params"]) if configs else []
    frac = [c["lap_fraction"] if c["lap_fraction"] is not None else np.nan for c in configs]
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    rows_v = sorted({c["params"][names[0]] for c in configs}, key=str) if len(names) == 2 else []
    cols_v = sorted({c["params"][names[1]] for c in configs}, key=str) if len(names) == 2 else []
    if len(names) == 2 and len(rows_v) * len(cols_v) == len(configs):
        grid = np.full((len(rows_v), len(cols_v)), np.nan)
        for c, f in zip(configs, frac):
            grid[rows_v.index(c["params"][names[0]]), cols_v.index(c["params"][names[1]])] = f
        im = ax.imshow(grid, vmin=0, vmax=1, cmap="viridis", origin="lower")
        ax.set_xticks(range(len(cols_v)), [str(v) for v in cols_v])
        ax.set_yticks(range(len(rows_v)), [str(v) for v in rows_v])
        ax.set_xlabel(names[1])
        ax.set_ylabel(names[0])
        for (i, j), f in np.ndenumerate(grid):
            ax.text(j, i, f"{f:.2f}", ha="center", va="center", color="w")
        fig.colorbar(im, label="fraction of (seed, track) trials that lap")
    else:
        labels = [" ".join(f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}"
                           for k, v in c["params"].items()) or "defaults" for c in configs]
        ax.bar(range(len(configs)), frac)
        ax.set_xticks(range(len(configs)), labels, rotation=60, ha="right", fontsize=7)
        ax.set_ylim(0, 1)
        ax.set_ylabel("fraction of (seed, track) trials that lap")
    ax.set_title(f"{plan['algo']}: {len(plan['seeds'])} seeds x {len(plan['tracks'])} tracks")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def report(summary: dict, folder: Path) -> None:
    """The table of configurations, the best one and Ray's figures, on stdout."""
    for c in summary["configs"]:
        params = " ".join(f"{k}={v}" for k, v in c["params"].items()) or "(defaults)"
        if not c["finished"]:
            print(f"  c{c['index']:03d} {params}: no trial finished")
            continue
        lt = c["lap_time_s"]["mean"]
        print(f"  c{c['index']:03d} {params}: {c['lap_fraction']:.0%} of {c['finished']} trials lap, "
              f"laps {c['laps']['mean']:.2f} +- {c['laps']['std']:.2f}, "
              f"lap time {'-' if lt is None else f'{lt:.2f} s'}")
    if summary["best"] is not None:
        params = " ".join(f"{k}={v}" for k, v in summary["best"]["params"].items()) or "(defaults)"
        print(f"best configuration: c{summary['best']['index']:03d} {params}")
    r = summary["ray"]
    line = (f"{summary['finished']} of {summary['trials']} trials finished ({r['trials_run']} now, "
            f"in {r['wall_time_s']:.1f} s on {r['nodes']} node(s), {r['slots']} slots")
    if r.get("overhead_per_trial_s") is not None:
        line += (f"; {r['trials_per_minute']} trials/min, Ray overhead "
                 f"{r['overhead_per_trial_s']:.3f} s per trial = {r['overhead_fraction']:.1%}")
    print(line + ")")
    print(f"saved {folder}/summary.json, summary.csv, summary.png, trials/<trial>/")
