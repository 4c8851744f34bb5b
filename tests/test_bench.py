"""``linefollow bench`` runs and reports (behaviour only: no timing is asserted)."""

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from linefollow.cli import app as cli
from linefollow.tools import bench, neighbour

from .conftest import alive

TINY = ["--sizes", "2,4", "--seconds", "0.01", "--repeats", "2", "--episodes", "5",
        "--memory-n", "4", "--sync-n", "2", "--no-ideal", "--no-ros", "--sb3-n", "0",
        "--no-libm", "--no-commands",   # its kernels' first compilation alone takes about half a minute
        "--mujoco-n", "2"]


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench") / "bench.json"
    assert cli.main(["bench", *TINY, "--out", str(out)]) == 0
    return json.loads(out.read_text())


def test_bench_measures_every_figure_side_by_side(results):
    rows = {(r["what"], r["n"]): r for r in results["rows"]}
    assert ("gymnasium.make (default wrappers)", 1) in rows
    assert ("SyncVectorEnv", 2) in rows
    for n in (2, 4):
        assert ("native vector env", n) in rows
        assert ("Simulator core (no env layer)", n) in rows
    one_core = rows[(bench.ONE_CORE, 4)]           # the largest size, with one numba thread
    assert one_core["note"] == "NUMBA_NUM_THREADS=1"
    assert "analytic" in rows[(bench.ANALYTIC, 4)]["note"]
    assert rows[(bench.ANALYTIC + ", one core", 4)]["note"].startswith("NUMBA_NUM_THREADS=1, ")
    assert not any(r["what"].startswith(bench.LIBM) for r in results["rows"])
    assert rows[(bench.BUSY, 4)]["note"] == bench.BUSY_NOTE             # the largest size only
    assert rows[(bench.BUSY_ONE_CORE, 4)]["note"] == "NUMBA_NUM_THREADS=1, " + bench.BUSY_NOTE
    assert (bench.BUSY, 2) not in rows
    for r in results["rows"]:
        assert r["linefollow"] > 0 and r["cartpole"] > 0
        assert 0 < r["ratio_low"] <= r["ratio"] <= r["ratio_high"]
    assert results["reset"]["linefollow_ms"] > 0 and results["reset"]["vector_n"] == 4
    assert results["training"]["episodes"] == 5 and results["training"]["learning_time_s"] > 0
    mem = results["memory"]
    assert mem["n"] == 4 and mem["linefollow_peak_rss_mb"] >= mem["linefollow_baseline_rss_mb"] > 0
    assert results["load_before"] and results["versions"]["gymnasium"]


def test_bench_table_has_the_ratios_and_the_other_figures(results):
    text = bench.table(results)
    head, rule, *lines = text.splitlines()
    assert "linefollow / CartPole" in head and rule.startswith("|---")
    assert sum(ln.startswith("| native vector env |") for ln in lines) == 2
    for word in ("reset", "Q-learning", "peak resident memory", "load average"):
        assert word in text


def test_bench_has_the_mujoco_rows_beside_the_core_s_or_says_why_not(results):
    mj = results["mujoco"]
    text = bench.table(results)
    if "skipped" in mj:              # no mujoco or no GL here: the reason, in one line
        assert f"MuJoCo engine: skipped ({mj['skipped']})" in text
        return
    one, batch = mj["one_robot"], mj["batch"]
    assert one["mujoco"] > 0 and one["core"] > 0 and one["wall"]["mujoco"] > 0
    assert one["mujoco_real_time"] == pytest.approx(one["mujoco"] / 14.0)
    assert batch["n"] == 2 and batch["mujoco"] > 0 and batch["core"] > 0
    assert "one robot with its camera, one core" in text and "2 robots batched" in text


def test_bench_table_reports_the_ros_latency_or_why_not(results):
    with_ros = dict(results, ros_latency={"frames": 600, "median_ms": 0.3, "p99_ms": 1.2,
                                          "node_median_ms": 0.2, "node_p99_ms": 0.4})
    assert "median 0.30 ms, p99 1.20 ms" in bench.table(with_ros)
    skipped = dict(results, ros_latency={"skipped": "ROS 1 (rospy) is not installed"})
    assert "ROS latency: skipped (ROS 1 (rospy) is not installed)" in bench.table(skipped)
    assert "ROS" not in bench.table(results)


def test_bench_json_goes_to_stdout(capsys, monkeypatch):
    fake = {"rows": [], "versions": {}, "machine": {"cpus": 1, "processor": "x"},
            "load_before": [0.0], "backend": "numpy"}
    monkeypatch.setattr(bench, "measure", lambda *a, **k: fake)
    assert cli.main(["bench", "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == fake


@pytest.mark.parametrize("bad", [["--sizes", "x"], ["--sizes", "0"], ["--repeats", "0"]])
def test_bench_rejects_bad_options(bad, capsys):
    assert cli.main(["bench", *bad]) == 2
    assert "error" in capsys.readouterr().err


def test_rounds_alternate_and_each_ratio_is_of_one_round(monkeypatch):
    """Both sides of a round see the same machine: a machine that is twice as fast in every
    other round gives the rounds' ratio, not a mix of a fast side and a slow one."""
    order = []
    speed = {"ours": 3.0, "peer": 6.0}

    def fake_once(fn, seconds, clock):
        order.append(fn())
        round_no = (len(order) - 1) // 2
        return speed[order[-1]] * (2.0 if round_no % 2 else 1.0)

    monkeypatch.setattr(bench, "_timed_once", fake_once)
    res = bench._alternating(lambda: "ours", lambda: "peer", 0.1, 4)
    assert order == ["ours", "peer", "peer", "ours", "ours", "peer", "peer", "ours"]
    assert res["ratio"] == res["ratio_low"] == res["ratio_high"] == 0.5
    assert res["linefollow"] == 4.5 and res["cartpole"] == 9.0


def test_the_libm_rows_time_the_texture_with_libms_sines(monkeypatch, capsys):
    """The rows ``--no-libm`` skips, without running them (their kernels' first compilation
    takes half a minute): our env's configuration, in this process and in the one-core child."""
    made, children, rows = [], [], []
    monkeypatch.setattr(bench, "_vector_env_work", lambda env_id, n, **kw: made.append((env_id, kw)))
    monkeypatch.setattr(bench, "_pair", lambda ours, theirs, t: {"ratio": 0.5})
    monkeypatch.setattr(bench, "_in_child", lambda *a, **kw: children.append(kw) or {"ratio": 0.5})
    bench._configured_rows(lambda what, n, res, note="": rows.append((what, n, note)), 4,
                           (0.01, 2), bench.LIBM, "texture", "libm")
    assert [r[0] for r in rows] == [bench.LIBM, bench.LIBM + ", one core"]
    ours = [kw["sim_cfg"] for env_id, kw in made if env_id == bench.ENV_ID]
    assert len(ours) == 1 and ours[0].camera.renderer == "texture"
    assert ours[0].physics.trig == "libm"
    assert children == [{"pair": True, "one_core": True, "renderer": "texture", "trig": "libm"}]
    made.clear()
    bench._child(json.dumps({"env": bench.ENV_ID, "n": 4, "seconds": 0.01, "repeats": 1,
                             "pair": True, "renderer": "texture", "trig": "libm"}))
    assert made[0][1]["sim_cfg"].physics.trig == "libm"
    assert json.loads(capsys.readouterr().out)["ratio"] == 0.5


def test_the_commands_row_times_each_command_beside_a_bare_python(monkeypatch):
    from linefollow.tools import command_times as ct

    ran = []

    def fake_wall(argv, cwd):
        ran.append(argv[1:])
        return 0.5 if argv[1] == "-c" else 1.0 + 0.1 * (len(ran) < 3)   # the first run: slower
    monkeypatch.setattr(ct, "_wall", fake_wall)
    res = ct.command_times(2)
    assert [r["command"] for r in res["rows"]] == [
        "linefollow train --seed 0", "linefollow drive --laps 3", "linefollow compare",
        "linefollow --help"]
    assert all(r["ratio"] == 2.0 and r["wall_s"] == 1.0 for r in res["rows"])   # best of each
    assert res["rows"][-1]["versus"] == ct.BARE_NUMPY and res["rows"][0]["versus"] == ct.BARE
    assert ran[:2] == [["-c", ct.BARE], ["-m", "linefollow", "train", "--seed", "0", "--out",
                                         ran[1][-1]]]          # in turn: bare, then the command
    assert len(ran) == 4 * 2 * 3 and ["-m", "linefollow", "--help"] in ran
    line = ct.lines(res)
    assert "`linefollow drive --laps 3` 1.00 s (2.0 x 0.50 s)" in line and "best of 2" in line


def test_the_machine_line_names_the_cpu_and_avx512(results):
    cpu = results["machine"]["cpu"]
    assert set(cpu) == {"model", "avx512", "avx2"}
    if cpu["model"]:
        wide = "with AVX-512" if cpu["avx512"] else "without AVX-512"
        assert f"{cpu['model']} {wide}" in bench.table(results)


def test_the_busy_neighbour_spins_during_the_block_and_is_gone_after_it():
    with neighbour.busy_neighbour() as proc:
        assert proc.poll() is None and alive(proc.pid)
    assert proc.returncode is not None and not alive(proc.pid)
    with pytest.raises(KeyboardInterrupt), neighbour.busy_neighbour() as proc:
        raise KeyboardInterrupt       # a Ctrl-C during the rows stops it too
    assert not alive(proc.pid)


def test_a_busy_neighbour_ends_when_its_bench_is_killed_outright():
    # A bench killed by SIGKILL runs no finally: its neighbour notices the parent gone.
    code = ("import os, signal; from linefollow.tools import neighbour\n"
            "with neighbour.busy_neighbour() as p:\n"
            "    print(p.pid, flush=True); os.kill(os.getpid(), signal.SIGKILL)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == -signal.SIGKILL
    pid = int(out.stdout.split()[0])
    deadline = time.monotonic() + 60        # a generous bound on a loaded machine, not a timing
    while alive(pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not alive(pid)


def test_the_a_b_script_steps_the_older_checkout_s_own_simulator(tmp_path):
    # scripts/ab_vector_env.py times this code against a copy of another checkout's package;
    # the package imports itself absolutely, so a copy that kept those imports ran this code
    # twice. In a child process: the copy's modules stay out of this one's.
    root = Path(__file__).resolve().parents[1]
    code = ("import sys; sys.path.insert(0, 'scripts'); import ab_vector_env as ab\n"
            f"cls = ab._load_old('.', {str(tmp_path)!r}); env = cls(8)\n"
            "ab._runs_its_own(env, '.')\n"
            "from linefollow.env.gym_env import LineFollowVectorEnv as Mine\n"
            "print(type(env.sim).__module__, cls is Mine)\n"
            "try:\n"
            "    ab._runs_its_own(Mine(8), 'this checkout')\n"
            "except SystemExit as e:\n"
            "    print(e)\n")
    out = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert lines[0] == "linefollow_old.engines.core.simulator False"
    assert lines[1] == ("this checkout: its env runs linefollow.engines.core.simulator, not the "
                        "copy's simulator")
