"""``linefollow replay BAG``: a bag's camera frames through perception and a policy, offline.

Reads ROS 1 bags (``rosbag record`` or ``linefollow ros record``) with the pure-Python
``rosbags`` library: no ROS installation is needed. For every ``sensor_msgs/Image`` on the camera
topic it prints the line state and the action the policy takes (a Q-table's greedy action, or the
original's hand controller, or a DQN ``model.pt``), and, when the bag also holds the commands,
the Twist that answered that frame.

A Twist has no header, so commands are paired with frames by the bag's receive times: a frame
gets the first command received after it and less than one frame period later (the median
interval between the bag's frames), each command at most once. How many frames found no command
and how many commands were left over is printed at the end.
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

from linefollow.argtypes import float_in, int_in
from linefollow.common.errors import LinefollowError, not_a
from linefollow.common.extras import install_hint
from linefollow.driving.hand import DEFAULT_SPEEDS


def add_parser(sub, name: str, help_text: str) -> None:
    p = sub.add_parser(name, help=help_text, description=__doc__.split("\n\n")[0])
    p.add_argument("bag", type=Path, metavar="BAG", help="a ROS 1 .bag file")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--q-table", type=Path, metavar="FILE",
                     help="a q_table.npy: its greedy action per frame")
    src.add_argument("--model", type=Path, metavar="FILE",
                     help="a model.pt from train --algo dqn: its greedy action per frame")
    src.add_argument("--policy", choices=["hand"], help="the original's hand controller")
    p.add_argument("--hand-speeds", default=DEFAULT_SPEEDS, metavar="B,b,m,s,S",
                   help="hand controller wheel speeds in rad/s (default: the fastest recorded set)")
    p.add_argument("--topic", default=None, metavar="T",
                   help="camera topic (default: /camera/image_raw, else the bag's only Image topic)")
    p.add_argument("--cmd-topic", default=None, metavar="T",
                   help="command topic shown beside each frame when present (default: cmd_vel "
                        "in the camera topic's namespace, e.g. /robot1/cmd_vel)")
    p.add_argument("--limit", type=int_in(0, 10**9), default=0, metavar="N", help="first N frames only")
    p.add_argument("--json", action="store_true", help="one JSON object per frame")
    p.add_argument("--speed", type=float_in(0.0, 1e4), default=None, metavar="X",
                   help="base wheel speed of the Q-table's actions [rad/s] (default: 15)")
    p.set_defaults(run=run)


def _policy(args):
    import numpy as np

    from linefollow.config import ActionConfig
    from linefollow.world.actions import wheel_table

    if args.q_table is not None:
        from linefollow.learners.qtable import QTable

        table = QTable.load(args.q_table)
        wheels = wheel_table(ActionConfig(speed=args.speed) if args.speed else ActionConfig())

        def act(state, row):
            a = int(table.greedy(np.array([state]))[0])
            return a, wheels[a]
        return act
    if args.model is not None:
        return _model_policy(args)
    if args.policy == "hand":
        from linefollow.driving.hand import HandController, HandSpeeds
        from linefollow.ros.convert import row_grey

        ctl = HandController(HandSpeeds.parse(args.hand_speeds))

        def act(state, row):
            return -1, np.asarray(ctl.wheels(row_grey(row)[None, :]), dtype=float).reshape(2)
        return act
    return None


def _model_policy(args):
    """A DQN's wheels for one frame, the way ``ros drive --model`` drives it."""
    import numpy as np

    from linefollow.options import trained_config, trained_sim_config
    from linefollow.policies import model_policy
    from linefollow.ros.node import PolicyBrain

    brain = PolicyBrain(model_policy(args.model,
                                        trained_sim_config(args, trained_config(args.model))))

    def act(state, row):
        _, w, _, _ = brain.decide(state, row)
        return -1, np.asarray(w, dtype=float)
    return act


def pair_commands(frame_t: list[float], cmd_t: list[float], period: float) -> list[int | None]:
    """For each frame time, the index of its command (receive time in [t, t + period), the first
    one not taken), or None. Both lists ascending."""
    out: list[int | None] = []
    j = 0
    for t in frame_t:
        while j < len(cmd_t) and cmd_t[j] < t:
            j += 1          # a command before this frame: it answered an earlier one (or none)
        if j < len(cmd_t) and cmd_t[j] < t + period:
            out.append(j)
            j += 1
        else:
            out.append(None)
    return out


def read_frames(bag: Path, topic: str | None = None, cmd_topic: str | None = None,
                on_count=None):
    """Yield (time [s], kind, message) for the camera topic ("image") and the commands ("cmd");
    ``on_count(n)`` first, with how many such messages the bag holds. The message is None when
    its bytes do not deserialize as its type; a bag whose structure breaks is one error line."""
    try:
        from rosbags.highlevel import AnyReader
    except ImportError as exc:
        raise LinefollowError("replay needs rosbags: " + install_hint("ros")) from exc
    if not bag.is_file():
        raise LinefollowError(not_a(bag, "bag file"))
    try:
        reader = AnyReader([bag])
        reader.open()
    except Exception as exc:  # rosbags raises its own error types for corrupt files
        raise LinefollowError(f"{bag}: not a readable ROS 1 bag ({exc})") from exc
    try:
        images = [c for c in reader.connections if c.msgtype == "sensor_msgs/msg/Image"]
        if topic is not None:
            cam = [c for c in images if c.topic == topic]
        else:
            cam = [c for c in images if c.topic == "/camera/image_raw"] or images
        topics = sorted({c.topic for c in cam})
        if not cam or len(topics) > 1:
            have = ", ".join(sorted({c.topic for c in images})) or "none"
            raise LinefollowError(f"{bag}: choose one camera topic with --topic (Image topics: {have})")
        if cmd_topic is None:   # /robot1/camera/image_raw -> /robot1/cmd_vel
            ns = topics[0].rsplit("/camera/", 1)[0] if "/camera/" in topics[0] else ""
            cmd_topic = ns + "/cmd_vel"
        cmds = [c for c in reader.connections
                if c.topic == cmd_topic and c.msgtype == "geometry_msgs/msg/Twist"]
        if on_count is not None:
            on_count(sum(c.msgcount for c in cam + cmds))
        for conn, t_ns, raw in _messages(bag, reader, cam + cmds):
            yield t_ns * 1e-9, "image" if conn in cam else "cmd", _deserialize(reader, raw, conn)
    finally:
        reader.close()


def _messages(bag: Path, reader, connections):
    """The bag's messages on ``connections``; one error line when its records cannot be read
    (a damaged chunk or index: what follows cannot be found)."""
    messages = reader.messages(connections=connections)
    while True:
        try:
            item = next(messages)
        except StopIteration:
            return
        except Exception as exc:  # rosbags raises its own error types for corrupt files
            raise LinefollowError(f"{bag}: a damaged ROS 1 bag ({exc})") from exc
        yield item


def _deserialize(reader, raw: bytes, conn):
    """The message, or None when its bytes are not one of its type (counted as malformed)."""
    try:
        return reader.deserialize(raw, conn.msgtype)
    except Exception:  # rosbags' own error types, or a struct or index error of its parser
        return None


def _emit(rec, as_json: bool, bar) -> None:
    """One frame's line on stdout, through the progress line ``bar`` (a terminal's is drawn
    again below it)."""
    if as_json:   # a recorded command may hold NaN or inf, which JSON has no number for
        bar.say(json.dumps({k: _finite_or_none(v) for k, v in rec.items()}, allow_nan=False))
        return
    line = f"{rec['frame']:6d} {rec['t']:9.3f} s  state {rec['state']} {rec['state_name']:<14}"
    if "action" in rec:
        line += f"  -> {rec['action_name']:<14} ({rec['wheels'][0]:.2f}, {rec['wheels'][1]:.2f})"
    if "recorded_cmd" in rec:
        line += f"  recorded ({rec['recorded_cmd'][0]:.2f}, {rec['recorded_cmd'][1]:.2f})"
    bar.say(line)


def _finite_or_none(value):
    """``value`` with every non-finite float of it (a list's too) as None (JSON's null)."""
    if isinstance(value, list):
        return [_finite_or_none(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _frame_period(times: list[float]) -> float:
    """The median interval between frames; the camera's configured rate for fewer than 2."""
    import numpy as np

    from linefollow.config import CameraConfig

    if len(times) < 2:
        return 1.0 / CameraConfig().rate
    return float(np.median(np.diff(times)))


def _read(args) -> tuple[list, list, int]:
    """The bag's camera frames [(t, Image or None)] (the first ``--limit``; None: it did not
    deserialize), commands [(t, [x, y, z])] and how many commands did not deserialize, with a
    progress line: a long bag takes seconds to read."""
    from linefollow.common.progress import Progress

    frames, cmds, bad_cmds = [], [], 0
    bar = Progress(0, f"replay: reading {args.bag.name}", text="opening the bag")
    try:
        def count(n: int) -> None:
            # the size is known once the bag is open: the time left counts from here
            bar.unknown, bar.total, bar.t0 = False, max(n, 1), time.perf_counter()

        for t, kind, msg in read_frames(args.bag, args.topic, args.cmd_topic, on_count=count):
            if kind == "cmd" and msg is None:
                bad_cmds += 1
            elif kind == "cmd":
                cmds.append((t, [msg.linear.x, msg.linear.y, msg.angular.z]))
            elif args.limit and len(frames) >= args.limit:
                break       # the commands up to the next frame are read: the last one's too
            else:
                frames.append((t, msg))
            bar.update(len(frames) + len(cmds), "messages")
        bar.total = max(len(frames) + len(cmds), 1)    # all read (--limit: fewer than the bag's)
        bar.update(len(frames) + len(cmds), "messages")
    finally:
        bar.close()
    return frames, cmds, bad_cmds


def run(args) -> int:
    from linefollow.common.progress import Progress
    from linefollow.ros.convert import MalformedImage, image_row, row_state
    from linefollow.world.actions import ACTION_NAMES
    from linefollow.world.perception import STATE_NAMES

    act = _policy(args)
    frames, cmds, bad_cmds = _read(args)
    period = _frame_period([t for t, _ in frames])
    pairs = pair_commands([t for t, _ in frames], [t for t, _ in cmds], period)
    counts = [0] * len(STATE_NAMES)
    bad = 0
    t0 = frames[0][0] if frames else 0.0
    bar = Progress(len(frames), f"replay {args.bag.name}: perception and policy")
    try:
        for n, ((t, msg), j) in enumerate(zip(frames, pairs)):
            bar.update(n, "frames")
            try:
                if msg is None:
                    raise MalformedImage("bytes", "not a sensor_msgs/Image: its bytes do not "
                                                  "deserialize")
                row = image_row(msg)
            except MalformedImage as exc:
                bad += 1
                bar.say(f"frame {n}: skipped ({exc})", sys.stderr)
                continue
            state = row_state(row)
            counts[state] += 1
            rec = {"frame": n, "t": round(t - t0, 4), "state": state,
                   "state_name": STATE_NAMES[state], "width": int(msg.width),
                   "height": int(msg.height), "encoding": msg.encoding}
            if act is not None:
                a, w = act(state, row)
                rec.update(action=a, action_name=ACTION_NAMES[a] if a >= 0 else args.policy or "dqn",
                           wheels=[round(float(w[0]), 4), round(float(w[1]), 4)])
            if j is not None:
                rec["recorded_cmd"] = cmds[j][1]
            _emit(rec, args.json, bar)
        bar.update(len(frames), "frames")
    finally:
        bar.close()
    _summary(frames, cmds, pairs, counts, (bad, bad_cmds), period)
    return 1 if not frames else 0


def _summary(frames, cmds, pairs, counts, bad: tuple[int, int], period: float) -> None:
    """The counts on stderr; ``bad``: the malformed frames and the commands that did not
    deserialize (left out of the pairing)."""
    from linefollow.world.perception import STATE_NAMES

    summary = ", ".join(f"{STATE_NAMES[s]} {c}" for s, c in enumerate(counts) if c)
    print(f"{len(frames)} frames ({bad[0]} malformed): {summary or 'none'}", file=sys.stderr)
    if bad[1]:
        print(f"{bad[1]} commands skipped: not a geometry_msgs/Twist (their bytes do not "
              "deserialize)", file=sys.stderr)
    if cmds:
        unpaired = sum(j is None for j in pairs)
        used = len(pairs) - unpaired
        print(f"{unpaired} of {len(frames)} frames had no command within one frame period "
              f"({period * 1000:.1f} ms); {len(cmds) - used} of {len(cmds)} commands unpaired",
              file=sys.stderr)
