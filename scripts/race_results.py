"""README figures of the learned racing drivers: race_city and the 20 held-out random tracks.

    .venv/bin/python scripts/race_results.py RUN_DIR [RUN_DIR ...] [--laps N] [--no-held-out]
        [--means] [--friction-circle] [--json FILE]

For each run folder (from ``linefollow train --preset race|race-ppo --out RUN_DIR``) it drives
its model.pt (or model.zip), as ``linefollow drive --model RUN_DIR/model.pt --track T --laps N`` does, on race_city
(``--laps``, 3 by default) and on random:9000-9019 (3 laps; ``--no-held-out`` skips them) from
the default start, a line loss counts as a failure, and prints laps, every lap time, the ratio
of the mean lap time to each track's minimum lap time (``linefollow.driving.limit.lap_limit``,
in the same physics) and to its camera-only limit, the peak deceleration and the largest
lateral acceleration after the first second. ``--friction-circle`` drives (and takes the
limits) with the friction circle on, whatever the model was trained with. ``--means`` also
drives each of the last generations' means (``last_means.json``; a PPO run: each of its last
rollouts' policies, ``last_policies.npz``) the same laps of race_city and counts those with no
line lost.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from linefollow import options, policies
from linefollow.cli import app as cli
from linefollow.common.cache import keep_torch_cache_here
from linefollow.driving.drive import drive
from linefollow.driving.limit import camera_lap_limit, lap_limit
from linefollow.learners import cem, ppo
from linefollow.world.perception import LOST
from linefollow.world.track import load_track

HELD_OUT = [f"random:{s}" for s in range(9000, 9020)]


def braking(traj: list, dt: float) -> dict:
    """Peak deceleration, the largest lateral acceleration (speed x turn rate) and the slowest
    speed after the first second, from a drive's trajectory (t, x, y, yaw, state): what a
    friction circle limits. Frames where the line was lost (the robot is reset) are left out."""
    rows = np.array([row[1:5] for row in traj])   # (t, x, y, yaw, state, wheels...)
    v = np.hypot(*np.diff(rows[:, :2], axis=0).T) / dt
    turn = (np.diff(rows[:, 2]) + np.pi) % (2 * np.pi) - np.pi
    lateral = np.abs(v * turn / dt)
    a = np.diff(v) / dt
    start = int(round(1.0 / dt))
    kept = rows[:, 3] != LOST
    driven = kept[1:] & kept[:-1]      # neither the step that lost the line nor the reset after
    keep_v, keep_a = driven[start:], (driven[1:] & driven[:-1])[start:]
    return {"peak_decel_m_s2": round(float(-a[start:][keep_a].min()), 2),
            "max_lateral_m_s2": round(float(lateral[start:][keep_v].max()), 3),
            "min_speed_m_s": round(float(v[start:][keep_v].min()), 3)}


def model_file(run: Path) -> Path:
    """The run's driver: model.pt (CEM) or model.zip (PPO)."""
    return run / "model.pt" if (run / "model.pt").exists() else run / "model.zip"


def last_policies(run: Path, sim_cfg):
    """(generation or steps, policy) of each of the run's last generations' means (CEM,
    last_means.json) or last rollouts' policies (PPO, last_policies.npz)."""
    if model_file(run).suffix == ".zip":
        # one network, given each kept policy's parameters in turn (each is driven before the
        # next is set)
        policy = ppo.load_policy(run / "model.zip", sim_cfg)
        for steps, params in ppo.load_checkpoints(run / "last_policies.npz", policy):
            ppo.use_parameters(policy, params)
            yield steps, policy
        return
    model = policies.load_model(run / "model.pt")
    means = json.loads((run / "last_means.json").read_text())
    for g, m in cem.means_models(model, means):
        yield g, cem.policy_from_model(m, sim_cfg)


def clean_means(run: Path, sim_cfg, laps: int) -> dict:
    """How many of the run's last means (or checkpoints) drive ``laps`` laps of race_city with
    no line lost, in the physics of ``sim_cfg``: (generation or steps, mean lap or None) of
    each."""
    track = load_track("race_city")
    checked = []
    for g, policy in last_policies(run, sim_cfg):
        rep = drive(track, policy, laps=laps, sim_cfg=sim_cfg)
        ok = rep.laps_completed == laps and rep.line_lost == 0
        checked.append((g, round(float(np.mean(rep.lap_times_s)), 2) if ok else None))
    return {"clean": sum(t is not None for _, t in checked), "of": len(checked),
            "checked": checked}


def one_track(name: str, policy, sim_cfg, laps: int) -> dict:
    track = load_track(name)
    traj: list = []
    rep = drive(track, policy, laps=laps, sim_cfg=sim_cfg, trajectory=traj)
    lim, cam = lap_limit(track, sim_cfg), camera_lap_limit(track, sim_cfg)
    ok = rep.laps_completed == laps and rep.line_lost == 0
    mean = sum(rep.lap_times_s) / len(rep.lap_times_s) if rep.lap_times_s else None
    return {"laps": rep.laps_completed, "lost": rep.line_lost, "ok": ok,
            "lap_times_s": [round(t, 2) for t in rep.lap_times_s],
            "mean_lap_s": round(mean, 3) if mean else None,
            "ratio": round(mean / lim, 3) if mean and lim else None,
            "camera_ratio": round(mean / cam, 3) if mean and cam else None,
            **braking(traj, 1.0 / sim_cfg.camera.rate)}


def one_run(run: Path, friction_circle: bool = False, laps: int = 3, held_out: bool = True,
            means: bool = False) -> dict:
    argv = ["drive", "--model", str(model_file(run))] + (["--friction-circle"] if friction_circle
                                                          else ["--no-friction-circle"])
    args = cli.build_parser().parse_args(argv)
    sim_cfg = options.trained_sim_config(args, options.trained_config(args.model))
    policy = policies.model_policy(args.model, sim_cfg)
    out = {"run": str(run), "tracks": {"race_city": one_track("race_city", policy, sim_cfg, laps)}}
    for name in HELD_OUT if held_out else []:
        out["tracks"][name] = one_track(name, policy, sim_cfg, 3)
    held = [out["tracks"][n] for n in HELD_OUT if n in out["tracks"]]
    out["held_out_lapped"] = sum(t["ok"] for t in held)
    ratios = [t["ratio"] for t in held if t["ok"] and t["ratio"]]
    out["held_out_mean_ratio"] = round(sum(ratios) / len(ratios), 3) if ratios else None
    out["held_out_max_ratio"] = round(max(ratios), 3) if ratios else None
    if means:
        out["means"] = clean_means(run, sim_cfg, laps)
    return out


def main(argv=None) -> int:
    keep_torch_cache_here()   # torch's compiler cache, not $TMPDIR/torchinductor_USER
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+", type=Path)
    p.add_argument("--json", type=Path, default=None)
    p.add_argument("--friction-circle", action="store_true")
    p.add_argument("--laps", type=int, default=3, help="laps of race_city (held-out tracks: 3)")
    p.add_argument("--no-held-out", dest="held_out", action="store_false")
    p.add_argument("--means", action="store_true",
                   help="also drive every mean of last_means.json the same laps of race_city")
    a = p.parse_args(argv)
    results = []
    for run in a.runs:
        r = one_run(run, a.friction_circle, a.laps, a.held_out, a.means)
        results.append(r)
        rc = r["tracks"]["race_city"]
        print(f"{run}: race_city {rc['laps']}/{a.laps} laps {rc['lap_times_s']} lost {rc['lost']} "
              f"ratio {rc['ratio']} (camera-only {rc['camera_ratio']}), peak deceleration "
              f"{rc['peak_decel_m_s2']} m/s^2, largest lateral {rc['max_lateral_m_s2']} m/s^2, "
              f"slowest {rc['min_speed_m_s']} m/s", flush=True)
        if a.held_out:
            print(f"  held-out lapped {r['held_out_lapped']}/20, mean ratio "
                  f"{r['held_out_mean_ratio']}, max {r['held_out_max_ratio']}")
            for name in HELD_OUT:
                t = r["tracks"][name]
                print(f"  {name}: {t['laps']}/3 lost {t['lost']} mean {t['mean_lap_s']} "
                      f"ratio {t['ratio']}")
        if a.means:
            m = r["means"]
            print(f"  last means with {a.laps} laps and no line lost: {m['clean']}/{m['of']} "
                  f"{m['checked']}", flush=True)
    if a.json is not None:
        a.json.write_text(json.dumps(results, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
