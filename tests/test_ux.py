"""What a user sees (issue 28): progress lines with a heartbeat, the greedy drive that ends
every run, plots that say what they plot, the messages and options of drive, compare, tracks
and ros, the normalised wheels action, a quiet pygame on a headless machine, drive --render."""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

from linefollow.cli.app import main
from linefollow.common.progress import Progress

SRC = Path(__file__).resolve().parents[1] / "src"


# -- progress ---------------------------------------------------------------------------------


def _lines_within(out: io.StringIO, n: int, timeout_s: float = 60.0) -> None:
    """Wait until ``out`` has ``n`` lines (a heartbeat thread starved by a loaded machine only
    comes later)."""
    t0 = time.monotonic()
    while len(out.getvalue().splitlines()) < n:
        assert time.monotonic() - t0 < timeout_s, out.getvalue()
        time.sleep(0.05)


def test_a_log_gets_a_heartbeat_line_between_slow_updates():
    out = io.StringIO()
    bar = Progress(10, "work", stream=out, log_every_s=0.2)
    bar.update(1, "one")
    _lines_within(out, 3)               # no update: the heartbeat repeats the line
    bar.close()
    lines = out.getvalue().splitlines()
    assert len(lines) >= 3 and all("1/10" in line and "one" in line for line in lines)
    assert len({line.split(" | ")[-1] for line in lines}) == len(lines)   # the time moves on


def test_time_left_counts_down_between_updates_and_cpu_clock_says_so():
    out = io.StringIO()
    bar = Progress(4, "cem", stream=out, clock="cpu", heartbeat=False)
    t = time.process_time()
    while time.process_time() - t < 0.05:       # some CPU time for the first unit
        pass
    bar.update(1)
    bar.update(4)
    bar.close()
    first, last = out.getvalue().splitlines()
    assert "of CPU left, ~" in first and first.endswith("at this load") and last.endswith("done")


def test_due_says_when_an_update_would_write_a_line():
    """A fast learner builds its progress text only when ``due``: then every line it would
    have written is written (a log's line at each tenth), and nothing else."""
    out = io.StringIO()
    bar = Progress(1000, "train", stream=out, heartbeat=False)
    due = []
    for done in range(1, 1001):
        if bar.due(done):
            due.append(done)
            before = out.getvalue().count("\n")
            bar.update(done, f"at {done}")
            due[-1] = (done, out.getvalue().count("\n") > before)
    written = [d for d, wrote in due if wrote]
    assert written == [1, *range(100, 1001, 100)]      # the first, then each tenth
    assert len(due) < 30                                # not every episode's text was built
    bar.close()


def test_work_of_unknown_size_says_what_it_does():
    out = io.StringIO()
    bar = Progress(0, "bench", stream=out, log_every_s=0.2)
    bar.say("stage one ...", out)
    bar.update(0, "stage one")
    _lines_within(out, 2)
    bar.close()
    lines = out.getvalue().splitlines()
    assert lines[0] == "stage one ..." and lines[1].startswith("bench | stage one | ")
    assert "/" not in lines[1] and "left" not in lines[1]


# -- the greedy drive, train's last lines ------------------------------------------------------


def test_train_ends_with_a_greedy_drive_and_the_next_commands(tmp_path, capsys):
    out = tmp_path / "q"
    assert main(["train", "--episodes", "300", "--out", str(out), "--quiet"]) == 0
    text = capsys.readouterr().out
    greedy = json.loads((out / "records.json").read_text())["greedy"]
    assert greedy["track"] == "race_city" and greedy["laps_requested"] == 3
    assert len(greedy["lap_times_s"]) == greedy["laps_completed"]
    assert greedy["limit_lap_s"] > 0
    assert f"greedy drive on race_city: {greedy['laps_completed']}/3 laps" in text
    assert f"next: linefollow drive --q-table {out}/q_table.npy" in text
    assert f"linefollow plot {out}" in text
    assert "tensorboard missing" not in text


def test_the_dqn_reports_its_greedy_drive_and_its_last_line_once(tmp_path, capsys):
    pytest.importorskip("torch")
    out = tmp_path / "d"
    # 1000 steps: the last progress tick is at the end, where the final line came again
    assert main(["train", "--algo", "dqn", "--steps", "1000", "--out", str(out)]) == 0
    cap = capsys.readouterr()
    records = json.loads((out / "records.json").read_text())
    assert records["greedy"]["laps_requested"] == 3
    assert "last 10 episodes" not in cap.out and "greedy drive on race_city" in cap.out
    final = [line for line in cap.err.splitlines() if f"{records['steps']}/1000" in line]
    assert len(final) == 1


def test_the_racing_runs_selection_is_said_in_words():
    from linefollow.tools.train import selection_line

    sel = {"track": "race_city", "chosen_generation": 98, "clean": True,
           "checked": [{"generation": 97, "slowest_lap_s": [None, None]},
                       {"generation": 98, "slowest_lap_s": [31.5, 33.0]},
                       {"generation": 99, "slowest_lap_s": [32.0, 33.5]}]}
    line = selection_line(sel, 3)
    assert line.startswith("kept generation 98:") and "generations 97-99" in line
    assert "31.50 s without the friction circle, 33.00 s with it" in line
    sel = dict(sel, chosen_generation=99, clean=False)
    assert "kept generation 99, the last: none of generations 97-99" in selection_line(sel, 3)
    assert "interrupted" in selection_line(None, 3)


# -- plots -------------------------------------------------------------------------------------


class _Recorder:
    """pyplot, keeping every figure it made (closing none) so a test can read its labels."""

    def __init__(self):
        from linefollow.tools.plotting import _pyplot

        self.plt, self.figs = _pyplot(), []

    def __getattr__(self, name):
        return getattr(self.plt, name)

    def subplots(self, *a, **kw):
        fig, axes = self.plt.subplots(*a, **kw)
        self.figs.append(fig)
        return fig, axes

    def close(self, fig=None):
        pass


def _texts(fig) -> str:
    parts = []
    for ax in fig.axes:
        parts += [ax.get_title(), ax.get_title("left"), ax.get_xlabel(), ax.get_ylabel()]
    return "\n".join(parts)


def _cem_run(folder: Path) -> Path:
    folder.mkdir()
    rows = ["episode,epsilon,steps,ret,progress_m,laps,end,env,step,loss,mean_max_q"]
    rows += [f"{g},{0.4 - 0.01 * g:.3f},100,{g - 5.0},{5.0 + g},{g % 3},truncated,0,"
             f"{(g + 1) * 1_747_200},nan,nan" for g in range(10)]
    (folder / "episodes.csv").write_text("\n".join(rows) + "\n")
    greedy = {"track": "race_city", "laps_requested": 3, "laps_completed": 3,
              "lap_times_s": [31.0, 30.9, 30.9], "lap_ratios_to_limit": [1.003, 0.999, 0.999],
              "limit_lap_s": 30.92, "line_lost": 0, "mean_speed_m_per_s": 1.58,
              "rms_cross_track_mm": 40.0}
    (folder / "records.json").write_text(json.dumps({"algo": "cem", "steps": 17_472_000,
                                                     "greedy": greedy}))
    (folder / "config.json").write_text(json.dumps(
        {"algo": "cem", "sim": {"reward": {"reward": "progress", "lost_penalty": 20.0},
                                "camera": {"rate": 14.0}}}))
    return folder


def test_a_racing_runs_curve_names_generations_units_and_the_searchs_spread(tmp_path):
    from linefollow.tools.plotting import plot_learning_curve

    rec = _Recorder()
    assert plot_learning_curve(_cem_run(tmp_path / "cem"), rec) is not None
    fig = rec.figs[0]
    text = _texts(fig)
    assert "10 generations, 17,472,000 steps" in text and "episodes" not in text.split("\n")[0]
    assert "return [m along the line" in text
    assert "search std. dev." in text and "epsilon" not in text
    assert "speed [m/s]" in text and "laps per episode" not in text
    assert "greedy drive after learning: 3/3 laps" in text
    assert fig.axes[-1].xaxis.get_major_formatter()(17_472_000, 0) == "17,472,000"


def test_a_ppo_runs_curve_names_rollouts_and_the_policys_spread(tmp_path):
    from linefollow.tools.plotting import plot_learning_curve

    run = _cem_run(tmp_path / "ppo")        # the same columns: one row per rollout
    for name in ("records.json", "config.json"):
        data = json.loads((run / name).read_text())
        (run / name).write_text(json.dumps({**data, "algo": "ppo"}))
    rec = _Recorder()
    assert plot_learning_curve(run, rec) is not None
    text = _texts(rec.figs[0])
    assert "10 rollouts" in text and "generation" not in text and "candidate" not in text
    assert "action std. dev." in text and "epsilon" not in text and "laps per episode" not in text
    assert "speed [m/s]" in text


def test_a_racing_drivers_trajectory_is_coloured_by_speed_with_lap_times(tmp_path):
    from linefollow.tools.plotting import plot_trajectory

    run = tmp_path / "race"
    run.mkdir()
    t = np.arange(200) / 14.0
    s = 1.5 * t                                    # 1.5 m/s along the bottom straight
    rows = ["t,x,y,yaw,state"] + [f"{a:.4f},{-3.4 + b:.5f},-6.22488,0.0,3" for a, b in zip(t, s)]
    (run / "trajectory.csv").write_text("\n".join(rows) + "\n")
    (run / "drive_config.json").write_text(json.dumps({"track": "race_city", "policy": "cem"}))
    (run / "drive.json").write_text(json.dumps({"lap_times_s": [], "mean_speed_m_per_s": 1.5}))
    rec = _Recorder()
    assert plot_trajectory(run, rec) is not None
    text = _texts(rec.figs[0])
    assert "speed [m/s]" in text and "cross-track" not in text
    assert "Speed: mean 1.50 m/s" in text and "no whole lap" in text


def test_tracks_png_draws_every_start_pose_and_explains_the_other_line(race_city, tmp_path, capsys):
    from linefollow.tools.plotting import _draw_track, other_line_note
    from linefollow.world.track import load_track

    rec = _Recorder()
    fig, ax = rec.subplots()
    _draw_track(ax, race_city, rec, every_start=True)
    starts = [ln for ln in ax.lines if ln.get_marker() == "o"]
    assert len(starts) == len(race_city.start_poses) == 3
    assert "race_city_inner" in other_line_note(race_city)
    assert other_line_note(load_track("random:3")) == ""
    assert main(["tracks", "--png", str(tmp_path / "t.png")]) == 0
    out = capsys.readouterr().out
    assert "3 start pose(s)" in out and "every one drawn" in out and "race_city_inner" in out


# -- messages and options ----------------------------------------------------------------------


def test_drive_policy_pid(capsys):
    assert main(["drive", "--policy", "pid", "--laps", "1"]) == 0
    assert capsys.readouterr().out.startswith("pid on race_city: 1/1 laps")


def test_compare_echoes_its_whole_command_and_charts_the_x_limit(tmp_path, capsys):
    from linefollow.tools.compare import chart_panels

    out = tmp_path / "cmp"
    assert main(["compare", "--laps", "1", "--drivers", "hand", "--out", str(out)]) == 0
    cap = capsys.readouterr()
    assert f"--out {out}`" in (out / "compare.md").read_text()
    assert "compare [" in cap.err and "hand on race_city" in cap.err
    rows = [{"driver": "a", "laps": 1, "laps_requested": 1, "mean_lap_s": 40.0,
             "mean_ratio_to_limit": 1.3, "rms_cross_track_mm": 5.0, "smoothness": 0.1,
             "line_lost": 0}]
    panels = {name: vals for name, vals, _ in chart_panels(rows)}
    assert panels["x limit"] == [1.3]


def test_ros_help_is_plain_text_and_names_launch(capsys):
    assert main(["ros", "--help"]) == 0
    text = capsys.readouterr().out
    assert "``" not in text and "learn|drive|sim|record|launch" in text
    assert "launch" in text.split("positional arguments")[1]


# -- Gymnasium: wheels-normalised, a quiet pygame ------------------------------------------------


def test_wheels_normalised_passes_check_env_without_a_warning():
    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env

    import linefollow  # noqa: F401

    env = gym.make("linefollow/LineFollow-v0", actions="wheels-normalised")
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
    import dataclasses

    from linefollow.config import ActionConfig, SimConfig
    from linefollow.world.modes import action_mode

    act = action_mode(dataclasses.replace(SimConfig(),
                                          actions=ActionConfig(actions="wheels-normalised")))
    w = act.wheels(act.check(np.array([[-1.0, 1.0]])))
    assert w[0, 0] == 0.0 and w[0, 1] == pytest.approx(act.max)
    assert act.wheels(act.check(np.array([[0.0, 3.0]])))[0].tolist() == \
        pytest.approx([act.max / 2, act.max])


def _headless_env() -> dict:
    env = {k: v for k, v in os.environ.items()
           if k not in ("DISPLAY", "WAYLAND_DISPLAY", "SDL_VIDEODRIVER", "SDL_AUDIODRIVER")}
    env["PYTHONPATH"] = str(SRC) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def test_check_env_on_a_headless_machine_prints_no_sdl_or_alsa_errors():
    pytest.importorskip("pygame")
    code = ("import gymnasium as gym, linefollow\n"
            "from gymnasium.utils.env_checker import check_env\n"
            "check_env(gym.make('linefollow/LineFollow-v0').unwrapped)\nprint('ok')\n")
    res = subprocess.run([sys.executable, "-c", code], env=_headless_env(), capture_output=True,
                         text=True, timeout=300)
    assert res.returncode == 0 and res.stdout.strip() == "ok"
    assert "XDG_RUNTIME_DIR" not in res.stderr and "ALSA" not in res.stderr


# -- watching a drive ------------------------------------------------------------------------


def test_drive_render_without_a_display_says_why_in_one_line(monkeypatch, capsys):
    for name in ("DISPLAY", "WAYLAND_DISPLAY"):
        monkeypatch.delenv(name, raising=False)
    assert main(["drive", "--policy", "pid", "--laps", "1", "--max-time", "1", "--render"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no window here, no display" in err[0]


def test_drive_render_shows_every_frame_in_a_window(monkeypatch, capsys):
    pytest.importorskip("pygame")
    import linefollow.world.render as render

    monkeypatch.setenv("DISPLAY", ":0")             # a display, drawn by SDL's dummy driver
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    shown = []
    real = render.show_human
    monkeypatch.setattr(render, "show_human",
                        lambda img, w, c, fps: (shown.append(img.shape), real(img, w, c, 1000))[1])
    assert main(["drive", "--policy", "pid", "--laps", "1", "--max-time", "1", "--render"]) == 1
    assert len(shown) == 15 and "no window" not in capsys.readouterr().err   # 1 s at 14 Hz + start


def test_the_video_overlay_says_speed_wheels_and_lap_times(race_city):
    from linefollow.driving.drive import along_line, drive
    from linefollow.driving.pid import PIDPolicy
    from linefollow.tools.video import motions

    traj: list = []
    rep = drive(race_city, PIDPolicy(), laps=1, trajectory=traj)
    moves = motions(traj, along_line(race_city, traj)[1])
    assert len(moves) == len(traj)
    mid = moves[len(moves) // 2]
    assert mid.speed == pytest.approx(rep.mean_speed_m_per_s, rel=0.1)
    assert mid.wheels is not None and mid.wheels[0] > 0
    lines = moves[-1].lines()
    assert lines[0].startswith("speed ") and "rad/s" in lines[1]
    assert moves[-1].lap_times == pytest.approx(rep.lap_times_s, abs=1e-6)
    assert f"last lap {rep.lap_times_s[0]:.2f} s" in lines[-1]


# -- progress lines of calibrate, limit, replay and plot (the commands silent until now) ------


def _progress_lines(err: str, label: str) -> list[str]:
    """stderr's progress lines (output not a terminal: one line each) that start with ``label``."""
    return [line for line in err.splitlines() if line.startswith(label)]


def test_calibrate_shows_the_fit_and_each_q_learning_check(capsys):
    assert main(["calibrate", "--grid-latency", "0", "--grid-wheel-slip", "0.07,0.075",
                 "--grid-lateral-friction", "0.08", "--qlearning-seeds", "1", "--json"]) == 0
    out = capsys.readouterr()
    json.loads(out.out)                                   # stdout stays the JSON
    fit = _progress_lines(out.err, "calibrate: lap-time fit")
    assert "2/2" in fit[-1] and "objective" in fit[-1] and fit[-1].endswith("done")
    check = _progress_lines(out.err, "calibrate: Q-learning check of candidate 1")
    assert "seed 0" in check[0] and check[-1].endswith("done")


def test_calibrate_mujoco_shows_each_stage(monkeypatch, capsys):
    """The stages' lines, with the hand controller's drives stubbed (each takes seconds in
    MuJoCo): the original's values, every candidate, the core's fit."""
    from linefollow.driving.hand import RECORDED
    from linefollow.tools import calibrate

    sets = [calibrate.SetResult((1.0,), rec, rec, rec is None) for _, rec in RECORDED]
    monkeypatch.setattr(calibrate, "hand_sets", lambda *a, **k: sets)
    assert main(["calibrate", "--engine", "mujoco", "--mujoco-grid-friction", "0.09,0.1",
                 "--mujoco-grid-wheel-damping", "0.08"]) == 0
    out = capsys.readouterr()
    lines = _progress_lines(out.err, "calibrate --engine mujoco")
    said = " ".join(lines)
    assert "the original's contact values" in said and "candidate 2/2" in said
    assert "the core's calibrated fit" in said and lines[-1].endswith("done")
    assert "candidate 2/2 {" in out.out and not _progress_lines(out.out, "calibrate --engine")


@pytest.mark.parametrize("extra, stages", [([], ["the speed profile"]),
                                           (["--camera", "--friction-circle"],
                                            ["the speed profile", "the camera-only limit"])])
def test_limit_shows_its_stages(extra, stages, capsys):
    assert main(["limit", "--json", *extra]) == 0
    out = capsys.readouterr()
    json.loads(out.out)
    lines = _progress_lines(out.err, "limit race_city")
    assert all(any(s in line for line in lines) for s in stages) and lines[-1].endswith("done")


def test_limit_out_shows_the_chart_stage(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    assert main(["limit", "--out", str(tmp_path / "lim")]) == 0
    lines = _progress_lines(capsys.readouterr().err, "limit race_city")
    assert any("limit.json, limit.png" in line for line in lines)


def test_replay_shows_reading_and_perception(tmp_path, capsys):
    pytest.importorskip("rosbags")
    from linefollow.ros.latency import synthetic_images

    from .test_replay import _bag_with_gaps

    bag = tmp_path / "gaps.bag"
    _bag_with_gaps(bag, synthetic_images() * 2)       # 16 frames, 11 commands
    assert main(["replay", str(bag), "--policy", "hand", "--json"]) == 0
    out = capsys.readouterr()
    assert len([json.loads(line) for line in out.out.splitlines()]) == 16   # stdout: frames only
    read = _progress_lines(out.err, "replay: reading gaps.bag")
    assert "27/27 | messages" in read[-1] and read[-1].endswith("done")
    frames = _progress_lines(out.err, "replay gaps.bag: perception and policy")
    assert "0/16 | frames" in frames[0] and "16/16 | frames" in frames[-1] \
        and frames[-1].endswith("done")
    assert main(["replay", str(bag), "--limit", "4"]) == 0     # fewer than the bag's: ends too
    assert _progress_lines(capsys.readouterr().err, "replay: reading")[-1].endswith("done")


def test_plot_shows_each_figure(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    rows = ["episode,step,steps,ret,laps,epsilon"] + [
        f"{i},{10 * (i + 1)},10,{-5.0 * i},0,{1 - i / 20}" for i in range(20)]
    (tmp_path / "episodes.csv").write_text("\n".join(rows) + "\n")
    assert main(["plot", str(tmp_path)]) == 0
    out = capsys.readouterr()
    assert out.out.splitlines() == [f"wrote {tmp_path / 'learning_curve.png'}"]
    lines = _progress_lines(out.err, f"plot {tmp_path}")
    said = " ".join(lines)
    assert all(s in said for s in ("learning curve", "Q-table", "trajectory"))
    assert "3/3" in lines[-1] and lines[-1].endswith("done")
