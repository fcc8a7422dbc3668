"""DV's stream format: our bytes equal dv's NetworkWriter's; our AEDAT4 files read back through dv."""

from __future__ import annotations

import socket
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from fakes.davis.server import RecordingSource, synthetic_events
from fakes.davis.simulator import EVENT_DTYPE
from fakes.davis.wire import Aedat4Writer, StreamInfo, event_packet, header_bytes

WRITER = textwrap.dedent("""
    import sys, time, numpy as np, dv_processing as dv
    port, path = int(sys.argv[1]), sys.argv[2]
    batches = np.load(path, allow_pickle=True)
    stream = dv.io.Stream.EventStream(0, "events", "DAVIS346_00000499", (346, 260))
    w = dv.io.NetworkWriter("127.0.0.1", port, stream)
    print("listening", flush=True)
    while w.getClientCount() == 0:
        time.sleep(0.005)
    for b in batches:
        st = dv.EventStore()
        for e in b:
            st.push_back(int(e["timestamp"]), int(e["x"]), int(e["y"]), bool(e["polarity"]))
        w.writeEvents(st)
    print("written", flush=True)
    time.sleep(60)  # deleting a writer with a client connected hangs: the test kills us
""")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _read_until(sock: socket.socket, n_bytes: int, timeout: float = 10.0) -> bytes:
    data = b""
    deadline = time.monotonic() + timeout
    sock.settimeout(0.2)
    while len(data) < n_bytes and time.monotonic() < deadline:
        try:
            chunk = sock.recv(1 << 20)
        except socket.timeout:
            continue
        if not chunk:
            break
        data += chunk
    return data


def _dv_writer_bytes(batches: list[np.ndarray], tmp_path, expected_len: int) -> bytes:
    path = tmp_path / "batches.npy"
    arr = np.empty(len(batches), dtype=object)
    arr[:] = batches
    np.save(path, arr, allow_pickle=True)
    port = _free_port()
    proc = subprocess.Popen([sys.executable, "-c", WRITER, str(port), str(path)], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "listening"
        sock = None
        deadline = time.monotonic() + 10
        while sock is None and time.monotonic() < deadline:
            try:
                sock = socket.create_connection(("127.0.0.1", port), timeout=1.0)
            except ConnectionRefusedError:
                time.sleep(0.02)
        assert sock is not None, "dv NetworkWriter did not accept"
        with sock:
            return _read_until(sock, expected_len)
    finally:
        proc.kill()
        proc.wait(timeout=10)


def _events(n: int, seed: int, t0: int) -> np.ndarray:
    ev = synthetic_events(1e6, n / 1e6, t0_us=t0, seed=seed)[:n]
    return ev


def test_header_and_packets_equal_dv_network_writer(tmp_path):
    batches = [_events(5, 1, 1000), _events(1, 2, 10_000), _events(3000, 3, 20_000)]
    ours = header_bytes([StreamInfo(0, "events", "EVTS", (346, 260), "DAVIS346_00000499")])
    ours += b"".join(event_packet(b) for b in batches)
    theirs = _dv_writer_bytes(batches, tmp_path, len(ours))
    assert len(theirs) == len(ours)
    assert theirs == ours


def test_server_stream_equals_dv_network_writer(tmp_path, servers):
    ev = _events(2500, 4, 5_000_000)
    # all events due at the first tick: our server sends them as one packet, as one writeEvents does
    srv = servers(RecordingSource(ev, t0_us=int(ev["timestamp"][-1]) + 1))
    expected = len(header_bytes([StreamInfo(0, "events", "EVTS", (346, 260), "DAVIS346_00000499")])) + 40 + 16 * len(ev)
    with socket.create_connection(("127.0.0.1", srv.port), timeout=2.0) as sock:
        ours = _read_until(sock, expected)
    theirs = _dv_writer_bytes([ev], tmp_path, expected)
    assert len(ours) == expected
    assert ours == theirs


def test_aedat4_writer_events_and_frames_read_by_dv(tmp_path):
    dv = pytest.importorskip("dv_processing")
    ev = _events(25_000, 5, 1_000_000)
    img = (np.arange(260 * 346) % 251).astype(np.uint8).reshape(260, 346)
    p = tmp_path / "w.aedat4"
    with Aedat4Writer(p, "DAVIS346_00000499", (346, 260), frames=True) as w:
        w.write_events(ev[:12_000])
        w.write_frame(1_005_000, 2000, img)
        w.write_events(ev[12_000:])
    r = dv.io.MonoCameraRecording(str(p))
    assert r.getCameraName() == "DAVIS346_00000499"
    assert tuple(r.getEventResolution()) == (346, 260)
    got = []
    while (b := r.getNextEventBatch()) is not None:
        got.append(b.numpy())
    got = np.concatenate(got)
    assert len(got) == len(ev)
    for k in ("timestamp", "x", "y", "polarity"):
        assert np.array_equal(got[k], ev[k])
    f = r.getNextFrame()
    assert f.timestamp == 1_005_000 and f.exposure.total_seconds() == pytest.approx(0.002)
    assert np.array_equal(np.asarray(f.image).reshape(260, 346), img)
    assert r.getNextFrame() is None


def test_frame_packet_refuses_without_frame_stream(tmp_path):
    with Aedat4Writer(tmp_path / "e.aedat4", "X", (346, 260)) as w:
        with pytest.raises(ValueError, match="without a frame stream"):
            w.write_frame(0, 1, np.zeros((260, 346), np.uint8))


def test_event_dtype_is_dv_layout():
    assert EVENT_DTYPE.itemsize == 16
    assert [EVENT_DTYPE.fields[k][1] for k in ("timestamp", "x", "y", "polarity")] == [0, 8, 10, 12]
