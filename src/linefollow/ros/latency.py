"""Latency of ``linefollow ros drive``: from a camera image to the Twist that answers it.

``run(frames=600, rate_hz=60)`` starts a private ROS master, the driving node (a Q-table whose
greedy action differs in every line state) and a feeder node, each in its own process, so the
calling process never imports rospy. The feeder publishes ``sensor_msgs/Image`` frames at
``rate_hz`` that cycle through all 8 line states and times each one from just before
``publish`` to the arrival of the Twist answering it (``time.perf_counter`` in one process):
``median_ms`` / ``p99_ms`` are that round trip (image serialisation and transport, the node's
deserialisation, perception, policy, Twist transport back), an upper bound on the node's
image-arrival-to-publication time. ``node_median_ms`` / ``node_p99_ms`` are measured inside the
node from the start of its image callback to ``publish`` returning.

The feeder (``python -m linefollow.ros.latency feed ...``) is also what the integration tests
use to play recorded Gazebo frames to the node.
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time
from pathlib import Path

import numpy as np

from linefollow.common.errors import LinefollowError


def synthetic_images(width: int = 50) -> list[np.ndarray]:
    """(1, W) grey rows, one per line state 0-7: road 74 with a 6-pixel black line (none for 7)."""
    from linefollow.world.perception import line_state

    rows = []
    for state in range(8):
        row = np.full((1, width), 74, dtype=np.uint8)
        if state < 7:
            centre = {0: 0.01, 1: 0.12, 2: 0.31, 3: 0.5, 4: 0.69, 5: 0.88, 6: 0.99}[state]
            c = int(round(centre * (width - 1)))
            lo, hi = max(0, c - 3), min(width, c + 3)
            if state == 0:
                lo, hi = 0, 2
            if state == 6:
                lo, hi = width - 2, width
            row[0, lo:hi] = 0
        if line_state(row) != state:   # a row too narrow to draw every state apart
            raise LinefollowError(f"--width {width}: too narrow for a row of each line state "
                                  f"(state {state} reads as {line_state(row)})")
        rows.append(row)
    return rows


def distinct_table():
    """A Q-table whose greedy action is s in state s (0-6): every state gives its own Twist."""
    from linefollow.learners.qtable import QTable

    q = -np.ones((8, 7))
    for s in range(7):
        q[s, s] = 0.0
    return QTable(q)


def run(frames: int = 600, rate_hz: float = 60.0, encoding: str = "rgb8", width: int = 50,
        timeout: float = 120.0) -> dict:
    """Median and 99th percentile [ms] of image -> Twist at ``rate_hz``; see the module doc."""
    from linefollow.ros.harness import RosMaster, ros_available

    why = ros_available()
    if why:
        raise LinefollowError(why)
    m = RosMaster(core="rosmaster")
    try:
        return _measure(m, frames, rate_hz, encoding, width, timeout)
    finally:
        m.close()
        m.cleanup()


def _measure(m, frames, rate_hz, encoding, width, timeout) -> dict:
    with m:
        table = m.tmp / "q_table.npy"
        distinct_table().save(table)
        node_stats, feed_out = m.tmp / "node.json", m.tmp / "feed.json"
        node = m.spawn(["ros", "drive", "--q-table", str(table), "--reset", "none",
                        "--stats", str(node_stats)], "drive")
        feeder = m.spawn(["feed", "--synthetic", "--frames", str(frames), "--rate", str(rate_hz),
                          "--encoding", encoding, "--width", str(width), "--out", str(feed_out)],
                         "feed", python_module="linefollow.ros.latency")
        try:
            rc = feeder.wait(timeout)
        except Exception:
            rc = None
        m.stop(node)
        if rc != 0 or not feed_out.is_file():
            raise RuntimeError(f"latency feeder failed (rc {rc}): {m.output(feeder)[-1500:]}\n"
                               f"node: {m.output(node)[-1500:]}")
        res = json.loads(feed_out.read_text())
        stats = json.loads(node_stats.read_text()) if node_stats.is_file() else {}
    lat = np.array([r["latency_ms"] for r in res["frames"] if r["latency_ms"] is not None])
    ok = sum(1 for r in res["frames"] if r["twist"] is not None and
             _expected_ok(r["state"], r["twist"]))
    out = {
        "median_ms": float(np.median(lat)) if len(lat) else float("nan"),
        "p99_ms": float(np.percentile(lat, 99)) if len(lat) else float("nan"),
        "max_ms": float(lat.max()) if len(lat) else float("nan"),
        "mean_ms": float(lat.mean()) if len(lat) else float("nan"),
        "frames": frames, "answered": int(len(lat)), "correct": ok, "rate_hz": rate_hz,
        "encoding": encoding, "width": width,
        "what": "image publish -> Twist received (round trip through the drive node)",
    }
    for k in ("node_median_ms", "node_p99_ms", "node_max_ms"):
        if k in stats:
            out[k] = stats[k]
    return out


def _expected_ok(state: int, twist) -> bool:
    from linefollow.config import ActionConfig
    from linefollow.world.actions import wheel_table

    a = int(distinct_table().greedy(np.array([state]))[0])
    w = wheel_table(ActionConfig())[a]
    return abs(twist[0] - w[0]) < 1e-9 and abs(twist[1] - w[1]) < 1e-9 and twist[2] == 0.0


# -- the feeder node ----------------------------------------------------------------------------------


def _load_frames(args) -> list[tuple[str, np.ndarray]]:
    if args.synthetic:
        rows = synthetic_images(args.width)
        return [(f"synthetic-{i % 8}", rows[i % 8]) for i in range(args.frames)]
    from linefollow.common.imageio import read_image

    files = sorted(p for p in Path(args.dir).iterdir() if p.suffix.lower() in (".png", ".jpg", ".jpeg"))
    files = files[::max(1, args.stride)]
    if args.frames:
        files = files[:args.frames]
    return [(p.name, read_image(p)) for p in files]


def _image_msg(Image, img: np.ndarray, encoding: str, seq: int, stamp):
    img = np.asarray(img, dtype=np.uint8)
    if img.ndim == 1:
        img = img[None, :]
    if encoding == "mono8":
        if img.ndim == 3:
            img = img.max(axis=-1)
        ch = 1
    else:
        if img.ndim == 2:
            img = np.repeat(img[..., None], 3, axis=-1)
        if encoding == "bgr8":
            img = img[..., ::-1]
        ch = 3
    img = np.ascontiguousarray(img)
    msg = Image()
    msg.header.seq, msg.header.stamp, msg.header.frame_id = seq, stamp, "camera"
    msg.height, msg.width = img.shape[0], img.shape[1]
    msg.encoding, msg.is_bigendian, msg.step = encoding, 0, img.shape[1] * ch
    msg.data = img.tobytes()
    return msg


def _malformed(Image):
    """Messages the node must skip (and log once), never crash on."""
    bad = []
    m = Image(height=1, width=50, encoding="yuv422", step=100, data=bytes(100))
    bad.append(m)
    m = Image(height=1, width=50, encoding="rgb8", step=100, data=bytes(100))    # step < 3 w
    bad.append(m)
    m = Image(height=2, width=50, encoding="mono8", step=50, data=bytes(60))     # data short
    bad.append(m)
    m = Image(height=0, width=0, encoding="rgb8", step=0, data=b"")
    bad.append(m)
    return bad


def _feed_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m linefollow.ros.latency feed")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--synthetic", action="store_true")
    src.add_argument("--dir", type=Path)
    p.add_argument("--frames", type=int, default=0)
    p.add_argument("--stride", type=int, default=1, help="--dir: every N-th file")
    p.add_argument("--rate", type=float, default=60.0, help="frames per second (0: on answer)")
    p.add_argument("--encoding", default="rgb8", choices=["rgb8", "bgr8", "mono8"])
    p.add_argument("--width", type=int, default=50)
    p.add_argument("--image-topic", default="/camera/image_raw")
    p.add_argument("--cmd-topic", default="/cmd_vel")
    p.add_argument("--answer-timeout", type=float, default=1.0)
    p.add_argument("--warmup", type=int, default=20)
    p.add_argument("--malformed-every", type=int, default=0,
                   help="also send a malformed image after every N frames")
    p.add_argument("--idle", type=float, default=0.0,
                   help="then stay silent this long and record the Twists that still come")
    p.add_argument("--out", type=Path, required=True)
    return p


class _Feeder:
    """Publishes images to the node under test and times the Twist that answers each one."""

    def __init__(self, rospy, args):
        from geometry_msgs.msg import Twist
        from sensor_msgs.msg import Image

        self.rospy, self.args, self.Image = rospy, args, Image
        self.got = threading.Event()
        self.lock = threading.Lock()
        self.last: dict = {}
        self.received: list[tuple[float, tuple]] = []
        self.pub = rospy.Publisher(args.image_topic, Image, queue_size=None, tcp_nodelay=True)
        self.sub = rospy.Subscriber(args.cmd_topic, Twist, self._on_twist, queue_size=None,
                                    tcp_nodelay=True)

    def _on_twist(self, msg) -> None:
        t = time.perf_counter()
        with self.lock:
            tw = (msg.linear.x, msg.linear.y, msg.angular.z)
            self.received.append((t, tw))
            self.last["t"], self.last["twist"] = t, tw
        self.got.set()

    def connected(self, timeout_s: float = 30.0) -> bool:
        deadline = time.monotonic() + timeout_s
        while not self._connected() and time.monotonic() < deadline:
            time.sleep(0.01)
        return self._connected()

    def _connected(self) -> bool:
        return self.pub.get_num_connections() >= 1 and self.sub.get_num_connections() >= 1

    def send(self, img, seq: int):
        """(time sent, latency in ms or None, the answering Twist or None)."""
        msg = _image_msg(self.Image, img, self.args.encoding, seq, self.rospy.Time.now())
        self.got.clear()
        t0 = time.perf_counter()
        self.pub.publish(msg)
        ok = self.got.wait(self.args.answer_timeout)
        with self.lock:
            if ok:
                return t0, (self.last["t"] - t0) * 1000.0, self.last["twist"]
        return t0, None, None

    def warm_up(self) -> tuple[int, int]:
        """Connections and caches, not counted: (frames answered, frames sent). Rows that see
        the line, so that a steering Twist (not the stop a node sends while still starting)
        shows the node is running."""
        warm = synthetic_images(50)[:7]
        answered, seq, streak = 0, 0, 0
        deadline = time.monotonic() + 30
        while streak < self.args.warmup and time.monotonic() < deadline:
            _, lat, tw = self.send(warm[seq % 7], seq)
            seq += 1
            answered += lat is not None
            streak = streak + 1 if tw is not None and any(tw) else 0
        return answered, seq

    def feed(self, frames: list, seq: int) -> tuple[list, int]:
        """Each frame at the rate asked for: (its record, malformed images answered)."""
        from linefollow.world.perception import line_state

        args = self.args
        period = 1.0 / args.rate if args.rate > 0 else 0.0
        bad = _malformed(self.Image)
        out, malformed_answers = [], 0
        t_next = time.perf_counter()
        for i, (name, img) in enumerate(frames):
            if period:
                delay = t_next - time.perf_counter()
                if delay > 0:
                    time.sleep(delay)
                t_next += period
            state = line_state(img)
            _, lat, tw = self.send(img, seq + i)
            out.append({"name": name, "state": state, "latency_ms": lat, "twist": tw})
            if args.malformed_every and (i + 1) % args.malformed_every == 0:
                self.got.clear()
                self.pub.publish(bad[(i // args.malformed_every) % len(bad)])
                malformed_answers += self.got.wait(0.05)
        return out, malformed_answers

    def idle(self, seconds: float) -> list:
        """The Twists that still come while no image is sent for ``seconds``."""
        with self.lock:
            n0 = len(self.received)
        time.sleep(seconds)
        with self.lock:
            return [tw for _, tw in self.received[n0:]]


def feed_main(argv=None) -> int:
    args = _feed_parser().parse_args(argv)
    from linefollow.ros.rosutil import init_node

    frames = _load_frames(args)
    rospy = init_node("linefollow_feeder", anonymous=True)
    feeder = _Feeder(rospy, args)
    if not feeder.connected():
        print("feeder: the node did not connect", file=sys.stderr)
        return 3
    warm_answered, seq = feeder.warm_up()
    out, malformed_answers = feeder.feed(frames, seq)
    idle = feeder.idle(args.idle) if args.idle > 0 else []
    every = args.malformed_every
    args.out.write_text(json.dumps({"frames": out, "malformed_sent": sum(
        1 for i in range(len(frames)) if every and (i + 1) % every == 0),
        "malformed_answered": malformed_answers, "idle_twists": idle,
        "warmup_answered": warm_answered}))
    rospy.signal_shutdown("done")
    return 0


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "feed":
        return feed_main(argv[1:])
    p = argparse.ArgumentParser(prog="python -m linefollow.ros.latency",
                                description="measure image -> Twist latency of ros drive")
    p.add_argument("--frames", type=int, default=600)
    p.add_argument("--rate", type=float, default=60.0)
    p.add_argument("--encoding", default="rgb8", choices=["rgb8", "bgr8", "mono8"])
    p.add_argument("--width", type=int, default=50)
    a = p.parse_args(argv)
    print(json.dumps(run(a.frames, a.rate, a.encoding, a.width), indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
