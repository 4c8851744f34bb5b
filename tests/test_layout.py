"""The code layout DEVELOPERS.md describes, checked so that it stays: imports flow one way
(commands -> options -> config/track/errors), no importlib for our own modules, short functions."""

import ast
from pathlib import Path

import linefollow

SRC = Path(linefollow.__file__).parent
# Owned by their own issues (issue 13): the DQN's training loop and the benchmark's measure.
LONG_ALLOWED = {("dqn.py", "train_dqn"), ("bench.py", "measure")}
MAX_LINES = 60


def _modules():
    for path in sorted(SRC.rglob("*.py")):
        if "gazebo_msgs" not in path.parts:   # generated code (scripts/gen-gazebo-msgs.sh)
            yield path, ast.parse(path.read_text())


def _imported(path: Path, tree) -> set[str]:
    """Our modules ``path`` imports (dotted, relative to the package), at any depth."""
    pkg = path.relative_to(SRC).with_suffix("").parts[:-1]
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level:
            base = pkg[:len(pkg) - node.level + 1]
            mod = ".".join((*base, *(node.module.split(".") if node.module else ())))
            out.add(mod)
            out.update(f"{mod}.{a.name}".lstrip(".") for a in node.names)
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("linefollow"):
            out.add(node.module.removeprefix("linefollow").lstrip("."))
    return out


def test_options_import_only_config_track_errors_argtypes():
    tree = ast.parse((SRC / "options.py").read_text())
    mods = {m.split(".")[0] for m in _imported(SRC / "options.py", tree)}
    assert mods <= {"config", "track", "errors", "argtypes"}, mods


def test_nothing_but_the_command_line_imports_cli_or_commands():
    # trials (a sweep's or --seeds' trial runs `train`) and sweepplan (a sweep varies train's
    # options) are parts of commands themselves.
    allowed = {"cli.py", "__main__.py", "trials.py", "sweepplan.py", "commands"}
    for path, tree in _modules():
        rel = path.relative_to(SRC)
        if rel.parts[0] in allowed or str(rel) in allowed:
            continue
        for mod in _imported(path, tree):
            top = mod.split(".")
            assert top[0] != "commands", f"{rel} imports {mod}"
            assert mod != "cli" and not mod.startswith("cli."), f"{rel} imports {mod}"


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
    from linefollow import cli

    parser = cli.build_parser()   # every command builds its options without a heavy import
    assert parser.prog == "linefollow"
    for name, module, _ in cli.COMMANDS:
        assert callable(module.add_parser), name
        if name != "ros":   # ros: each sub-command sets its own run
            assert callable(module.run), name
