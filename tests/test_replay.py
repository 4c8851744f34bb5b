"""``linefollow replay``: commands paired with frames by receive time, every model type."""

from __future__ import annotations

import json

import numpy as np
import pytest

from .test_ros import _write_bag


def test_pairing_by_receive_time():
    from linefollow.ros.replay import pair_commands

    p = 0.1
    frames = [0.0, 0.1, 0.2, 0.3, 0.4]
    # frame 1's answer comes late (after frame 2 arrived) but within a period; frame 3 gets none;
    # a command before the first frame and a second answer to frame 4 are left over
    cmds = [-0.05, 0.01, 0.19, 0.21, 0.45, 0.46]
    assert pair_commands(frames, cmds, p) == [1, 2, 3, None, 4]
    assert pair_commands(frames, [], p) == [None] * 5
    assert pair_commands([], cmds, p) == []


def _bag_with_gaps(path, rows):
    """Like _write_bag, but the command of every 3rd frame is missing and every 4th comes late
    (0.8 of a frame period after its frame)."""
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC)
    Image, Header = ts.types["sensor_msgs/msg/Image"], ts.types["std_msgs/msg/Header"]
    Time, Twist, Vector3 = (ts.types[n] for n in ("builtin_interfaces/msg/Time",
                                                  "geometry_msgs/msg/Twist",
                                                  "geometry_msgs/msg/Vector3"))
    period = 71_428_571
    with Writer(path) as w:
        ci = w.add_connection("/camera/image_raw", Image.__msgtype__, typestore=ts)
        ct = w.add_connection("/cmd_vel", Twist.__msgtype__, typestore=ts)
        msgs = []
        for i, row in enumerate(rows):
            t_ns = 10**9 + i * period
            data = np.repeat(row[..., None], 3, axis=-1)
            img = Image(header=Header(seq=i, stamp=Time(sec=t_ns // 10**9, nanosec=t_ns % 10**9),
                                      frame_id="camera"), height=row.shape[0], width=row.shape[1],
                        encoding="rgb8", is_bigendian=0, step=data.strides[0],
                        data=np.ascontiguousarray(data).ravel())
            msgs.append((t_ns, ci, ts.serialize_ros1(img, Image.__msgtype__)))
            if i % 3 == 2:
                continue
            late = period * 0.8 if i % 4 == 3 else 1000
            tw = Twist(linear=Vector3(x=float(i), y=0.0, z=0.0), angular=Vector3(x=0.0, y=0.0, z=0.0))
            msgs.append((t_ns + int(late), ct, ts.serialize_ros1(tw, Twist.__msgtype__)))
        for t_ns, c, raw in sorted(msgs, key=lambda m: m[0]):
            w.write(c, t_ns, raw)


def test_replay_pairs_late_commands_and_counts_the_missing(tmp_path, capsys):
    pytest.importorskip("rosbags")
    from linefollow.cli.app import main
    from linefollow.ros.latency import synthetic_images

    rows = synthetic_images() * 2            # 16 frames
    bag = tmp_path / "gaps.bag"
    _bag_with_gaps(bag, rows)
    assert main(["replay", str(bag), "--policy", "hand", "--json"]) == 0
    out = capsys.readouterr()
    recs = [json.loads(line) for line in out.out.splitlines()]
    assert len(recs) == 16
    for i, r in enumerate(recs):
        if i % 3 == 2:
            assert "recorded_cmd" not in r, r
        else:
            assert r["recorded_cmd"][0] == float(i), r
    missing = sum(1 for i in range(16) if i % 3 == 2)
    assert f"{missing} of 16 frames had no command within one frame period" in out.err
    assert "0 of 11 commands unpaired" in out.err


def test_replay_a_dqn_model(tmp_path, capsys):
    pytest.importorskip("rosbags")
    pytest.importorskip("torch")
    from linefollow.cli.app import main
    from linefollow.ros.latency import synthetic_images

    run = tmp_path / "dqn"
    assert main(["train", "--algo", "dqn", "--steps", "600", "--dqn-learning-starts", "500",
                 "--max-steps", "200", "--out", str(run), "--quiet"]) == 0
    bag = tmp_path / "frames.bag"
    _write_bag(bag, synthetic_images())
    capsys.readouterr()
    assert main(["replay", str(bag), "--model", str(run / "model.pt"), "--json"]) == 0
    recs = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert len(recs) == 8
    for r in recs:
        assert r["action_name"] == "dqn" and all(np.isfinite(r["wheels"]))
    assert main(["replay", str(bag), "--model", str(tmp_path / "nope.pt")]) == 2


def _spoilt_bags(folder):
    """A bag whose image and command do not deserialize, one with a NaN and an inf command."""
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC)
    Image, Twist, Vector3 = (ts.types[n] for n in ("sensor_msgs/msg/Image",
                                                   "geometry_msgs/msg/Twist",
                                                   "geometry_msgs/msg/Vector3"))
    Header, Time = ts.types["std_msgs/msg/Header"], ts.types["builtin_interfaces/msg/Time"]
    img = Image(header=Header(seq=0, stamp=Time(sec=1, nanosec=0), frame_id="c"), height=1,
                width=50, encoding="rgb8", is_bigendian=0, step=150,
                data=np.full(150, 255, np.uint8))
    nan = Twist(linear=Vector3(x=float("nan"), y=float("inf"), z=0.0),
                angular=Vector3(x=0.0, y=0.0, z=0.0))
    for name, image, cmd in (("garbage.bag", b"\x01\x02\x03", b"\x04"),
                             ("nan.bag", ts.serialize_ros1(img, Image.__msgtype__),
                              ts.serialize_ros1(nan, Twist.__msgtype__))):
        with Writer(folder / name) as w:
            ci = w.add_connection("/camera/image_raw", Image.__msgtype__, typestore=ts)
            ct = w.add_connection("/cmd_vel", Twist.__msgtype__, typestore=ts)
            w.write(ci, 10**9, image)
            w.write(ct, 10**9 + 1000, cmd)
    return folder / "garbage.bag", folder / "nan.bag"


def test_replay_counts_messages_that_do_not_deserialize_and_writes_valid_json(tmp_path, capsys):
    """A message whose bytes are not its type is skipped and counted; a NaN or inf recorded
    command is JSON's null, not the invalid NaN / Infinity."""
    pytest.importorskip("rosbags")
    from linefollow.cli.app import main

    garbage, nan = _spoilt_bags(tmp_path)
    assert main(["replay", str(garbage), "--policy", "hand", "--json"]) == 0
    out = capsys.readouterr()
    assert out.out == ""
    assert "frame 0: skipped (not a sensor_msgs/Image" in out.err
    assert "1 frames (1 malformed)" in out.err and "1 commands skipped" in out.err
    assert main(["replay", str(nan), "--policy", "hand", "--json"]) == 0

    def refuse(name):
        raise AssertionError(f"{name} is not JSON")

    (rec,) = [json.loads(line, parse_constant=refuse)
              for line in capsys.readouterr().out.splitlines()]
    assert rec["recorded_cmd"] == [None, None, 0.0]


def test_replay_of_a_damaged_bag_is_one_error_line(tmp_path, capsys):
    """200 bytes flipped in the middle of a good bag break a record header: one line naming
    the bag (the message loop was outside the error handling)."""
    pytest.importorskip("rosbags")
    from linefollow.cli.app import main
    from linefollow.ros.latency import synthetic_images

    bag = tmp_path / "damaged.bag"
    _write_bag(bag, synthetic_images() * 4)
    data = bytearray(bag.read_bytes())
    mid = len(data) // 2
    data[mid:mid + 200] = bytes(b ^ 0xFF for b in data[mid:mid + 200])
    bag.write_bytes(bytes(data))
    assert main(["replay", str(bag), "--policy", "hand"]) == 2
    err = [line for line in capsys.readouterr().err.splitlines() if not line.startswith("replay")]
    assert err == [f"linefollow replay: error: {bag}: a damaged ROS 1 bag (Header could not be "
                   "read from file.)"]
