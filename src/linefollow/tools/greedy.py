"""The greedy drive that ends every learner's run: what the learned driver does without exploring.

A learner's own episodes explore (epsilon-greedy, or CEM's sampled candidates), so their returns
and laps understate the driver that is saved. ``train`` therefore drives the saved driver
greedily for ``GREEDY_LAPS`` laps on its track from the first start pose
(``driving.drive.drive``, its default time budget), and reports the laps, the lap times and
their ratio to the track's limit ("x limit", ``driving.limit``) in the console, in records.json
(``greedy``) and on the learning curve.
"""

from __future__ import annotations

from pathlib import Path

GREEDY_LAPS = 3


def evaluate(track, policy, sim_cfg, laps: int = GREEDY_LAPS) -> dict:
    """records.json's ``greedy``: the drive's report (``DriveReport.to_dict``) with its track."""
    from linefollow.driving.drive import drive

    return drive(track, policy, laps=laps, sim_cfg=sim_cfg).to_dict()


def summary(g: dict) -> str:
    """One console line of a greedy drive."""
    laps = f"{g['laps_completed']}/{g['laps_requested']} laps"
    if g["lap_times_s"]:
        times = ", ".join(f"{t:.2f}" for t in g["lap_times_s"])
        ratios = g["lap_ratios_to_limit"]
        mean = sum(ratios) / len(ratios)
        laps += f", lap times {times} s ({mean:.3f} x limit {g['limit_lap_s']:.2f} s)"
    return (f"greedy drive on {g['track']}: {laps}, line lost {g['line_lost']}x, RMS "
            f"cross-track {g['rms_cross_track_mm']:.1f} mm")


def curve_label(g: dict) -> str:
    """The learning curve's note of the greedy drive (shorter than ``summary``)."""
    text = f"greedy drive after learning: {g['laps_completed']}/{g['laps_requested']} laps"
    ratios = g.get("lap_ratios_to_limit") or []
    if ratios:
        text += (f", mean lap {sum(g['lap_times_s']) / len(g['lap_times_s']):.2f} s "
                 f"= {sum(ratios) / len(ratios):.3f} x limit")
    return text


def next_commands(out: Path, source: str) -> str:
    """What to run next with a run folder ``out`` whose driver is ``source`` (--q-table FILE or
    --model FILE)."""
    return (f"next: linefollow drive {source} --laps 3 --out {out}   (add --video "
            f"{out}/drive.mp4 or --render to watch it); linefollow plot {out}")
