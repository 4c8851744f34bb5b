"""The metrics logger: standard TensorBoard tags, hparams, one folder per run, one CSV schema."""

from __future__ import annotations

import re

import pytest

from linefollow.cli.app import main
from linefollow.records.metrics import COLUMNS, TB_DIR
from linefollow.tools.plotting import _read_csv

pytest.importorskip("tensorboard")


def _events(folder):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(folder))
    acc.Reload()
    return acc


def test_qlearning_logs_the_standard_tags_hparams_and_one_event_file(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["train", "--episodes", "300", "--out", str(out), "--quiet"]) == 0
    files = list((out / TB_DIR).iterdir())
    assert len(files) == 1 and files[0].name.startswith("events.out.tfevents")
    acc = _events(out / TB_DIR)
    tags = set(acc.Tags()["scalars"])
    for tag in ("rollout/ep_rew_mean", "rollout/ep_len_mean", "charts/episodic_return",
                "charts/episodic_length", "charts/SPS", "charts/epsilon", "charts/laps"):
        assert tag in tags
    returns = acc.Scalars("charts/episodic_return")
    csv = _read_csv(out / "episodes.csv")
    assert [e.value for e in returns] == pytest.approx(csv["ret"].tolist(), abs=0.051)
    assert [e.step for e in returns] == csv["step"].astype(int).tolist()   # x = env steps
    assert csv["step"][-1] == csv["steps"].sum()
    hp = acc.PluginTagToContent("hparams")
    assert "_hparams_/experiment" in hp and "_hparams_/session_start_info" in hp
    assert b"qlearning.alpha" in hp["_hparams_/session_start_info"]

    # a second run into the same folder replaces tb/: still one event file
    assert main(["train", "--episodes", "50", "--out", str(out), "--quiet"]) == 0
    assert len(list((out / TB_DIR).iterdir())) == 1
    assert len(_events(out / TB_DIR).Scalars("charts/episodic_return")) == 50
    assert "tb/" in capsys.readouterr().out


def test_one_csv_schema_keeps_the_qlearning_values(tmp_path):
    out = tmp_path / "run"
    assert main(["train", "--episodes", "3", "--out", str(out), "--quiet"]) == 0
    lines = (out / "episodes.csv").read_text().splitlines()
    assert lines[0] == ",".join(COLUMNS)
    assert lines[0].startswith("episode,epsilon,steps,ret,progress_m,laps,end,")
    # the original columns, formatted as before (seed 0's first episode)
    assert lines[1].startswith("0,1.000000,30,-1028.0,1.172,0,lost,0,30,")


def test_dqn_logs_td_loss_with_the_same_schema(tmp_path):
    pytest.importorskip("torch")
    out = tmp_path / "dqn"
    assert main(["train", "--algo", "double-dqn", "--steps", "1500", "--dqn-learning-starts",
                 "500", "--out", str(out), "--quiet"]) == 0
    assert (out / "episodes.csv").read_text().splitlines()[0] == ",".join(COLUMNS)
    tags = set(_events(out / TB_DIR).Tags()["scalars"])
    assert {"losses/td_loss", "charts/SPS", "rollout/ep_rew_mean", "charts/episodic_return",
            "charts/epsilon"} <= tags
    csv = _read_csv(out / "episodes.csv")
    assert (csv["loss"][-3:] > 0).all()


def test_without_tensorboard_the_csv_is_still_written(tmp_path, monkeypatch, capsys):
    import linefollow.records.metrics as metrics

    monkeypatch.setattr(metrics, "tensorboard_available", lambda: False)
    out = tmp_path / "run"
    assert main(["train", "--episodes", "5", "--out", str(out), "--quiet"]) == 0
    assert not (out / TB_DIR).exists()
    assert len((out / "episodes.csv").read_text().splitlines()) == 6
    assert "pip install -e '.[tensorboard]'" in capsys.readouterr().out


def test_progress_line_shows_return_time_left_and_the_summarys_time(tmp_path, capsys):
    assert main(["train", "--episodes", "200", "--out", str(tmp_path / "r")]) == 0
    cap = capsys.readouterr()
    last = [line for line in cap.err.splitlines() if line.startswith("train [")][-1]
    assert "200/200" in last and "return -" in last and last.endswith("done")
    shown = re.search(r"\| (\d+\.\d\d) s, ", last).group(1)
    summary = re.search(r"in (\d+\.\d\d) s", cap.out).group(1)
    assert shown == summary


def test_the_racing_driver_logs_its_generations_with_the_standard_tags(tmp_path):
    pytest.importorskip("torch")
    out = tmp_path / "race"
    assert main(["train", "--preset", "race", "--cem-generations", "3", "--cem-population", "4",
                 "--cem-tracks", "race_city", "--cem-horizon-s", "1", "--out", str(out),
                 "--quiet"]) == 0
    acc = _events(out / TB_DIR)
    assert {"rollout/ep_rew_mean", "charts/best_return", "charts/SPS"} <= set(acc.Tags()["scalars"])
    means = acc.Scalars("rollout/ep_rew_mean")
    gens = (out / "generations.csv").read_text().splitlines()[1:]
    assert len(means) == 3 == len(gens)
    assert [round(e.value, 4) for e in means] == [float(g.split(",")[2]) for g in gens]
