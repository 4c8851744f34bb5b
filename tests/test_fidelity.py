"""The calibrated simulator against the original's only real figures (Gazebo lap times)."""

import dataclasses

import numpy as np
import pytest

from linefollow import _kernels
from linefollow.agents.hand import RECORDED, HandController
from linefollow.calibrate import hand_sets
from linefollow.config import ConfigError, PhysicsConfig, QLearningConfig, SimConfig
from linefollow.driving import HandPolicy, drive
from linefollow.sim import Simulator
from linefollow.training import train_qlearning


def test_calibrated_defaults_reproduce_the_gazebo_lap_times_and_the_failure(race_city):
    for speeds, recorded in RECORDED:
        rep = drive(race_city, HandPolicy(HandController(speeds)), laps=1, max_time_s=120)
        if recorded is None:   # Gazebo: left the line at the fifth set
            assert rep.line_lost >= 1
        else:
            assert rep.line_lost == 0 and rep.laps_completed == 1
            assert rep.lap_times_s[0] == pytest.approx(recorded, rel=0.03)


def test_batched_calibration_drives_equal_single_drives(race_city):
    res = hand_sets(SimConfig())
    for r, (speeds, _) in zip(res, RECORDED):
        rep = drive(race_city, HandPolicy(HandController(speeds)), laps=1, max_time_s=120)
        assert r.lost == (rep.line_lost >= 1)
        if not r.lost:
            assert r.lap_s == pytest.approx(rep.lap_times_s[0], abs=1e-9)


def test_ideal_is_the_kinematic_simulator(race_city):
    """--ideal: laps about 8 % faster than Gazebo and no failure at the fifth set."""
    res = hand_sets(SimConfig(physics=PhysicsConfig.ideal()))
    assert not any(r.lost for r in res)
    assert res[3].lap_s == pytest.approx(38.5, abs=0.1)
    assert not PhysicsConfig.ideal().dynamic and PhysicsConfig().dynamic


def _run(backend, physics, race_city, n=3, steps=250):
    sim = Simulator(race_city, n, SimConfig(physics=physics), backend=backend)
    sim.reset()
    rng = np.random.default_rng(0)
    states = []
    for t in range(steps):
        f = sim.step_wheels(rng.uniform(10, 30, size=(n, 2)))
        states.append(f.state.copy())
        if t == 100:
            sim.reset([1])
    return (sim.x, sim.y, sim.yaw, sim.odometer, sim.progress, sim.drivetrain.w, np.array(states))


@pytest.mark.skipif(not _kernels.AVAILABLE, reason="numba is not installed")
@pytest.mark.parametrize("physics", [
    PhysicsConfig(),
    PhysicsConfig(latency=0.1, motor_time_constant=0.02, wheel_slip=0.05, lateral_friction=0.1,
                  motor_gain=0.9, motor_imbalance=0.02),
    PhysicsConfig(sensor_noise=20.0, latency=0.03),
])
def test_numpy_and_numba_drivetrains_are_bit_identical(race_city, physics):
    a = _run("numpy", physics, race_city)
    b = _run("numba", physics, race_city)
    for u, v in zip(a, b):
        assert u.tobytes() == v.tobytes()


@pytest.mark.skipif(not _kernels.AVAILABLE, reason="numba is not installed")
def test_fused_trainer_matches_the_reference_with_latency(race_city):
    cfg = QLearningConfig(episodes=120, max_steps=80, random_start=True)
    sim_cfg = SimConfig(physics=PhysicsConfig(latency=0.09))   # more than a frame: a queue
    a = train_qlearning(race_city, cfg, sim_cfg, seed=3, backend="numpy")
    b = train_qlearning(race_city, cfg, sim_cfg, seed=3, backend="numba")
    assert a.table.q.tobytes() == b.table.q.tobytes()
    assert [e.steps for e in a.episodes] == [e.steps for e in b.episodes]


def test_noise_turns_the_fused_trainer_off_and_is_seeded(race_city):
    noisy = SimConfig(physics=PhysicsConfig(sensor_noise=30.0))
    assert not Simulator(race_city, 1, noisy).fused_ok
    cfg = QLearningConfig(episodes=20, max_steps=50)
    a = train_qlearning(race_city, cfg, noisy, seed=1)
    b = train_qlearning(race_city, cfg, noisy, seed=1)
    assert a.table.q.tobytes() == b.table.q.tobytes()


def test_latency_delays_the_command(race_city):
    phys = dataclasses.replace(PhysicsConfig.ideal(), latency=10 / 210)
    sim = Simulator(race_city, 1, SimConfig(physics=phys))
    sim.reset()
    sim.step_wheels(np.array([[20.0, 20.0]]))
    moved = sim.odometer[0]
    ideal = Simulator(race_city, 1, SimConfig(physics=PhysicsConfig.ideal()))
    ideal.reset()
    ideal.step_wheels(np.array([[20.0, 20.0]]))
    # the command arrives 10 of 15 sub-steps (1/210 s each) into the frame
    assert moved == pytest.approx(ideal.odometer[0] * (1 - 10 / 15), rel=1e-9)


def test_physics_options_are_checked():
    with pytest.raises(ConfigError):
        PhysicsConfig(wheel_slip=1.5)
    with pytest.raises(ConfigError):
        PhysicsConfig(latency=-0.1)
