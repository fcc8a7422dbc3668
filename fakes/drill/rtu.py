"""Modbus RTU slave framing on a pty: CRC-16, request parsing, exception answers.

A frame ends when its expected length for the function code is complete and its CRC checks, or at a silent
interval of t3.5 (1.75 ms above 19200 baud, as the spec fixes it); a frame with a bad CRC is dropped
without an answer, as a real slave does, and counted.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field

__all__ = ["crc16", "with_crc", "expected_request_length", "RtuCounters", "SILENT_INTERVAL_S"]

SILENT_INTERVAL_S = 0.00175


def crc16(data: bytes) -> int:
    """Modbus CRC-16 (polynomial 0xA001 reflected, initial value 0xFFFF)."""
    crc = 0xFFFF
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = (crc >> 1) ^ 0xA001 if crc & 1 else crc >> 1
    return crc


def with_crc(pdu: bytes) -> bytes:
    return pdu + struct.pack("<H", crc16(pdu))


def crc_ok(frame: bytes) -> bool:
    return len(frame) >= 4 and crc16(frame[:-2]) == struct.unpack("<H", frame[-2:])[0]


def expected_request_length(buf: bytes) -> int | None:
    """Length of the request at the start of ``buf`` from its function code, or None (unknown yet)."""
    if len(buf) < 2:
        return None
    fc = buf[1]
    if fc in (3, 4, 6):
        return 8
    if fc == 16:
        return None if len(buf) < 7 else 9 + buf[6]
    return None


@dataclass
class RtuCounters:
    frames_ok: int = 0
    bad_crc: int = 0
    too_short: int = 0
    other_address: int = 0
    exceptions: int = 0
    responses: int = 0
    corrupted_responses: int = 0
    garbage_sent: int = 0
    extra: dict[str, int] = field(default_factory=dict)
