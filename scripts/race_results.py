"""README figures of the learned racing drivers: race_city and the 20 held-out random tracks.

    .venv/bin/python scripts/race_results.py RUN_DIR [RUN_DIR ...] [--json FILE]

For each run folder (from ``linefollow train --preset race --out RUN_DIR``) it drives its
model.pt, as ``linefollow drive --model RUN_DIR/model.pt --track T --laps 3`` does, on race_city
and on random:9000-9019 (3 laps from the default start, a line loss counts as a failure), and
prints laps, lap times and, where ``linefollow.limit.lap_limit`` exists, the ratio to each
track's minimum lap time.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from linefollow import cli, dqn
from linefollow.driving import drive
from linefollow.track import load_track

HELD_OUT = [f"random:{s}" for s in range(9000, 9020)]


def limit_of(track, sim_cfg):
    try:
        from linefollow.limit import lap_limit
    except ImportError:
        return None
    res = lap_limit(track, sim_cfg)
    return float(getattr(res, "lap_time_s", res))


def one_run(run: Path) -> dict:
    args = cli.build_parser().parse_args(["drive", "--model", str(run / "model.pt")])
    sim_cfg = cli.trained_sim_config(args, cli._trained_config(args.model))
    policy = dqn.load_policy(args.model, sim_cfg)
    out = {"run": str(run), "tracks": {}}
    for name in ["race_city"] + HELD_OUT:
        track = load_track(name)
        rep = drive(track, policy, laps=3, sim_cfg=sim_cfg)
        lim = limit_of(track, sim_cfg)
        ok = rep.laps_completed == 3 and rep.line_lost == 0
        mean = sum(rep.lap_times_s) / len(rep.lap_times_s) if rep.lap_times_s else None
        out["tracks"][name] = {"laps": rep.laps_completed, "lost": rep.line_lost, "ok": ok,
                               "lap_times_s": [round(t, 2) for t in rep.lap_times_s],
                               "mean_lap_s": round(mean, 3) if mean else None,
                               "ratio": round(mean / lim, 3) if mean and lim else None}
    held = [out["tracks"][n] for n in HELD_OUT]
    out["held_out_lapped"] = sum(t["ok"] for t in held)
    ratios = [t["ratio"] for t in held if t["ok"] and t["ratio"]]
    out["held_out_mean_ratio"] = round(sum(ratios) / len(ratios), 3) if ratios else None
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+", type=Path)
    p.add_argument("--json", type=Path, default=None)
    a = p.parse_args(argv)
    results = []
    for run in a.runs:
        r = one_run(run)
        results.append(r)
        rc = r["tracks"]["race_city"]
        print(f"{run}: race_city {rc['laps']}/3 laps {rc['lap_times_s']} lost {rc['lost']} "
              f"ratio {rc['ratio']}; held-out lapped {r['held_out_lapped']}/20, mean ratio "
              f"{r['held_out_mean_ratio']}", flush=True)
        for name in HELD_OUT:
            t = r["tracks"][name]
            print(f"  {name}: {t['laps']}/3 lost {t['lost']} mean {t['mean_lap_s']} "
                  f"ratio {t['ratio']}")
    if a.json is not None:
        a.json.write_text(json.dumps(results, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
