"""The run folder of one training, written the same way by every learner.

Q-learning, q-speed, the DQN, CEM, ``ros learn`` and every sweep or ``--seeds`` trial (which run
``train``) write through ``TrainingRun``: the learner's own files (a Q-table, a model), then
``episodes.csv`` (``metrics.EpisodeRow``'s columns, one schema for all), ``records.json`` and
``config.json``, and TensorBoard events in ``tb/`` when installed. The folder is a
``rundir.RunFolder``: checked and locked when the run opens, replaced whole when it is saved.
"""

from __future__ import annotations

from pathlib import Path

from linefollow.records.metrics import TB_DIR, Metrics
from linefollow.records.rundir import RunFolder


class TrainingRun:
    """``with TrainingRun(out, config) as run:`` learn (logging into ``run.metrics``), write the
    learner's files at ``run.path(name)``, then ``run.save(records)``. Leaving the block without
    ``save`` (an error) leaves the folder as it was."""

    def __init__(self, out: str | Path, config: dict, tensorboard: bool = True):
        self.out = out                      # as the user gave it, for the messages
        self.config = config
        self.folder = RunFolder(out)        # before any work: a bad or locked --out fails now
        self.metrics = Metrics(self.folder.path(TB_DIR) if tensorboard else None, config)
        self._files: list[str] = []

    def path(self, name: str) -> Path:
        """Where to write the learner's file ``name`` (it is listed by ``saved``)."""
        self._files.append(name)
        return self.folder.path(name)

    def write_text(self, name: str, text: str) -> None:
        self.path(name).write_text(text)

    def save(self, records: dict, episodes_csv: str | None = None,
             config: dict | None = None, csv_name: str = "episodes.csv") -> None:
        """Close the metrics, write records.json, episodes.csv (the metrics' episodes unless
        given; a learner without episodes gives its own table and ``csv_name``) and
        config.json (the one given here, else the one given at the start), and put the folder
        in place."""
        if config is not None:
            self.config = config
        self.metrics.close()
        text = self.metrics.csv() if episodes_csv is None else episodes_csv
        names = ["records.json", csv_name, "config.json"]
        self.folder.write_text(csv_name, text)
        self.folder.write_json("records.json", records)
        self.folder.write_json("config.json", self.config)
        self._files += names
        self.folder.commit()

    def saved(self) -> str:
        """The line that tells what was saved where."""
        m = self.metrics
        tail = f", {TB_DIR}/" if m.tensorboard else (f"; {m.note}" if m.note else "")
        return f"saved {self.out}/{', '.join(self._files)}{tail}"

    def abort(self) -> None:
        """Leave the folder as it was (nothing after ``save``)."""
        self.folder.abort()

    def __enter__(self) -> "TrainingRun":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.abort()   # nothing after save; else the stage goes and the folder stays
