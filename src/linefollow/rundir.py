"""Run folders: every output of a run is staged, then moved into place only when the run ends.

A run that fails part-way therefore overwrites nothing that an earlier run saved; a run stopped
with Ctrl-C still ends normally (it saves what it learned).
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path


class RunFolder:
    def __init__(self, out: str | Path):
        self.out = Path(out)
        self.out.mkdir(parents=True, exist_ok=True)
        self.stage = Path(tempfile.mkdtemp(prefix=".partial-", dir=self.out))
        self._names: list[str] = []

    def path(self, name: str) -> Path:
        """Where to write ``name`` (a file or a folder) now; it appears in the run folder at
        ``commit``, replacing what an earlier run left under that name."""
        if name not in self._names:
            self._names.append(name)
        return self.stage / name

    def write_text(self, name: str, text: str) -> None:
        self.path(name).write_text(text)

    def write_json(self, name: str, data) -> None:
        self.write_text(name, json.dumps(data, indent=2, sort_keys=True) + "\n")

    def commit(self) -> None:
        for name in self._names:
            staged, target = self.stage / name, self.out / name
            if not staged.exists():       # asked for, never written (e.g. no tensorboard)
                continue
            if staged.is_dir() and target.is_dir():   # a folder (tb/) replaces the last run's
                shutil.rmtree(target)
            os.replace(staged, target)
        shutil.rmtree(self.stage, ignore_errors=True)

    def abort(self) -> None:
        shutil.rmtree(self.stage, ignore_errors=True)

    def __enter__(self) -> "RunFolder":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.commit()
        else:
            self.abort()
