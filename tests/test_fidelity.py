"""The calibrated simulator against the original's only real figures (Gazebo lap times)."""

import dataclasses

import numpy as np
import pytest

from linefollow.config import ConfigError, PhysicsConfig, QLearningConfig, SimConfig
from linefollow.driving.drive import HandPolicy, drive
from linefollow.driving.hand import RECORDED, HandController
from linefollow.engines.core import _kernels
from linefollow.engines.core.simulator import Simulator
from linefollow.learners.qlearning import train_qlearning
from linefollow.tools.calibrate import hand_sets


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
    PhysicsConfig(max_wheel_speed=20.0, friction_circle=True),
    PhysicsConfig(friction_circle=True, latency=0.05, motor_time_constant=0.02, lateral_friction=0.3),
])
def test_numpy_and_numba_drivetrains_are_bit_identical(race_city, physics):
    a = _run("numpy", physics, race_city)
    b = _run("numba", physics, race_city)
    for u, v in zip(a, b):
        assert u.tobytes() == v.tobytes()


def _substep_reference(dt, x, y, yaw, odo, steps, wheels):
    """Drivetrain.step as it was: every sub-step its own arc, the yaw wrapped each time."""
    from linefollow.engines.core import robot

    rows = np.arange(len(x))
    m = steps
    dt.buf[rows, m % dt.nbuf, 0] = dt.gain_r * wheels[:, 0]
    dt.buf[rows, m % dt.nbuf, 1] = dt.gain_l * wheels[:, 1]
    for j in range(dt.k):
        if j == dt.rr:
            sel = m >= dt.d
            dt.recv[sel] = dt.buf[rows[sel], ((m - dt.d) % dt.nbuf)[sel]]
        tick = (m * dt.k + j) % dt.p == 0
        dt.applied[tick] = dt.recv[tick]
        dw = (dt.applied - dt.w) * dt.alpha
        dt.w += np.minimum(np.maximum(dw, -dt.max_dw), dt.max_dw)
        v = dt.ground * (dt.r * (dt.w[:, 0] + dt.w[:, 1]) / 2.0)
        om = dt.ground * (dt.r * (dt.w[:, 0] - dt.w[:, 1]) / dt.b)
        with np.errstate(divide="ignore", invalid="ignore"):
            om = np.where(np.abs(v * om) > dt.lat, np.copysign(dt.lat / np.abs(v), om), om)
        x[:], y[:], yaw[:] = robot.integrate(x, y, yaw, v, om, dt.h, dt.portable)
        odo += np.abs(v) * dt.h


@pytest.mark.parametrize("physics", [
    PhysicsConfig(),
    PhysicsConfig(latency=0.1, motor_time_constant=0.02, wheel_slip=0.05, lateral_friction=0.1,
                  motor_gain=0.9, motor_imbalance=0.02),
])
def test_merged_arcs_are_the_substep_integration(race_city, physics):
    """Merging sub-steps of equal (v, omega) into one arc changes the motion by rounding only."""
    n = 6
    sim = Simulator(race_city, n, SimConfig(physics=physics), backend="numpy")
    sim.reset()
    ref = Simulator(race_city, n, SimConfig(physics=physics), backend="numpy")
    ref.reset()
    x, y, yaw, odo = ref.x.copy(), ref.y.copy(), ref.yaw.copy(), ref.odometer.copy()
    rng = np.random.default_rng(3)
    wheels_table = sim.wheels
    for _ in range(300):
        wheels = wheels_table[rng.integers(0, 7, n)] * rng.uniform(0.5, 2.0)
        sim._drive(wheels)
        _substep_reference(ref.drivetrain, x, y, yaw, odo, ref.steps, wheels)
        ref.steps += 1
        dtr, dref = sim.drivetrain, ref.drivetrain
        for a, b in ((dtr.w, dref.w), (dtr.applied, dref.applied), (dtr.recv, dref.recv)):
            assert a.tobytes() == b.tobytes()
        np.testing.assert_allclose(sim.x, x, rtol=0, atol=1e-9)
        np.testing.assert_allclose(sim.y, y, rtol=0, atol=1e-9)
        np.testing.assert_allclose(np.angle(np.exp(1j * (sim.yaw - yaw))), 0, atol=1e-9)
        np.testing.assert_allclose(sim.odometer, odo, rtol=1e-12)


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
