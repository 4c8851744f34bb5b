"""The memory driver (driving/memory.py): maps the lap with its encoders on the first lap, then
races the mapped lap's speed plan, from its camera row and encoders alone."""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest

from linefollow.config import SimConfig
from linefollow.driving.drive import drive
from linefollow.driving.memory import MemoryPolicy


def _circle() -> SimConfig:
    cfg = SimConfig()
    return dataclasses.replace(cfg, physics=dataclasses.replace(cfg.physics, friction_circle=True))


class _SeesOnly:
    """The policy behind a frame of only the camera image and the encoders: any other read
    (the map pose, the line state) fails."""

    def __init__(self, policy):
        self.policy, self.name = policy, policy.name

    def reset(self):
        self.policy.reset()

    def wheels(self, frame):
        return self.policy.wheels(SimpleNamespace(image=frame.image,
                                                  wheel_speeds=frame.wheel_speeds))


def test_laps_after_the_first_race_the_mapped_lap_with_the_circle(race_city):
    cfg = _circle()
    policy = MemoryPolicy(cfg)
    rep = drive(race_city, _SeesOnly(policy), laps=2, sim_cfg=cfg)
    assert rep.laps_completed == 2 and rep.line_lost == 0
    first, second = rep.lap_times_s
    assert second < 0.75 * first                      # the plan, not the mapping lap's pace
    assert second <= 1.10 * rep.limit_lap_s           # within the stretch goal
    assert policy.lap_length == pytest.approx(race_city.length, rel=0.01)


def test_closing_the_loop_calibrates_the_encoders(race_city):
    """A driver told wheels 5 % larger than they are reads 5 % too far and turns 5 % too much;
    the loop's one full turn corrects both."""
    cfg = _circle()
    robot = dataclasses.replace(cfg.robot, wheel_radius=1.05 * cfg.robot.wheel_radius)
    policy = MemoryPolicy(dataclasses.replace(cfg, robot=robot))
    rep = drive(race_city, policy, laps=2, sim_cfg=cfg)
    assert rep.laps_completed == 2 and rep.line_lost == 0
    assert policy.odometry_scale == pytest.approx(1 / 1.05, rel=0.01)
    assert policy.lap_length == pytest.approx(race_city.length, rel=0.01)


def test_speeding_up_out_of_a_bend_leaves_the_turn_its_grip():
    """random:9007 with the circle: commanded at once, the plan's higher speed out of a bend
    took the grip the turn needed, and the robot slid off in its second lap."""
    from linefollow.world.track import load_track

    cfg = _circle()
    rep = drive(load_track("random:9007"), MemoryPolicy(cfg), laps=3, sim_cfg=cfg)
    assert rep.laps_completed == 3 and rep.line_lost == 0, rep.summary()


def test_a_lost_line_keeps_the_map(race_city):
    cfg = _circle()
    policy = MemoryPolicy(cfg)
    drive(race_city, policy, laps=2, sim_cfg=cfg)
    length, plan = policy.lap_length, policy._plan
    policy.reset()
    assert policy.lap_length == length and policy._plan is plan


def test_needs_the_encoders():
    policy = MemoryPolicy(SimConfig())
    frame = SimpleNamespace(image=np.zeros((1, 50), np.uint8), wheel_speeds=None)
    with pytest.raises(ValueError, match="encoders"):
        policy.wheels(frame)


def test_drive_cli_offers_it(tmp_path, capsys):
    from linefollow.cli.app import main

    assert main(["drive", "--policy", "memory", "--track", "race_city", "--laps", "2",
                 "--friction-circle", "--json"]) == 0
    import json

    rep = json.loads(capsys.readouterr().out)
    assert rep["policy"] == "memory" and rep["laps_completed"] == 2 and rep["line_lost"] == 0


def test_drive_cli_refuses_it_on_the_kinematic_robot_up_front(tmp_path, capsys):
    """--ideal leaves the core's robot without encoders: the drive was a traceback at its first
    frame (after --out was claimed); now it is one line before any work."""
    from linefollow.cli.app import main

    out = tmp_path / "d"
    assert main(["drive", "--policy", "memory", "--ideal", "--laps", "1", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--policy memory" in err[0] and "--ideal" in err[0], err
    assert not out.exists()
