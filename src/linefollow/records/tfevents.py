"""TensorBoard's event file, written directly: TFRecord framing around ``Event`` protobufs.

tensorboard's own ``EventFileWriter`` hands every event to a thread through a queue and frames
it with a pure-Python CRC32C: 2000 Q-learning episodes (14,000 scalars) took 1.6-3.4 s of a 3 s
``train``. Here the scalars of one step share one ``Event`` (one ``Summary`` with a value per
tag, which TensorBoard reads as the same scalars), encoded here in protobuf's wire format (the
bytes of its ``SerializeToString``, without building its objects), and a batch of records is
framed at once, the CRC32C computed over all records together with numpy.

A TFRecord is: uint64 length, uint32 masked CRC32C of the length's 8 bytes, the data, uint32
masked CRC32C of the data (all little-endian). The hyperparameters are the two summaries
tensorboard's ``hparams.summary_v2`` builds, encoded here too (that module imports tensorboard's
TensorFlow stub, half a second; protobuf itself 20-30 ms).
"""

from __future__ import annotations

import hashlib
import itertools
import json
import os
import socket
import struct
import time
from pathlib import Path

import numpy as np

CRC32C_POLY = 0x82F63B78     # CRC-32C (Castagnoli), bit-reflected
CRC_MASK_DELTA = 0xA282EAD8  # TFRecord's masked CRC: rotate right by 15, add this
FILE_VERSION = "brain.Event:2"
WRITER_NAME = "linefollow.records.tfevents"
HPARAMS_PLUGIN = "hparams"   # tensorboard.plugins.hparams.metadata's names
EXPERIMENT_TAG = "_hparams_/experiment"
SESSION_START_TAG = "_hparams_/session_start_info"

_uid = itertools.count()     # tensorboard's file names end in a per-process counter too


def _crc_table() -> np.ndarray:
    table = np.arange(256, dtype=np.uint32)
    for _ in range(8):
        table = np.where(table & 1, (table >> 1) ^ np.uint32(CRC32C_POLY), table >> 1)
    return table.astype(np.uint32)


_TABLE = _crc_table()


def masked_crc32c(records: list[bytes]) -> np.ndarray:
    """The masked CRC32C of each record, computed for all of them a byte column at a time."""
    lengths = np.fromiter((len(r) for r in records), dtype=np.int64, count=len(records))
    width = int(lengths.max()) if len(records) else 0
    padded = np.zeros((len(records), width), dtype=np.uint8)
    flat = np.frombuffer(b"".join(records), dtype=np.uint8)
    padded[np.arange(width) < lengths[:, None]] = flat   # row-major: each record's bytes in order
    crc = np.full(len(records), 0xFFFFFFFF, dtype=np.uint32)
    for j in range(width):
        stepped = _TABLE[(crc ^ padded[:, j]) & 0xFF] ^ (crc >> 8)
        crc = np.where(lengths > j, stepped, crc)
    crc ^= np.uint32(0xFFFFFFFF)
    rotated = (crc >> 15) | (crc << 17)
    return (rotated.astype(np.uint64) + CRC_MASK_DELTA).astype(np.uint32)


def frame(records: list[bytes]) -> bytes:
    """The TFRecord framing of each record, concatenated."""
    if not records:
        return b""
    lengths = np.array([len(r) for r in records], dtype="<u8")
    heads = [h.tobytes() for h in lengths]
    head_crc = masked_crc32c(heads).astype("<u4")
    data_crc = masked_crc32c(records).astype("<u4")
    return b"".join(h + hc.tobytes() + r + dc.tobytes()
                    for h, hc, r, dc in zip(heads, head_crc, records, data_crc))


# Protobuf's wire format of the messages written by hand (tensorboard's event.proto and
# summary.proto): a field's key is (number << 3) | wire type (0 varint, 1 fixed 64-bit,
# 2 length-delimited, 5 fixed 32-bit).
_WALL_TIME = b"\x09"        # Event.wall_time, double
_STEP = b"\x10"             # Event.step, int64
_FILE_VERSION = b"\x1a"     # Event.file_version, string
_SUMMARY = b"\x2a"          # Event.summary, Summary
_SOURCE = b"\x52"           # Event.source_metadata, SourceMetadata (its writer: field 1)
_VALUE = b"\x0a"            # Summary.value, repeated Value
_TAG = b"\x0a"              # Value.tag, string
_SIMPLE_VALUE = b"\x15"     # Value.simple_value, float
_DOUBLE = struct.Struct("<d")


def _varint(n: int) -> bytes:
    """A base-128 varint; a negative int64 as its 64-bit two's complement (10 bytes)."""
    n &= (1 << 64) - 1
    out = bytearray()
    while n >= 0x80:
        out.append((n & 0x7F) | 0x80)
        n >>= 7
    out.append(n)
    return bytes(out)


def _field(key: bytes, data: bytes) -> bytes:
    """A length-delimited field."""
    return key + _varint(len(data)) + data


def _text(key: bytes, text: str) -> bytes:
    """A string field."""
    return _field(key, text.encode("utf-8"))


def _double(key: bytes, x: float) -> bytes:
    """A double field, left out at 0 as proto3 does."""
    w = _DOUBLE.pack(x)
    return b"" if w == bytes(8) else key + w


def _event_head(wall: float, step: int) -> bytes:
    """An Event's wall_time and step, each left out at its default (zero), as proto3 does."""
    return _double(_WALL_TIME, wall) + (_STEP + _varint(step) if step else b"")


def first_event(wall: float) -> bytes:
    """The event every file starts with: the file version and who wrote it."""
    return (_event_head(wall, 0) + _text(_FILE_VERSION, FILE_VERSION)
            + _field(_SOURCE, _text(b"\x0a", WRITER_NAME)))


def scalar_events(scalars: list[tuple[str, float, int, float]]) -> list[bytes]:
    """Serialised ``Event``s of ``(tag, value, step, wall_time)``: consecutive scalars of the
    same step and wall time share one event. The bytes protobuf's ``SerializeToString`` gives
    (``tests/test_tfevents.py``), made without its objects: 14,000 scalars in 12 ms, not 30."""
    with np.errstate(over="ignore"):    # beyond float32: inf, as protobuf's float field
        values = np.array([s[1] for s in scalars], dtype=np.float64).astype("<f4").tobytes()
    heads: dict[str, bytes] = {}        # a tag's Value up to its float
    out = []
    i = 0
    for (step, wall), group in itertools.groupby(scalars, key=lambda s: (s[2], s[3])):
        parts = []
        for tag, _, _, _ in group:
            head = heads.get(tag)
            if head is None:
                inner = _text(_TAG, tag) + _SIMPLE_VALUE
                head = heads[tag] = _VALUE + _varint(len(inner) + 4) + inner
            parts.append(head + values[4 * i:4 * i + 4])
            i += 1
        out.append(_event_head(float(wall), int(step)) + _field(_SUMMARY, b"".join(parts)))
    return out


# The hparams plugin's messages (tensorboard's summary.proto, tensor.proto, the plugin's
# api.proto and plugin_data.proto, google.protobuf.Value): their field keys
_SUMMARY_VALUE_METADATA = b"\x4a"     # Summary.Value.metadata (9)
_SUMMARY_VALUE_TENSOR = b"\x42"       # Summary.Value.tensor (8)
_METADATA_PLUGIN_DATA = b"\x0a"       # SummaryMetadata.plugin_data (1)
_PLUGIN_NAME, _PLUGIN_CONTENT = b"\x0a", b"\x12"  # PluginData.plugin_name (1), content (2)
_DT_FLOAT_TENSOR = b"\x08\x01" + _field(b"\x12", _field(b"\x12", b""))
# TensorProto{dtype DT_FLOAT, tensor_shape {dim [{}]}}: summary_v2's empty tensor
_EXPERIMENT, _SESSION_START = b"\x12", b"\x1a"    # HParamsPluginData (2, 3)
_TIME_CREATED, _HPARAM_INFO, _METRIC_INFO = b"\x19", b"\x22", b"\x2a"   # Experiment (3, 4, 5)
_NAME = b"\x0a"                      # HParamInfo.name, MetricInfo.name (1)
_METRIC_TAG = b"\x12"                # MetricName.tag (2)
_HPARAMS, _GROUP, _START_TIME = b"\x0a", b"\x22", b"\x29"  # SessionStartInfo (1, 4, 5)
_NUMBER, _STRING, _BOOL = b"\x11", b"\x1a", b"\x20"      # google.protobuf.Value (2, 3, 4)


def _plugin_summary(tag: str, content: bytes) -> bytes:
    """A ``Summary`` holding the hparams plugin's data, as ``summary_v2._summary_pb`` makes it."""
    meta = _field(_METADATA_PLUGIN_DATA, _text(_PLUGIN_NAME, HPARAMS_PLUGIN)
                  + _field(_PLUGIN_CONTENT, content))
    value = (_text(_TAG, tag) + _field(_SUMMARY_VALUE_TENSOR, _DT_FLOAT_TENSOR)
             + _field(_SUMMARY_VALUE_METADATA, meta))
    return _field(_VALUE, value)


def _hparam_value(value) -> bytes:
    """A ``google.protobuf.Value``: bool, str, else a number."""
    if isinstance(value, bool):
        return _BOOL + _varint(int(value))
    if isinstance(value, str):
        return _text(_STRING, value)
    return _NUMBER + _DOUBLE.pack(float(value))


def hparams_summaries(hparams: dict, metrics: list[str], start: float) -> list[bytes]:
    """The experiment (names of the hyperparameters and metrics) and the session start (their
    values) summaries, serialised: the messages ``hparams_config_pb`` and ``hparams_pb`` of
    ``summary_v2`` make (``tests/test_tfevents.py``), without importing protobuf.
    ``hparams`` values are bool, int, float or str."""
    experiment = (_double(_TIME_CREATED, start)
                  + b"".join(_field(_HPARAM_INFO, _text(_NAME, k)) for k in hparams)
                  + b"".join(_field(_METRIC_INFO, _field(_NAME, _text(_METRIC_TAG, m)))
                             for m in metrics))
    group = hashlib.sha256(json.dumps(hparams, sort_keys=True, separators=(",", ":"))
                           .encode("utf-8")).hexdigest()
    entries = b"".join(_field(_HPARAMS, _text(b"\x0a", name)
                              + _field(b"\x12", _hparam_value(hparams[name])))
                       for name in sorted(hparams))      # map entries {key 1, value 2}
    session = entries + _text(_GROUP, group) + _double(_START_TIME, start)
    return [_plugin_summary(EXPERIMENT_TAG, _field(_EXPERIMENT, experiment)),
            _plugin_summary(SESSION_START_TAG, _field(_SESSION_START, session))]


class EventFile:
    """One event file in ``folder``, named as tensorboard names its own."""

    def __init__(self, folder: Path):
        folder.mkdir(parents=True, exist_ok=True)
        name = "events.out.tfevents.%010d.%s.%s.%s" % (time.time(), socket.gethostname(),
                                                       os.getpid(), next(_uid))
        self.path = folder / name
        self._file = open(self.path, "wb")   # noqa: SIM115 (closed in close())
        self.write([first_event(time.time())])

    def write(self, events: list[bytes]) -> None:
        """Append serialised ``Event``s and flush them to the file."""
        self._file.write(frame(events))
        self._file.flush()

    def summaries(self, summaries: list[bytes], step: int = 0) -> None:
        """Append one event per serialised ``Summary`` at ``step``."""
        self.write([_event_head(time.time(), step) + _field(_SUMMARY, s) for s in summaries])

    def close(self) -> None:
        self._file.close()
