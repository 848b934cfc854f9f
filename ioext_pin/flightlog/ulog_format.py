"""Writing the ULog binary format (PX4's self-describing log format, file version 1).

pyulog 1.3 reads ULog files and its ``ULog.write_ulog`` re-serialises a log it has *parsed*; it
has no public way to build a log from data, so the tool writes the format itself, following
PX4's specification (``dev_log/ulog_file_format``), and every test reads the result back with
pyulog. Layout written:

- header: magic ``"ULog" 0x01 0x12 0x35``, version byte 1, ``uint64`` start time (us);
- definitions: the flag-bits message ``'B'`` (all flags zero, no appended data), one format
  message ``'F'`` per topic (``name:type field;...``), information messages ``'I'``
  (``char[n] key`` = value) and parameters ``'P'`` (``float`` / ``int32_t``);
- data: one subscription ``'A'`` (multi id 0) per topic, then the data messages ``'D'`` of all
  topics merged in timestamp order.

Every message starts with ``uint16 msg_size`` (bytes after the 3-byte header) and ``uint8
msg_type``; all values are little endian, fields packed without padding. Each topic's first
field is ``uint64_t timestamp`` (us), as PX4 requires.
"""

from __future__ import annotations

import struct
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ioext_pin.outputs import write_atomic

__all__ = ["Topic", "write_ulog_file", "ULOG_TYPES"]

MAGIC = b"ULog\x01\x12\x35"
#: ULog field types the writer supports -> numpy little-endian dtype.
ULOG_TYPES = {"uint64_t": "<u8", "uint32_t": "<u4", "uint16_t": "<u2", "uint8_t": "u1",
              "int32_t": "<i4", "int16_t": "<i2", "int8_t": "i1", "float": "<f4",
              "double": "<f8", "bool": "u1"}


@dataclass(frozen=True)
class Topic:
    """One logged topic: its fields and its samples.

    Attributes
    ----------
    name : topic (message format) name, e.g. ``"vehicle_attitude"``.
    fields : ``(type, name, size)`` per field after ``timestamp``; ``size`` 0 is a scalar,
        ``n > 0`` an array ``type[n]``; types are keys of :data:`ULOG_TYPES`.
    timestamp : (N,) sample times (us since boot).
    values : field name -> (N,) or (N, size) values (cast to the field type on writing).
    """

    name: str
    fields: tuple[tuple[str, str, int], ...]
    timestamp: np.ndarray
    values: Mapping[str, np.ndarray]

    def format_message(self) -> bytes:
        text = "".join(f"{t}[{n}] {name};" if n else f"{t} {name};"
                       for t, name, n in (("uint64_t", "timestamp", 0),) + self.fields)
        return f"{self.name}:{text}".encode()

    def data_messages(self, msg_id: int) -> np.ndarray:
        """(N, bytes) rows, each one complete ``'D'`` message."""
        layout: list[tuple[str, str] | tuple[str, str, tuple[int]]] = [
            ("size", "<u2"), ("type", "u1"), ("msg_id", "<u2"), ("timestamp", "<u8")]
        layout += [(name, ULOG_TYPES[t], (n,)) if n else (name, ULOG_TYPES[t])
                   for t, name, n in self.fields]
        dtype = np.dtype(layout)
        rows = np.zeros(len(self.timestamp), dtype)
        rows["size"], rows["type"], rows["msg_id"] = dtype.itemsize - 3, ord("D"), msg_id
        rows["timestamp"] = self.timestamp
        for _, name, _ in self.fields:
            rows[name] = self.values[name]
        return rows.view(np.uint8).reshape(len(rows), dtype.itemsize)


def _message(kind: str, payload: bytes) -> bytes:
    return struct.pack("<HB", len(payload), ord(kind)) + payload


def _key_value(key: str, value: bytes) -> bytes:
    key_bytes = key.encode()
    return struct.pack("<B", len(key_bytes)) + key_bytes + value


def write_ulog_file(path: str | Path, topics: Sequence[Topic], *, info: Mapping[str, str],
                    parameters: Mapping[str, float | int], start_us: int = 0) -> Path:
    """Write ``topics`` as a ULog file.

    Parameters
    ----------
    path : output file (``.ulg``).
    topics : the topics, each logged as multi-instance 0 with message id = its index.
    info : information messages (``char[n]`` strings, e.g. ``sys_name``).
    parameters : PX4-style parameters; ``int`` is written as ``int32_t``, ``float`` as ``float``.
    start_us : logging start time in the header (us).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    parts = [MAGIC, struct.pack("<BQ", 1, int(start_us)),
             _message("B", bytes(16) + struct.pack("<3Q", 0, 0, 0))]
    parts += [_message("F", topic.format_message()) for topic in topics]
    for key, text in info.items():
        encoded = str(text).encode()
        parts.append(_message("I", _key_value(f"char[{len(encoded)}] {key}", encoded)))
    for key, value in parameters.items():
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.number)):
            raise TypeError(f"parameter {key}: expected int or float, got {value!r}")
        packed = (("int32_t", struct.pack("<i", int(value))) if isinstance(value, (int, np.integer))
                  else ("float", struct.pack("<f", float(value))))
        parts.append(_message("P", _key_value(f"{packed[0]} {key}", packed[1])))
    for msg_id, topic in enumerate(topics):
        parts.append(_message("A", struct.pack("<BH", 0, msg_id) + topic.name.encode()))
    rows = [topic.data_messages(i) for i, topic in enumerate(topics)]
    stamps = np.concatenate([np.asarray(t.timestamp, np.uint64) for t in topics])
    which = np.concatenate([np.full(len(t.timestamp), i) for i, t in enumerate(topics)])
    index = np.concatenate([np.arange(len(t.timestamp)) for t in topics])
    order = np.lexsort((which, stamps))          # time order, ties by topic (stable)
    parts += [rows[which[k]][index[k]].tobytes() for k in order]
    write_atomic(path, b"".join(parts))
    return path
