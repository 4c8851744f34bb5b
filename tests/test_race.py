"""The learned racing driver (cem.py) and train --preset: it learns speed, presets, bad input."""

import json

import numpy as np
import pytest

from linefollow import policies, presets
from linefollow.cli.app import build_parser, main
from linefollow.config import ActionConfig, CEMConfig, RewardConfig, SimConfig
from linefollow.engines.core.simulator import Simulator
from linefollow.learners import cem
from linefollow.policies import QTablePolicy
from linefollow.world.track import race_city

from .test_cli import assert_one_line_error, run_cli

pytest.importorskip("torch")

# A short learning: a few small generations on race_city alone.
SHORT = ["--cem-generations", "8", "--cem-population", "24", "--cem-tracks", "race_city",
         "--cem-horizon-s", "8", "--cem-circle-horizon-s", "8", "--cem-starts", "2"]


@pytest.fixture(scope="module")
def short_race(tmp_path_factory):
    out = tmp_path_factory.mktemp("race")
    assert main(["train", "--preset", "race", "--seed", "0", "--out", str(out), "--quiet",
                 *SHORT]) == 0
    return out


def progress_per_step(track, policy, sim_cfg, steps=300):
    """Metres along the line per step of a ``steps``-step episode (it ends early when the line
    is lost: what was driven until then counts, over all ``steps``)."""
    sim = Simulator(track, 1, sim_cfg, max_steps=None)
    frame = sim.reset()
    for _ in range(steps):
        frame = sim.step_wheels(np.asarray(policy.wheels(frame), dtype=float).reshape(1, 2))
        if frame.lost[0]:
            break
    return float(sim.progress[0]) / steps


def test_a_short_race_run_beats_the_fixed_speed_q_table(short_race, trained_q):

    sim_cfg = SimConfig()
    policy = policies.model_policy(short_race / "model.pt", sim_cfg)
    assert policy.name == "cem"
    track = race_city()
    learned = progress_per_step(track, policy, sim_cfg)
    table = progress_per_step(track, QTablePolicy(trained_q.table, sim_cfg), sim_cfg)
    assert learned > 1.2 * table > 0


def test_the_run_folder_and_drive_use_the_trained_settings(short_race, capsys):
    cfg = json.loads((short_race / "config.json").read_text())
    assert cfg["preset"] == "race" and cfg["sim"]["actions"]["actions"] == "wheels"
    assert cfg["sim"]["reward"] == {"reward": "progress", "progress_per_metre": 1.0,
                                    "lost_penalty": 20.0,
                                    "line_rewards": RewardConfig().line_rewards}
    rows = (short_race / "generations.csv").read_text().splitlines()
    assert rows[0].startswith("generation,best,mean") and len(rows) == 9
    from linefollow.records.metrics import COLUMNS

    eps = (short_race / "episodes.csv").read_text().splitlines()
    assert eps[0] == ",".join(COLUMNS) and len(eps) == 9      # the shared schema, a generation a row
    last = dict(zip(COLUMNS, eps[-1].split(",")))
    assert last["episode"] == "7" and int(last["step"]) > 0 and last["end"] in ("lost", "truncated")
    rec = json.loads((short_race / "records.json").read_text())
    assert rec["generations"] == 8 and rec["cpu_time_s"] > 0
    main(["drive", "--model", str(short_race / "model.pt"), "--laps", "1", "--max-time", "10",
          "--json"])
    rep = json.loads(capsys.readouterr().out)
    assert rep["policy"] == "cem" and rep["mean_speed_m_per_s"] > 0.6   # faster than 15 rad/s


def test_wheel_commands_never_exceed_the_cap(short_race):
    from linefollow.config import PhysicsConfig

    cfg = SimConfig(physics=PhysicsConfig(max_wheel_speed=12.0))
    policy = policies.model_policy(short_race / "model.pt", cfg)
    sim = Simulator(race_city(), 1, cfg)
    frame = sim.reset()
    for _ in range(50):
        w = policy.wheels(frame)
        assert 0.0 <= w.min() and w.max() <= 12.0
        frame = sim.step_wheels(w)


def test_same_seed_same_driver_other_seed_another():
    cfg = CEMConfig(generations=2, population=8, tracks="race_city", horizon_s=2.0, starts=1)
    sim_cfg = SimConfig(actions=ActionConfig(actions="wheels"), reward=RewardConfig(reward="progress"))
    a = cem.train_cem(cfg, sim_cfg, seed=1)
    b = cem.train_cem(cfg, sim_cfg, seed=1)
    c = cem.train_cem(cfg, sim_cfg, seed=2)
    assert a.model["weights"] == b.model["weights"] != c.model["weights"]
    assert a.generations_csv() == b.generations_csv()


def test_presets_fill_in_only_what_was_not_given():
    args = build_parser().parse_args(["train", "--preset", "race", "--lost-penalty", "5"])
    presets.apply(args)
    assert (args.algo, args.actions, args.reward, args.lost_penalty) == ("cem", "wheels",
                                                                        "progress", 5.0)
    args = build_parser().parse_args(["train", "--preset", "race-circle", "--cem-starts", "2"])
    presets.apply(args)
    assert (args.friction_circle, args.cem_both_physics, args.cem_starts, args.lost_penalty) == \
        (True, False, 2, 200.0)
    args = build_parser().parse_args(["train", "--preset", "speed4"])
    presets.apply(args)
    assert args.algo == "q-speed"
    args = build_parser().parse_args(["train", "--preset", "original"])
    presets.apply(args)
    assert args.algo == "qlearning" and args.actions is None


def test_the_circles_ppo_preset_is_the_measured_runs_options():
    """``race-ppo-circle`` is what docs/racing.md measured as options: nothing else."""
    given = ("train --preset race-ppo --friction-circle --steps 30000000 --ppo-gamma 0.995 "
             "--lost-penalty 10 --ppo-rolling 0.65 --ppo-k 8 --ppo-anneal-lr "
             "--ppo-anneal-from 0.85").split()
    a = build_parser().parse_args(["train", "--preset", "race-ppo-circle"])
    b = build_parser().parse_args(given)
    presets.apply(a)
    presets.apply(b)
    assert {**vars(a), "preset": None} == {**vars(b), "preset": None}
    assert a.ppo_k == 8 and a.friction_circle is True and a.ppo_anneal_from == 0.85


def test_help_says_what_each_preset_sets(capsys):
    assert main(["train", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    text += " " + text.replace("- ", "-")     # argparse may wrap a name after its hyphen
    for name in presets.PRESETS:
        assert f"{name}:" in text
    assert "--actions wheels" in text and "--algo q-speed" in text


def test_cem_track_ranges():
    assert cem.track_names("race_city, random:3..5") == ["race_city", "random:3", "random:4",
                                                         "random:5"]


@pytest.mark.parametrize("argv", [
    ["--preset", "nope"],
    ["--actions", "wheels"],                      # the tabular learner has discrete steering
    ["--algo", "cem", "--actions", "steer", "--reward", "progress"],
    ["--algo", "dqn", "--actions", "wheels"],
    ["--actions", "fly"],
    ["--preset", "race", "--cem-tracks", "random:x..y"],
])
def test_bad_input_is_one_error_line(tmp_path, argv, capsys):
    assert main(["train", "--out", str(tmp_path / "r"), "--quiet", *argv]) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and "error" in err[0], err
    assert not (tmp_path / "r").exists()


def test_a_bad_preset_from_the_real_command_line(tmp_path):
    assert_one_line_error(run_cli("train", "--preset", "fastest", "--out", tmp_path / "r"))


def test_compare_lists_every_model_beside_the_other_drivers(short_race, tmp_path):
    import shutil

    from linefollow.tools.compare import compare, make_drivers

    other = tmp_path / "seed9"
    shutil.copytree(short_race, other)
    drivers = make_drivers(SimConfig(), model=[short_race / "model.pt", other / "model.pt"],
                           which=("hand", "dqn"))
    assert list(drivers) == ["hand", f"cem {short_race.name}", "cem seed9"]
    rows = compare([race_city()], drivers, SimConfig(), laps=1)
    assert [r["driver"] for r in rows] == list(drivers)
    assert rows[1] == {**rows[2], "driver": rows[1]["driver"]}       # the same driver twice


def test_double_dqn_learns_with_steer_speed_actions_and_drives_them():
    from linefollow.config import DQNConfig
    from linefollow.learners import dqn

    sim_cfg = SimConfig(actions=ActionConfig(actions="steer-speed"),
                        reward=RewardConfig(reward="progress"))
    cfg = DQNConfig(steps=600, learning_starts=200, num_envs=2, batch_size=32, hidden="16")
    res = dqn.train_dqn(race_city(), cfg, sim_cfg, seed=0)
    assert res.model["n_outputs"] == 21 and res.model["n_inputs"] == 4 * 50 + 2
    policy = dqn.policy_from_model(res.model, SimConfig())      # its action mode from the model
    sim = Simulator(race_city(), 1, SimConfig())
    frame = sim.reset()
    for _ in range(5):
        w = policy.wheels(frame)
        frame = sim.step_wheels(w)
    assert policy.act.name == "steer-speed" and w.shape == (1, 2)


def _sim(circle: bool, track=None) -> Simulator:
    from dataclasses import replace

    cfg = SimConfig(actions=ActionConfig(actions="wheels"))
    cfg = replace(cfg, physics=replace(cfg.physics, friction_circle=circle))
    return Simulator(track or race_city(), 1, cfg, max_steps=None)


@pytest.mark.parametrize("circle", [False, True])
def test_the_observation_reads_the_encoders_and_finds_the_grip(circle):
    from linefollow.world import modes

    sim = _sim(circle)
    obs = modes.observation("rows", 1, 50, 4, 60.0)
    frame = sim.reset()
    obs.reset(np.arange(1), frame)
    command = np.array([[20.0, 20.0]])
    for _ in range(5):
        frame = sim.step_wheels(command)
        obs.step(frame, command)
    np.testing.assert_allclose(obs.wheels, sim.drivetrain.w, rtol=1e-6)
    if circle:       # the circle lets the wheels gain at most ~1.5 rad/s a frame
        assert obs.wheels.max() < 10.0 and obs.peak[0] < 0.03
    else:            # the torque limit: the command is reached within one frame
        assert obs.wheels.min() == 20.0 and obs.peak[0] == pytest.approx(20.0 / 60.0)


def _drive_features(policy, sim, steps):
    frame = sim.reset()
    policy.reset()
    commands = []
    for _ in range(steps):
        commands.append(policy.wheels(frame).copy())
        frame = sim.step_wheels(commands[-1])
    return cem.features(policy._seen, policy.scale, policy.grip_scale)[0], np.array(commands)


def test_the_race_driver_knows_its_grip_and_uses_it(short_race):

    policy = policies.model_policy(short_race / "model.pt", SimConfig())
    grip, _ = _drive_features(policy, _sim(False), 10)
    no_grip, _ = _drive_features(policy, _sim(True), 10)
    assert grip[-1] == 1.0 and no_grip[-1] < 0.3          # the last input: the grip found
    # the same view and wheel speeds, only the grip differs: the network answers differently
    other = grip.copy()
    other[-1] = no_grip[-1]
    out = cem.wheel_command(policy.net, np.stack([grip, other])[None], policy.scale)[0]
    assert not np.allclose(out[0], out[1])


def test_the_race_driver_cannot_be_fooled_by_the_map_pose(short_race):
    """The same course moved 8 m across the map: the same view, the same commands."""
    from linefollow.world.track import Centreline, Pose, Track, render_floor

    def course(dx, dy):
        phi = np.arange(628) * (2 * np.pi / 628)
        line = Centreline(np.stack([dx + 1.0 * np.cos(phi), dy + 1.0 * np.sin(phi)], axis=1))
        floor = render_floor([(line, 0.069)], line, 1.12, 0.02)
        return Track("circle", line, 0.069, floor, [Pose(dx + 1.0, dy, np.pi / 2)])

    policy = policies.model_policy(short_race / "model.pt", SimConfig())
    here, a = _drive_features(policy, _sim(False, course(0.0, 0.0)), 40)
    there, b = _drive_features(policy, _sim(False, course(8.0, -4.0)), 40)
    assert np.array_equal(a, b) and np.array_equal(here, there) and a.max() > 0


def test_the_kept_model_is_the_fastest_clean_one_of_the_last_means(monkeypatch):
    """cem._select: of the last means, the fastest whose check drive laps clean in every physics;
    when none does, the last mean."""
    from types import SimpleNamespace

    from linefollow.driving import drive as driving

    cfg, sim_cfg = CEMConfig(hidden=2), SimConfig(actions=ActionConfig(actions="wheels"))
    n_in = cem.n_inputs(cfg.k)
    dim = cem.n_weights(n_in, cfg.hidden)
    means = [(g, np.full(dim, float(g))) for g in range(3)]

    def fake_drive(track, policy, laps, sim_cfg):
        g = int(policy.net[0].flat[0])          # which mean drives
        circle = sim_cfg.physics.friction_circle
        lost = 1 if (g == 2 and circle) else 0  # the fastest one loses the line with the circle
        return SimpleNamespace(laps_completed=3, line_lost=lost, lap_times_s=[35.0 - g] * 3)

    monkeypatch.setattr(driving, "drive", fake_drive)
    model, sel = cem._select(means, race_city(), cfg, sim_cfg, 0, n_in)
    assert (sel["chosen_generation"], sel["clean"]) == (1, True)
    assert model["weights"][0] == 1.0
    assert [c["slowest_lap_s"] for c in sel["checked"]] == [[35.0, 35.0], [34.0, 34.0], [33.0, None]]

    monkeypatch.setattr(driving, "drive", lambda track, policy, laps, sim_cfg: SimpleNamespace(
        laps_completed=2, line_lost=0, lap_times_s=[30.0, 30.0]))
    model, sel = cem._select(means, race_city(), cfg, sim_cfg, 0, n_in)
    assert (sel["chosen_generation"], sel["clean"], model["weights"][0]) == (2, False, 2.0)


def test_half_the_starts_roll_and_the_driver_reads_their_speed():
    """cem._rolling_speeds: the first half of the starts from rest, the others rolling at up to
    ``rolling`` of the cap; a rolling start's encoders are what the observation starts from."""
    from linefollow.world import modes

    rng = np.random.default_rng(0)
    speeds = cem._rolling_speeds(rng, CEMConfig(starts=6, rolling=0.5), 60.0)
    assert (speeds[:3] == 0.0).all() and (speeds[3:] > 0.0).all() and (speeds <= 30.0).all()
    assert (cem._rolling_speeds(rng, CEMConfig(starts=6, rolling=0.0), 60.0) == 0.0).all()
    sim = _sim(True)
    frame = sim.reset(poses=[sim.track.start_poses[0]], speeds=speeds[3:4])
    obs = modes.observation("rows", 1, 50, 4, 60.0)
    obs.reset(np.arange(1), frame)
    assert obs.wheels[0].tolist() == pytest.approx([speeds[3]] * 2) and obs.peak[0] == 0.0


def test_the_run_folder_keeps_the_last_means_and_each_drives(short_race):
    """last_means.json: the last --cem-select generations' means (8 generations, select 10:
    all 8), each a model of the saved network; the kept one is among them."""
    model = policies.load_model(short_race / "model.pt")
    means = json.loads((short_race / "last_means.json").read_text())
    models = cem.means_models(model, means)
    assert [g for g, _ in models] == list(range(8))
    chosen = json.loads((short_race / "records.json").read_text())["selection"]["chosen_generation"]
    assert dict(models)[chosen]["weights"] == model["weights"]
    sim_cfg = SimConfig(actions=ActionConfig(actions="wheels"))
    policy = cem.policy_from_model(models[0][1], sim_cfg)
    assert policy.wheels(Simulator(race_city(), 1, sim_cfg).reset()).shape == (1, 2)


def test_ctrl_c_keeps_the_means_learned_so_far():
    cfg = CEMConfig(generations=5, population=4, tracks="race_city", starts=1, horizon_s=1.0,
                    circle_horizon_s=1.0, both_physics=False)
    sim_cfg = SimConfig(actions=ActionConfig(actions="wheels"), reward=RewardConfig(reward="progress"))

    def stop_after_two(gen, result):
        if gen.generation == 1:
            raise KeyboardInterrupt

    res = cem.train_cem(cfg, sim_cfg, seed=0, on_generation=stop_after_two)
    assert res.interrupted and [g for g, _ in res.last_means] == [0, 1]
    assert res.model["weights"] == res.last_means[-1][1]


def test_the_run_folder_names_the_first_training_track(tmp_path):
    """config.json's track is the one the run's greedy drive lapped: the first of --cem-tracks
    (it said race_city whatever the run learned on)."""
    out = tmp_path / "run"
    assert main(["train", "--preset", "race", "--out", str(out), "--quiet", "--cem-generations",
                 "1", "--cem-population", "4", "--cem-tracks", "random:5,race_city",
                 "--cem-horizon-s", "2", "--cem-circle-horizon-s", "2", "--cem-starts", "1"]) == 0
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["track"] == "random:5"
    assert json.loads((out / "records.json").read_text())["greedy"]["track"] == "random:5"
