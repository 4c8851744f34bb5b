"""``linefollow replay BAG``: a bag's camera frames through perception and a policy, offline.

Reads ROS 1 bags (``rosbag record`` or ``linefollow ros record``) with the pure-Python
``rosbags`` library: no ROS installation is needed. For every ``sensor_msgs/Image`` on the camera
topic it prints the line state and the action the policy takes (a Q-table's greedy action, or the
original's hand controller), and, when the bag also holds the commands, the Twist that was
published after that frame.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from ..errors import LinefollowError
from ..extras import install_hint


def add_parser(sub, name: str, help_text: str) -> None:
    p = sub.add_parser(name, help=help_text, description=__doc__.split("\n\n")[0])
    p.add_argument("bag", type=Path, metavar="BAG", help="a ROS 1 .bag file")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--q-table", type=Path, metavar="FILE",
                     help="a q_table.npy: its greedy action per frame")
    src.add_argument("--policy", choices=["hand"], help="the original's hand controller")
    p.add_argument("--hand-speeds", default="33.5,30.1,28.7,27.3,26.5", metavar="B,b,m,s,S",
                   help="hand controller wheel speeds in rad/s (default: the fastest recorded set)")
    p.add_argument("--topic", default=None, metavar="T",
                   help="camera topic (default: /camera/image_raw, else the bag's only Image topic)")
    p.add_argument("--cmd-topic", default="/cmd_vel", metavar="T",
                   help="command topic shown beside each frame when present (default: /cmd_vel)")
    p.add_argument("--limit", type=int, default=0, metavar="N", help="first N frames only")
    p.add_argument("--json", action="store_true", help="one JSON object per frame")
    p.add_argument("--speed", type=float, default=None, metavar="X",
                   help="base wheel speed of the Q-table's actions [rad/s] (default: 15)")
    p.set_defaults(run=run)


def _policy(args):
    import numpy as np

    from ..actions import wheel_table
    from ..config import ActionConfig

    if args.q_table is not None:
        from ..agents.qlearning import QTable

        table = QTable.load(args.q_table)
        wheels = wheel_table(ActionConfig(speed=args.speed) if args.speed else ActionConfig())

        def act(state, row):
            a = int(table.greedy(np.array([state]))[0])
            return a, wheels[a]
        return act
    if args.policy == "hand":
        from ..agents.hand import HandController, HandSpeeds
        from .convert import row_grey

        ctl = HandController(HandSpeeds.parse(args.hand_speeds))

        def act(state, row):
            return -1, np.asarray(ctl.wheels(row_grey(row)[None, :]), dtype=float).reshape(2)
        return act
    return None


def read_frames(bag: Path, topic: str | None = None, cmd_topic: str | None = "/cmd_vel"):
    """Yield (time [s], kind, message) for the camera topic ("image") and the commands ("cmd")."""
    try:
        from rosbags.highlevel import AnyReader
    except ImportError as exc:
        raise LinefollowError("replay needs rosbags: " + install_hint("ros")) from exc
    if not bag.is_file():
        raise LinefollowError(f"{bag}: no such bag file")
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
        cmds = [c for c in reader.connections
                if c.topic == cmd_topic and c.msgtype == "geometry_msgs/msg/Twist"]
        for conn, t_ns, raw in reader.messages(connections=cam + cmds):
            kind = "image" if conn in cam else "cmd"
            yield t_ns * 1e-9, kind, reader.deserialize(raw, conn.msgtype)
    finally:
        reader.close()


def run(args) -> int:
    from ..actions import ACTION_NAMES
    from ..perception import STATE_NAMES
    from .convert import MalformedImage, image_row, row_state

    act = _policy(args)
    counts = [0] * len(STATE_NAMES)
    n, bad, t0 = 0, 0, None
    pending = None

    def emit(rec):
        if args.json:
            print(json.dumps(rec))
        else:
            line = f"{rec['frame']:6d} {rec['t']:9.3f} s  state {rec['state']} {rec['state_name']:<14}"
            if "action" in rec:
                line += f"  -> {rec['action_name']:<14} ({rec['wheels'][0]:.2f}, {rec['wheels'][1]:.2f})"
            if "recorded_cmd" in rec:
                line += f"  recorded ({rec['recorded_cmd'][0]:.2f}, {rec['recorded_cmd'][1]:.2f})"
            print(line)

    for t, kind, msg in read_frames(args.bag, args.topic, args.cmd_topic):
        t0 = t if t0 is None else t0
        if kind == "cmd":
            if pending is not None and "recorded_cmd" not in pending:
                pending["recorded_cmd"] = [msg.linear.x, msg.linear.y, msg.angular.z]
            continue
        if pending is not None:
            emit(pending)
            pending = None
        if args.limit and n >= args.limit:
            break
        try:
            row = image_row(msg)
        except MalformedImage as exc:
            bad += 1
            print(f"frame {n}: skipped ({exc})", file=sys.stderr)
            n += 1
            continue
        state = row_state(row)
        counts[state] += 1
        rec = {"frame": n, "t": round(t - t0, 4), "state": state, "state_name": STATE_NAMES[state],
               "width": int(msg.width), "height": int(msg.height), "encoding": msg.encoding}
        if act is not None:
            a, w = act(state, row)
            rec.update(action=a, action_name=ACTION_NAMES[a] if a >= 0 else "hand",
                       wheels=[round(float(w[0]), 4), round(float(w[1]), 4)])
        pending = rec
        n += 1
    if pending is not None:
        emit(pending)
    summary = ", ".join(f"{STATE_NAMES[s]} {c}" for s, c in enumerate(counts) if c)
    print(f"{n} frames ({bad} malformed): {summary or 'none'}", file=sys.stderr)
    return 1 if n == 0 else 0
