"""The event file written directly reads in TensorBoard as tensorboard's own writer's did."""

from __future__ import annotations

import os
import time

import pytest

from linefollow.records import tfevents

pytest.importorskip("tensorboard")


def _scalars(folder):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(folder))
    acc.Reload()
    return {tag: [(e.wall_time, e.step, e.value) for e in acc.Scalars(tag)]
            for tag in acc.Tags()["scalars"]}, acc


def test_the_masked_crc32c_is_tensorboards():
    from tensorboard.compat.tensorflow_stub.pywrap_tensorflow import masked_crc32c

    records = [b"", b"a", os.urandom(7), os.urandom(8), os.urandom(300), b"\xff" * 33]
    assert tfevents.masked_crc32c(records).tolist() == [masked_crc32c(r) for r in records]


def test_events_written_by_hand_are_the_bytes_of_tensorboards_protobufs():
    from tensorboard.compat.proto.event_pb2 import Event, SourceMetadata
    from tensorboard.compat.proto.summary_pb2 import Summary

    wall = time.time()
    values = [0.0, -0.0, 1.5, -2.25e-3, 1e40, -1e40, float("inf"), float("nan"), 3.4e38, 1e-46]
    tags = ["a", "charts/episodic_return", "é/ünï", "x" * 200]
    scalars = [(tags[i % 4], v, step, t) for i, v in enumerate(values)
               for step, t in ((0, wall), (7, 0.0), (-3, -1.5), (2 ** 40, wall + i))]
    ours = tfevents.scalar_events(scalars)
    theirs = []
    for tag, value, step, t in scalars:   # each step and time once: one event a scalar
        summary = Summary(value=[Summary.Value(tag=tag, simple_value=value)])
        theirs.append(Event(wall_time=t, step=step, summary=summary).SerializeToString())
    assert ours == theirs
    two = [("a", 1.0, 5, wall), ("b", 2.0, 5, wall)]
    both = Summary(value=[Summary.Value(tag=t, simple_value=v) for t, v, _, _ in two])
    assert tfevents.scalar_events(two) == [Event(wall_time=wall, step=5,
                                                 summary=both).SerializeToString()]
    first = Event(wall_time=wall, file_version=tfevents.FILE_VERSION,
                  source_metadata=SourceMetadata(writer=tfevents.WRITER_NAME))
    assert tfevents.first_event(wall) == first.SerializeToString()


def test_scalars_read_back_as_from_tensorboards_writer(tmp_path):
    from tensorboard.compat.proto.event_pb2 import Event
    from tensorboard.compat.proto.summary_pb2 import Summary
    from tensorboard.summary.writer.event_file_writer import EventFileWriter

    wall = time.time()
    scalars = [(tag, 0.1 * i + k, 30 * i, wall + i) for i in range(50)
               for k, tag in enumerate(("charts/episodic_return", "charts/laps", "rollout/x"))]
    scalars += [("losses/td_loss", 2.5, 1500, wall + 99), ("charts/SPS", 1e6, 1500, wall + 99.5)]
    old = EventFileWriter(str(tmp_path / "old"))   # what metrics.py used: one event a scalar
    for tag, value, step, t in scalars:
        summary = Summary(value=[Summary.Value(tag=tag, simple_value=float(value))])
        old.add_event(Event(wall_time=t, step=step, summary=summary))
    old.close()
    new = tfevents.EventFile(tmp_path / "new")
    new.write(tfevents.scalar_events(scalars))
    new.close()
    (old_scalars, _), (new_scalars, _) = _scalars(tmp_path / "old"), _scalars(tmp_path / "new")
    assert new_scalars == old_scalars and len(new_scalars["rollout/x"]) == 50
    # one event for the scalars of one step: 50 + 2 (and the file's first)
    assert len(new.path.read_bytes()) < len(next((tmp_path / "old").iterdir()).read_bytes())


def _hparams_parts(summary) -> tuple:
    """A hparams summary's fields, its plugin content parsed (a map's entries in any order)."""
    from tensorboard.compat.proto.summary_pb2 import Summary
    from tensorboard.plugins.hparams import plugin_data_pb2

    (value,) = Summary.FromString(summary.SerializeToString()).value    # a copy, changed here
    data = plugin_data_pb2.HParamsPluginData.FromString(value.metadata.plugin_data.content)
    value.metadata.plugin_data.ClearField("content")
    return value, data


def test_hparams_are_the_summaries_of_tensorboards_hparams_plugin(tmp_path):
    from tensorboard.compat.proto.summary_pb2 import Summary
    from tensorboard.plugins.hparams import summary_v2 as hp

    values = {"qlearning.alpha": 0.5, "qlearning.episodes": 2000, "random_start": True,
              "track": "race_city", "off": False, "zero": 0, "empty": "", "ünï": -1e300}
    start = time.time()
    ours = tfevents.hparams_summaries(values, ["rollout/ep_rew_mean", "charts/SPS"], start)
    theirs = [hp.hparams_config_pb([hp.HParam(k) for k in values],
                                   [hp.Metric("rollout/ep_rew_mean"), hp.Metric("charts/SPS")],
                                   time_created_secs=start),
              hp.hparams_pb(values, start_time_secs=start)]
    assert ([_hparams_parts(Summary.FromString(s)) for s in ours]
            == [_hparams_parts(t) for t in theirs])
    assert all(len(s) == len(t.SerializeToString()) for s, t in zip(ours, theirs))
    f = tfevents.EventFile(tmp_path)
    f.summaries(ours)
    f.close()
    content = _scalars(tmp_path)[1].PluginTagToContent("hparams")
    assert set(content) == {tfevents.EXPERIMENT_TAG, tfevents.SESSION_START_TAG}
