"""``linefollow train --seeds``: several seeds at once, each the same run as ``--seed S``."""

import json

import pytest

from linefollow import cli
from linefollow.errors import LinefollowError


@pytest.mark.parametrize("text, seeds", [("1..4", [1, 2, 3, 4]), ("1,2,5", [1, 2, 5]),
                                         ("0..2,7", [0, 1, 2, 7]), ("3", [3])])
def test_seed_lists(text, seeds):
    assert cli.parse_seeds(text) == seeds


@pytest.mark.parametrize("text", ["", "a", "3..1", "1,1", "-1", "1..x"])
def test_bad_seed_lists(text):
    with pytest.raises(LinefollowError):
        cli.parse_seeds(text)


@pytest.mark.parametrize("jobs", ["1", "2"])
def test_seeds_train_like_single_runs_and_write_a_summary(tmp_path, capsys, jobs):
    small = ["--episodes", "20", "--max-steps", "200"]
    assert cli.main(["train", "--seeds", "1..2", "--jobs", jobs, "--out", str(tmp_path / "many"),
                     *small]) == 0
    assert cli.main(["train", "--seed", "2", "--quiet", "--out", str(tmp_path / "one"), *small]) == 0
    many = (tmp_path / "many" / "seed2" / "q_table.npy").read_bytes()
    assert many == (tmp_path / "one" / "q_table.npy").read_bytes()
    summary = json.loads((tmp_path / "many" / "summary.json").read_text())
    assert summary["seeds"] == [1, 2] and [r["exit"] for r in summary["runs"]] == [0, 0]
    assert summary["runs"][0]["records"]["episodes"] == 20
    assert "trained 2 of 2 seeds" in capsys.readouterr().out
