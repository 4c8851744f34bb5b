"""Hostile or mistaken input ends in one clear error line (or the documented safe behaviour)."""

import math
import os
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

from linefollow.common.imageio import ImageFileError, read_image
from linefollow.config import CameraConfig, ConfigError
from linefollow.learners.qtable import QTable, QTableError
from linefollow.world.track import TrackError, load_track


def run_cli(*args, timeout=120):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.run([sys.executable, "-m", "linefollow", *map(str, args)], env=env,
                          capture_output=True, text=True, timeout=timeout)


def one_error_line(proc, *words):
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert proc.returncode == 2 and len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    for w in words:
        assert w in lines[0], lines[0]


def _ring(n=400, radius=1.5, centre=None, scale=0.01):
    yy, xx = np.mgrid[0:n, 0:n]
    cx, cy = centre or (n / 2, n / 2)
    r = np.hypot(xx - cx, yy - cy) * scale
    return np.abs(r - radius) < 0.03


def test_a_q_table_header_claiming_a_huge_array_is_refused_unread(tmp_path):
    path = tmp_path / "huge.npy"
    with open(path, "wb") as f:
        np.lib.format.write_array_header_1_0(
            f, {"descr": "<f8", "fortran_order": False, "shape": (100_000, 1_000_000)})
    with pytest.raises(QTableError, match="claims 100,000,000,000 entries"):
        QTable.load(path)


def test_an_npz_or_object_array_given_as_a_q_table_is_refused(tmp_path):
    np.savez(tmp_path / "t.npz", q=np.zeros((8, 7)))
    os.replace(tmp_path / "t.npz", tmp_path / "t.npy")
    with pytest.raises(QTableError, match="npz"):
        QTable.load(tmp_path / "t.npy")
    np.save(tmp_path / "o.npy", np.array([None, None]), allow_pickle=True)
    with pytest.raises(QTableError, match="Python objects"):
        QTable.load(tmp_path / "o.npy")


def test_a_16_bit_png_is_scaled_not_clipped(tmp_path):
    row = np.full((1, 50), 74 * 257, np.uint16)
    row[0, 20:31] = 0
    Image.fromarray(row).save(tmp_path / "row16.png")
    img = read_image(tmp_path / "row16.png")
    assert img.dtype == np.uint8 and img[0, 0] == 74 and img[0, 25] == 0


def test_an_image_too_large_to_decode_is_one_error(tmp_path):
    Image.new("L", (9000, 9000)).save(tmp_path / "big.png")   # 81 M pixels: over the bound
    with pytest.raises(ImageFileError, match="pixels"):
        read_image(tmp_path / "big.png")


def test_perceive_reports_a_bad_file_and_goes_on_with_the_rest(tmp_path):
    Image.new("L", (9000, 9000)).save(tmp_path / "big.png")
    row = np.full((1, 50), 74, np.uint8)
    row[0, 20:31] = 0
    Image.fromarray(row).save(tmp_path / "row.png")
    proc = run_cli("perceive", tmp_path / "big.png", tmp_path / "row.png")
    assert proc.returncode == 1 and "Traceback" not in proc.stderr
    assert "row.png: 3" in proc.stdout


def test_drawing_scales_that_would_blow_up_memory_are_refused(tmp_path):
    path = tmp_path / "ring.png"
    Image.fromarray(np.where(_ring(), 0, 255).astype(np.uint8)).save(path)
    with pytest.raises(TrackError, match="between"):
        load_track(str(path), scale=1e-9)
    with pytest.raises(TrackError, match="texels"):
        load_track(str(path), scale=0.5)    # 200 m a side at 5 mm texels


def test_a_second_drawn_loop_is_an_error_not_ignored(tmp_path):
    two = _ring(n=800, radius=1.2, centre=(200, 400)) | _ring(n=800, radius=1.2, centre=(600, 400))
    path = tmp_path / "two.png"
    Image.fromarray(np.where(two, 0, 255).astype(np.uint8)).save(path)
    with pytest.raises(TrackError, match="2 separate dark lines"):
        load_track(str(path), scale=0.01)
    one = two.copy()
    one[:, 400:] = False
    one[395:398, 700:703] = True     # a speck of dirt is not a second line
    Image.fromarray(np.where(one, 0, 255).astype(np.uint8)).save(path)
    assert load_track(str(path), scale=0.01).length == pytest.approx(2 * math.pi * 1.2, rel=0.03)


def test_clip_near_beyond_clip_far_is_refused():
    with pytest.raises(ConfigError, match="clip-near"):
        CameraConfig(clip_near=2.0, clip_far=1.0)


def test_drive_at_speed_zero_ends_and_max_time_must_be_a_time(tmp_path):
    out = tmp_path / "q"
    assert run_cli("train", "--episodes", 5, "--out", out, "--quiet").returncode == 0
    proc = run_cli("drive", "--q-table", out / "q_table.npy", "--speed", 0)
    assert proc.returncode == 1 and "0/3 laps" in proc.stdout    # stopped by the time budget
    for bad in ("nan", "inf", "-1", "0"):
        one_error_line(run_cli("drive", "--policy", "hand", "--max-time", bad), "--max-time")


@pytest.mark.parametrize("args,words", [
    (("train", "--seed", "-1"), ("--seed", "outside")),
    (("train", "--algo", "dqn", "--seed", str(2**70)), ("--seed", "outside")),
    (("train", "--num-envs", "1000000000"), ("--num-envs",)),
    (("train", "--seeds=0..99999999999"), ("--seeds", "more than")),
    (("bench", "--seconds", "nan"), ("--seconds",)),
    (("bench", "--sizes", "100000000"), ("--sizes",)),
    (("compare", "--laps", "0"), ("--laps",)),
    (("compare", "--drivers", "nosuch"), ("--drivers", "choose from")),
    (("drive", "--policy", "hand", "--laps", "0"), ("--laps",)),
])
def test_numbers_nobody_checked_are_one_error_line(args, words):
    one_error_line(run_cli(*args), *words)


def test_the_largest_seed_trains(tmp_path):
    proc = run_cli("train", "--algo", "dqn", "--seed", 2**63 - 1, "--steps", 50, "--out",
                   tmp_path / "d", "--quiet")
    assert proc.returncode == 0, proc.stderr


@pytest.mark.parametrize("grid", ["", "0:1:0", "nan", "1:0:0.1", "0:1000:0.0001", "5", "a,b"])
def test_calibrate_refuses_an_empty_or_broken_grid(grid):
    one_error_line(run_cli("calibrate", "--grid-latency", grid), "bad grid")


def test_calibrate_says_so_when_no_candidate_learns(monkeypatch, capsys):
    from linefollow.cli import app as cli
    from linefollow.tools import calibrate

    monkeypatch.setattr(calibrate, "qlearning_ok", lambda cfg, seeds, on_seed=None: [(0, 0, 1)])
    rc = cli.main(["calibrate", "--grid-latency", "0", "--grid-wheel-slip", "0.075",
                   "--grid-lateral-friction", "0.08,0.09", "--qlearning-seeds", "1"])
    out = capsys.readouterr().out
    assert rc == 1 and "NO candidate's Q-learning drives 3 laps" in out
    assert "\nfitted" not in out


@pytest.mark.parametrize("args,words", [
    (("train", "--algo", "dqn", "--alpha", "0.5", "--episodes", "3"), ("--alpha, --episodes",)),
    (("train", "--steps", "100"), ("--steps", "--algo qlearning")),
    (("train", "--preset", "race", "--episodes", "3"), ("--episodes", "--algo cem")),
    (("train", "--algo", "dqn", "--dqn-batch-size", "500", "--dqn-buffer-size", "100"),
     ("batch-size", "buffer-size")),
])
def test_options_that_would_be_ignored_or_learn_nothing_are_refused(args, words):
    one_error_line(run_cli(*args), *words)


def test_stepping_before_reset_raises_in_both_envs():
    import gymnasium as gym

    from linefollow.env.gym_env import LineFollowEnv, LineFollowVectorEnv

    with pytest.raises(gym.error.ResetNeeded):
        LineFollowEnv().step(0)
    with pytest.raises(gym.error.ResetNeeded):
        LineFollowVectorEnv(2).step(np.zeros(2, np.int64))


@pytest.mark.parametrize("action", [3.7, 3.0, True, 7, -1, np.array([1, 2])])
def test_a_float_or_out_of_space_action_raises(action):
    from linefollow.env.gym_env import LineFollowEnv

    env = LineFollowEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(action)


def test_vector_env_actions_must_be_whole_and_one_per_robot():
    from linefollow.env.gym_env import LineFollowVectorEnv

    env = LineFollowVectorEnv(2)
    env.reset(seed=0)
    for bad in (np.array([3.7, 1.0]), np.array([1, 2, 3])):
        with pytest.raises(ValueError, match="whole number"):
            env.step(bad)
    env.step(np.array([1, 2]))   # a valid one still steps


@pytest.mark.parametrize("kwargs", [{}, {"random_start": True}, {"backend": "numpy"}])
def test_vector_env_refuses_an_action_outside_the_space_and_changes_nothing(kwargs):
    """The fused step checks the range in its kernel, before any robot moves; with random
    starts the env checks it before drawing the new poses; the numpy path in Python."""
    from linefollow.env.gym_env import LineFollowVectorEnv

    def stepped(bad):
        env = LineFollowVectorEnv(3, **kwargs)
        env.reset(seed=0)
        for _ in range(300):     # until a robot loses the line: its restart is pending
            if env.step(np.array([0, 6, 3]))[2].any():
                break
        assert env._autoreset.any()
        if bad is not None:
            with pytest.raises(ValueError, match="0-6"):
                env.step(bad)
        out = env.step(np.array([2, 4, 1]))
        return np.concatenate([np.ravel(out[0]), out[1], env.sim.x, env.sim.yaw])

    clean = stepped(None)
    for bad in (np.array([1, 7, 2]), np.array([-1, 0, 0]), np.array([0, 0, 2**40])):
        np.testing.assert_array_equal(stepped(bad), clean)


def _trained(tmp_path):
    out = tmp_path / "q"
    assert run_cli("train", "--episodes", 5, "--out", out, "--quiet").returncode == 0
    return out


def test_a_config_json_with_an_unknown_key_or_broken_is_one_error_line(tmp_path):
    import json

    out = _trained(tmp_path)
    cfg = json.loads((out / "config.json").read_text())
    cfg["sim"]["camera"]["bogus"] = 1
    (out / "config.json").write_text(json.dumps(cfg))
    one_error_line(run_cli("drive", "--q-table", out / "q_table.npy"), "bogus")
    (out / "config.json").write_text("{not json")
    one_error_line(run_cli("drive", "--q-table", out / "q_table.npy"), "not a readable config.json")


def test_plot_reads_a_half_written_episodes_csv(tmp_path):
    out = _trained(tmp_path)
    text = (out / "episodes.csv").read_text()
    (out / "episodes.csv").write_text(text[: len(text) // 2 + 7])   # cut inside a row
    proc = run_cli("plot", out)
    assert proc.returncode == 0 and "Traceback" not in proc.stderr, proc.stderr
    assert (out / "learning_curve.png").is_file()


@pytest.mark.parametrize("key,value", [("obs", "pose"), ("k", 0), ("hidden", "64,64"),
                                       ("n_inputs", -5), ("state_dict", None), ("hidden", [32]),
                                       ("sim", "race"), ("hidden", [65536] * 16)])
def test_a_model_with_wrong_metadata_is_one_error_line(tmp_path, key, value):
    torch = pytest.importorskip("torch")
    out = tmp_path / "d"
    assert run_cli("train", "--algo", "dqn", "--steps", 200, "--out", out, "--quiet").returncode == 0
    model = torch.load(out / "model.pt", weights_only=True)
    model[key] = value
    torch.save(model, tmp_path / "bad.pt")
    one_error_line(run_cli("drive", "--model", tmp_path / "bad.pt", "--max-time", 5), "model")


@pytest.mark.parametrize("args,words", [
    (("tracks", "--track", "nosuch"), ("unknown track",)),
    (("train", "--track", "", "--episodes", "1"), ("--track", "empty")),
    (("train", "--scale", "nan", "--episodes", "1"), ("--scale", "finite")),
    (("train", "--scale", "inf", "--episodes", "1"), ("--scale", "finite")),
    (("drive", "--policy", "hand", "--hand-speeds", "nan,1,1,1,1"), ("--hand-speeds", "finite")),
    (("drive", "--policy", "hand", "--hand-speeds", "inf,1,1,1,1"), ("--hand-speeds", "finite")),
    (("tracks", "--png", "out.txt"), ("--png", ".png")),
])
def test_values_that_must_be_refused_are_one_error_line(args, words):
    one_error_line(run_cli(*args), *words)


@pytest.fixture(scope="module")
def race_model(tmp_path_factory):
    torch = pytest.importorskip("torch")
    out = tmp_path_factory.mktemp("race")
    assert run_cli("train", "--preset", "race", "--seed", 0, "--out", out, "--quiet",
                   "--cem-generations", 1, "--cem-population", 4, "--cem-tracks", "race_city",
                   "--cem-horizon-s", 1, "--cem-circle-horizon-s", 1,
                   "--cem-select", 0).returncode == 0
    return torch.load(out / "model.pt", weights_only=True)


@pytest.mark.parametrize("change", [
    {"k": 10**9}, {"k": "4"}, {"k": None}, {"sim": "race"}, {"hidden": 2.5},
    {"cem": {"grip_scale": float("nan")}},
    {"sim": {"physics": {"max_wheel_speed": 1e308}}},
    {"sim": {"physics": {"max_wheel_speed": float("nan")}}},
    {"weights": "nan"},
])
def test_a_racing_model_with_wrong_metadata_is_one_error_line(tmp_path, race_model, change):
    torch = pytest.importorskip("torch")
    model = {**race_model, **change}
    if change == {"weights": "nan"}:
        model["weights"] = np.full(len(race_model["weights"]), np.nan)
    torch.save(model, tmp_path / "bad.pt")
    one_error_line(run_cli("drive", "--model", tmp_path / "bad.pt", "--max-time", 2), "model")


def test_a_dqn_of_nan_weights_is_refused(tmp_path):
    torch = pytest.importorskip("torch")
    out = tmp_path / "d"
    assert run_cli("train", "--algo", "dqn", "--steps", 200, "--out", out, "--quiet").returncode == 0
    model = torch.load(out / "model.pt", weights_only=True)
    name = next(iter(model["state_dict"]))
    model["state_dict"][name] = torch.full_like(model["state_dict"][name], float("nan"))
    torch.save(model, tmp_path / "nan.pt")
    one_error_line(run_cli("drive", "--model", tmp_path / "nan.pt", "--max-time", 2), "finite")


# -- issue 27 ------------------------------------------------------------------------------------


@pytest.mark.parametrize("key,value", [
    ("track", 5), ("track", ["race_city"]), ("sim.camera.width", "50"),
    ("sim.camera.width", 50.5), ("sim.camera.width", True), ("sim.actions.speed", "15"),
    ("q_speed.change", "0.1"), ("scale", "x"), ("sim.camera", [1]), ("sim.camera.width", 10**9),
    ("sim.actions.speed", 10**400),
])
def test_a_config_json_of_wrong_types_is_read_through_the_typed_config(tmp_path, key, value):
    import json

    from linefollow.common.errors import LinefollowError
    from linefollow.options import trained_config

    cfg = {"algo": "q-speed" if key.startswith("q_speed") else "qlearning", "track": "race_city",
           "sim": {"camera": {"width": 50}, "actions": {"speed": 15.0}}, "q_speed": {}}
    *path, last = key.split(".")
    inner = cfg
    for part in path:
        inner = inner[part]
    inner[last] = value
    (tmp_path / "config.json").write_text(json.dumps(cfg))
    with pytest.raises(LinefollowError, match=key.split(".")[-1]):
        trained_config(tmp_path / "q_table.npy")


def test_drive_beside_a_config_json_of_a_wrong_type_is_one_error_line(tmp_path):
    import json

    out = _trained(tmp_path)
    cfg = json.loads((out / "config.json").read_text())
    cfg["sim"]["camera"]["width"] = "50"
    (out / "config.json").write_text(json.dumps(cfg))
    one_error_line(run_cli("drive", "--q-table", out / "q_table.npy"), "sim.camera.width",
                   "whole number")


def test_rewards_that_would_learn_an_infinite_table_and_a_complex_table_are_refused(tmp_path):
    one_error_line(run_cli("train", "--line-rewards=-3,-2,-1,0,-1,-2,-3,-1e308", "--episodes", 1),
                   "line-rewards", "1e+06")
    np.save(tmp_path / "c.npy", np.zeros((8, 7), complex) + 1j)
    with pytest.raises(QTableError, match="complex"):
        QTable.load(tmp_path / "c.npy")


@pytest.mark.parametrize("table,words", [
    (np.zeros((8, 7), bool), "not true/false values"),     # was "must hold finite numbers"
    (np.full((8, 7), "a"), "not text"),
    (np.zeros((8, 7), "datetime64[s]"), "not dates"),
    (np.full((8, 7), np.nan), "must hold finite numbers"),
])
def test_a_q_table_of_no_numbers_says_what_it_holds(tmp_path, table, words):
    np.save(tmp_path / "t.npy", table)
    with pytest.raises(QTableError, match=words):
        QTable.load(tmp_path / "t.npy")


@pytest.mark.parametrize("drawing,scale,words", [
    ("all-dark", 0.001, "dark across"),           # the tracer followed it for 25 s
    ("all-dark-big", 0.001, "pixels are dark"),    # 8000 x 8000: 3.6 GB of coordinates
    ("dots", 0.005, "patches"),                    # the one-line check's flood fill: 0.9 GB
])
def test_a_drawing_that_is_no_line_is_refused_before_the_work(tmp_path, drawing, scale, words):
    side = {"all-dark": 1000, "all-dark-big": 3000, "dots": 3000}[drawing]
    image = np.zeros((side, side), np.uint8)
    if drawing == "dots":
        image[:] = 255
        image[::7, ::7] = 0
    Image.fromarray(image).save(tmp_path / "d.png")
    with pytest.raises(TrackError, match=words):
        load_track(str(tmp_path / "d.png"), scale)


def test_an_image_over_pillows_bomb_limit_is_one_error_without_its_warning(tmp_path):
    import warnings

    Image.new("L", (9500, 9500)).save(tmp_path / "big.png")   # 90 M pixels: Pillow warns
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ImageFileError, match="pixels"):
            read_image(tmp_path / "big.png")


def test_cem_tracks_are_bounded_and_a_drawing_among_them_takes_scale(tmp_path):
    one_error_line(run_cli("train", "--preset", "race", "--cem-tracks", "random:0..100000"),
                   "cem-tracks", "100,001 tracks")
    one_error_line(run_cli("train", "--preset", "race", "--cem-tracks", "random:9..2"),
                   "cem-tracks", "empty range")
    pytest.importorskip("torch")
    Image.fromarray(np.where(_ring(), 0, 255).astype(np.uint8)).save(tmp_path / "ring.png")
    proc = run_cli("train", "--preset", "race", "--cem-tracks", tmp_path / "ring.png", "--scale",
                   0.01, "--out", tmp_path / "r", "--quiet", "--cem-generations", 1,
                   "--cem-population", 2, "--cem-horizon-s", 1, "--cem-circle-horizon-s", 1,
                   "--cem-select", 0)
    assert proc.returncode == 0 and "greedy drive on ring.png" in proc.stdout, proc.stderr


def test_a_q_network_too_big_to_allocate_is_refused_before_it_is_built():
    pytest.importorskip("torch")
    one_error_line(run_cli("train", "--algo", "dqn", "--dqn-hidden", "100000,100000", "--steps",
                           10), "10,020,900,007 parameters", "--dqn-hidden")


@pytest.mark.parametrize("given", [
    ["--friction-circle", "--hand-speeds", "30,20,10,5,2"],
    ["--no-friction-circle", "--hand-speeds=-1,2,3,4,5", "--ideal", "--track", "race_city_inner"],
    ["--model", "a b.pt", "--model", "c.pt", "--sweep", "--line-rewards=-1,-1,0,0,0,-1,-1,-9"],
])
def test_the_compare_footer_gives_back_the_options_it_was_run_with(given):
    import shlex

    from linefollow.cli import app
    from linefollow.tools.compare import command_line

    parser = app.build_parser()
    args = parser.parse_args(["compare", *given])
    footer = command_line(args)
    again = parser.parse_args(shlex.split(footer)[1:])
    assert {k: v for k, v in vars(again).items() if k != "_parser"} == \
        {k: v for k, v in vars(args).items() if k != "_parser"}, footer


@pytest.mark.parametrize("command,work", [
    (("drive", "--policy", "hand", "--laps", "3"), "linefollow.driving.drive.drive"),
    (("compare", "--drivers", "hand", "--laps", "1"), "linefollow.tools.compare._drive_all"),
    (("bench", "--no-ros"), "linefollow.tools.bench.measure"),
])
def test_an_out_that_cannot_be_written_is_refused_before_the_work(tmp_path, monkeypatch, capsys,
                                                                  command, work):
    """Before: the drive, the comparison and every benchmark ran first, then one error line."""
    from linefollow.cli import app

    def worked(*args, **kwargs):
        raise AssertionError(f"{work} ran before --out was checked")

    monkeypatch.setattr(work, worked)
    target = tmp_path / "taken"
    if command[0] == "bench":
        target.mkdir()             # bench --out is a file: a folder cannot be it
    else:
        target.write_text("a file, not a folder")
    assert app.main([*command, "--out", str(target)]) == 2
    err = capsys.readouterr().err
    assert "taken" in err and len(err.strip().splitlines()) == 1, err


@pytest.mark.parametrize("command", [("train", "--episodes", 1, "--quiet"),
                                     ("drive", "--policy", "hand", "--laps", 1),
                                     ("compare", "--drivers", "hand", "--laps", 1),
                                     ("limit",), ("ros", "record", "--duration", 1)])
def test_an_out_whose_name_is_not_utf8_is_one_line_and_leaves_nothing(tmp_path, command):
    name = os.fsdecode(b"bad\xffname")
    env = dict(os.environ, PYTHONIOENCODING="utf-8")   # strict: a surrogate cannot be printed
    proc = subprocess.run([sys.executable, "-m", "linefollow", *map(str, command), "--out", name],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    one_error_line(proc, "UTF-8")
    assert os.listdir(tmp_path) == []


def test_an_sb3_zip_whose_n_envs_is_nan_drives(tmp_path):
    """SB3's own fields that driving does not need are not read (n_envs "nan" was a traceback)."""
    import json
    import zipfile

    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import DQN

    from linefollow.learners.sb3 import make_vec

    DQN("MlpPolicy", make_vec(num_envs=2, obs="state"), learning_starts=10, seed=0).save(
        tmp_path / "good.zip")
    with zipfile.ZipFile(tmp_path / "good.zip") as z, \
            zipfile.ZipFile(tmp_path / "nan.zip", "w") as out:
        for item in z.infolist():
            data = z.read(item)
            if item.filename == "data":
                data = json.dumps({**json.loads(data), "n_envs": "nan"})
            out.writestr(item, data)
    proc = run_cli("drive", "--model", tmp_path / "nan.zip", "--max-time", 2)
    assert proc.returncode == 1 and "sb3-dqn on race_city" in proc.stdout, proc.stderr


READERS = [("drive", "--q-table", "{}", "Q-table file"), ("drive", "--model", "{}", "model file"),
           ("drive", "--model", "{}.zip", "model file"), ("perceive", "{}", "file"),
           ("replay", "{}", "bag file"), ("tracks", "--track", "{}.png", "--png", "o.png", "file")]


@pytest.mark.parametrize("argv", READERS, ids=lambda a: " ".join(a[:-1]))
@pytest.mark.parametrize("kind", ["missing", "folder", "device"])
def test_a_file_argument_that_is_no_file_is_named_as_what_it_is(tmp_path, capsys, argv, kind):
    from linefollow.cli.app import main

    if kind == "device" and not os.path.exists("/dev/null"):
        pytest.skip("no /dev/null here")
    base = {"missing": str(tmp_path / "gone"), "folder": str(tmp_path / "dir"),
            "device": str(tmp_path / "dev")}[kind]
    *args, what = argv
    path = args[[a.startswith("{}") for a in args].index(True)].format(base)
    if kind == "folder":
        os.mkdir(path)
    elif kind == "device":
        os.symlink("/dev/null", path)
    if args[0] == "replay":
        pytest.importorskip("rosbags")
    assert main([a.format(base) for a in args]) != 0
    err = capsys.readouterr().err.strip().splitlines()
    expect = {"missing": f"{path}: no such {what}", "folder": f"{path}: a folder, not a {what}",
              "device": f"{path}: a device, pipe or socket, not a {what}"}[kind]
    assert len(err) == 1 and err[0].endswith(expect), err
    assert not os.path.exists(tmp_path / "o.png")


@pytest.mark.parametrize("kind", ["missing", "file", "device"])
def test_plot_names_a_run_folder_that_is_none(tmp_path, capsys, kind):
    from linefollow.cli.app import main

    if kind == "device" and not os.path.exists("/dev/null"):
        pytest.skip("no /dev/null here")
    path = tmp_path / "run"
    if kind == "file":
        path.write_text("x")
    elif kind == "device":
        os.symlink("/dev/null", path)
    assert main(["plot", str(path)]) == 2
    expect = {"missing": "no such run folder", "file": "a file, not a run folder",
              "device": "a device, pipe or socket, not a run folder"}[kind]
    assert capsys.readouterr().err.strip().endswith(f"{path}: {expect}")


# -- model files whose description disagrees with their weights -----------------------------------


def _main_one_error_line(capsys, argv, *words):
    """``linefollow ARGV`` in this process: exit 2 and one error line holding ``words``."""
    from linefollow.cli.app import main

    assert main([str(a) for a in argv]) == 2
    captured = capsys.readouterr()
    lines = [ln for ln in captured.err.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in captured.err, captured.err
    for w in words:
        assert w in lines[0], lines[0]


def _dqn_model(n_outputs=7):
    """A tiny DQN model.pt's contents, as train --algo dqn writes them (random weights, one
    hidden layer of 4): no training needed."""
    from dataclasses import asdict

    from linefollow.config import DQNConfig, SimConfig
    from linefollow.learners import dqn

    cfg, sim = DQNConfig(hidden="4"), SimConfig()
    n_in = cfg.k * sim.camera.width
    net = dqn.build_qnet(n_in, (4,), n_outputs)
    return {"format": dqn.MODEL_FORMAT, "algo": "dqn", "state_dict": net.state_dict(),
            "n_inputs": n_in, "n_outputs": n_outputs, "hidden": [4], "obs": cfg.obs, "k": cfg.k,
            "width": sim.camera.width, "track": "race_city", "seed": 0, "dqn": asdict(cfg),
            "sim": asdict(sim)}


def _complex(state_dict):
    return {k: v.to(_torch().complex64) for k, v in state_dict.items()}


def _torch():
    return pytest.importorskip("torch")


@pytest.mark.parametrize("change,words", [
    (lambda m: m.update(k=2), ("n_inputs = 200", "k = 2", "give 100")),
    (lambda m: m.update(obs="state"), ("n_inputs = 200", "obs state", "give 8")),
    (lambda m: m.update(obs="row"), ("n_inputs = 200", "give 50")),
    (lambda m: m["sim"]["actions"].update(actions="steer-speed"), ("give 202", "has 21")),
    (lambda m: m["sim"]["actions"].update(actions="wheels"), ("wheels is continuous",)),
    (lambda m: m.update({**_dqn_model(21), "n_outputs": 21}), ("n_outputs = 21", "has 7")),
    (lambda m: m.update(state_dict=_complex(m["state_dict"])), ("complex",)),
], ids=["k", "obs-state", "obs-row", "steer-speed", "wheels", "outputs", "complex"])
def test_a_dqn_whose_description_disagrees_with_its_weights_is_one_error_line(
        tmp_path, capsys, change, words):
    """A network whose inputs or outputs are not the ones its k, camera, obs and action mode
    imply was a shape error or an IndexError at the first frame; complex weights drove on their
    real parts after one torch warning."""
    import warnings

    _spoilt(tmp_path, _dqn_model, change, "dqn")
    for extra in (["drive"], ["compare", "--drivers", "pid,dqn"]):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            _main_one_error_line(capsys, [*extra, "--model", tmp_path / "bad.pt", "--laps", 1],
                                 str(tmp_path / "bad.pt"), *words)
        assert not [w for w in caught if "complex" in str(w.message)]   # refused, not warned


def test_compare_refuses_a_bad_model_before_it_learns_its_q_table(tmp_path, capsys,
                                                                  monkeypatch):
    """compare's default drivers learn a Q-table (about a second): a bad --model was refused
    only after it."""
    from linefollow.learners import qlearning

    def learning(*args, **kwargs):
        raise AssertionError("the Q-table was learned before the model was read")

    from linefollow.cli.app import main

    monkeypatch.setattr(qlearning, "train_qlearning", learning)
    _spoilt(tmp_path, _dqn_model, lambda m: m.update(k=2), "dqn")
    assert main(["compare", "--model", str(tmp_path / "bad.pt")]) == 2
    err = capsys.readouterr().err   # the progress line may come first
    assert "Traceback" not in err and "n_inputs" in err.splitlines()[-1], err


def _spoilt(tmp_path, make, change, name: str) -> None:
    """tmp_path/good.pt, a model ``make`` builds that drives as ``name``, and bad.pt, the same
    model after ``change``."""
    from linefollow import policies

    torch = _torch()
    torch.save(make(), tmp_path / "good.pt")
    assert policies.model_policy(tmp_path / "good.pt").name == name
    model = make()
    change(model)
    torch.save(model, tmp_path / "bad.pt")


def _cem_model():
    """A tiny racing driver's model.pt contents (random weights): no training needed."""
    from linefollow import config
    from linefollow.config import CEMConfig, SimConfig
    from linefollow.learners import cem

    cfg, sim = CEMConfig(hidden=2), SimConfig()
    sim = config.replace(sim, actions=config.replace(sim.actions, actions="wheels"))
    n_in = cem.n_inputs(cfg.k, True)
    mean = np.random.default_rng(0).normal(0.0, 0.1, cem.n_weights(n_in, cfg.hidden))
    return cem._model(mean, cfg, sim, 0, n_in)


@pytest.mark.parametrize("change,words", [
    (lambda m: m["sim"]["actions"].update(actions="steer"), ("action mode 'steer'",)),
    (lambda m: m["sim"]["actions"].update(actions="wheels-normalised"), ("is not wheels",)),
    (lambda m: m["weights"].__setitem__(0, "x"), ("weights are not one list of real numbers",)),
    (lambda m: m.update(weights=[[1, 2], [3]]), ("weights are not one list",)),
    (lambda m: m.update(weights={"a": 1}), ("weights are not one list",)),
    (lambda m: m.update(weights=_torch().tensor(m["weights"], dtype=_torch().complex128)),
     ("complex",)),
    (lambda m: m["cem"].update(speed_input="no"), ("speed_input = 'no'",)),
], ids=["steer", "normalised", "string", "ragged", "dict", "complex", "speed-input"])
def test_a_racing_driver_of_wrong_weights_or_actions_is_one_error_line(tmp_path, capsys, change,
                                                                       words):
    """A racing driver's weights that are not one list of real numbers, an action mode that is
    not its wheel speeds, a string for a bool: each was a traceback or drove wrongly."""
    _spoilt(tmp_path, _cem_model, change, "cem")
    _main_one_error_line(capsys, ["drive", "--model", tmp_path / "bad.pt", "--laps", 1],
                         str(tmp_path / "bad.pt"), "metadata is wrong", *words)


@pytest.mark.parametrize("hidden", ["64,,64", "64,", ",64", "64,0", "64,-3", " "])
def test_an_empty_or_non_positive_q_network_layer_is_refused(tmp_path, capsys, hidden):
    """"64,,64" was read as 64,64 and stored as written in config.json."""
    from linefollow.config import DQNConfig

    with pytest.raises(ConfigError, match="hidden"):
        DQNConfig(hidden=hidden)
    _main_one_error_line(capsys, ["train", "--algo", "dqn", f"--dqn-hidden={hidden}", "--steps",
                                  10, "--out", tmp_path / "d", "--quiet"], "--dqn-hidden")
    assert not (tmp_path / "d").exists()
