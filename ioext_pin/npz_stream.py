"""An uncompressed NPZ written block by block while the data is produced.

:class:`StreamedNpz` lays out an archive that :func:`numpy.load` reads like one of
:func:`numpy.savez`: one stored (not deflated) ``<key>.npy`` member per array, zip64 records,
CRC-32 of every member. The large arrays are declared first with their final shape
(:meth:`~StreamedNpz.reserve`); their rows are then written in order, block by block
(:meth:`~StreamedNpz.write_rows`: one ``pwrite`` per block at the member's place, the CRC
accumulated), so a long run never holds a second copy of its data and never re-reads it to
write the file. Small arrays known only at the end (names, a status, a JSON text) follow at
:meth:`~StreamedNpz.close`, which writes the local headers (with their CRC), the central
directory and the end records. The members keep the order of declaration (as ``np.savez``'s
keywords do).

Each large member's data starts 64-byte aligned in the file (an alignment extra field in its
local header, id ``0xD935`` as written by Android's ``zipalign``), so :meth:`~StreamedNpz.mapped`
returns aligned arrays that map the written file (copy-on-write: the file never changes
through them) instead of a copy in memory.

The file is written where the caller says; atomicity (a temporary name, then a rename) is the
caller's (:func:`ioext_pin.outputs.atomic_target`).
"""

from __future__ import annotations

import io
import mmap
import os
import struct
import time
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["StreamedNpz"]

_ALIGN = 64
_ZIP64 = 0xFFFFFFFF
_VERSION = 45                                    # zip64 (APPNOTE 4.5)
_MADE_BY = (3 << 8) | _VERSION                   # Unix: the mode in the external attributes
_LOCAL = struct.Struct("<IHHHHHIIIHH")           # local file header, before name and extras
_CENTRAL = struct.Struct("<IHHHHHHIIIHHHHHII")   # central directory header
_ZIP64_EXTRA_LOCAL = struct.Struct("<HHQQ")      # sizes
_ZIP64_EXTRA_CENTRAL = struct.Struct("<HHQQQ")   # sizes and the local header's offset
_PAD_EXTRA = struct.Struct("<HHH")               # id 0xD935, size, alignment (then zeros)
_ZIP64_END = struct.Struct("<IQHHIIQQQQ")
_ZIP64_LOCATOR = struct.Struct("<IIQI")
_END = struct.Struct("<IHHHHIIH")


def _npy_header(shape: tuple[int, ...], dtype: np.dtype) -> bytes:
    """The ``.npy`` header (format 1.0, or 2.0 when it does not fit) of a C-ordered array."""
    header = {"descr": np.lib.format.dtype_to_descr(dtype), "fortran_order": False,
              "shape": shape}
    buffer = io.BytesIO()
    try:
        np.lib.format.write_array_header_1_0(buffer, header)
    except ValueError:
        buffer = io.BytesIO()
        np.lib.format.write_array_header_2_0(buffer, header)
    return buffer.getvalue()


def _dos_time() -> tuple[int, int]:
    """The local time as a DOS (time, date) pair, as zip members record it."""
    t = time.localtime()
    return ((t.tm_hour << 11) | (t.tm_min << 5) | (t.tm_sec // 2),
            ((max(t.tm_year, 1980) - 1980) << 9) | (t.tm_mon << 5) | t.tm_mday)


@dataclass
class _Member:
    """One ``.npy`` member: its local header's offset, the alignment padding, the ``.npy``
    header's length, the ``.npy`` content's size, the CRC so far; for a reserved array its
    shape, dtype and the rows written."""

    name: bytes
    offset: int
    padding: int                 # bytes of the alignment extra field (0: none)
    header_size: int
    size: int
    crc: int
    shape: tuple[int, ...] = ()
    dtype: np.dtype = np.dtype(np.float64)
    rows_written: int = 0

    @property
    def row_bytes(self) -> int:
        return int(np.prod(self.shape[1:], dtype=np.int64)) * self.dtype.itemsize

    @property
    def local_size(self) -> int:
        """Bytes of the local header with its name and extra fields."""
        return _LOCAL.size + len(self.name) + _ZIP64_EXTRA_LOCAL.size + self.padding

    @property
    def data_offset(self) -> int:
        return self.offset + self.local_size + self.header_size

    @property
    def end(self) -> int:
        return self.offset + self.local_size + self.size


class StreamedNpz:
    """An uncompressed NPZ at ``path`` (created; an existing file is an error) written while
    its arrays are produced (module docstring): :meth:`reserve` the large arrays, fill them
    with :meth:`write_rows`, optionally :meth:`mapped`, then :meth:`close` with the small
    ones; :meth:`abort` closes without finishing (the caller removes the file)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_EXCL
                           | getattr(os, "O_CLOEXEC", 0) | getattr(os, "O_BINARY", 0), 0o666)
        self._members: list[_Member] = []
        self._by_key: dict[str, _Member] = {}
        self._end = 0
        self._time, self._date = _dos_time()

    def _add(self, key: str, content: bytes, size: int, align: bool) -> _Member:
        """A member ``key`` whose ``.npy`` content starts with ``content`` (the header, or all
        of it) and has ``size`` bytes, placed after the last one."""
        if key in self._by_key:
            raise ValueError(f"array {key!r} is already in the archive")
        name = f"{key}.npy".encode()
        padding = 0
        if align:                # the data (after the npy header, a multiple of 64) aligned
            start = self._end + _LOCAL.size + len(name) + _ZIP64_EXTRA_LOCAL.size
            padding = _PAD_EXTRA.size + (-(start + _PAD_EXTRA.size)) % _ALIGN
        member = _Member(name, self._end, padding, len(content), size, zlib.crc32(content))
        self._members.append(member)
        self._by_key[key] = member
        self._end = member.end
        self._pwrite(content, member.offset + member.local_size)
        return member

    def reserve(self, key: str, shape: tuple[int, ...], dtype: np.dtype | type = np.float64
                ) -> None:
        """Declare the large array ``key`` of ``shape`` (rows first) and ``dtype``; its rows
        follow through :meth:`write_rows`. Only before :meth:`close`'s small arrays."""
        shape = tuple(int(s) for s in shape)
        dtype = np.dtype(dtype)
        header = _npy_header(shape, dtype)
        rows = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
        member = self._add(key, header, len(header) + rows, align=True)
        member.shape, member.dtype = shape, dtype

    def write_rows(self, key: str, start: int, rows: np.ndarray) -> None:
        """Write ``rows`` (any layout; the dtype and trailing shape of the reservation) as rows
        ``start ..`` of ``key``; blocks come in order, from row 0, without gaps."""
        member = self._by_key[key]
        if start != member.rows_written:
            raise ValueError(f"{key}: rows written in order: expected row "
                             f"{member.rows_written}, got {start}")
        if rows.shape[1:] != member.shape[1:] or rows.dtype != member.dtype:
            raise ValueError(f"{key}: a block of shape {rows.shape} {rows.dtype}, expected "
                             f"(n, {', '.join(map(str, member.shape[1:]))}) {member.dtype}")
        if start + len(rows) > member.shape[0]:
            raise ValueError(f"{key}: rows beyond the reserved {member.shape[0]}")
        data = np.ascontiguousarray(rows).reshape(-1).view(np.uint8).data
        member.crc = zlib.crc32(data, member.crc)
        self._pwrite(data, member.data_offset + start * member.row_bytes)
        member.rows_written = start + len(rows)

    def _unfinished(self) -> list[str]:
        return [m.name.decode()[:-4] for m in self._members
                if m.shape and m.rows_written < m.shape[0]]

    def mapped(self) -> dict[str, np.ndarray]:
        """The reserved arrays as the file holds them (rows not yet written read as zeros):
        copy-on-write mappings of it (writing to them changes memory, not the file)."""
        size = max((m.end for m in self._members), default=0)
        if size == 0:
            return {}
        if self._fd >= 0 and os.fstat(self._fd).st_size < size:
            os.ftruncate(self._fd, size)         # no page of the mapping beyond the end
        with open(self.path, "rb") as handle:
            view = mmap.mmap(handle.fileno(), size, access=mmap.ACCESS_COPY)
        return {m.name.decode()[:-4]: np.ndarray(m.shape, m.dtype, buffer=view,
                                                  offset=m.data_offset)
                for m in self._members if m.shape}

    def close(self, small: dict[str, np.ndarray] | None = None) -> Path:
        """Append the ``small`` arrays (written whole), then the headers, the central
        directory and the end records; returns the path. Every reserved row must be written."""
        missing = self._unfinished()
        if missing:
            raise ValueError(f"rows missing from {', '.join(missing)}")
        for key, array in (small or {}).items():
            array = np.asanyarray(array)
            buffer = io.BytesIO()
            np.lib.format.write_array(buffer, array, allow_pickle=False)
            content = buffer.getvalue()
            self._add(key, content, len(content), align=False)
        for member in self._members:
            self._pwrite(self._local_header(member), member.offset)
        directory = b"".join(self._central_header(m) for m in self._members)
        start = self._end
        count = len(self._members)
        end64 = start + len(directory)
        tail = (_ZIP64_END.pack(0x06064B50, _ZIP64_END.size - 12, _VERSION, _VERSION, 0, 0,
                                count, count, len(directory), start)
                + _ZIP64_LOCATOR.pack(0x07064B50, 0, end64, 1)
                + _END.pack(0x06054B50, 0, 0, min(count, 0xFFFF), min(count, 0xFFFF),
                            min(len(directory), _ZIP64), min(start, _ZIP64), 0))
        self._pwrite(directory + tail, start)
        os.close(self._fd)
        self._fd = -1
        return self.path

    def abort(self) -> None:
        """Close the file unfinished (not a readable archive; the caller removes it)."""
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1

    def _pwrite(self, data: bytes | memoryview, offset: int) -> None:
        """Write all of ``data`` at ``offset`` (``os.pwrite``; seek and write without it)."""
        view = memoryview(data)
        while view:
            if hasattr(os, "pwrite"):
                written = os.pwrite(self._fd, view, offset)
            else:                                    # Windows
                os.lseek(self._fd, offset, os.SEEK_SET)
                written = os.write(self._fd, view)
            view, offset = view[written:], offset + written

    def _local_header(self, m: _Member) -> bytes:
        extras = _ZIP64_EXTRA_LOCAL.pack(1, 16, m.size, m.size)
        if m.padding:
            extras += (_PAD_EXTRA.pack(0xD935, m.padding - 4, _ALIGN)
                       + bytes(m.padding - _PAD_EXTRA.size))
        return _LOCAL.pack(0x04034B50, _VERSION, 0, 0, self._time, self._date, m.crc, _ZIP64,
                           _ZIP64, len(m.name), len(extras)) + m.name + extras

    def _central_header(self, m: _Member) -> bytes:
        extra = _ZIP64_EXTRA_CENTRAL.pack(1, 24, m.size, m.size, m.offset)
        return _CENTRAL.pack(0x02014B50, _MADE_BY, _VERSION, 0, 0, self._time, self._date,
                             m.crc, _ZIP64, _ZIP64, len(m.name), len(extra), 0, 0, 0,
                             0o100644 << 16, _ZIP64) + m.name + extra
