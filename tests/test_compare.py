"""compare: every driver on the same tracks, one table; the PID baseline."""

import json

import numpy as np
import pytest

from linefollow.cli.app import main
from linefollow.config import SimConfig
from linefollow.driving.drive import drive
from linefollow.driving.pid import PIDPolicy
from linefollow.tools import compare


def test_pid_drives_race_city_without_losing_the_line(race_city):
    rep = drive(race_city, PIDPolicy(), laps=1)
    assert rep.laps_completed == 1 and rep.line_lost == 0
    assert rep.rms_cross_track_mm < 15


def test_pid_error_sign_and_lost_search():
    pid = PIDPolicy()
    rows = np.full((2, 50), 74, dtype=np.uint8)
    rows[0, 40:45] = 0          # robot 0: line on its right: turn right (left wheel faster)
    rows[1, 5:10] = 0           # robot 1: line on its left: turn left
    frame = type("F", (), {"image": rows[:, None, :]})()
    w = pid.wheels(frame)
    assert w[0, 1] > w[0, 0] and w[1, 0] > w[1, 1]
    lost = type("F", (), {"image": np.full((2, 1, 50), 74, dtype=np.uint8)})()
    w = pid.wheels(lost)        # no line: search at the max turn, towards where it was last seen
    full = 2 * pid.gains.max_turn * pid.half_track
    assert w[0, 1] - w[0, 0] == pytest.approx(full) and w[1, 0] - w[1, 1] == pytest.approx(full)


def test_robustness_redraws_the_floor(race_city):
    thin = compare.Robustness(line_width=0.03).track(race_city)
    grey = compare.Robustness(contrast=0.5).track(race_city)
    assert (thin.floor.image == 0).sum() < 0.6 * (race_city.floor.image == 0).sum()
    assert (grey.floor.image == 0).sum() == 0 and (grey.floor.image == 37).sum() > 0
    cfg = compare.Robustness(noise=5.0, motor_gain=0.9, latency=0.05).sim_config(SimConfig())
    assert (cfg.physics.sensor_noise, cfg.physics.motor_gain, cfg.physics.latency) == (5.0, 0.9, 0.05)


def test_compare_table_json_csv_png(tmp_path, capsys, trained_q):
    qpath = tmp_path / "q.npy"
    trained_q.table.save(qpath)
    rc = main(["compare", "--track", "random:9000", "--laps", "1", "--q-table", str(qpath),
               "--out", str(tmp_path / "cmp"), "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    rows = out["results"][0]["rows"]
    assert [r["driver"] for r in rows] == ["hand", "pid", "q-table"]
    for r in rows:
        assert set(compare.METRICS) <= set(r)
    for name in ("compare.md", "compare.csv", "compare.png"):
        assert (tmp_path / "cmp" / name).stat().st_size > 0
    md = (tmp_path / "cmp" / "compare.md").read_text()
    assert "| pid |" in md and "command: `linefollow" in md


def test_suite_uses_unseen_seeds(capsys):
    rc = main(["compare", "--suite", "2", "--drivers", "pid", "--ideal"])
    assert rc == 0
    out = capsys.readouterr().out
    assert "2-track suite (random:9000..)" in out and "kinematic" in out
