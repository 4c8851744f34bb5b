"""Plots: learning curve over environment steps with return and laps; trajectory coloured by
cross-track error with the direction; values on the comparison bars; tracks --png as a map."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from linefollow.cli.app import main  # noqa: E402
from linefollow.tools import plotting  # noqa: E402


@pytest.fixture
def figures(monkeypatch):
    """Every figure the plotting code closes, kept for inspection."""
    plt = plotting._pyplot()
    kept = []
    real_close = plt.close
    monkeypatch.setattr(plt, "close", lambda fig=None: kept.append(fig))
    yield kept
    for fig in kept:
        real_close(fig)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    assert main(["train", "--episodes", "300", "--out", str(out), "--quiet"]) == 0
    main(["drive", "--q-table", str(out / "q_table.npy"), "--laps", "1", "--max-time", "20",
          "--out", str(out)])
    return out


def test_learning_curve_is_over_steps_with_return_and_laps(run, figures):
    plotting.plot_learning_curve(run, plotting._pyplot())
    (fig,) = figures
    top, bottom = fig.axes[:2]
    assert "return" in top.get_ylabel() and "laps" in bottom.get_ylabel()
    assert "environment steps" in bottom.get_xlabel()
    steps = plotting._read_csv(run / "episodes.csv")["step"]
    assert top.lines[0].get_xdata()[-1] == steps[-1]          # x = env steps, not episodes
    assert (run / "learning_curve.png").is_file()


def test_trajectory_coloured_by_cross_track_with_direction(run, figures):
    plotting.plot_trajectory(run, plotting._pyplot())
    (fig,) = figures
    ax, err = fig.axes[:2]
    from matplotlib.collections import LineCollection
    from matplotlib.quiver import Quiver

    (path,) = [c for c in ax.collections if isinstance(c, LineCollection)]
    assert path.get_array().max() > 1.0                        # mm of cross-track error
    assert any(isinstance(c, Quiver) for c in ax.collections)  # driving direction
    line = [ln for ln in ax.lines if ln.get_label() == "the line"][0]
    assert line.get_zorder() > path.get_zorder()               # the line stays visible
    assert "RMS" in err.get_title()


def test_tracks_png_is_a_map_in_metres(tmp_path, figures):
    assert main(["tracks", "--track", "random:1", "--png", str(tmp_path / "t.png")]) == 0
    (fig,) = figures
    ax = fig.axes[0]
    assert ax.get_xlabel() == "x [m]" and ax.get_ylabel() == "y [m]"
    labels = [ln.get_label() for ln in ax.lines]
    assert "start" in labels and "the line" in labels
    assert (tmp_path / "t.png").read_bytes()[:4] == b"\x89PNG"


def test_compare_bars_show_their_values(tmp_path, figures):
    from linefollow.tools.compare import chart

    rows = [{"driver": "a", "laps": 3, "laps_requested": 3, "mean_lap_s": 88.31,
             "rms_cross_track_mm": 27.8, "smoothness": 1.166, "line_lost": 0},
            {"driver": "b", "laps": 1, "laps_requested": 3, "mean_lap_s": None,
             "rms_cross_track_mm": 2.3, "smoothness": 0.013, "line_lost": 2}]
    chart(rows, tmp_path / "c.png", "t")
    texts = {t.get_text() for ax in figures[0].axes for t in ax.texts}
    assert {"88.3", "27.8", "1.17", "0.013", "2", "100", "33.3"} <= texts
    assert np.isfinite([ax.get_ylim()[1] for ax in figures[0].axes]).all()


def test_a_run_with_a_wall_curve_gets_a_wall_time_axis(run, figures, tmp_path):
    import json
    import shutil

    plotting.plot_learning_curve(run, plotting._pyplot())     # Q-learning: no wall curve
    dqn_like = tmp_path / "dqn"
    shutil.copytree(run, dqn_like)
    steps = plotting._read_csv(run / "episodes.csv")["step"]
    last = int(steps[-1])
    (dqn_like / "records.json").write_text(json.dumps(
        {"wall_curve": [[0, 0.0], [last // 2, 1.0], [last, 4.0]]}))
    plotting.plot_learning_curve(dqn_like, plotting._pyplot())
    plain, timed = figures
    every = lambda fig: [c for a in fig.axes for c in (a, *a.child_axes)]  # noqa: E731
    assert not any("wall" in a.get_xlabel() for a in every(plain))
    (wall,) = [a for a in every(timed) if "wall time" in a.get_xlabel()]
    # the top axis maps steps to seconds through the curve: half the steps took 1 s of 4
    to_s = wall._functions[0]
    assert to_s(np.array([last // 2, last])).tolist() == [1.0, 4.0]


def _bad_episodes_without_a_column(run, folder):
    text = (run / "episodes.csv").read_text().splitlines()
    header = text[0].split(",")
    keep = [i for i, name in enumerate(header) if name != "ret"]
    (folder / "episodes.csv").write_text(
        "\n".join(",".join(line.split(",")[i] for i in keep) for line in text) + "\n")
    return "episodes.csv: no column 'ret'"


def _bad_episodes_not_utf8(run, folder):
    (folder / "episodes.csv").write_bytes((run / "episodes.csv").read_bytes()[:200] + b"\xff\xfe\n")
    return "episodes.csv: not a CSV file of linefollow's (not UTF-8 text)"


def _bad_trajectory_of_text(run, folder):
    lines = (run / "trajectory.csv").read_text().splitlines()
    lines[5] = "abc," + lines[5].split(",", 1)[1]
    (folder / "trajectory.csv").write_text("\n".join(lines) + "\n")
    return "trajectory.csv: column 't' holds text ('abc'), not numbers"


@pytest.mark.parametrize("spoil", [_bad_episodes_without_a_column, _bad_episodes_not_utf8,
                                   _bad_trajectory_of_text])
def test_a_spoilt_csv_is_one_error_line(run, tmp_path, capsys, spoil):
    """Issue 27: three files that raised a traceback each (KeyError, UnicodeDecodeError,
    ValueError) give one line naming the file and what is wrong in it."""
    folder = tmp_path / "spoilt"
    folder.mkdir()
    if spoil is _bad_trajectory_of_text:
        for name in ("drive_config.json", "drive.json"):
            (folder / name).write_bytes((run / name).read_bytes())
    expected = spoil(run, folder)
    assert main(["plot", str(folder)]) == 2
    err = capsys.readouterr().err.splitlines()
    others = [line for line in err if not line.startswith(f"plot {folder} ")]   # no progress
    assert len(others) == 1 and others[0].startswith(f"linefollow plot: error: {folder / expected}")


def test_a_folder_with_nothing_to_plot_says_so_before_any_progress(tmp_path, capsys):
    (tmp_path / "notes.txt").write_text("not a run\n")
    assert main(["plot", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err == (f"linefollow plot: error: {tmp_path}: nothing to plot (no episodes.csv, "
                   "q_table.npy or trajectory.csv)\n")


def _first_rows(text: str, value: str, rows: int) -> str:
    """episodes.csv with every number of its first ``rows`` data rows replaced by ``value``."""
    import re

    lines = text.splitlines()
    for i in range(1, rows + 1):
        lines[i] = re.sub(r"-?\d[\d.e+-]*|nan", value, lines[i])
    return "\n".join(lines) + "\n"


SPOILT = [   # (file, its new text from the good one or None to remove it, the error's start)
    ("drive_config.json", lambda t: "garbage\n", "not a JSON file of linefollow's"),
    ("config.json", lambda t: "[]", "holds [], not a JSON object"),
    ("config.json", lambda t: '{"sim": "x"}', 'sim is "x", not a JSON object'),
    ("config.json", lambda t: '{"sim": {"reward": "x"}}', 'sim.reward is "x", not a JSON'),
    ("drive.json", lambda t: '{"lap_times_s": "abc"}', 'lap_times_s is "abc", not a list'),
    ("drive.json", lambda t: json.dumps({**json.loads(t), "lap_ratios_to_limit": ["a"]}),
     'lap_ratios_to_limit is ["a"], not a list of finite numbers'),
    ("episodes.csv", lambda t: _first_rows(t, "inf", 1), "column 'ret' holds inf, not a finite"),
    ("episodes.csv", lambda t: _first_rows(t, "1e308", 2), "column 'ret' holds 1e+308, not a"),
]


@pytest.mark.parametrize("name, spoil, expected", SPOILT)
def test_a_spoilt_file_of_a_run_is_one_line_and_no_plot_is_drawn(run, tmp_path, capsys, name,
                                                                   spoil, expected):
    """Each crashed with a traceback (JSONDecodeError, AttributeError, ValueError, TypeError,
    matplotlib's NaN/Inf limits, numpy's arange) after some plots were written; every file is
    now checked before the first is drawn, so the folder's plots stay as they were."""
    import shutil

    folder = tmp_path / "spoilt"
    shutil.copytree(run, folder)
    old = {}
    for png in ("learning_curve.png", "q_table.png", "trajectory.png"):
        (folder / png).write_bytes(b"old " + png.encode())
        old[png] = (folder / png).read_bytes()
    if name == "config.json":   # the variant of the audit: a config.json alone names the track
        (folder / "drive_config.json").unlink()
    (folder / name).write_text(spoil((folder / name).read_text()))
    assert main(["plot", str(folder)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith(f"linefollow plot: error: {folder / name}: "
                                               + expected), err
    assert {p.name: p.read_bytes() for p in folder.glob("*.png")} == old
    assert not list(folder.glob(".partial-*"))


def _full_disk_at(monkeypatch, call: int):
    """``Figure.savefig`` writes half a PNG and fails for want of space at its ``call``-th call."""
    import errno

    from matplotlib.figure import Figure

    real, calls = Figure.savefig, []

    def savefig(fig, path, **kw):
        calls.append(path)
        if len(calls) != call:
            return real(fig, path, **kw)
        with open(path, "wb") as f:
            f.write(b"\x89PNG half")
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(Figure, "savefig", savefig)


def test_a_full_disk_while_plotting_leaves_the_old_plots_whole(run, tmp_path, capsys,
                                                              monkeypatch):
    """savefig wrote straight to the PNG: a full disk left a truncated one. Now each is drawn
    beside its target and renamed, all of a run's together: the second failing leaves every
    old PNG as it was, and no temporary file."""
    import shutil

    folder = tmp_path / "full"
    shutil.copytree(run, folder)
    for png in ("learning_curve.png", "q_table.png", "trajectory.png"):
        (folder / png).write_bytes(b"old " + png.encode())
    before = {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file()}
    _full_disk_at(monkeypatch, 2)
    assert main(["plot", str(folder)]) == 2
    err = [line for line in capsys.readouterr().err.splitlines() if not line.startswith("plot ")]
    assert err == [f"linefollow plot: error: cannot write {folder / 'q_table.png'}: No space "
                   "left on device"]
    assert {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file()} == before


def test_tracks_png_on_a_full_disk_keeps_the_old_map(tmp_path, capsys, monkeypatch):
    out = tmp_path / "map.png"
    assert main(["tracks", "--track", "random:1", "--png", str(out)]) == 0
    good = out.read_bytes()
    _full_disk_at(monkeypatch, 1)
    assert main(["tracks", "--track", "random:2", "--png", str(out)]) == 2
    assert capsys.readouterr().err == (f"linefollow tracks: error: cannot write {out}: No space "
                                       "left on device\n")
    assert out.read_bytes() == good and [p.name for p in tmp_path.iterdir()] == ["map.png"]
