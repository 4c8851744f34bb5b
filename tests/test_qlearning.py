import numpy as np
import pytest

from linefollow.config import ActionConfig, ConfigError, QLearningConfig, RewardConfig, SimConfig
from linefollow.learners.qlearning import draw
from linefollow.learners.qtable import QTable, QTableError
from linefollow.world.actions import STOP, wheel_table


def test_wheel_table_is_the_originals():
    t = wheel_table(ActionConfig())
    assert t[0] == pytest.approx((15 + 15 / 7, 15 - 15 / 7))
    assert t[1] == pytest.approx((15 + 15 / 8.5, 15 - 15 / 8.5))
    assert t[2] == pytest.approx((15 + 1.5, 15 - 1.5))
    assert t[3] == pytest.approx((15, 15))
    assert t[6] == pytest.approx((15 - 15 / 7, 15 + 15 / 7))
    assert t[STOP] == pytest.approx((0, 0))
    assert list(RewardConfig().table()) == [-3, -2, -1, 0, -1, -2, -3, -1000]


def test_epsilon_schedule_is_per_episode_and_documented():
    cfg = QLearningConfig()
    assert cfg.epsilon(0) == pytest.approx(1.0)
    assert cfg.epsilon(500) == pytest.approx(0.61, abs=0.005)
    assert cfg.epsilon(1000) == pytest.approx(0.374, abs=0.005)
    assert cfg.epsilon(2000) == pytest.approx(0.144, abs=0.005)


def test_update_is_the_bellman_rule_and_the_lost_state_is_terminal():
    t = QTable()
    t.q[4] = [0, 0, 0, 0, 0, 0, -10]
    t.update(np.array([3]), np.array([2]), np.array([-1.0]), np.array([4]), np.array([False]))
    assert t.q[3, 2] == pytest.approx(0.8 * (-1 + 0.95 * 0))
    t.q[7] = 50.0  # must never be bootstrapped from
    t.update(np.array([5]), np.array([6]), np.array([-1000.0]), np.array([7]), np.array([True]))
    assert t.q[5, 6] == pytest.approx(-800.0)


def test_greedy_stops_when_lost_and_explores_uniformly():
    t = QTable()
    t.q[3, 4] = 1.0
    assert list(t.greedy(np.array([3, 7]))) == [4, STOP]
    u, acts = draw(np.random.default_rng(0), 7000)   # what every loop explores with
    counts = np.bincount(acts, minlength=7)
    assert counts.min() > 850 and acts.max() < 7 and 0 <= u.min() and u.max() < 1


def test_save_load_round_trip_and_bad_files(tmp_path):
    t = QTable()
    t.q[:] = np.arange(56).reshape(8, 7)
    p = tmp_path / "q.npy"
    t.save(p)
    assert np.array_equal(QTable.load(p).q, t.q)
    with pytest.raises(QTableError, match="no such"):
        QTable.load(tmp_path / "missing.npy")
    (tmp_path / "corrupt.npy").write_bytes(b"\x93NUMPY garbage")
    with pytest.raises(QTableError, match="not a readable"):
        QTable.load(tmp_path / "corrupt.npy")
    np.save(tmp_path / "shape.npy", np.zeros((7, 8)))
    with pytest.raises(QTableError, match="shape"):
        QTable.load(tmp_path / "shape.npy")
    np.save(tmp_path / "nan.npy", np.full((8, 7), np.nan))
    with pytest.raises(QTableError, match="finite"):
        QTable.load(tmp_path / "nan.npy")
    np.save(tmp_path / "obj.npy", np.array([{"a": 1}], dtype=object))
    with pytest.raises(QTableError):
        QTable.load(tmp_path / "obj.npy")


def test_text_form_names_states_and_marks_the_best_action():
    t = QTable()
    t.q[3, 3] = 5.0
    text = t.to_text()
    assert "3 middle" in text and "5.000*" in text and "sharp right" in text


def test_line_rewards_are_config_the_simulator_and_learner_read():
    """The reward table is a config field: the simulator's frames carry it, a bad one is refused."""
    from linefollow.engines.core.simulator import Simulator
    from linefollow.world.track import load_track

    track = load_track("race_city")
    flat = SimConfig(reward=RewardConfig(line_rewards="1,2,3,4,5,6,7,-50"))
    frame = Simulator(track, 1, flat).reset()
    assert frame.reward[0] == float(frame.state[0]) + 1.0
    for bad in ("1,2,3", "a,b,c,d,e,f,g,h", "0,0,0,0,0,0,0,inf"):
        with pytest.raises(ConfigError, match="line-rewards"):
            RewardConfig(line_rewards=bad)


def test_line_rewards_change_what_q_learning_learns(tmp_path):
    from linefollow.cli.app import main

    for name, extra in (("a", []), ("b", ["--line-rewards", "0,0,0,0,0,0,0,-1000"])):
        assert main(["train", "--episodes", "30", "--seed", "0", "--quiet",
                     "--out", str(tmp_path / name), *extra]) == 0
    a = np.load(tmp_path / "a" / "q_table.npy")
    b = np.load(tmp_path / "b" / "q_table.npy")
    assert not np.array_equal(a, b)


def test_a_q_table_policy_drives_each_state_at_its_greedy_actions_wheels():
    from linefollow.engines.frame import Frame
    from linefollow.policies import QTablePolicy

    q = np.random.default_rng(4).normal(size=QTable.shape)
    policy = QTablePolicy(QTable(q))
    states = np.arange(QTable.shape[0])
    frame = Frame(None, states, None, None, None)
    want = wheel_table(SimConfig().actions)[QTable(q).greedy(states)]
    assert np.array_equal(policy.wheels(frame), want)
    assert len({tuple(w) for w in want}) > 2          # the table tells the states apart


@pytest.mark.parametrize("which", ["learned", "loses the line"])
def test_a_q_table_drive_in_one_call_a_frame_reports_what_the_frame_loop_does(
        race_city, trained_q, which, monkeypatch):
    """``drive`` steps a state-driven policy with the compiled one-robot step (no trajectory
    asked for); the frame loop (a trajectory asked for) gives the same report, line losses,
    restarts and lap times included, with and without the circle."""
    from linefollow.config import PhysicsConfig
    from linefollow.driving import drive as driving
    from linefollow.driving.drive import drive
    from linefollow.engines.core import _kernels
    from linefollow.policies import QTablePolicy

    if not _kernels.AVAILABLE:
        pytest.skip("numba is not installed")
    fast_drives = []
    by_state = driving._drive_by_state
    monkeypatch.setattr(driving, "_drive_by_state",
                        lambda *a: fast_drives.append(1) or by_state(*a))
    q = trained_q.table.q.copy()
    if which == "loses the line":
        q[:, 0] += 1e3                       # always the sharpest turn of one side
    for cfg in (SimConfig(), SimConfig(physics=PhysicsConfig(friction_circle=True))):
        policy = QTablePolicy(QTable(q), cfg)
        fast = drive(race_city, policy, laps=2, sim_cfg=cfg, max_time_s=190.0).to_dict()
        rows: list = []
        slow = drive(race_city, policy, laps=2, sim_cfg=cfg, max_time_s=190.0,
                     trajectory=rows).to_dict()
        assert fast == slow and len(rows) == fast["steps"] + 1 and len(fast_drives) == 1
        fast_drives.clear()
        assert (fast["line_lost"] > 3) == (which == "loses the line")
        assert (fast["laps_completed"] == 2) == (which == "learned")


def test_laps_of_one_robot_is_its_entry_of_laps(race_city):
    from linefollow.engines.core.simulator import Simulator

    sim = Simulator(race_city, 5, backend="numpy")
    length = race_city.length
    sim.progress[:] = [0.0, length - 1e-9, length, 2 * length + 0.5, np.nextafter(3 * length, 0)]
    assert [sim.laps_of(i) for i in range(5)] == sim.laps.tolist() == [0, 0, 1, 2, 2]
