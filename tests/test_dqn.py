"""Deep Q-learning: targets, learning beats chance, model round trip, CLI, Ctrl-C, no torch."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from linefollow import policies
from linefollow.cli.app import main
from linefollow.config import ConfigError, DQNConfig
from linefollow.driving.drive import drive
from linefollow.learners import dqn

torch = pytest.importorskip("torch")

# A short run that learns something in a few seconds: quick epsilon decay, early learning.
SHORT = DQNConfig(steps=5000, learning_starts=500, train_frequency=1, target_update=250,
                  buffer_size=5000, batch_size=64, epsilon_fraction=0.5, max_steps=400,
                  num_envs=1)


class RandomPolicy:
    name = "random"

    def __init__(self, seed, sim_cfg=None):
        from linefollow.config import SimConfig
        from linefollow.world.actions import wheel_table

        self.rng = np.random.default_rng(seed)
        self.table = wheel_table((sim_cfg or SimConfig()).actions)

    def wheels(self, frame):
        return self.table[self.rng.integers(0, 7, size=len(frame.state))]


@pytest.fixture(scope="module")
def short_run(race_city):
    return dqn.train_dqn(race_city, SHORT, seed=0)


def test_double_dqn_targets_use_the_online_net_to_pick_and_the_target_net_to_score():
    online = torch.nn.Linear(2, 3, bias=False)
    target = torch.nn.Linear(2, 3, bias=False)
    with torch.no_grad():
        online.weight.copy_(torch.tensor([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]]))   # picks by x
        target.weight.copy_(torch.tensor([[10.0, 0.0], [0.0, 20.0], [0.0, 100.0]]))
    s2 = torch.tensor([[1.0, 0.0], [0.0, 1.0]])
    r = torch.tensor([1.0, 1.0])
    alive = torch.zeros(2)
    double = dqn.td_targets(online, target, s2, r, alive, 0.5, double=True)
    plain = dqn.td_targets(online, target, s2, r, alive, 0.5, double=False)
    assert double.tolist() == [1 + 0.5 * 10, 1 + 0.5 * 20]     # target's value of online's pick
    assert plain.tolist() == [1 + 0.5 * 10, 1 + 0.5 * 100]     # target's own max
    lost = torch.tensor([1.0, 0.0])                              # terminal: reward only
    assert dqn.td_targets(online, target, s2, r, lost, 0.5, True).tolist() == [1.0, 11.0]


def test_replay_memory_adds_many_transitions_at_once_and_overwrites_the_oldest():
    mem = dqn.ReplayMemory(5, 2)
    obs = np.arange(14, dtype=np.uint8).reshape(7, 2)
    mem.add(obs[:3], obs[:3] + 100, np.arange(3), np.arange(3) * 0.5, np.array([0, 1, 0]))
    assert mem.size == 3 and mem.pos == 3
    mem.add(obs[3:], obs[3:] + 100, np.arange(3, 7), np.arange(3, 7) * 0.5, np.zeros(4))
    # 7 transitions into 5 places: 5 and 6 replaced 0 and 1, in the order they came
    assert mem.size == 5 and mem.pos == 2
    assert mem.actions.tolist() == [5, 6, 2, 3, 4]
    assert (mem.obs[0] == obs[5]).all() and (mem.next_obs[1] == obs[6] + 100).all()
    assert mem.lost.tolist() == [0, 0, 0, 0, 0] and mem.rewards[2] == 1.0
    o, a, r, o2, lost = mem.sample(np.random.default_rng(0), 64)
    assert set(a.tolist()) == {2, 3, 4, 5, 6}                  # only what is stored
    for i in range(64):                                        # rows stay together
        k = int(a[i])
        assert torch.allclose(o[i], torch.from_numpy(obs[k]).float() / 255)
        assert torch.allclose(o2[i], torch.from_numpy(obs[k] + 100).float() / 255)
        assert r[i] == k * 0.5


def test_epsilon_greedy_acts_for_every_robot_from_one_batch():
    learner = dqn.QLearner(4, 7, DQNConfig(hidden="8"))
    x = np.random.default_rng(1).integers(0, 256, size=(50, 4)).astype(np.uint8)
    greedy, best_q = learner.act(x, 0.0, np.random.default_rng(0))
    with torch.no_grad():   # the learner's own inputs: x / 255 rounds otherwise than x * (1 / 255)
        q = learner.q_net(dqn._inputs(x))
    assert greedy.tolist() == q.argmax(dim=1).tolist()
    assert np.array_equal(best_q, q.max(dim=1).values.numpy())
    explored, _ = learner.act(x, 1.0, np.random.default_rng(0))
    assert (explored != greedy).sum() > 20 and set(explored.tolist()) <= set(range(7))


def test_adam_takes_the_steps_torch_adam_takes():
    torch.manual_seed(0)
    ours, ref = torch.nn.Linear(5, 3), torch.nn.Linear(5, 3)
    ref.load_state_dict(ours.state_dict())
    opts = dqn.Adam(ours.parameters(), lr=1e-2), torch.optim.Adam(ref.parameters(), lr=1e-2)
    start = ours.weight.detach().clone()
    for _ in range(50):
        x = torch.rand(8, 5)
        for net, opt in zip((ours, ref), opts):
            opt.zero_grad()
            net(x).pow(2).sum().backward()
            opt.step()
    assert (ours.weight - start).abs().max() > 0.1                   # it moved
    for p, q in zip(ours.parameters(), ref.parameters()):
        assert torch.allclose(p, q, atol=1e-6), (p - q).abs().max()


def test_learning_does_not_import_torch_dynamo():
    """torch.optim would (a second of CPU at start): the learner keeps its own Adam."""
    code = ("import sys; from linefollow.learners import dqn; from linefollow.config import DQNConfig; "
            "from linefollow.world.track import load_track; dqn.train_dqn(load_track('race_city'), "
            "DQNConfig(steps=300, learning_starts=100, batch_size=32, num_envs=4), seed=0); "
            "print('torch._dynamo' in sys.modules)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=300)
    assert proc.stdout.strip() == "False", proc.stderr


def test_short_learning_beats_a_random_policy(race_city, short_run):
    assert not short_run.interrupted and short_run.steps == SHORT.steps
    assert short_run.gradient_steps == SHORT.steps - SHORT.learning_starts
    learned = dqn.policy_from_model(short_run.model)
    budget = 40.0   # simulated seconds each (560 steps)
    rep = drive(race_city, learned, laps=3, max_time_s=budget)
    chance = drive(race_city, RandomPolicy(0), laps=3, max_time_s=budget)
    # random steering loses the line about every 35 steps
    assert chance.line_lost >= 8
    assert rep.line_lost <= chance.line_lost / 3, (rep.line_lost, chance.line_lost)
    assert rep.distance_m >= chance.distance_m - 1e-9
    # the episodes' logged figures are there and sane
    eps = short_run.episodes
    assert len(eps) > 10 and all(e.end in ("lost", "truncated") for e in eps)
    assert eps[0].epsilon > eps[-1].epsilon
    assert np.mean([e.steps for e in eps[-5:]]) > np.mean([e.steps for e in eps[:20]])
    assert np.isfinite([e.mean_max_q for e in eps]).all()


def test_same_seed_gives_the_same_model_and_another_seed_does_not(race_city):
    cfg = DQNConfig(steps=800, learning_starts=300, target_update=200, max_steps=200)
    a = dqn.train_dqn(race_city, cfg, seed=3).model["state_dict"]
    b = dqn.train_dqn(race_city, cfg, seed=3).model["state_dict"]
    c = dqn.train_dqn(race_city, cfg, seed=4).model["state_dict"]
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert not all(torch.equal(a[k], c[k]) for k in a)


def test_vector_env_collection_and_every_obs_mode_train(race_city):
    for obs in ("state", "row", "rows"):
        cfg = DQNConfig(steps=600, learning_starts=200, obs=obs, k=2, num_envs=3, max_steps=100,
                        double=False, epsilon_schedule="exp", huber=False, hidden="16")
        res = dqn.train_dqn(race_city, cfg, seed=0)
        assert res.steps >= 600 and res.episodes
        assert res.model["n_inputs"] == {"state": 8, "row": 50, "rows": 100}[obs]
        policy = dqn.policy_from_model(res.model)
        rep = drive(race_city, policy, laps=1, max_time_s=5.0)
        assert rep.steps == 70


def test_model_round_trip_and_the_policy_keeps_its_row_stack(tmp_path, race_city, short_run):
    path = tmp_path / "model.pt"
    dqn.save_model(short_run.model, path)
    policy = policies.model_policy(path)
    assert policy.name == "double-dqn" and policy.k == SHORT.k
    # the loaded net is the trained one
    x = torch.rand(5, short_run.model["n_inputs"])
    ref = dqn.build_qnet(short_run.model["n_inputs"], tuple(short_run.model["hidden"]))
    ref.load_state_dict(short_run.model["state_dict"])
    assert torch.equal(policy.net(x), ref(x))
    # the stack: filled with the first frame after a reset, then shifted, newest last
    from linefollow.engines.core.simulator import Simulator

    sim = Simulator(race_city, 1)
    f0 = sim.reset()
    x0 = policy.inputs(f0).reshape(SHORT.k, 50).copy()
    assert (x0 == f0.image[0, 0]).all()
    f1 = sim.step(np.array([0]))
    x1 = policy.inputs(f1).reshape(SHORT.k, 50)
    assert (x1[:-1] == x0[1:]).all() and (x1[-1] == f1.image[0, 0]).all()
    policy.reset()
    x2 = policy.inputs(f0).reshape(SHORT.k, 50)
    assert (x2 == f0.image[0, 0]).all()


def test_cli_train_writes_the_run_folder_and_drive_uses_the_model(tmp_path, capsys):
    out = tmp_path / "run"
    rc = main(["train", "--algo", "double-dqn", "--obs", "rows", "--steps", "1500", "--seed", "1",
               "--dqn-learning-starts", "500", "--dqn-k", "3", "--max-steps", "300",
               "--out", str(out), "--quiet"])
    assert rc == 0
    for name in ("model.pt", "episodes.csv", "records.json", "config.json"):
        assert (out / name).is_file(), name
    assert not list(out.glob(".partial-*"))
    header = (out / "episodes.csv").read_text().splitlines()[0].split(",")
    for col in ("ret", "steps", "laps", "epsilon", "loss", "mean_max_q"):
        assert col in header
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["algo"] == "double-dqn" and cfg["dqn"]["double"] and cfg["dqn"]["k"] == 3
    assert cfg["dqn"]["max_steps"] == 300
    assert cfg["num_envs"] == cfg["dqn"]["num_envs"] == DQNConfig().num_envs   # its default
    rec = json.loads((out / "records.json").read_text())
    # N robots step together: the last batched step may pass the budget by up to N - 1
    assert 1500 <= rec["steps"] < 1500 + DQNConfig().num_envs and rec["steps_per_second"] > 0
    # the learning curve against wall time: (steps, s) from the start to the end of learning
    curve = np.array(rec["wall_curve"])
    assert curve[0].tolist() == [0, 0] and curve[-1, 0] == rec["steps"]
    assert (np.diff(curve[:, 0]) > 0).all() and (np.diff(curve[:, 1]) >= 0).all()
    assert curve[-1, 1] == pytest.approx(rec["learning_time_s"], abs=1e-3)
    # the same seed again: the same model.pt and episodes.csv, byte for byte
    again = tmp_path / "again"
    assert main(["train", "--algo", "double-dqn", "--obs", "rows", "--steps", "1500", "--seed",
                 "1", "--dqn-learning-starts", "500", "--dqn-k", "3", "--max-steps", "300",
                 "--out", str(again), "--quiet"]) == 0
    for name in ("model.pt", "episodes.csv"):
        assert (again / name).read_bytes() == (out / name).read_bytes(), name
    capsys.readouterr()
    rc = main(["drive", "--model", str(out / "model.pt"), "--laps", "1", "--max-time", "10",
               "--json"])
    rep = json.loads(capsys.readouterr().out)
    # 10 s of driving cannot complete a 49 m lap: exit 1, "fewer laps than asked"
    assert rc == 1 and rep["policy"] == "double-dqn" and rep["track"] == "race_city"
    assert rep["steps"] > 0 and rep["laps_completed"] == 0
    rc = main(["drive", "--model", str(out / "model.pt"), "--laps", "1", "--max-time", "10",
               "--track", "race_city_inner", "--json"])
    assert rc == 1 and json.loads(capsys.readouterr().out)["track"] == "race_city_inner"


def test_ctrl_c_saves_the_model_learned_so_far(tmp_path, monkeypatch, capsys):
    real = dqn.train_dqn

    def interrupted_after_three_episodes(*args, **kw):
        inner = kw["on_episode"]

        def on_episode(log, res):
            inner(log, res)
            if len(res.episodes) >= 3:
                raise KeyboardInterrupt
        kw["on_episode"] = on_episode
        return real(*args, **kw)

    monkeypatch.setattr(dqn, "train_dqn", interrupted_after_three_episodes)
    out = tmp_path / "run"
    rc = main(["train", "--algo", "dqn", "--steps", "100000", "--out", str(out), "--quiet"])
    assert rc == 130
    assert "interrupted" in capsys.readouterr().out
    rec = json.loads((out / "records.json").read_text())
    assert rec["interrupted"] and rec["episodes"] == 3 and rec["steps"] < 100000
    assert policies.model_policy(out / "model.pt").name == "dqn"


def test_bad_model_files_and_options_give_one_error_line(tmp_path, capsys):
    bad = tmp_path / "model.pt"
    bad.write_bytes(b"not a model")
    assert main(["drive", "--model", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not a readable DQN model" in err[0]
    torch.save({"something": 1}, bad)
    assert main(["drive", "--model", str(bad)]) == 2
    assert "not a linefollow DQN model" in capsys.readouterr().err
    assert main(["drive", "--model", str(tmp_path / "missing.pt")]) == 2
    assert main(["train", "--algo", "dqn", "--dqn-epsilon-schedule", "cosine",
                 "--out", str(tmp_path / "x")]) == 2
    assert "epsilon-schedule" in capsys.readouterr().err
    with pytest.raises(ConfigError):
        DQNConfig(hidden="64,x")
    with pytest.raises(ConfigError):
        DQNConfig(gamma=1.5)


def test_without_torch_dqn_says_how_to_install_it(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "torch", None)      # `import torch` now fails
    rc = main(["train", "--algo", "double-dqn", "--steps", "10", "--out", str(tmp_path / "r")])
    assert rc == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and "pip install -e '.[dqn]'" in err[0] and "torch==2.13.0" in err[0]
    assert not (tmp_path / "r" / "model.pt").exists()
    rc = main(["drive", "--model", str(tmp_path / "model.pt")])
    assert rc == 2 and ".[dqn]" in capsys.readouterr().err


def test_import_linefollow_and_its_dqn_module_stay_light_without_torch():
    code = ("import sys; sys.modules['torch'] = None; import linefollow, linefollow.learners.dqn, "
            "linefollow.cli.app, gymnasium; assert 'linefollow/LineFollow-v0' in "
            "gymnasium.registry; print('ok')")
    env = dict(os.environ)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                          timeout=120)
    assert proc.returncode == 0 and proc.stdout.strip() == "ok", proc.stderr
    proc = subprocess.run([sys.executable, "-c", "import linefollow, sys; "
                           "print('torch' in sys.modules, 'linefollow.env.gym_env' in sys.modules)"],
                          capture_output=True, text=True, timeout=120)
    assert proc.stdout.split() == ["False", "False"], proc.stderr


def test_docs_example_runs(tmp_path, monkeypatch):
    """The README example (docs/env-and-dqn.md): trains SB3 on the env, with a tiny budget."""
    pytest.importorskip("stable_baselines3")
    doc = Path(__file__).resolve().parents[1] / "docs" / "env-and-dqn.md"
    text = doc.read_text()
    code = text.split("```python\n", 1)[1].split("```", 1)[0]
    assert "TIMESTEPS = " in code
    code = "\n".join("TIMESTEPS = 300" if ln.startswith("TIMESTEPS = ") else ln
                     for ln in code.splitlines())
    monkeypatch.chdir(tmp_path)
    exec(compile(code, str(doc), "exec"), {"__name__": "__main__"})


@pytest.mark.slow
def test_the_defaults_learn_a_driver_that_laps_race_city_three_times(race_city):
    """Issue 14's pixel learner: ``train --algo double-dqn --obs rows`` with its defaults."""
    res = dqn.train_dqn(race_city, DQNConfig(), seed=0)
    rep = drive(race_city, dqn.policy_from_model(res.model), laps=3)
    assert rep.laps_completed == 3 and rep.line_lost == 0, (rep.laps_completed, rep.line_lost)
