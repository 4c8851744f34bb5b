"""``linefollow limit``: the track's minimum lap time (``driving.limit``), printed, and with
``--out`` written as limit.json and the speed profile limit.png."""

from __future__ import annotations

import json
from pathlib import Path

from linefollow.driving import limit


def add_parser(sub, name: str, help_text: str) -> None:
    from linefollow.config import PhysicsConfig
    from linefollow.options import add_config_options, add_track_options

    p = sub.add_parser(name, help=help_text, description=limit.__doc__.split("\n\n")[0])
    add_track_options(p)
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="write limit.json and limit.png (the speed profile) here")
    p.add_argument("--camera", action="store_true",
                   help="also the camera-only limit: a point mass that must be able to brake to "
                        "the track's slowest corner speed within the camera's look-ahead")
    p.add_argument("--ideal", action="store_true",
                   help="every PhysicsConfig effect off (no slip, friction or torque limit)")
    add_config_options(p, PhysicsConfig)
    p.set_defaults(run=run)


def run(args) -> int:
    from linefollow.options import load_track_from, sim_config_from_options

    sim_cfg = sim_config_from_options(args)
    track = load_track_from(args)
    # the stages, for the progress line (a long drawing's passes, matplotlib's import)
    stages = ["the speed profile"] + ["the camera-only limit"] * args.camera \
        + ["limit.json, limit.png"] * (args.out is not None)
    from linefollow.records.rundir import optional

    # the folder is checked (and claimed) before the work: a bad --out is refused at once
    with optional(args.out) as run_dir:
        info = _work(args, track, sim_cfg, stages, run_dir)
    _print(args, track, info)
    return 0


def _work(args, track, sim_cfg, stages: list[str], run_dir) -> dict:
    from linefollow.common.progress import Progress

    bar = Progress(len(stages), f"limit {track.name}")
    try:
        bar.update(0, stages[0])
        prof = limit.profile(track, sim_cfg)
        info = limit.summary(track, sim_cfg, prof)
        if args.camera:
            bar.update(1, stages[1])
            cam = limit.camera_profile(track, sim_cfg)
            info["camera_look_ahead_m"] = round(limit.look_ahead(sim_cfg), 4)
            info["camera_limit_lap_s"] = round(cam.lap_s, 3)
            info["camera_top_speed_m_per_s"] = round(float(cam.v.max()), 4)
        if run_dir is not None:
            bar.update(len(stages) - 1, stages[-1])
            _write(run_dir, track, prof, info)
        bar.update(len(stages), "done")
    finally:
        bar.close()
    return info


def _write(run_dir, track, prof, info: dict) -> None:
    """limit.json (the result and the profile every 5 cm) and limit.png into ``run_dir``."""
    from linefollow.tools.plotting import limit_chart

    every = max(1, int(round(0.05 * len(prof.s) / track.length)))   # every 5 cm
    run_dir.write_json("limit.json", {**info, "profile": {
        "s_m": [round(float(x), 3) for x in prof.s[::every]],
        "v_m_per_s": [round(float(x), 4) for x in prof.v[::every]]}})
    limit_chart(prof, info, run_dir.path("limit.png"))


def _print(args, track, info: dict) -> None:
    if args.json:
        print(json.dumps(info, indent=2))
    else:
        circle = ", friction circle" if info["friction_circle"] else ""
        print(f"{track.name}: {info['length_m']:.2f} m, limit {info['limit_lap_s']:.2f} s per lap "
              f"at {info['max_wheel_speed']:g} rad/s{circle} (top speed "
              f"{info['top_speed_m_per_s']:.3f} m/s, mean {info['mean_speed_m_per_s']:.3f} m/s, "
              f"slowest {info['min_speed_m_per_s']:.3f} m/s)")
        if args.camera:
            print(f"camera-only limit {info['camera_limit_lap_s']:.2f} s per lap (look-ahead "
                  f"{info['camera_look_ahead_m']:.3f} m, fastest "
                  f"{info['camera_top_speed_m_per_s']:.3f} m/s)")
    if args.out is not None and not args.json:
        print(f"wrote {args.out}/limit.json, limit.png")
