"""DV's stream format, hand-written: the IOHE header, EVTS event packets and FRME frame packets.

Reconstructed from dv-processing 2.0.4's own output (see ``/work/shared/docs/dv-processing-notes.md``):

* header: ``u32 length`` + a flatbuffer with file identifier ``IOHE`` holding ``compression`` (int32,
  0 = none), ``dataTablePosition`` (int64, −1: none) and ``infoNode`` (an XML description of the
  streams: ``typeIdentifier``, ``sizeX``, ``sizeY``, ``source`` = camera name);
* each packet: ``int32 stream id`` + ``u32 size`` + a size-prefixed flatbuffer (``EVTS``: a vector of
  16-byte Event structs, which are exactly dv's numpy rows; ``FRME``: a Frame table).

The same bytes, prefixed with ``#!AER-DAT4.0\\r\\n``, are an AEDAT4 file that ``MonoCameraRecording``
reads.  A tiny flatbuffers builder (back-to-front, the library's alignment rules) makes the
flatbuffers so that the bytes equal dv's ``NetworkWriter``'s (checked by a test).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

__all__ = ["AEDAT4_MAGIC", "StreamInfo", "header_bytes", "event_packet", "frame_packet", "Aedat4Writer",
           "events_to_bytes"]

AEDAT4_MAGIC = b"#!AER-DAT4.0\r\n"
_EVENT_ROW = np.dtype({"names": ["timestamp", "x", "y", "polarity"], "formats": ["<i8", "<i2", "<i2", "i1"],
                       "offsets": [0, 8, 10, 12], "itemsize": 16})


class _Builder:
    """Minimal flatbuffers builder: the buffer grows towards the front, offsets count from the end."""

    def __init__(self) -> None:
        self.buf = bytearray()
        self.minalign = 1
        self._fields: dict[int, int] = {}
        self._table_start = 0

    @property
    def offset(self) -> int:
        return len(self.buf)

    def _prepend(self, b: bytes) -> None:
        self.buf[0:0] = b

    def prep(self, size: int, additional: int) -> None:
        self.minalign = max(self.minalign, size)
        pad = (-(len(self.buf) + additional)) % size
        if pad:
            self._prepend(bytes(pad))

    def string(self, s: bytes) -> int:
        self.prep(4, len(s) + 1)
        self._prepend(s + b"\0")
        self._prepend(struct.pack("<I", len(s)))
        return self.offset

    def vector(self, data: bytes, n: int, elem_align: int) -> int:
        self.prep(4, len(data))
        self.prep(elem_align, len(data))
        self._prepend(data)
        self._prepend(struct.pack("<I", n))  # aligned already (4 | elem_align)
        return self.offset

    def start_table(self) -> None:
        self._fields = {}
        self._table_start = self.offset

    def scalar(self, slot: int, fmt: str, value) -> None:
        size = struct.calcsize(fmt)
        self.prep(size, 0)
        self._prepend(struct.pack(fmt, value))
        self._fields[slot] = self.offset

    def uoffset(self, slot: int, target: int) -> None:
        self.prep(4, 0)
        self._prepend(struct.pack("<I", self.offset + 4 - target))
        self._fields[slot] = self.offset

    def end_table(self) -> int:
        self.prep(4, 0)
        self._prepend(b"\0\0\0\0")
        obj = self.offset
        n = max(self._fields) + 1 if self._fields else 0
        slots = [obj - self._fields[k] if k in self._fields else 0 for k in range(n)]
        vt = struct.pack("<HH", 4 + 2 * n, obj - self._table_start) + struct.pack(f"<{n}H", *slots)
        self._prepend(vt)
        vt_off = self.offset
        pos = len(self.buf) - obj
        self.buf[pos:pos + 4] = struct.pack("<i", vt_off - obj)
        return obj

    def finish(self, root: int, ident: bytes, size_prefix: bool) -> bytes:
        self.prep(self.minalign, 8 + (4 if size_prefix else 0))
        self._prepend(ident)
        self.prep(4, 0)
        self._prepend(struct.pack("<I", self.offset + 4 - root))
        if size_prefix:
            self._prepend(struct.pack("<I", len(self.buf)))
        return bytes(self.buf)


@dataclass(frozen=True)
class StreamInfo:
    """One output stream of the header: id, name, type (EVTS / FRME), resolution, camera name."""

    stream_id: int
    name: str
    type_identifier: str
    size: tuple[int, int]
    source: str
    module: str = "dv-processing"
    description: str | None = None


def _xml(streams: list[StreamInfo]) -> bytes:
    lines = ['<dv version="2.0">', '    <node name="outInfo" path="/outInfo/">']
    for s in streams:
        p = f"/outInfo/{s.stream_id}/"
        lines.append(f'        <node name="{s.stream_id}" path="{p}">')
        lines.append('            <attr key="compression" type="string">NONE</attr>')
        lines.append(f'            <attr key="originalModuleName" type="string">{s.module}</attr>')
        lines.append(f'            <attr key="originalOutputName" type="string">{s.name}</attr>')
        if s.description is not None:
            lines.append(f'            <attr key="typeDescription" type="string">{s.description}</attr>')
        lines.append(f'            <attr key="typeIdentifier" type="string">{s.type_identifier}</attr>')
        lines.append(f'            <node name="info" path="{p}info/">')
        lines.append(f'                <attr key="sizeX" type="int">{int(s.size[0])}</attr>')
        lines.append(f'                <attr key="sizeY" type="int">{int(s.size[1])}</attr>')
        lines.append(f'                <attr key="source" type="string">{s.source}</attr>')
        lines.append("            </node>")
        lines.append("        </node>")
    lines += ["    </node>", "</dv>", ""]
    return "\n".join(lines).encode()


def header_bytes(streams: list[StreamInfo]) -> bytes:
    """The IOHE header as sent on connect (u32 length + flatbuffer)."""
    b = _Builder()
    info = b.string(_xml(streams))
    b.start_table()
    b.scalar(1, "<q", -1)  # dataTablePosition: none
    b.uoffset(2, info)
    b.scalar(0, "<i", 0)  # compression NONE
    root = b.end_table()
    return b.finish(root, b"IOHE", size_prefix=True)  # dv's u32 length is the flatbuffer's size prefix


def events_to_bytes(events: NDArray) -> bytes:
    """Events (any structured array with timestamp, x, y, polarity) as 16-byte Event structs."""
    rows = np.zeros(len(events), dtype=_EVENT_ROW)
    for k in ("timestamp", "x", "y", "polarity"):
        rows[k] = events[k]
    return rows.tobytes()


def event_packet(events: NDArray, stream_id: int = 0) -> bytes:
    """One EVTS packet: int32 stream id + u32 size + size-prefixed flatbuffer (layout is fixed)."""
    data = events_to_bytes(events)
    n = len(events)
    # Fixed layout of dv's EventPacket flatbuffer: [size][root=16][EVTS][pad 2][vtable 6][table 8][len][structs]
    fb = (struct.pack("<II4s", 28 + 16 * n, 16, b"EVTS") + b"\0\0" + struct.pack("<HHH", 6, 8, 4)
          + struct.pack("<iI", 6, 4) + struct.pack("<I", n) + data)
    return struct.pack("<iI", stream_id, len(fb)) + fb


def frame_packet(timestamp_us: int, exposure_us: int, image: NDArray[np.uint8], stream_id: int = 1) -> bytes:
    """One FRME packet (grey frame): the fields dv's writer sets (timestamps, exposure, size, pixels)."""
    img = np.ascontiguousarray(image, dtype=np.uint8)
    h, w = img.shape
    b = _Builder()
    pix = b.vector(img.tobytes(), img.size, 1)
    b.start_table()
    b.scalar(11, "<q", int(exposure_us))  # exposure
    b.scalar(4, "<q", int(timestamp_us + exposure_us))  # timestampEndOfExposure
    b.scalar(3, "<q", int(timestamp_us))  # timestampStartOfExposure
    b.scalar(0, "<q", int(timestamp_us))  # timestamp
    b.uoffset(10, pix)
    b.scalar(7, "<h", h)
    b.scalar(6, "<h", w)
    root = b.end_table()
    fb = b.finish(root, b"FRME", size_prefix=True)
    return struct.pack("<iI", stream_id, len(fb)) + fb


class Aedat4Writer:
    """Writes an AEDAT4 file (events on stream 0, optional frames on stream 1) without compression.

    The file has no data table (``dataTablePosition`` −1); dv's reader scans the packets.  A file cut
    short (killed writer) stays readable up to its last whole packet.
    """

    def __init__(self, path: str | Path, camera_name: str, resolution: tuple[int, int], frames: bool = False,
                 max_packet_events: int = 10_000) -> None:
        self.path = Path(path)
        self.max_packet_events = max_packet_events
        streams = [StreamInfo(0, "events", "EVTS", resolution, camera_name, "MonoCameraWriter",
                              "Custom data type output.")]
        if frames:
            streams.append(StreamInfo(1, "frames", "FRME", resolution, camera_name, "MonoCameraWriter",
                                      "Custom data type output."))
        self._f = open(self.path, "wb")
        self._f.write(AEDAT4_MAGIC + header_bytes(streams))
        self._frames = frames

    def write_events(self, events: NDArray) -> None:
        for k in range(0, len(events), self.max_packet_events):
            self._f.write(event_packet(events[k:k + self.max_packet_events], 0))

    def write_frame(self, timestamp_us: int, exposure_us: int, image: NDArray[np.uint8]) -> None:
        if not self._frames:
            raise ValueError(f"{self.path}: this AEDAT4 writer was opened without a frame stream")
        self._f.write(frame_packet(timestamp_us, exposure_us, image, 1))

    def flush(self) -> None:
        self._f.flush()

    def close(self) -> None:
        if not self._f.closed:
            self._f.close()

    def __enter__(self) -> "Aedat4Writer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
