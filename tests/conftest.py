import os
from pathlib import Path

import pytest

SHARED = Path(__file__).resolve().parents[1].parent / "shared"
FRAMES = SHARED / "data" / "gazebo-camera-frames"
MAP_PNG = SHARED / "reference" / "race_city_map_1cm.png"


def need_shared(path: Path) -> Path:
    """Skip (not fail) when ../shared, which is not part of the repository, is absent."""
    if not path.exists():
        pytest.skip(f"{path} is not here (../shared is not part of the repository)")
    return path


def alive(pid: int) -> bool:
    """Whether process pid runs (a zombie, dead but not yet reaped, does not)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:   # the state follows the command's name, which is in brackets and may hold spaces
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


@pytest.fixture(scope="session")
def race_city():
    from linefollow.world.track import race_city

    return race_city()


@pytest.fixture(scope="session")
def trained_q(race_city):
    """The documented 2000-episode Q-learning on race_city, seed 0 (about 1 s with numba)."""
    from linefollow.learners.qlearning import train_qlearning

    return train_qlearning(race_city, seed=0)


@pytest.fixture(scope="session")
def node_kernels(race_city):
    """The kernels a ``ros sim`` node steps with, in numba's cache before the first test that
    starts nodes: on a fresh clone each node process would otherwise compile them first (30 s
    and more on a busy machine), inside its test's time budget (a launch test of 30 episodes
    took longer than its 120 s on a fresh clone's .ci/run)."""
    import numpy as np

    from linefollow.engines import simulator

    sim = simulator(race_city, 1, None, max_steps=None)
    sim.reset(poses=[race_city.start_poses[0]])
    sim.step_wheels(np.zeros((1, 2)))
    sim.reset(np.array([0]))       # the reset of some robots: another kernel
    sim.step_wheels(np.zeros((1, 2)))


@pytest.fixture(scope="session", autouse=True)
def _own_cache(tmp_path_factory):
    # linefollow's cache (common/cache.py: the floors) in the session's tmp folder, not ~/.cache
    os.environ["LINEFOLLOW_CACHE_DIR"] = str(tmp_path_factory.mktemp("linefollow-cache"))
    # and torch's compile cache, which it makes as /tmp/torchinductor_USER when SB3 first
    # builds an optimiser
    os.environ["TORCHINDUCTOR_CACHE_DIR"] = str(tmp_path_factory.mktemp("torchinductor"))
    yield


@pytest.fixture(autouse=True)
def _headless(monkeypatch, tmp_path):
    # SB3's default logger makes a folder in the temp dir for every model: keep it in the test's
    monkeypatch.setenv("SB3_LOGDIR", str(tmp_path / "sb3-log"))
    monkeypatch.setenv("MPLBACKEND", "Agg")
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    monkeypatch.setenv("SDL_AUDIODRIVER", "dummy")
    yield


os.environ.setdefault("MPLBACKEND", "Agg")
# The kernels through numba's JIT and its cache, in this process and every command a test
# starts: built ahead of time (engines/core/aot.py) they would be built again in every
# session's own cache (30 s each family). tests/test_startup.py builds them where it checks them.
os.environ["LINEFOLLOW_AOT"] = "0"


def pytest_collection_modifyitems(config, items):
    """Under pytest-xdist (`make test` runs two workers, one per core), the tests that start a
    roscore or a Ray cluster run one after another on one worker: each starts several
    processes of its own, and two at once on two cores would only slow both. The rest spread
    over both workers. Without xdist the mark does nothing."""
    for item in items:
        if item.get_closest_marker("ros") or item.get_closest_marker("ray"):
            item.add_marker(pytest.mark.xdist_group("clusters"))


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    """A failed ROS test shows every node's log (the master's, the simulator's, roslaunch's):
    the node that hung is often not the one the test was waiting for."""
    outcome = yield
    rep = outcome.get_result()
    master = getattr(item, "funcargs", {}).get("ros")
    if rep.failed and call.when == "call" and hasattr(master, "report"):
        rep.sections.append(("ROS logs", master.report()))
