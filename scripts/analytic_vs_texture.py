"""How far the analytic renderer's frames and laps lie from the texture's.

    .venv/bin/python scripts/analytic_vs_texture.py [--n 64] [--steps 400]

For race_city, race_city_inner and random:3: N robots driven at random wheel speeds (10-30
rad/s, the same for both renderers, so both see the same poses; robots that either renderer
loses are reset in both), and per frame the share of pixels that differ, the share of those
beside an edge of the texture's image (the pixel or a neighbour has another grey), and the
share of frames with the same line state. Then the recorded hand-controller sets
(``calibrate.hand_sets``) with both renderers, in the calibrated and the kinematic physics.
"""

from __future__ import annotations

import argparse

import numpy as np

from linefollow.calibrate import hand_sets
from linefollow.config import CameraConfig, PhysicsConfig, SimConfig
from linefollow.sim import Simulator
from linefollow.track import load_track

ANALYTIC = CameraConfig(renderer="analytic")


def frames(name: str, n: int, steps: int) -> str:
    track = load_track(name)
    a, t = Simulator(track, n, SimConfig(camera=ANALYTIC)), Simulator(track, n, SimConfig())
    a.reset()
    t.reset()
    rng = np.random.default_rng(0)
    pixels = differ = beside = same = 0
    for _ in range(steps):
        wheels = rng.uniform(10, 30, size=(n, 2))
        fa, ft = a.step_wheels(wheels), t.step_wheels(wheels)
        ia, it = fa.image.reshape(n, -1), ft.image.reshape(n, -1)
        d = ia != it
        change = it[:, 1:] != it[:, :-1]
        edge = np.zeros_like(d)
        edge[:, 1:] |= change
        edge[:, :-1] |= change
        pixels += d.size
        differ += int(d.sum())
        beside += int((d & edge).sum())
        same += int((fa.state == ft.state).sum())
        lost = fa.lost | ft.lost
        if lost.any():
            a.reset(lost)
            t.reset(lost)
    return (f"| {name} | {100 * differ / pixels:.2f} % | {100 * beside / max(differ, 1):.1f} % | "
            f"{100 * same / (n * steps):.2f} % |")


def laps(physics: PhysicsConfig, what: str) -> list[str]:
    a = hand_sets(SimConfig(camera=ANALYTIC, physics=physics))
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
    args = ap.parse_args()
    print("| track | pixels that differ | of them beside a texture edge | same line state |")
    print("|---|---:|---:|---:|")
    for name in ("race_city", "race_city_inner", "random:3"):
        print(frames(name, args.n, args.steps))
    print("\n| physics | hand set | texture lap | analytic lap | analytic / texture |")
    print("|---|---:|---:|---:|---:|")
    for physics, what in ((PhysicsConfig(), "calibrated"), (PhysicsConfig.ideal(), "kinematic")):
        print("\n".join(laps(physics, what)))


if __name__ == "__main__":
    main()
