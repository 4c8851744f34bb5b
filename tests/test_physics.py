"""The wheel-speed cap (a saturated motor) and the friction circle (braking within the grip)."""

import dataclasses

import numpy as np
import pytest

from linefollow.cli import app as cli
from linefollow.config import ConfigError, PhysicsConfig, SimConfig
from linefollow.engines.core.robot import GRAVITY
from linefollow.engines.core.simulator import Simulator


def _sim(race_city, physics, backend="numpy"):
    sim = Simulator(race_city, 1, SimConfig(physics=physics), max_steps=None, backend=backend)
    sim.reset()
    return sim


def test_the_cap_clamps_the_kinematic_robot(race_city):
    phys = dataclasses.replace(PhysicsConfig.ideal(), max_wheel_speed=20.0)
    capped, free = _sim(race_city, phys), _sim(race_city, PhysicsConfig.ideal())
    capped.step_wheels(np.array([[35.0, 30.0]]))
    free.step_wheels(np.array([[20.0, 20.0]]))
    assert capped.x[0] == free.x[0] and capped.yaw[0] == free.yaw[0]
    assert PhysicsConfig.ideal().max_wheel_speed == PhysicsConfig().max_wheel_speed == 60.0


def test_the_cap_clamps_the_drivetrain_both_ways(race_city):
    sim = _sim(race_city, PhysicsConfig())
    for _ in range(20):
        sim.step_wheels(np.array([[100.0, -100.0]]))
    assert sim.drivetrain.w[0].tolist() == [60.0, -60.0]
    sim = _sim(race_city, PhysicsConfig(max_wheel_speed=25.0, motor_gain=2.0))
    for _ in range(20):
        sim.step_wheels(np.array([[20.0, 10.0]]))
    assert sim.drivetrain.w[0].tolist() == [25.0, 20.0]   # the gain, then saturation


def _ground_speeds(race_city, circle: bool):
    """Ground speed per frame: 30 rad/s straight until steady, then a stop command."""
    sim = _sim(race_city, PhysicsConfig(friction_circle=circle))
    g, r = sim.drivetrain.ground, sim.drivetrain.r
    speeds = []
    for t in range(60):
        cmd = [[30.0, 30.0]] if t < 30 else [[0.0, 0.0]]
        sim.step_wheels(np.array(cmd))
        speeds.append(g * r * sim.drivetrain.w[0].mean())
    return np.array(speeds), sim.dt


def test_the_friction_circle_limits_braking(race_city):
    free, dt = _ground_speeds(race_city, False)
    grip, _ = _ground_speeds(race_city, True)
    mu_g = PhysicsConfig().lateral_friction * GRAVITY
    assert free[29] == grip[29] == pytest.approx(0.925 * 0.04 * 30)      # both at full speed
    assert free[30] == 0.0                                  # the torque stops it within a frame
    decel = -np.diff(grip[29:]) / dt
    assert decel.max() <= mu_g * (1 + 1e-9)                 # never harder than the tyres allow
    # and that hard while it brakes (in the first frame the stop reaches the plugin late)
    assert decel[1:10].min() == pytest.approx(mu_g, rel=1e-6)
    assert grip[-1] == 0.0                                  # it does stop, 1.4 s later


def test_the_friction_circle_leaves_the_grip_for_the_corner(race_city):
    """Braking while turning at the lateral limit: no grip is left to brake with."""
    phys = PhysicsConfig(friction_circle=True)
    sim = _sim(race_city, phys)
    for _ in range(40):                       # a steady left turn at the lateral limit
        sim.step_wheels(np.array([[34.0, 26.0]]))
    before = sim.drivetrain.w[0].copy()
    sim.step_wheels(np.array([[30.0, 22.0]]))  # slower, same turn: asks for braking
    assert sim.drivetrain.w[0].mean() == pytest.approx(before.mean(), abs=1e-9)


def test_the_friction_circle_changes_nothing_within_the_grip(race_city):
    weak = dict(motor_torque=0.1)     # the torque accelerates the ground at 0.46 m/s^2 < 0.08 g
    a = _sim(race_city, PhysicsConfig(friction_circle=True, **weak))
    b = _sim(race_city, PhysicsConfig(**weak))
    for t in range(60):
        cmd = np.array([[10.0, 10.0]]) if t < 30 else np.array([[10.5, 9.5]])
        for sim in (a, b):
            sim.step_wheels(cmd)
    assert a.x[0] == b.x[0] and a.y[0] == b.y[0]


def test_max_wheel_speed_zero_is_one_error_line(capsys):
    with pytest.raises(ConfigError):
        PhysicsConfig(max_wheel_speed=0.0)
    rc = cli.main(["drive", "--policy", "hand", "--max-wheel-speed", "0", "--laps", "1"])
    err = capsys.readouterr().err
    assert rc == 2 and len(err.strip().splitlines()) == 1 and "max-wheel-speed" in err


def test_fixed_speed_drivers_with_the_friction_circle_as_documented(race_city, trained_q):
    """docs/fidelity.md: the Q-table laps as before; the hand ladder's fastest set still laps,
    slower, and its third set leaves the line."""
    from linefollow.driving.drive import HandPolicy, drive
    from linefollow.driving.hand import RECORDED, HandController
    from linefollow.policies import QTablePolicy

    cfg = SimConfig(physics=PhysicsConfig(friction_circle=True))
    rep = drive(race_city, QTablePolicy(trained_q.table, cfg), laps=3, sim_cfg=cfg)
    assert rep.laps_completed == 3 and rep.line_lost == 0
    assert rep.lap_times_s[1] == pytest.approx(88.29, abs=0.05)
    fastest = drive(race_city, HandPolicy(HandController(RECORDED[3][0])), laps=1,
                    max_time_s=120, sim_cfg=cfg)
    assert fastest.line_lost == 0 and fastest.lap_times_s[0] == pytest.approx(43.43, abs=0.05)
    third = drive(race_city, HandPolicy(HandController(RECORDED[2][0])), laps=1,
                  max_time_s=120, sim_cfg=cfg)
    assert third.line_lost >= 1


@pytest.mark.parametrize("backend", ["numpy", "numba"])
@pytest.mark.parametrize("latency", [None, 0.15])    # calibrated; two frames in the pipeline
def test_a_rolling_start_is_a_robot_that_has_been_driving_straight(race_city, backend, latency):
    """``reset(speeds=...)``: the encoders read the speed at once and the robot keeps it,
    moving as far in a frame as one that drove straight at that command until steady."""
    pytest.importorskip("numba") if backend == "numba" else None
    phys = PhysicsConfig(friction_circle=True)
    phys = phys if latency is None else dataclasses.replace(phys, latency=latency)
    steady = _sim(race_city, phys, backend)
    for _ in range(40):
        steady.step_wheels(np.array([[30.0, 30.0]]))
    rolling = _sim(race_city, phys, backend)
    start = race_city.start_poses[0]
    frame = rolling.reset(poses=[start], speeds=np.array([30.0]))
    assert frame.wheel_speeds[0].tolist() == [30.0, 30.0]
    x0, y0 = rolling.x[0], rolling.y[0]
    sx, sy = steady.x[0], steady.y[0]
    frame = rolling.step_wheels(np.array([[30.0, 30.0]]))
    steady.step_wheels(np.array([[30.0, 30.0]]))
    assert frame.wheel_speeds[0].tolist() == [30.0, 30.0]
    moved = np.hypot(rolling.x[0] - x0, rolling.y[0] - y0)
    assert moved == pytest.approx(np.hypot(steady.x[0] - sx, steady.y[0] - sy), rel=1e-9)
    assert moved == pytest.approx(rolling.drivetrain.ground * rolling.drivetrain.r * 30.0
                                  * rolling.dt, rel=1e-9)
    # and a reset without speeds stands still again
    assert rolling.reset().wheel_speeds[0].tolist() == [0.0, 0.0]
