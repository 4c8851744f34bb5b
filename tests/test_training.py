import numpy as np
import pytest

from linefollow.config import QLearningConfig
from linefollow.driving.drive import HandPolicy, drive
from linefollow.driving.hand import RECORDED, HandController
from linefollow.engines.core import _kernels
from linefollow.learners import qlearning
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


def _same_as_the_reference(race_city, cfg, seed=4):
    a = train_qlearning(race_city, cfg, seed=seed, backend="numpy")
    b = train_qlearning(race_city, cfg, seed=seed, backend="numba")
    assert a.table.q.tobytes() == b.table.q.tobytes()
    assert qlearning.csv_text(a.episodes) == qlearning.csv_text(b.episodes)
    return b


@pytest.mark.skipif(not _kernels.AVAILABLE, reason="numba is not installed")
@pytest.mark.parametrize("max_steps, chunk", [(60, 4096), (61, 4096), (64, 16), (61, 16)])
def test_the_kernels_own_restarts_and_raw_draws_are_the_reference_loops(race_city, max_steps,
                                                                        chunk, monkeypatch):
    """From the default start the kernel restarts the robot and makes the exploration draws
    from raw words: every chunk at 60 steps; none at 61 (an odd count: numpy's draws); with
    chunks of 16, several an episode, and at 61 an odd last chunk, after which the generator
    holds a half and numpy draws until an odd count again."""
    monkeypatch.setattr(qlearning, "DRAW_CHUNK", chunk)
    res = _same_as_the_reference(race_city, QLearningConfig(episodes=50, max_steps=max_steps))
    assert {e.end for e in res.episodes} == {"lost", "truncated"}


@pytest.mark.skipif(not _kernels.AVAILABLE, reason="numba is not installed")
def test_a_chunk_the_kernel_gives_back_is_drawn_by_numpy_from_the_same_place(race_city,
                                                                               monkeypatch):
    """numpy redraws an action half in about 4 of 2**32; the kernel then hands the chunk back.
    Here every chunk is handed back: the generator is wound back and numpy draws it."""
    given_back = []
    init, give_back = qlearning.RawDraws.__init__, qlearning.RawDraws.give_back

    def rejecting(self, *args):
        init(self, *args)
        self.reject_below = np.uint64(2 ** 32)

    monkeypatch.setattr(qlearning.RawDraws, "__init__", rejecting)
    monkeypatch.setattr(qlearning.RawDraws, "give_back",
                        lambda self, raw: (given_back.append(len(raw)), give_back(self, raw)))
    _same_as_the_reference(race_city, QLearningConfig(episodes=40, max_steps=60))
    assert given_back == [90] * 40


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
