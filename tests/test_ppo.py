"""train --algo ppo (--preset race-ppo): a tiny run writes a model.zip that drive reads through
the safe loader and ends with the greedy drive; the same seed writes the same bytes; its options
and the zip's linefollow.json are checked."""

from __future__ import annotations

import json
import zipfile

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("torch")

from linefollow.cli.app import main  # noqa: E402

# Two rollouts of 8 robots x 64 steps: seconds, not a driver.
TINY = ["--preset", "race-ppo", "--steps", "1024", "--num-envs", "8", "--ppo-n-steps", "64",
        "--ppo-batch-size", "128", "--ppo-epochs", "2", "--quiet"]


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("ppo") / "run"
    assert main(["train", *TINY, "--seed", "3", "--out", str(out)]) == 0
    return out


def test_a_tiny_ppo_run_writes_a_drivable_model_and_a_greedy_eval(tiny_run, capsys):
    records = json.loads((tiny_run / "records.json").read_text())
    assert records["algo"] == "ppo" and records["steps"] == 1024 and records["rollouts"] == 2
    greedy = records["greedy"]
    assert greedy["track"] == "race_city" and greedy["laps_requested"] == 3
    assert {"laps_completed", "lap_times_s", "lap_ratios_to_limit"} <= set(greedy)
    curve = (tiny_run / "curve.csv").read_text().splitlines()
    assert curve[0].startswith("wall_s,cpu_s,steps") and len(curve) == 3
    assert [int(r.split(",")[2]) for r in curve[1:]] == [512, 1024]
    with zipfile.ZipFile(tiny_run / "model.zip") as z:
        meta = json.loads(z.read("linefollow.json"))
    assert meta["actions"] == "wheels-normalised" and meta["k"] == 4
    capsys.readouterr()
    code = main(["drive", "--model", str(tiny_run / "model.zip"), "--laps", "1", "--max-time",
                 "20"])
    assert code in (0, 1)               # 1: the lap was not completed in 20 s
    assert "ppo on race_city" in capsys.readouterr().out


def test_the_ppo_driver_commands_wheel_speeds_from_its_inputs(tiny_run):
    from linefollow import load_policy
    from linefollow.config import SimConfig
    from linefollow.engines.core.simulator import Simulator
    from linefollow.world.track import load_track

    policy = load_policy(tiny_run / "model.zip")
    assert type(policy).__name__ == "PPORacePolicy"
    sim = Simulator(load_track("race_city"), 2, SimConfig())
    frame = sim.reset()
    policy.reset()
    for _ in range(5):
        wheels = policy.wheels(frame)
        assert wheels.shape == (2, 2) and np.all((wheels >= 0) & (wheels <= 60.0))
        frame = sim.step_wheels(wheels)


def test_the_last_rollouts_policies_are_kept_and_drive(tiny_run):
    """last_policies.npz: one policy per rollout (2 here), each the network that collected it;
    the first is not the final model's (an update came after it), and each drives."""
    from linefollow.config import SimConfig
    from linefollow.driving.drive import drive
    from linefollow.learners import ppo
    from linefollow.world.track import load_track

    final = ppo.load_policy(tiny_run / "model.zip")
    kept = ppo.load_checkpoints(tiny_run / "last_policies.npz", final)
    assert [s for s, _ in kept] == [512, 1024]
    own = final.model.policy.state_dict()
    first = kept[0][1]
    assert set(first) == set(own)
    assert any(not np.array_equal(first[k], own[k].numpy()) for k in own)
    policy = ppo.load_policy(tiny_run / "model.zip", SimConfig())
    ppo.use_parameters(policy, first)
    assert all(np.array_equal(v.numpy(), first[k])
               for k, v in policy.model.policy.state_dict().items())
    rep = drive(load_track("race_city"), policy, laps=1, max_time_s=5.0)
    assert rep.steps > 0


@pytest.mark.parametrize("spoil", ["not a zip", "pickle", "shape", "nan"])
def test_a_spoilt_last_policies_file_is_one_error(tiny_run, tmp_path, spoil):
    from linefollow.common.errors import LinefollowError
    from linefollow.learners import ppo

    final = ppo.load_policy(tiny_run / "model.zip")
    path = tmp_path / "last_policies.npz"
    with np.load(tiny_run / "last_policies.npz") as z:
        arrays = {k: z[k] for k in z.files}
    name = next(k for k in arrays if k.startswith("0/"))
    if spoil == "not a zip":
        path.write_bytes(b"hello")
    elif spoil == "pickle":          # an object array needs unpickling: never read
        arrays[name] = np.array([{"a": 1}], dtype=object)
        np.savez(path, **arrays)
    elif spoil == "shape":
        arrays[name] = np.zeros(3)
        np.savez(path, **arrays)
    else:
        arrays[name] = np.full_like(arrays[name], np.nan)
        np.savez(path, **arrays)
    with pytest.raises(LinefollowError, match="last_policies.npz"):
        ppo.load_checkpoints(path, final)


@pytest.mark.slow
def test_the_same_seed_writes_the_same_model_bytes(tiny_run, tmp_path):
    """In another process too: SB3 writes its functions' memory addresses into the zip."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    import linefollow

    again = tmp_path / "again"
    src = str(Path(linefollow.__file__).parents[1])      # this code, not an installed copy
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([src, os.environ.get("PYTHONPATH", "")])}
    subprocess.run([sys.executable, "-m", "linefollow.cli.app", "train", *TINY, "--seed", "3",
                    "--out", str(again)], check=True, capture_output=True, env=env)
    assert (again / "model.zip").read_bytes() == (tiny_run / "model.zip").read_bytes()
    assert (again / "episodes.csv").read_text() == (tiny_run / "episodes.csv").read_text()
    assert (again / "last_policies.npz").read_bytes() == \
        (tiny_run / "last_policies.npz").read_bytes()
    other = tmp_path / "other"
    assert main(["train", *TINY, "--seed", "4", "--out", str(other)]) == 0
    assert (other / "model.zip").read_bytes() != (tiny_run / "model.zip").read_bytes()


@pytest.mark.parametrize("argv, words", [
    (["train", "--ppo-gamma", "0.9", "--episodes", "1"], "--ppo-gamma: not an option of --algo"),
    (["train", "--algo", "ppo", "--actions", "wheels", "--reward", "progress"],
     "use --actions wheels-normalised"),
    (["train", "--preset", "race-ppo", "--reward", "table"], "use --reward progress"),
])
def test_wrong_ppo_options_are_one_line(argv, words, tmp_path, capsys):
    assert main([*argv, "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0], err
    assert not (tmp_path / "x").exists()


def _rewrite(src, dst, change) -> None:
    with zipfile.ZipFile(src) as z:
        parts = {n: z.read(n) for n in z.namelist()}
    change(parts)
    with zipfile.ZipFile(dst, "w") as z:
        for n, b in parts.items():
            z.writestr(n, b)


def test_a_ppo_zip_whose_linefollow_json_does_not_fit_is_one_line(tiny_run, tmp_path, capsys):
    def wrong_k(parts):
        parts["linefollow.json"] = json.dumps({**json.loads(parts["linefollow.json"]), "k": 3})

    def no_meta(parts):
        del parts["linefollow.json"]

    for change, words in ((wrong_k, "does not read the 9 inputs"),
                          (no_meta, "continuous actions but has no linefollow.json")):
        path = tmp_path / f"{change.__name__}.zip"
        _rewrite(tiny_run / "model.zip", path, change)
        assert main(["drive", "--model", str(path), "--laps", "1"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and words in err[0], err


def test_anneal_lr_decays_the_learning_rate_to_zero_over_the_budget(tmp_path):
    """--ppo-anneal-lr: SB3's rate at the last update is near 0, at the first the configured."""
    import io

    from stable_baselines3 import PPO

    out = tmp_path / "annealed"
    assert main(["train", *TINY, "--ppo-anneal-lr", "--ppo-learning-rate", "0.001", "--seed", "3",
                 "--out", str(out)]) == 0
    model = PPO.load(io.BytesIO((out / "model.zip").read_bytes()), device="cpu")  # our own file
    assert model.lr_schedule(1.0) == pytest.approx(0.001)
    assert model.lr_schedule(0.0) == pytest.approx(0.0)
    assert model.policy.optimizer.param_groups[0]["lr"] < 0.001 / 2   # at the last rollout


def test_anneal_from_keeps_the_full_rate_until_its_fraction_of_the_budget(tmp_path):
    """--ppo-anneal-from 0.5: the full rate over the first half of the budget, then linear to 0."""
    import io

    from stable_baselines3 import PPO

    out = tmp_path / "late"
    assert main(["train", *TINY, "--ppo-anneal-lr", "--ppo-anneal-from", "0.5",
                 "--ppo-learning-rate", "0.001", "--seed", "3", "--out", str(out)]) == 0
    model = PPO.load(io.BytesIO((out / "model.zip").read_bytes()), device="cpu")  # our own file
    rates = [model.lr_schedule(left) for left in (1.0, 0.6, 0.5, 0.25, 0.0)]
    assert rates == pytest.approx([0.001, 0.001, 0.001, 0.0005, 0.0])


def test_a_gsde_driver_is_read_back_with_its_exploration_weights(tmp_path):
    """--ppo-sde: the safe loader builds the policy with gSDE's weights and drives as SB3 does."""
    import io

    from stable_baselines3 import PPO

    from linefollow import load_policy

    out = tmp_path / "gsde"
    assert main(["train", *TINY, "--ppo-sde", "--ppo-sde-sample-freq", "4", "--seed", "3",
                 "--out", str(out)]) == 0
    own = PPO.load(io.BytesIO((out / "model.zip").read_bytes()), device="cpu")  # our own file
    assert own.use_sde and own.sde_sample_freq == 4
    policy = load_policy(out / "model.zip")
    net = policy.model.policy
    assert net.use_sde and tuple(net.log_std.shape) == (64, 2)
    x = np.random.default_rng(0).uniform(-1, 1, (16, 11)).astype(np.float32)
    mine, _ = policy.model.predict(x, deterministic=True)
    theirs, _ = own.predict(x, deterministic=True)
    np.testing.assert_array_equal(mine, theirs)


def test_initial_action_sets_the_untrained_policy_s_mean_wheel_command(tmp_path):
    """--ppo-initial-action 0.5: the network starts at 3/4 of the cap on both wheels (two tiny
    rollouts later its output bias has moved only a little from there)."""
    from linefollow import load_policy

    biases = {}
    for value in ("0.5", "0"):
        out = tmp_path / value
        assert main(["train", *TINY, "--ppo-initial-action", value, "--seed", "3", "--out",
                     str(out)]) == 0
        biases[value] = load_policy(out / "model.zip").model.policy.action_net.bias.detach()
    np.testing.assert_allclose(biases["0.5"].numpy(), 0.5, atol=0.05)
    np.testing.assert_allclose(biases["0"].numpy(), 0.0, atol=0.05)


def test_the_speed_turn_basis_learns_a_speed_and_a_turn_and_drives_them_as_wheel_speeds(tmp_path):
    """--ppo-action-basis speed-turn: the zip says so, the initial action sets the speed alone,
    and the driver turns the network's (speed, turn) into (speed + turn, speed - turn), as the
    training env does."""
    from linefollow import load_policy
    from linefollow.config import ActionConfig, PPOConfig, RewardConfig, SimConfig
    from linefollow.engines.core.simulator import Simulator
    from linefollow.learners import ppo
    from linefollow.world.track import race_city

    np.testing.assert_array_equal(ppo.to_wheels(np.array([[0.5, 0.25], [-1, 1]]), "speed-turn"),
                                  [[0.75, 0.25], [0.0, -2.0]])
    np.testing.assert_array_equal(ppo.to_wheels(np.array([[0.5, 0.25]]), "wheels"), [[0.5, 0.25]])
    sim_cfg = SimConfig(actions=ActionConfig(actions="wheels-normalised"),
                        reward=RewardConfig(reward="progress"))
    env = ppo.RaceVecEnv(PPOConfig(num_envs=2, action_basis="speed-turn"), sim_cfg, seed=0)
    env.step_async(np.array([[0.5, 0.25], [0.0, -0.5]], np.float32))   # what the env is sent
    np.testing.assert_array_equal(env._actions, [[0.75, 0.25], [-0.5, 0.5]])
    env.close()
    out = tmp_path / "run"
    assert main(["train", *TINY, "--ppo-action-basis", "speed-turn", "--ppo-initial-action", "0.5",
                 "--seed", "3", "--out", str(out)]) == 0
    policy = load_policy(out / "model.zip")
    assert policy.basis == "speed-turn" and policy.model.meta["ppo"]["action_basis"] == "speed-turn"
    np.testing.assert_allclose(policy.model.policy.action_net.bias.detach().numpy(), [0.5, 0.0],
                               atol=0.05)
    policy.model.predict = lambda x, deterministic: (np.array([[0.5, 0.25]], np.float32), None)
    frame = Simulator(race_city(), 1, policy.sim_cfg).reset()
    cap = policy.scale
    np.testing.assert_allclose(policy.wheels(frame), [[1.75 * cap / 2, 1.25 * cap / 2]])


def _both_physics_env(num_envs: int):
    from dataclasses import replace

    from linefollow.config import PPOConfig, SimConfig
    from linefollow.learners import ppo

    sim = SimConfig()
    sim = replace(sim, actions=replace(sim.actions, actions=ppo.ACTIONS),
                  reward=replace(sim.reward, reward="progress"))
    return ppo.BothPhysicsVecEnv(PPOConfig(num_envs=num_envs, rolling=0.0), sim, seed=3)


def test_both_physics_drives_the_first_half_with_the_circle_and_the_second_without():
    """From rest at full throttle the circle's half gains grip-limited wheel speed frame by frame;
    the other half is at the cap within two frames. The seeds are those of one env of all."""
    env = _both_physics_env(8)
    assert [p.fleet.sim.physics.friction_circle for p in env.parts] == [True, False]
    assert env.seed(7) == list(range(7, 15))
    assert len(env.get_attr("render_mode")) == 8
    assert env.reset().shape == (8, env.observation_space.shape[0])
    circle, other = (p.fleet.sim.x.copy() for p in env.parts)
    assert not np.any(circle == other)        # each half draws its own starts
    for _ in range(2):
        env.step_async(np.ones((8, 2), np.float32))
        x, reward, done, infos = env.step_wait()
    wheels = x[:, -3]                  # the right encoder / the cap (cem.features)
    assert np.all(wheels[:4] < 0.1) and np.all(wheels[4:] == 1.0), wheels
    assert reward.shape == done.shape == (8,) and len(infos) == 8
    env.close()


def test_both_physics_learns_the_same_bytes_twice_and_not_those_of_one_physics(tmp_path):
    runs = {}
    for name, extra in (("a", ["--ppo-both-physics"]), ("b", ["--ppo-both-physics"]),
                        ("circle", ["--friction-circle"])):
        runs[name] = tmp_path / name
        assert main(["train", *TINY, *extra, "--seed", "3", "--out", str(runs[name])]) == 0
    a, b, circle = ((runs[n] / "model.zip").read_bytes() for n in ("a", "b", "circle"))
    assert a == b and a != circle


def test_both_physics_with_an_odd_number_of_robots_is_one_line(tmp_path, capsys):
    out = tmp_path / "x"
    assert main(["train", *TINY, "--ppo-both-physics", "--num-envs", "7", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--num-envs 7 is odd" in err[0], err
    assert not out.exists()


@pytest.mark.slow
def test_a_ppo_run_leaves_torch_s_cache_folder_in_linefollow_s_cache_not_the_temp_folder(tmp_path):
    """torch makes $TMPDIR/torchinductor_USER when it first builds an optimiser."""
    import os
    import subprocess
    import sys

    temp, cache = tmp_path / "tmp", tmp_path / "cache"
    temp.mkdir()
    env = {k: v for k, v in os.environ.items() if k != "TORCHINDUCTOR_CACHE_DIR"}
    env.update(TMPDIR=str(temp), LINEFOLLOW_CACHE_DIR=str(cache))
    subprocess.run([sys.executable, "-m", "linefollow", "train", *TINY, "--out",
                    str(tmp_path / "run")], check=True, capture_output=True, env=env)
    assert not any(temp.iterdir()), list(temp.iterdir())
    assert (cache / "torchinductor").is_dir()
