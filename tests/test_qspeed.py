"""The original's speed learner (Speed_4), train --algo q-speed: states, actions, reward, runs."""

import json

import numpy as np
import pytest

from linefollow.cli import app as cli
from linefollow.config import QLearningConfig, SimConfig, SpeedQConfig
from linefollow.engines.frame import Frame
from linefollow.learners import qspeed
from linefollow.learners.qlearning import train_qlearning


def _frame(states):
    states = np.asarray(states)
    return Frame(np.zeros((len(states), 1, 50), np.uint8), states, np.zeros(len(states)),
                 states == 7, np.zeros(len(states), bool))


def test_states_bins_lost_and_stopped():
    lr = qspeed.SpeedLearner(5, SpeedQConfig(), SimConfig())
    lr.speed[:] = [20.0, 24.99, 25.0, 40.0, 0.0]
    assert lr.states(np.array([3, 3, 0, 6, 3])).tolist() == [3, 3, 7, 27, qspeed.STOPPED]
    assert lr.states(np.array([7, 7, 7, 7, 7])).tolist() == [qspeed.LOST] * 5


def test_actions_change_the_speed_and_steering_keeps_it():
    lr = qspeed.SpeedLearner(4, SpeedQConfig(), SimConfig())
    lr.speed[:] = 30.0
    w = lr.wheels(np.array([0, 3, 6, 3]))              # steering: the speed stays (defect fixed)
    assert lr.speed.tolist() == [30.0] * 4
    assert w[1].tolist() == [30.0, 30.0] and w[0, 0] == pytest.approx(30 + 30 / 7)
    w = lr.wheels(np.array([qspeed.SLOWER, qspeed.FASTER, qspeed.HALT, qspeed.FASTER]))
    assert lr.speed.tolist() == pytest.approx([28.5, 31.5, 0.0, 31.5])
    assert w[0, 0] == pytest.approx(28.5 * (1 + 1 / 7))   # slower keeps the last steering
    assert w[2].tolist() == [0.0, 0.0]
    lr.speed[:] = [20.0, 40.0, 0.0, 0.0]
    lr.wheels(np.array([qspeed.SLOWER, qspeed.FASTER, qspeed.FASTER, 3]))
    assert lr.speed.tolist() == [20.0, 40.0, 20.0, 0.0]  # within [low, high]; restart at low


def test_reward_is_two_line_plus_one_speed():
    lr = qspeed.SpeedLearner(4, SpeedQConfig(), SimConfig())
    lr.speed[:] = [40.0, 20.0, 30.0, 0.0]
    s, r, lost = lr.observe(_frame([3, 1, 7, 3]))
    assert r.tolist() == [0 + 3, 2 * -2 + 0, 2 * -1000 + 0, 0 - 3]
    assert lost.tolist() == [False, False, True, False] and s[2] == qspeed.LOST


def test_speed4_starts_on_race_city_and_quarters_elsewhere(race_city):
    assert len(qspeed.start_poses(race_city)) == 4
    from linefollow.world.track import random_track

    t = random_track(5)
    poses = qspeed.start_poses(t)
    s, d, _ = t.line.project(np.array([[p.x, p.y] for p in poses]))
    assert np.allclose(d, 0, atol=1e-6) and np.allclose(np.diff(s), t.length / 4, rtol=1e-3)


def _train(race_city, seed, episodes=150):
    cfg = QLearningConfig(episodes=episodes, max_steps=100)
    task = qspeed.task(SpeedQConfig(), SimConfig(), race_city)
    return train_qlearning(race_city, cfg, SimConfig(), seed=seed, task=task)


def test_training_is_seeded_and_fills_the_speed_table(race_city):
    a, b, c = _train(race_city, 1), _train(race_city, 1), _train(race_city, 2)
    assert a.table.q.shape == (30, 10) and a.table.q.tobytes() == b.table.q.tobytes()
    assert a.table.q.tobytes() != c.table.q.tobytes()
    assert max(e.steps for e in a.episodes) <= 100
    assert np.count_nonzero(a.table.q[:28]) > 50 and not a.table.q[qspeed.LOST].any()


def test_train_and_drive_a_q_speed_run(tmp_path, capsys):
    out = tmp_path / "qs"
    assert cli.main(["train", "--algo", "q-speed", "--episodes", "300", "--quiet",
                     "--out", str(out)]) == 0
    conf = json.loads((out / "config.json").read_text())
    assert conf["algo"] == "q-speed" and conf["q_speed"]["low"] == 20.0
    assert conf["qlearning"]["max_steps"] == 100
    capsys.readouterr()
    cli.main(["drive", "--q-table", str(out / "q_table.npy"), "--laps", "1", "--json",
              "--max-time", "20"])
    rep = json.loads(capsys.readouterr().out)
    assert rep["policy"] == "q-speed" and rep["steps"] > 0
    # a q-speed table without its config.json is refused in one line, not misread
    (tmp_path / "bare").mkdir()
    (tmp_path / "bare" / "q_table.npy").write_bytes((out / "q_table.npy").read_bytes())
    assert cli.main(["drive", "--q-table", str(tmp_path / "bare" / "q_table.npy")]) == 2
    assert "shape" in capsys.readouterr().err


@pytest.mark.parametrize("bad", [["--obs", "rows"], ["--q-speed-low", "50"]])
def test_q_speed_refuses_what_it_cannot_do(bad, capsys):
    assert cli.main(["train", "--algo", "q-speed", "--episodes", "1", "--quiet", *bad]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


@pytest.mark.slow
def test_the_documented_seed_laps_at_its_lowest_speed(race_city):
    """README: seed 0 with Speed_4's defaults laps race_city 3/3 at 20 rad/s (66.3 s a lap)."""
    from linefollow.driving.drive import drive

    cfg = QLearningConfig(max_steps=SpeedQConfig().max_steps)
    task = qspeed.task(SpeedQConfig(), SimConfig(), race_city)
    table = train_qlearning(race_city, cfg, SimConfig(), seed=0, task=task).table
    rep = drive(race_city, qspeed.SpeedQPolicy(table, SpeedQConfig(), SimConfig()), laps=3)
    assert rep.laps_completed == 3 and rep.line_lost == 0
    assert rep.lap_times_s[1] == pytest.approx(66.29, abs=0.05)
