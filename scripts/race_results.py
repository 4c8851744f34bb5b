"""README figures of the learned racing drivers: race_city and the 20 held-out random tracks.

    .venv/bin/python scripts/race_results.py RUN_DIR [RUN_DIR ...] [--json FILE]

For each run folder (from ``linefollow train --preset race --out RUN_DIR``) it drives its
model.pt, as ``linefollow drive --model RUN_DIR/model.pt --track T --laps 3`` does, on race_city
and on random:9000-9019 (3 laps from the default start, a line loss counts as a failure), and
prints laps, lap times and the ratio of the mean lap time to each track's minimum lap time
(``linefollow.driving.limit.lap_limit``, in the same physics). ``--friction-circle`` drives (and takes
the limit) with the friction circle on, whatever the model was trained with.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from linefollow import options, policies
from linefollow.cli import app as cli
from linefollow.driving.drive import drive
from linefollow.driving.limit import lap_limit
from linefollow.world.track import load_track

HELD_OUT = [f"random:{s}" for s in range(9000, 9020)]


def braking(traj: list, dt: float) -> dict:
    """Peak deceleration along the path and the slowest speed after the first second, from a
    drive's trajectory (t, x, y, yaw, state): what a friction circle would limit."""
    xy = np.array([(x, y) for _, x, y, _, _ in traj])
    v = np.hypot(*np.diff(xy, axis=0).T) / dt
    a = np.diff(v) / dt
    start = int(round(1.0 / dt))
    return {"peak_decel_m_s2": round(float(-a[start:].min()), 2),
            "min_speed_m_s": round(float(v[start:].min()), 3)}


def one_run(run: Path, friction_circle: bool = False) -> dict:
    argv = ["drive", "--model", str(run / "model.pt")] + (["--friction-circle"] if friction_circle
                                                          else ["--no-friction-circle"])
    args = cli.build_parser().parse_args(argv)
    sim_cfg = options.trained_sim_config(args, options.trained_config(args.model))
    policy = policies.model_policy(args.model, sim_cfg)
    out = {"run": str(run), "tracks": {}}
    for name in ["race_city"] + HELD_OUT:
        track = load_track(name)
        traj: list = []
        rep = drive(track, policy, laps=3, sim_cfg=sim_cfg, trajectory=traj)
        lim = lap_limit(track, sim_cfg)
        ok = rep.laps_completed == 3 and rep.line_lost == 0
        mean = sum(rep.lap_times_s) / len(rep.lap_times_s) if rep.lap_times_s else None
        out["tracks"][name] = {"laps": rep.laps_completed, "lost": rep.line_lost, "ok": ok,
                               "lap_times_s": [round(t, 2) for t in rep.lap_times_s],
                               "mean_lap_s": round(mean, 3) if mean else None,
                               "ratio": round(mean / lim, 3) if mean and lim else None,
                               **braking(traj, 1.0 / sim_cfg.camera.rate)}
    held = [out["tracks"][n] for n in HELD_OUT]
    out["held_out_lapped"] = sum(t["ok"] for t in held)
    ratios = [t["ratio"] for t in held if t["ok"] and t["ratio"]]
    out["held_out_mean_ratio"] = round(sum(ratios) / len(ratios), 3) if ratios else None
    out["held_out_max_ratio"] = round(max(ratios), 3) if ratios else None
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+", type=Path)
    p.add_argument("--json", type=Path, default=None)
    p.add_argument("--friction-circle", action="store_true")
    a = p.parse_args(argv)
    results = []
    for run in a.runs:
        r = one_run(run, a.friction_circle)
        results.append(r)
        rc = r["tracks"]["race_city"]
        print(f"{run}: race_city {rc['laps']}/3 laps {rc['lap_times_s']} lost {rc['lost']} "
              f"ratio {rc['ratio']}, peak deceleration {rc['peak_decel_m_s2']} m/s^2, slowest "
              f"{rc['min_speed_m_s']} m/s; held-out lapped {r['held_out_lapped']}/20, mean ratio "
              f"{r['held_out_mean_ratio']}, max {r['held_out_max_ratio']}", flush=True)
        for name in HELD_OUT:
            t = r["tracks"][name]
            print(f"  {name}: {t['laps']}/3 lost {t['lost']} mean {t['mean_lap_s']} "
                  f"ratio {t['ratio']}")
    if a.json is not None:
        a.json.write_text(json.dumps(results, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
