"""The package layout DEVELOPERS.md describes, checked so that it stays: folders by concept whose
imports flow one way (``LAYERS``), no import circle between modules, no importlib for our own
modules, short functions."""

import ast
from pathlib import Path

import pytest

import linefollow

SRC = Path(linefollow.__file__).parent
# Owned by their own issues (issue 13): the DQN's training loop and the benchmark's measure.
LONG_ALLOWED = {("dqn.py", "train_dqn"), ("bench.py", "measure")}
MAX_LINES = 60

# The parts of the package, bottom to top: a module imports only from its own part or from a
# part below it. (Top-level modules are parts of their own; ``linefollow/__init__.py`` is the
# public API, above everything, and imports lazily.)
LAYERS = (
    ("common",),                      # errors, extras, safe readers, the progress line
    ("config", "presets"),            # the typed config: every number once
    ("world", "records"),             # track, camera, perception, modes; run folders and logs
    ("engines", "options", "argtypes"),  # the simulation engines; options every command shares
    ("env",),                         # the Gymnasium environments
    ("driving",),                     # drive a policy, lap times, the hand controller, the limit
    ("learners",),                    # Q-learning, q-speed, DQN, CEM, the SB3 glue
    ("policies",),                    # every learner's saved model as a policy
    ("ros",),                         # ROS 1 nodes, an edge
    ("tools",),                       # calibrate, compare, bench, plots, video, train
    ("sweeps",),                      # train --seeds and Ray Tune sweeps
    ("cli", "__main__"),              # the command line, an edge
)
RANK = {part: i for i, parts in enumerate(LAYERS) for part in parts}


def _modules():
    for path in sorted(SRC.rglob("*.py")):
        if "gazebo_msgs" not in path.parts:   # generated code (scripts/gen-gazebo-msgs.sh)
            yield path, ast.parse(path.read_text())


def _name(path: Path) -> str:
    parts = path.relative_to(SRC).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


NAMES = {_name(path) for path, _ in _modules()}


def _imported(tree) -> set[str]:
    """Our modules a module imports (dotted, relative to the package), at any depth."""
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            assert node.level == 0, f"line {node.lineno}: a relative import"
            mods = [node.module or ""]
        elif isinstance(node, ast.Import):
            mods = [a.name for a in node.names]
        else:
            continue
        for mod in mods:
            if mod != "linefollow" and not mod.startswith("linefollow."):
                continue
            mod = mod.removeprefix("linefollow").lstrip(".")
            names = [a.name for a in node.names] if isinstance(node, ast.ImportFrom) else []
            subs = [f"{mod}.{n}".lstrip(".") for n in names]
            modules = [s for s in subs if s in NAMES]
            out.update(modules or ([mod] if mod else []))
    return out


def _part(name: str) -> str:
    return name.split(".")[0]


IMPORTS = {_name(path): _imported(tree) for path, tree in _modules()}


def test_every_part_of_the_package_is_in_a_layer():
    parts = {_part(n) for n in NAMES if n}
    assert parts <= set(RANK), parts - set(RANK)


@pytest.mark.parametrize("name", sorted(n for n in NAMES if n))
def test_imports_flow_down_the_layers(name):
    up = [m for m in IMPORTS[name]
          if m and RANK[_part(m)] > RANK[_part(name)]]
    assert not up, f"{name} imports {up} from a layer above it"


def test_there_is_no_import_circle():
    """Every module's imports (lazy ones too) form no circle: a walk that meets a module it is
    still inside has found one."""
    state: dict[str, int] = {}   # 1: being walked, 2: done

    def walk(name: str, path: list[str]) -> None:
        state[name] = 1
        for dep in sorted(IMPORTS.get(name, ())):
            if not dep:
                continue   # the public API's package: __version__ only
            if state.get(dep) == 1:
                raise AssertionError(" -> ".join(path[path.index(dep):] + [dep]))
            if dep not in state:
                walk(dep, path + [dep])
        state[name] = 2

    for name in sorted(NAMES):
        if name and name not in state:
            walk(name, [name])


def test_the_learners_drivers_and_tools_never_import_the_command_line():
    for name, deps in IMPORTS.items():
        if _part(name) in ("cli", "__main__") or not name:
            continue
        assert not [d for d in deps if _part(d) == "cli"], name


def test_no_importlib_for_our_own_modules():
    for path, tree in _modules():
        for node in ast.walk(tree):
            if isinstance(node, ast.Attribute) and node.attr == "import_module":
                raise AssertionError(f"{path.relative_to(SRC)}:{node.lineno} uses import_module")


def test_functions_are_at_most_60_lines():
    long = []
    for path, tree in _modules():
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > MAX_LINES and (path.name, node.name) not in LONG_ALLOWED:
                    long.append(f"{path.relative_to(SRC)}:{node.name} {n} lines")
    assert not long, long


def test_every_command_module_has_add_parser_and_run():
    from linefollow.cli import app as cli

    parser = cli.build_parser()   # every command builds its options without a heavy import
    assert parser.prog == "linefollow"
    for name, load, _ in cli.COMMANDS:
        module = load()
        assert callable(module.add_parser), name
        if name != "ros":   # ros: each sub-command sets its own run
            assert callable(module.run), name


def test_the_public_api_is_what_readme_uses():
    from linefollow import (  # noqa: I001
        LineFollowEnv,
        LineFollowVectorEnv,
        SimConfig,
        Simulator,
        drive,
        load_policy,
        load_track,
    )

    assert callable(drive) and callable(load_policy) and callable(load_track)
    assert LineFollowEnv.__name__ == "LineFollowEnv" and LineFollowVectorEnv and SimConfig
    assert Simulator.__name__ == "Simulator"


def test_readme_imports_only_the_public_api():
    """README's Python examples import linefollow's names from ``linefollow`` alone."""
    import re

    readme = (SRC.parents[1] / "README.md").read_text()
    imports = re.findall(r"^from (linefollow[\w.]*) import (.+)$", readme, flags=re.M)
    assert imports and all(mod == "linefollow" for mod, _ in imports), imports
    for _, names in imports:
        for name in (n.strip() for n in names.split(",")):
            assert name in linefollow.__all__, name
