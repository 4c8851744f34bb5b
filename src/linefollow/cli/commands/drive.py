"""``linefollow drive``: drive the track with a learned or hand-written policy, and report."""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

from linefollow import argtypes
from linefollow.common.errors import LinefollowError
from linefollow.config import MAX_DRIVE_TIME_S
from linefollow.driving.hand import DEFAULT_SPEEDS
from linefollow.options import (
    MAX_LAPS,
    add_engine_option,
    add_sim_options,
    add_track_options,
    load_track_from,
    mujoco_config_from_options,
    trained_config,
    trained_sim_config,
)


def add_parser(sub, name: str, help_text: str) -> None:
    p = sub.add_parser(name, help=help_text)
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--q-table", type=Path, metavar="FILE", help="a q_table.npy from train")
    src.add_argument("--model", type=Path, metavar="FILE",
                     help="a model.pt from train --algo dqn, or a Stable-Baselines3 .zip (PPO, A2C, "
                          "DQN; SB3 zips hold pickles: load only your own)")
    src.add_argument("--policy", choices=["hand", "pid", "memory"],
                     help="a built-in controller: hand (the original's ladder on the camera row), "
                          "pid (a PID on the line's centre, the one compare shows) or memory "
                          "(maps the lap with its encoders on the first lap, then races it)")
    p.add_argument("--hand-speeds", default=DEFAULT_SPEEDS, metavar="B,b,m,s,S",
                   help="hand controller wheel speeds biggest..smallest in rad/s "
                        "(default: the fastest recorded set)")
    add_track_options(p, default=None)
    p.add_argument("--laps", type=argtypes.int_in(1, MAX_LAPS), default=3,
                   help="laps to drive (default: 3)")
    p.add_argument("--max-time", type=argtypes.float_in(0.0, MAX_DRIVE_TIME_S, lo_open=True),
                   default=None, metavar="S",
                   help="simulated seconds allowed (default: each lap at half the base speed)")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.add_argument("--out", type=argtypes.out_path, default=None, metavar="DIR",
                   help="also write drive.json and trajectory.csv into this folder")
    p.add_argument("--video", type=argtypes.out_path, default=None, metavar="FILE",
                   help="also write a video of the drive from above (.mp4: H.264 yuv420p, needs "
                        "the video extra; .gif), one frame per camera frame")
    p.add_argument("--render", "--watch", action="store_true",
                   help="show the drive live in a window, in real time (needs a display and the "
                        "human extra; where there is none, one line says why and the drive goes "
                        "on; closing the window stops the drive)")
    add_sim_options(p)
    add_engine_option(p)
    p.set_defaults(run=run)


def _policy(args, trained: dict, sim_cfg):
    """The policy the options name: a Q-table, a model or a built-in controller."""
    from linefollow.driving.drive import HandPolicy
    from linefollow.driving.hand import HandController, HandSpeeds
    from linefollow.policies import model_policy, table_policy

    if args.q_table is not None:
        return table_policy(args.q_table, trained, sim_cfg)
    if args.model is not None:
        return model_policy(args.model, sim_cfg)
    if args.policy == "pid":
        from linefollow.driving.pid import PIDPolicy

        return PIDPolicy(sim_cfg=sim_cfg)
    if args.policy == "memory":
        from linefollow.driving.memory import MemoryPolicy

        return MemoryPolicy(sim_cfg)
    return HandPolicy(HandController(HandSpeeds.parse(args.hand_speeds)))


def run(args) -> int:
    from linefollow.driving.drive import drive
    from linefollow.records import rundir

    if args.video is not None:
        from linefollow.tools.video import check_target

        check_target(args.video)           # before driving: a bad name costs nothing
    trained = trained_config(args.q_table or args.model)
    sim_cfg = trained_sim_config(args, trained)
    if args.track is None and trained.get("track"):
        args.track, args.scale = trained["track"], args.scale or trained.get("scale")
    _check_memory(args, sim_cfg)
    track = load_track_from(args)
    policy = _policy(args, trained, sim_cfg)
    # the frames are kept only for a file or a video (without them a Q-table's drive is one
    # compiled call a frame: drive._drive_by_state)
    traj: list | None = [] if args.out is not None or args.video is not None else None
    # --out is opened (checked, locked) before the drive: a file or a foreign folder costs nothing
    with rundir.optional(args.out) as out:
        view = _live_view(args, track, sim_cfg)
        try:
            rep = drive(track, policy, laps=args.laps, sim_cfg=sim_cfg, max_time_s=args.max_time,
                        trajectory=traj, on_frame=view, engine=args.engine,
                        mujoco=mujoco_config_from_options(args))
        finally:
            if view is not None:
                view.close()
        if out is not None:
            _write_drive(out, rep, traj, track, policy, sim_cfg)
    if args.video is not None:
        from linefollow.tools.video import drive_video

        n = drive_video(args.video, track, sim_cfg, traj, f"{policy.name} on {track.name}")
        print(f"wrote {args.video}: {n} frames at {sim_cfg.camera.rate:g} frames/s",
              file=sys.stderr if args.json else sys.stdout)
    if args.json:
        print(json.dumps(rep.to_dict(), indent=2))
    else:
        print(rep.summary())
    return 0 if rep.laps_completed >= args.laps else 1


def _check_memory(args, sim_cfg) -> None:
    """The memory driver maps the lap from the wheel encoders: the core's kinematic robot
    (--ideal) has none, and the drive ended in a traceback at its first frame."""
    if args.policy == "memory" and args.engine == "core" and not sim_cfg.physics.dynamic:
        raise LinefollowError("--policy memory maps the lap with the wheel encoders, which the "
                              "kinematic robot (--ideal: every drivetrain effect off) has none "
                              "of: drop --ideal")


def _live_view(args, track, sim_cfg):
    """--render's window (tools.watch.LiveView), or None with one line saying why not."""
    if not args.render:
        return None
    from linefollow.tools import watch

    why = watch.unavailable()
    if why:
        print(f"drive --render: no window here, {why}; driving without one (--video FILE "
              "records the drive to watch later)", file=sys.stderr)
        return None
    return watch.LiveView(track, sim_cfg, sim_cfg.camera.rate)


def _write_drive(run, rep, traj: list, track, policy, sim_cfg) -> None:
    """drive.json, trajectory.csv and drive_config.json, staged in the run folder ``run``."""
    run.write_json("drive.json", rep.to_dict())
    lines = ["t,x,y,yaw,state"] + [f"{t:.4f},{x:.5f},{y:.5f},{yaw:.5f},{s}"
                                   for t, x, y, yaw, s, *_ in traj]
    run.write_text("trajectory.csv", "\n".join(lines) + "\n")
    run.write_json("drive_config.json", {"track": track.name, "policy": policy.name,
                                         "sim": dataclasses.asdict(sim_cfg)})
