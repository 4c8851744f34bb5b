"""trainrun.TrainingRun: the one writer of a training run's folder (every learner uses it)."""

import json

import pytest

from linefollow.records.metrics import EpisodeRow
from linefollow.records.trainrun import TrainingRun


def test_a_saved_run_holds_the_learners_files_and_the_three_records(tmp_path):
    out = tmp_path / "run"
    with TrainingRun(out, {"algo": "x", "seed": 3}, tensorboard=False) as run:
        run.metrics.episode(EpisodeRow(0, 1.0, 5, -2.0, 0.5, 0, "lost"))
        run.write_text("table.txt", "learned\n")
        assert not out.exists()                 # staged until save
        run.save({"steps": 5})
    assert sorted(p.name for p in out.iterdir()) == [".linefollow.json", "config.json",
                                                     "episodes.csv", "records.json", "table.txt"]
    assert json.loads((out / "config.json").read_text()) == {"algo": "x", "seed": 3}
    assert json.loads((out / "records.json").read_text()) == {"steps": 5}
    assert (out / "episodes.csv").read_text().splitlines()[1].startswith("0,1.000000,5,-2.0,")
    assert run.saved() == f"saved {out}/table.txt, records.json, episodes.csv, config.json"


def test_a_config_given_at_save_and_a_learner_with_generations_not_episodes(tmp_path):
    out = tmp_path / "run"
    with TrainingRun(out, {}, tensorboard=False) as run:
        run.save({"generations": 1}, "generation,best\n0,1.0\n", config={"algo": "late"},
                 csv_name="generations.csv")
    assert sorted(p.name for p in out.iterdir()) == [".linefollow.json", "config.json",
                                                     "generations.csv", "records.json"]
    assert json.loads((out / "config.json").read_text()) == {"algo": "late"}
    assert (out / "generations.csv").read_text() == "generation,best\n0,1.0\n"
    assert run.saved() == f"saved {out}/records.json, generations.csv, config.json"


def test_a_run_that_fails_before_save_leaves_the_old_folder(tmp_path):
    out = tmp_path / "run"
    with TrainingRun(out, {"n": 1}, tensorboard=False) as run:
        run.save({"n": 1})
    with pytest.raises(RuntimeError):
        with TrainingRun(out, {"n": 2}, tensorboard=False) as run:
            run.write_text("half.txt", "x")
            raise RuntimeError("learning failed")
    assert json.loads((out / "records.json").read_text()) == {"n": 1}
    assert not (out / "half.txt").exists()
    assert not list(tmp_path.glob(".partial-*"))   # its stage is gone
