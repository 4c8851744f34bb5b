"""The MuJoCo engine (engines/mujoco): behind the same env, drive and CLI as the core, calibrated to
the original's Gazebo laps. Skipped when mujoco or a working GL is missing (CI installs both:
the extra ``mujoco`` and scripts/gl-deps.sh)."""

from __future__ import annotations

import hashlib
import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest


def _why_not() -> str | None:
    """Why the MuJoCo engine cannot run here (None: it can)."""
    from linefollow.common.errors import LinefollowError

    try:
        from linefollow.engines.mujoco import gl

        mujoco = gl.mujoco_module()
        gl.OffscreenRenderer(mujoco.MjModel.from_xml_string("<mujoco/>"), 1, 1, "mipmap").close()
    except LinefollowError as exc:
        return str(exc)
    return None


WHY = _why_not()
pytestmark = pytest.mark.skipif(WHY is not None, reason=WHY or "")


def _sim(track, n=1, mujoco=None, **kw):
    from linefollow.engines.mujoco.simulator import MujocoSimulator

    return MujocoSimulator(track, n, max_steps=None, mujoco=mujoco, **kw)


# -- the env ------------------------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("obs", ["state", "row", "rows"])
@pytest.mark.parametrize("actions", ["steer", "wheels"])
def test_the_env_checker_passes(obs, actions):
    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env

    from linefollow.env.gym_env import LineFollowEnv

    env = LineFollowEnv(obs=obs, actions=actions, engine="mujoco")
    assert type(env.sim).__name__ == "MujocoSimulator"
    check_env(env, skip_render_check=True)
    made = gym.make("linefollow/LineFollow-v0", obs=obs, actions=actions, engine="mujoco")
    assert type(made.unwrapped.sim).__name__ == "MujocoSimulator"
    check_env(made.unwrapped, skip_render_check=True)
    made.close()


def _digest(seed: int, steps: int = 150) -> str:
    """Every observation, reward, flag and info of a random-action run, hashed."""
    from linefollow.env.gym_env import LineFollowEnv

    h = hashlib.sha256()
    e = LineFollowEnv(obs="rows", k=2, engine="mujoco", random_start=True, start_lateral=0.02)
    obs, info = e.reset(seed=seed)
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        obs, r, term, trunc, info = e.step(int(rng.integers(7)))
        h.update(np.ascontiguousarray(obs).tobytes() + np.float64(r).tobytes())
        h.update(bytes([term, trunc]) + repr(sorted(info.items())).encode())
        if term or trunc:
            obs, info = e.reset()
    return h.hexdigest()


@pytest.mark.slow
def test_same_seed_same_bytes():
    assert _digest(3) == _digest(3)
    assert _digest(3) != _digest(4)


def test_the_vector_env_steps_mujoco_robots():
    from linefollow.env.gym_env import LineFollowVectorEnv

    v = LineFollowVectorEnv(num_envs=3, obs="state", engine="mujoco")
    obs, info = v.reset(seed=1)
    for _ in range(5):
        obs, r, term, trunc, info = v.step(np.zeros(3, dtype=np.int64))
    assert obs.shape == (3,) and type(v._fleet.sim).__name__ == "MujocoSimulator"
    assert not term.any()


# -- the world: camera and rest pose -------------------------------------------------------------


def _line_pixels(frame) -> tuple[int, int]:
    from linefollow.world.perception import middle_rows, segment

    line = np.flatnonzero(segment(middle_rows(frame.image))[0])
    return int(line[0]), int(line[-1])


def test_the_camera_sees_the_line_the_core_sees(race_city):
    """At 40 poses on the line the MuJoCo camera sees the line where the core's ray cast does,
    to a pixel at either edge; so the line states agree but where an edge sits on a state's
    boundary (measured: 38 of 40 with the default bilinear filter, 39 with nearest)."""
    from linefollow.engines.core.simulator import Simulator
    from linefollow.world.track import Pose

    mj, core = _sim(race_city), Simulator(race_city, 1, max_steps=None)
    agree, states = 0, set()
    for s in np.linspace(0, race_city.length, 41)[:-1]:
        xy, yaw = race_city.line.point_at(s)
        pose = [Pose(float(xy[0]), float(xy[1]), float(yaw))]
        a, b = mj.reset(poses=pose), core.reset(poses=pose)
        (a0, a1), (b0, b1) = _line_pixels(a), _line_pixels(b)
        assert abs(a0 - b0) <= 1 and abs(a1 - b1) <= 1, (s, (a0, a1), (b0, b1))
        agree += int(a.state[0] == b.state[0])
        states.add(int(b.state[0]))
    assert agree >= 38, agree
    assert len(states) >= 2      # corners and straights: more than one state compared


def test_the_robot_rests_on_its_caster_as_in_gazebo(race_city):
    """The settled robot's nose-down tilt (3.55 deg) and its camera: the core's effective pose
    (CameraConfig) within a millimetre and 0.2 deg."""
    from linefollow.config import CameraConfig

    sim = _sim(race_city)
    w, x, y, z = sim.rest.quat
    pitch = math.degrees(math.asin(2 * (w * y - z * x)))
    assert pitch == pytest.approx(3.55, abs=0.05)
    cam, core = sim.camera_at_rest(), CameraConfig()
    assert cam.height_above_ground == pytest.approx(core.height_above_ground, abs=1e-3)
    assert cam.forward_of_axle == pytest.approx(core.forward_of_axle, abs=1.5e-3)
    assert cam.pitch == pytest.approx(core.pitch, abs=math.radians(0.2))
    sim.reset()
    assert sim.body_state(0)["v"] == pytest.approx(0.0, abs=1e-3)
    assert math.degrees(sim.body_state(0)["pitch"]) == pytest.approx(pitch, abs=1e-6)


def test_an_unstable_simulation_is_an_error_not_a_silent_reset(race_city, tmp_path,
                                                               monkeypatch):
    """MuJoCo only warns when a simulation blows up: the engine checks every frame. (An
    explicit integrator with a stiff servo and no torque limit: kv h / I is about 10^4.)"""
    from linefollow.config import MujocoConfig, PhysicsConfig, SimConfig
    from linefollow.engines.mujoco.gl import MujocoWarning
    from linefollow.engines.mujoco.simulator import MujocoSimulator

    monkeypatch.chdir(tmp_path)      # MuJoCo writes MUJOCO_LOG.TXT where it runs
    cfg = SimConfig(physics=PhysicsConfig(motor_torque=0.0))
    with pytest.raises(MujocoWarning, match="MuJoCo warnings"):
        sim = MujocoSimulator(race_city, 1, cfg, mujoco=MujocoConfig(integrator="Euler",
                                                                     servo_gain=1e4))
        sim.reset()
        for _ in range(20):
            sim.step_wheels(np.array([[60.0, -60.0]]))


# -- drivers trained or tuned in the core, driven in MuJoCo --------------------------------------


@pytest.mark.slow
def test_a_q_table_learned_in_the_core_laps_in_mujoco(race_city):
    from linefollow.driving.drive import drive
    from linefollow.learners.qlearning import train_qlearning
    from linefollow.policies import QTablePolicy

    table = train_qlearning(race_city, seed=0).table
    rep = drive(race_city, QTablePolicy(table), laps=3, engine="mujoco")
    assert rep.laps_completed == 3 and rep.line_lost == 0, rep.summary()


def test_the_memory_driver_calibrates_its_encoders_and_races_in_mujoco(race_city):
    """MuJoCo's tyres roll on a smaller radius than the core's calibration says (the encoders
    read 7.7 % short a lap): closing the loop corrects it, and the second lap races."""
    import dataclasses

    from linefollow.config import SimConfig
    from linefollow.driving.drive import drive
    from linefollow.driving.memory import MemoryPolicy

    cfg = SimConfig()
    cfg = dataclasses.replace(cfg, physics=dataclasses.replace(cfg.physics, friction_circle=True))
    policy = MemoryPolicy(cfg)
    rep = drive(race_city, policy, laps=2, sim_cfg=cfg, engine="mujoco")
    assert rep.laps_completed == 2 and rep.line_lost == 0, rep.summary()
    assert policy.lap_length == pytest.approx(race_city.length, rel=0.01)
    assert policy.odometry_scale > 1.03
    assert rep.lap_times_s[1] < 0.8 * rep.lap_times_s[0]


def _fifth_set(mujoco):
    from linefollow.driving.drive import HandPolicy, drive
    from linefollow.driving.hand import RECORDED, HandController
    from linefollow.world.track import race_city

    speeds, recorded = RECORDED[4]
    assert recorded is None          # the set the original lost the line at
    return drive(race_city(), HandPolicy(HandController(speeds)), laps=1, max_time_s=120,
                 engine="mujoco", mujoco=mujoco)


@pytest.mark.slow
def test_the_fifth_set_leaves_the_line_as_in_gazebo_and_laps_with_the_original_values():
    from linefollow.config import MujocoConfig

    calibrated = _fifth_set(None)
    assert calibrated.laps_completed == 0 and calibrated.line_lost >= 1, calibrated.summary()
    original = _fifth_set(MujocoConfig.original())
    assert original.laps_completed == 1 and original.line_lost == 0, original.summary()


# -- the command line ----------------------------------------------------------------------------


@pytest.mark.slow
def test_drive_and_compare_with_engine_mujoco(capsys):
    from linefollow.cli.app import main

    assert main(["drive", "--policy", "hand", "--engine", "mujoco", "--laps", "1",
                 "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["engine"] == "mujoco" and rep["laps_completed"] == 1
    assert main(["compare", "--engine", "mujoco", "--drivers", "hand,pid", "--laps", "1"]) == 0
    out = capsys.readouterr().out
    assert "mujoco" in out and "ratio to core" in out, out


def _cli(*args: str, **env: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "linefollow", *args], capture_output=True,
                          text=True, env={**os.environ, **env}, timeout=120)


def test_without_a_working_gl_one_line_says_what_to_install():
    out = _cli("drive", "--policy", "hand", "--engine", "mujoco", "--laps", "1",
               MUJOCO_GL="bogus")
    assert out.returncode == 2
    assert out.stderr.count("\n") == 1 and "Traceback" not in out.stderr, out.stderr
    assert "libegl1" in out.stderr and "libosmesa6" in out.stderr


def test_without_mujoco_one_line_names_the_extra(tmp_path):
    (tmp_path / "mujoco.py").write_text("raise ImportError('no mujoco here')\n")
    out = _cli("drive", "--policy", "hand", "--engine", "mujoco", "--laps", "1",
               PYTHONPATH=os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")]))
    assert out.returncode == 2
    assert out.stderr.count("\n") == 1 and "pip install -e '.[mujoco]'" in out.stderr, out.stderr
