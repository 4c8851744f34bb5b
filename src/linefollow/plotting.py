"""PNG plots of a run folder: learning curve, Q-matrix heatmap, driven trajectory on the map."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from .errors import LinefollowError
from .extras import install_hint


def _pyplot():
    try:
        import matplotlib
    except ImportError as exc:
        raise LinefollowError("plotting needs matplotlib: " + install_hint("plot")) from exc
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _read_csv(path: Path) -> dict[str, np.ndarray]:
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    if not rows:
        return {}
    out = {}
    for k in rows[0]:
        try:
            out[k] = np.array([float(r[k]) for r in rows])
        except ValueError:
            out[k] = np.array([r[k] for r in rows])
    return out


def _smooth(v: np.ndarray, k: int) -> np.ndarray:
    k = max(1, min(k, len(v)))
    return np.convolve(v, np.ones(k) / k, mode="valid")


def plot_learning_curve(run_dir: Path, plt) -> Path | None:
    path = run_dir / "episodes.csv"
    if not path.is_file():
        return None
    ep = _read_csv(path)
    if not ep:
        return None
    fig, ax = plt.subplots(figsize=(8, 4.5))
    x = ep["episode"]
    k = max(1, len(x) // 50)
    ax.plot(x, ep["steps"], ".", ms=2, alpha=0.3, color="tab:blue", label="steps per episode")
    ax.plot(x[k - 1:], _smooth(ep["steps"], k), color="tab:blue", label=f"mean of {k}")
    ax.set_xlabel("episode")
    ax.set_ylabel("steps per episode (one step per camera frame)")
    ax2 = ax.twinx()
    ax2.plot(x, ep["epsilon"], color="tab:orange", label="epsilon")
    ax2.set_ylabel("epsilon", color="tab:orange")
    ax2.set_ylim(0, 1.05)
    ax.legend(loc="upper left")
    ax.set_title(f"Learning curve: {run_dir.name}")
    fig.tight_layout()
    out = run_dir / "learning_curve.png"
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def plot_q_table(run_dir: Path, plt) -> Path | None:
    from .actions import ACTION_NAMES, NUM_ACTIONS
    from .agents.qlearning import QTable
    from .perception import STATE_NAMES

    path = run_dir / "q_table.npy"
    if not path.is_file():
        return None
    q = QTable.load(path).q
    fig, ax = plt.subplots(figsize=(8, 5))
    shown = np.sign(q) * np.log10(1 + np.abs(q))   # -1000 would drown the rest on a linear scale
    im = ax.imshow(shown, cmap="viridis", aspect="auto")
    ax.set_xticks(range(NUM_ACTIONS), ACTION_NAMES[:NUM_ACTIONS], rotation=30, ha="right")
    ax.set_yticks(range(len(STATE_NAMES)), [f"{i} {n}" for i, n in enumerate(STATE_NAMES)])
    for s in range(q.shape[0]):
        best = int(np.argmax(q[s])) if s < 7 else -1
        for a in range(q.shape[1]):
            ax.text(a, s, f"{q[s, a]:.1f}" + ("*" if a == best else ""), ha="center",
                    va="center", fontsize=7, color="white" if shown[s, a] < shown.mean() else "black")
    fig.colorbar(im, ax=ax, label="sign(Q) log10(1 + |Q|)")
    ax.set_title("Q-matrix (* = greedy action)")
    fig.tight_layout()
    out = run_dir / "q_table.png"
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def plot_trajectory(run_dir: Path, plt) -> Path | None:
    from .track import load_track

    path = run_dir / "trajectory.csv"
    cfg_path = run_dir / "drive_config.json"
    if not path.is_file():
        return None
    tr = _read_csv(path)
    track_name = "race_city"
    scale = None
    if cfg_path.is_file():
        track_name = json.loads(cfg_path.read_text()).get("track", track_name)
    train_cfg = run_dir / "config.json"
    if train_cfg.is_file():
        c = json.loads(train_cfg.read_text())
        if c.get("track") and Path(str(c["track"])).name == track_name:
            track_name, scale = c["track"], c.get("scale")
    track = load_track(track_name, scale)
    fig, ax = plt.subplots(figsize=(7, 7))
    ax.imshow(track.floor.image, cmap="gray", vmin=0, vmax=255, extent=track.floor.extent)
    lost = tr["state"] == 7
    ax.plot(tr["x"], tr["y"], "-", color="tab:red", lw=1, label="driven path")
    if lost.any():
        ax.plot(tr["x"][lost], tr["y"][lost], "x", color="yellow", label="line lost")
    p = track.start_poses[0]
    ax.plot([p.x], [p.y], "o", color="tab:green", label="start")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(loc="upper right")
    ax.set_title(f"Driven trajectory on {track.name}")
    fig.tight_layout()
    out = run_dir / "trajectory.png"
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def plot_run(run_dir: str | Path) -> list[Path]:
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise LinefollowError(f"{run_dir}: no such run folder")
    plt = _pyplot()
    written = [p for p in (plot_learning_curve(run_dir, plt), plot_q_table(run_dir, plt),
                           plot_trajectory(run_dir, plt)) if p is not None]
    if not written:
        raise LinefollowError(f"{run_dir}: nothing to plot (no episodes.csv, q_table.npy or "
                              "trajectory.csv)")
    return written
