"""How far the analytic renderer's frames and laps lie from the texture's.

    .venv/bin/python scripts/analytic_vs_texture.py [--n 64] [--steps 400] [--trig libm]

For race_city, race_city_inner and random:3 (``tools.agreement``): N robots driven at
random wheel speeds, the same for both renderers, so both see the same poses; the share of
pixels that differ, the share of those beside an edge of the texture's image, and the share of
frames with the same line state. Then the recorded hand-controller sets
(``calibrate.hand_sets``) with both renderers, in the calibrated and the kinematic physics;
``--trig libm``: the analytic laps with libm's sines (the texture's keep the default's).
"""

from __future__ import annotations

import argparse
import dataclasses

from linefollow.config import CameraConfig, PhysicsConfig, SimConfig
from linefollow.tools.agreement import agreement
from linefollow.tools.calibrate import hand_sets
from linefollow.world.track import load_track

ANALYTIC = CameraConfig(renderer="analytic")


def frames(name: str, n: int, steps: int) -> str:
    r = agreement(load_track(name), n, steps)
    return (f"| {name} | {100 * r.differ / r.pixels:.2f} % | "
            f"{100 * r.beside / max(r.differ, 1):.1f} % | {100 * r.same_state / r.frames:.2f} % |")


def laps(physics: PhysicsConfig, what: str, trig: str) -> list[str]:
    a = hand_sets(SimConfig(camera=ANALYTIC, physics=dataclasses.replace(physics, trig=trig)))
    t = hand_sets(SimConfig(physics=physics))
    out = []
    for k, (ra, rt) in enumerate(zip(a, t, strict=True), 1):
        def lap(r):
            return "left the line" if r.lost else f"{r.lap_s:.2f} s"
        rel = (f"{100 * (ra.lap_s / rt.lap_s - 1):+.2f} %" if not (ra.lost or rt.lost) else "-")
        out.append(f"| {what} | {k} | {lap(rt)} | {lap(ra)} | {rel} |")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=64)
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--trig", default=PhysicsConfig().trig,
                    help="the analytic laps' sines (PhysicsConfig.trig; default: its default)")
    args = ap.parse_args()
    print("| track | pixels that differ | of them beside a texture edge | same line state |")
    print("|---|---:|---:|---:|")
    for name in ("race_city", "race_city_inner", "random:3"):
        print(frames(name, args.n, args.steps))
    print("\n| physics | hand set | texture lap | analytic lap | analytic / texture |")
    print("|---|---:|---:|---:|---:|")
    for physics, what in ((PhysicsConfig(), "calibrated"), (PhysicsConfig.ideal(), "kinematic")):
        print("\n".join(laps(physics, what, args.trig)))


if __name__ == "__main__":
    main()
