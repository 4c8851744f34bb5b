import numpy as np
import pytest

from linefollow.config import QLearningConfig
from linefollow.driving.drive import HandPolicy, drive
from linefollow.driving.hand import RECORDED, HandController
from linefollow.engines.core import _kernels
from linefollow.learners.qlearning import train_qlearning
from linefollow.policies import QTablePolicy
from linefollow.world.track import race_city_inner


def test_learned_table_drives_three_laps_without_losing_the_line(race_city, trained_q):
    assert len(trained_q.episodes) == 2000 and not trained_q.interrupted
    rep = drive(race_city, QTablePolicy(trained_q.table), laps=3)
    assert rep.laps_completed == 3 and rep.line_lost == 0
    assert len(rep.lap_times_s) == 3
    # 49 m at 0.6 m/s is about 82 s per lap
    assert all(75 < t < 90 for t in rep.lap_times_s)
    assert rep.rms_cross_track_mm < 60


def test_learning_episodes_get_longer(trained_q):
    steps = np.array([e.steps for e in trained_q.episodes])
    assert steps[-200:].mean() > 5 * steps[:200].mean()
    # 15 rad/s = 0.6 m/s at the wheels, less the calibrated slip on the ground
    from linefollow.config import PhysicsConfig
    v = 0.6 * (1 - PhysicsConfig().wheel_slip)
    assert trained_q.records()["mean_speed_m_per_s"] == pytest.approx(v, abs=0.01)


def test_same_seed_gives_the_same_table_and_another_seed_does_not(race_city):
    cfg = QLearningConfig(episodes=200)
    a = train_qlearning(race_city, cfg, seed=5)
    b = train_qlearning(race_city, cfg, seed=5)
    c = train_qlearning(race_city, cfg, seed=6)
    assert a.table.q.tobytes() == b.table.q.tobytes()
    assert a.table.q.tobytes() != c.table.q.tobytes()


@pytest.mark.skipif(not _kernels.AVAILABLE, reason="numba is not installed")
def test_compiled_training_is_identical_to_the_reference_loop(race_city):
    cfg = QLearningConfig(episodes=150, max_steps=60, random_start=True)
    a = train_qlearning(race_city, cfg, seed=2, backend="numpy")
    b = train_qlearning(race_city, cfg, seed=2, backend="numba")
    assert a.table.q.tobytes() == b.table.q.tobytes()
    assert [e.steps for e in a.episodes] == [e.steps for e in b.episodes]
    assert {e.end for e in a.episodes} == {"lost", "truncated"}


def test_step_limit_truncates_episodes(race_city):
    res = train_qlearning(race_city, QLearningConfig(episodes=30, max_steps=20), seed=0)
    assert max(e.steps for e in res.episodes) == 20
    assert any(e.end == "truncated" for e in res.episodes)


def test_parallel_robots_learn_on_one_table(race_city):
    res = train_qlearning(race_city, QLearningConfig(episodes=100), seed=0, num_robots=4)
    assert len(res.episodes) == 100
    assert sorted(e.episode for e in res.episodes) == list(range(100))


def test_learned_table_also_drives_the_inner_line(trained_q):
    rep = drive(race_city_inner(), QTablePolicy(trained_q.table), laps=1)
    assert rep.laps_completed == 1


def test_hand_controller_at_the_fastest_recorded_set_laps(race_city):
    speeds, recorded = RECORDED[3]
    rep = drive(race_city, HandPolicy(HandController(speeds)), laps=1)
    assert rep.laps_completed == 1 and rep.line_lost == 0
    assert rep.lap_times_s[0] == pytest.approx(recorded, rel=0.15)
