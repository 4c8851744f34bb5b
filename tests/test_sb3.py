"""Stable-Baselines3: the VecEnv adapter gives the native env's transitions (with SB3's autoreset
and terminal_observation), PPO trains on it, the rows recipe works, drive/compare load a .zip."""

from __future__ import annotations

import copy
import json
import pickle
import zipfile

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
torch = pytest.importorskip("torch")

from linefollow.cli.app import main  # noqa: E402
from linefollow.env.gym_env import LineFollowVectorEnv  # noqa: E402
from linefollow.learners.sb3 import LineFollowVecEnv, make_vec, rows_policy_kwargs  # noqa: E402

KW = dict(track="race_city", obs="rows", k=2, max_steps=25, random_start=True,
          start_lateral=0.03, start_yaw=0.2)


def _native_transitions(n: int, steps: int, actions: np.ndarray):
    """Per sub-env (obs, action, reward, next_obs, terminated, truncated) of the native env;
    its NEXT_STEP reset steps are not transitions and take no action from the stream."""
    env = LineFollowVectorEnv(n, **KW)
    obs, _ = env.reset(seed=7)
    out = [[] for _ in range(n)]
    used = np.zeros(n, dtype=np.int64)
    resetting = np.zeros(n, dtype=bool)
    while min(len(o) for o in out) < steps:
        a = actions[np.arange(n), np.minimum(used, actions.shape[1] - 1)]
        nxt, r, te, tr, _ = env.step(a)
        for i in np.flatnonzero(~resetting):
            out[i].append((obs[i], a[i], r[i], nxt[i], te[i], tr[i]))
        used += ~resetting
        resetting = te | tr
        obs = nxt
    return [o[:steps] for o in out]


def _adapter_transitions(n: int, steps: int, actions: np.ndarray):
    venv = LineFollowVecEnv(LineFollowVectorEnv(n, **KW))
    venv.seed(7)
    obs = venv.reset()
    out = [[] for _ in range(n)]
    truncations = 0
    for t in range(steps):
        nxt, r, done, infos = venv.step(actions[:, t])
        for i in range(n):
            info = infos[i]
            final = info.get("terminal_observation", nxt[i])
            assert ("terminal_observation" in info) == bool(done[i])
            truncated = bool(info["TimeLimit.truncated"])
            truncations += truncated
            out[i].append((obs[i], actions[i, t], r[i], final, bool(done[i] and not truncated),
                           truncated))
        obs = nxt
    assert truncations > 0            # the step limit was reached at least once
    return out


def test_adapter_gives_the_native_transitions():
    n, steps = 4, 120
    actions = np.random.default_rng(3).integers(0, 7, size=(n, steps))
    native = _native_transitions(n, steps, actions)
    mine = _adapter_transitions(n, steps, actions)
    ends = 0
    for a, b in zip(native, mine):
        for (o1, a1, r1, n1, te1, tr1), (o2, a2, r2, n2, te2, tr2) in zip(a, b):
            assert np.array_equal(o1, o2) and a1 == a2 and r1 == r2
            assert np.array_equal(n1, n2) and bool(te1) == te2 and bool(tr1) == tr2
            ends += te2 or tr2
    assert ends > 8                   # many autoresets were compared, both kinds


def test_adapter_info_and_monitor():
    venv = make_vec(num_envs=3, obs="state", max_steps=10)
    venv.seed(0)
    obs = venv.reset()
    assert obs.shape == (3,)
    native = LineFollowVectorEnv(3, obs="state", max_steps=10)   # the same robots, its info
    native.reset(seed=0)
    for t in range(10):
        obs, rew, done, infos = venv.step(np.full(3, 3))
        _, _, _, _, info = native.step(np.full(3, 3))
        for key in ("progress", "laps", "cross_track"):    # every robot's, every step
            assert np.array_equal(venv.step_info[key], info[key])
        if t < 9:                  # mid-episode: what SB3 reads every step, nothing more
            assert not done.any() and all(i == {"TimeLimit.truncated": False} for i in infos)
    assert done.all() and all("episode" in i and i["TimeLimit.truncated"] for i in infos)
    assert {"progress", "laps", "cross_track", "terminal_observation"} <= set(infos[0])
    for i, mine in enumerate(infos):   # the values of the step that ended each episode
        assert type(mine["progress"]) is float and type(mine["laps"]) is int
        assert mine["progress"] == info["progress"][i] and mine["laps"] == info["laps"][i]
        assert mine["cross_track"] == info["cross_track"][i]
    assert infos[0]["progress"] > 0
    assert torch.get_num_threads() == 1


def _ppo_params(seed: int):
    from stable_baselines3 import PPO

    model = PPO("MlpPolicy", make_vec(num_envs=8, obs="state", max_steps=300), n_steps=32,
                batch_size=64, n_epochs=1, seed=seed, verbose=0)
    model.learn(512)
    return model, torch.nn.utils.parameters_to_vector(model.policy.parameters()).detach()


def test_ppo_trains_on_the_native_vector_env_deterministically(tmp_path):
    model, p1 = _ppo_params(0)
    _, p2 = _ppo_params(0)
    assert model.num_timesteps == 512
    assert torch.equal(p1, p2)        # same seed, same weights


def test_rows_recipe_trains_saves_and_drives(tmp_path, capsys):
    from stable_baselines3 import PPO

    venv = make_vec(num_envs=4, obs="rows", k=4, max_steps=200)
    model = PPO("MlpPolicy", venv, policy_kwargs=rows_policy_kwargs(k=4), n_steps=32,
                batch_size=64, n_epochs=1, seed=0)
    model.learn(256)
    assert type(model.policy.features_extractor).__name__ == "RowsExtractor"
    path = tmp_path / "ppo_rows.zip"
    model.save(path)
    assert main(["drive", "--model", str(path), "--laps", "1", "--max-time", "5"]) in (0, 1)
    assert "sb3-ppo on race_city" in capsys.readouterr().out


def test_drive_and_compare_take_an_sb3_zip(tmp_path, capsys):
    from stable_baselines3 import DQN

    model = DQN("MlpPolicy", make_vec(num_envs=2, obs="state"), learning_starts=10, seed=0)
    model.learn(100)
    path = tmp_path / "dqn.zip"
    model.save(path)
    assert main(["drive", "--model", str(path), "--laps", "1", "--max-time", "3"]) in (0, 1)
    assert "sb3-dqn on race_city" in capsys.readouterr().out
    assert main(["compare", "--model", str(path), "--drivers", "pid,dqn", "--json",
                 "--laps", "1"]) == 0
    rows = json.loads(capsys.readouterr().out)
    names = [r["driver"] for r in rows["results"][0]["rows"]]
    assert names == ["pid", "sb3-dqn"]


def test_bad_sb3_files_are_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.zip"
    bad.write_bytes(b"not a zip at all")
    nodata = tmp_path / "nodata.zip"
    with zipfile.ZipFile(nodata, "w") as z:
        z.writestr("x", "y")
    wrong_policy = tmp_path / "wrong.zip"
    with zipfile.ZipFile(wrong_policy, "w") as z:
        z.writestr("data", json.dumps({"policy_class": {"__init__": "<function Evil.__init__>"}}))
    for path, text in ((bad, "not a Stable-Baselines3 .zip"), (nodata, "no readable data"),
                       (wrong_policy, "not one linefollow drives"),
                       (tmp_path / "missing.zip", "no such model file")):
        assert main(["drive", "--model", str(path)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and text in err[0], err


def test_bench_compares_ppo_on_the_native_env_and_dummyvecenv():
    from linefollow.tools import bench

    res = bench._sb3_ppo(4)
    assert res["num_envs"] == 4 and res["timesteps"] == 256
    assert res["native_steps_per_s"] > 0 and res["dummy_steps_per_s"] > 0
    assert len(res["native_runs"]) == len(res["dummy_runs"]) == res["rounds"] == 5
    assert res["native_steps_per_s"] == pytest.approx(float(np.median(res["native_runs"])), rel=1e-3)
    base = {"rows": [], "versions": {}, "machine": {"cpus": 1, "processor": "x"},
            "load_before": [0.0], "backend": "numba"}
    text = bench.table(dict(base, sb3_ppo=res))
    assert "SB3 PPO" in text and "DummyVecEnv" in text and f"{res['ratio']:.1f} x" in text
    assert "median of 5 alternating rounds" in text and "round by round: " in text
    assert len(res["round_ratios"]) == 5


def test_batch_monitor_equals_sb3s_vecmonitor():
    from stable_baselines3.common.vec_env import VecMonitor

    from linefollow.learners.sb3 import BatchMonitor

    kw = dict(obs="state", max_steps=15, random_start=True, start_yaw=0.6)
    sb3s, mine = (cls(make_vec(num_envs=6, monitor=False, **kw)) for cls in (VecMonitor, BatchMonitor))
    assert isinstance(make_vec(num_envs=2), BatchMonitor)
    for venv in (sb3s, mine):
        venv.seed(5)
        venv.reset()
    actions = np.random.default_rng(2).integers(0, 7, size=(60, 6))
    for a in actions:
        (o1, r1, d1, i1), (o2, r2, d2, i2) = sb3s.step(a), mine.step(a)
        assert np.array_equal(o1, o2) and np.array_equal(r1, r2) and np.array_equal(d1, d2)
        for x, y in zip(i1, i2):
            assert x.keys() == y.keys()
            for key in x.keys() - {"episode", "terminal_observation"}:
                assert x[key] == y[key]
            if "episode" in x:
                ex, ey = x["episode"], y["episode"]
                assert ex["r"] == ey["r"] and ex["l"] == ey["l"] and type(ex["r"]) is type(ey["r"])
    assert mine.episode_count == sb3s.episode_count > 10       # many ends, of both kinds
    assert np.array_equal(mine.episode_returns, sb3s.episode_returns)
    assert np.array_equal(mine.episode_lengths, sb3s.episode_lengths)


@pytest.mark.slow
def test_the_bench_ppo_setup_learns_to_follow_the_line(tmp_path, capsys):
    """The bench's PPO is one to learn with, not only to time: after 32 of its rollouts (1 M
    steps) on make_vec(1024) its own sampled episodes keep the line several times longer than
    the untrained policy's, and its greedy policy laps race_city, which the untrained one
    cannot (it loses the line again and again)."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.logger import Logger

    from linefollow.learners.sb3 import BENCH_PPO

    rollout = BENCH_PPO["n_steps"] * 1024
    model = PPO("MlpPolicy", make_vec(num_envs=1024, obs="state"), seed=0, verbose=0,
                **copy.deepcopy(BENCH_PPO))
    model.set_logger(Logger(None, []))
    model.save(tmp_path / "untrained.zip")
    model.learn(rollout)                 # the episodes of the first rollout: the untrained policy
    assert np.mean([e["l"] for e in model.ep_info_buffer]) < 60
    model.learn(31 * rollout, reset_num_timesteps=False)
    assert np.mean([e["l"] for e in model.ep_info_buffer]) > 150     # the last 100 episodes
    model.save(tmp_path / "trained.zip")
    drives = {}
    for name in ("untrained", "trained"):
        main(["drive", "--model", str(tmp_path / f"{name}.zip"), "--laps", "1", "--json"])
        drives[name] = json.loads(capsys.readouterr().out)
    assert drives["untrained"]["line_lost"] > 10 and drives["untrained"]["laps_completed"] == 0
    assert drives["trained"]["line_lost"] == 0 and drives["trained"]["laps_completed"] == 1


def test_the_info_of_a_running_robot_is_read_only():
    venv = make_vec(num_envs=3, obs="state", max_steps=10)
    venv.reset()
    _, _, done, infos = venv.step(np.full(3, 3))
    assert not done.any() and infos[0] == {"TimeLimit.truncated": False}
    with pytest.raises(TypeError, match="read-only"):
        infos[0]["mine"] = 1
    with pytest.raises(TypeError, match="read-only"):
        infos[1].update(mine=1)
    for mine in (infos[2].copy(), copy.copy(infos[2]), copy.deepcopy(infos[2]),
                 pickle.loads(pickle.dumps(infos[2]))):
        mine["mine"] = 1              # a copy is the user's
        assert type(mine) is dict
    assert infos[2] == {"TimeLimit.truncated": False}


class _Marker:
    """A pickle that would create a file when unpickled (what a hostile .zip holds)."""

    def __init__(self, path):
        self.path = str(path)

    def __reduce__(self):
        return (open, (self.path, "w"))


def _hostile_copy(src, dst, marker, entry: str) -> None:
    """``src`` with ``entry`` ("policy_kwargs", "observation_space" or "policy.pth") replaced by
    a pickle that would create ``marker``."""
    import base64

    with zipfile.ZipFile(src) as z:
        parts = {n: z.read(n) for n in z.namelist()}
    evil = pickle.dumps(_Marker(marker))
    if entry == "policy.pth":
        parts[entry] = evil
    else:
        data = json.loads(parts["data"])
        old = data.get(entry) if isinstance(data.get(entry), dict) else {}
        data[entry] = {":type:": "<class 'dict'>", **old,
                       ":serialized:": base64.b64encode(evil).decode()}
        parts["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as z:
        for n, b in parts.items():
            z.writestr(n, b)


def test_an_sb3_zip_never_runs_code_on_load(tmp_path, capsys):
    """Every pickle in a .zip is left unread: a hostile one in policy_kwargs, in a space or as
    the weights creates no file, and the weights one is refused with one line."""
    from stable_baselines3 import DQN

    good = tmp_path / "good.zip"
    DQN("MlpPolicy", make_vec(num_envs=2, obs="state"), learning_starts=10, seed=0).save(good)
    for entry in ("policy_kwargs", "observation_space", "policy.pth"):
        marker, path = tmp_path / f"ran-{entry}", tmp_path / f"evil-{entry}.zip"
        _hostile_copy(good, path, marker, entry)
        code = main(["drive", "--model", str(path), "--laps", "1", "--max-time", "1"])
        err = capsys.readouterr().err.strip().splitlines()
        assert not marker.exists(), entry
        if entry == "policy.pth":
            assert code == 2 and len(err) == 1 and "not a loadable SB3 model" in err[0], err
        else:       # the JSON beside the pickle says all we need: it drives
            assert code in (0, 1), err


def test_an_sb3_zip_bomb_is_refused_before_it_is_read(tmp_path, capsys):
    from linefollow.learners import sb3

    bomb = tmp_path / "bomb.zip"
    with zipfile.ZipFile(bomb, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("data", b" " * (sb3.MAX_DATA_BYTES + 1))
    assert bomb.stat().st_size < sb3.MAX_DATA_BYTES // 100
    assert main(["drive", "--model", str(bomb)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "too big" in err[0], err


def test_an_sb3_zip_with_settings_we_cannot_read_is_one_line(tmp_path, capsys):
    from stable_baselines3 import DQN

    good = tmp_path / "good.zip"
    DQN("MlpPolicy", make_vec(num_envs=2, obs="state"), learning_starts=10, seed=0).save(good)
    with zipfile.ZipFile(good) as z:
        parts = {n: z.read(n) for n in z.namelist()}
    data = json.loads(parts["data"])
    for key, value in (("policy_kwargs", {"features_extractor_class": "<class 'os.system'>"}),
                       ("policy_kwargs", {"net_arch": [10**9]}),
                       ("observation_space", {**data["observation_space"], "n": "nan"})):
        path = tmp_path / "odd.zip"
        with zipfile.ZipFile(path, "w") as z:
            for n, b in parts.items():
                z.writestr(n, json.dumps({**data, key: value}) if n == "data" else b)
        assert main(["drive", "--model", str(path)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and str(path) in err[0], err


@pytest.mark.parametrize("kind,words", [("nan", "not all finite"), ("complex", "complex")])
def test_an_sb3_zip_of_nan_or_complex_weights_is_one_line(tmp_path, capsys, kind, words):
    """NaN weights were a traceback in the first frame's distribution; complex ones drove on
    their real parts after one torch warning. Both are refused as the DQN loader refuses them."""
    import io
    import warnings

    from stable_baselines3 import PPO

    good = tmp_path / "good.zip"
    PPO("MlpPolicy", make_vec(num_envs=2, obs="state"), n_steps=8, batch_size=8, seed=0).save(good)
    with zipfile.ZipFile(good) as z:
        parts = {n: z.read(n) for n in z.namelist()}
    state = torch.load(io.BytesIO(parts["policy.pth"]), weights_only=True)
    for name, v in state.items():
        if v.is_floating_point():
            state[name] = v.to(torch.complex64) if kind == "complex" else torch.full_like(
                v, float("nan"))
    raw = io.BytesIO()
    torch.save(state, raw)
    path = tmp_path / f"{kind}.zip"
    with zipfile.ZipFile(path, "w") as z:
        for n, b in parts.items():
            z.writestr(n, raw.getvalue() if n == "policy.pth" else b)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert main(["drive", "--model", str(path), "--laps", "1", "--max-time", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(path) in err[0] and words in err[0], err
    assert not [w for w in caught if "complex" in str(w.message)]   # refused, not warned about
