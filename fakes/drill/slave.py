"""The simulated drill unit: a Modbus RTU slave on a pty with the physics of :mod:`fakes.drill.physics`.

One thread owns the pty and the physics clock (no locks needed between them); the hook thread calls in
under ``lock``.  The pty's slave end is published as a real tty path that pyserial opens.
"""

from __future__ import annotations

import json
import math
import os
import random
import select
import struct
import termios
import threading
import time
import tty
from dataclasses import asdict

import numpy as np

from cellctl.foundation.geometry import invert, pose_to_matrix

from .physics import MATERIALS, DrillModel, DrillParams, ModbusError
from .rtu import SILENT_INTERVAL_S, RtuCounters, crc_ok, expected_request_length, with_crc
from .world import EndEffectorWorld

__all__ = ["DrillSlave"]

TICK_S = 0.002


class DrillSlave:
    def __init__(self, world: EndEffectorWorld, params: DrillParams | None = None, slave_id: int = 1,
                 seed: int = 0):
        self.world = world
        self.slave_id = slave_id
        self.lock = threading.RLock()
        self.counters = RtuCounters()
        self.drilled: list[dict] = []
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        tty.setraw(self._master)
        self.pty_path = os.ttyname(self._slave)
        wp = world.workpiece
        if wp.material not in MATERIALS:
            raise ValueError(f"plate.material {wp.material!r}: expected one of {sorted(MATERIALS)}")
        self._params, self._seed = params or DrillParams(), seed
        self._initial_B_T_E = world.tool.B_T_E
        self.model = self._new_model()
        self._rng = random.Random(seed + 1)
        self._frozen = False
        self._frozen_answers = False
        self._link_dead = False
        self._corrupt_next = 0
        self._garbage_next = 0
        self._running = True
        self._wake_r, self._wake_w = os.pipe()
        self._thread = threading.Thread(target=self._run, name="drill-rtu", daemon=True)

    def _new_model(self) -> DrillModel:
        wp = self.world.workpiece
        return DrillModel(self._params, MATERIALS[wp.material], wp.thickness,
                          depth_of_surface=self._surface_distance, on_hole=self._record_hole,
                          now=time.monotonic(), seed=self._seed)

    # ---- world ------------------------------------------------------------------------------------
    def _surface_distance(self) -> float:
        hit = self.world.tool.axis_hit(self.world.workpiece, "D")
        return hit.distance * hit.cos_tilt if math.isfinite(hit.distance) else math.inf

    def _record_hole(self, now: float) -> None:
        wp = self.world.workpiece
        hit = self.world.tool.axis_hit(wp, "D")
        i, _ = hit.nearest_hole(wp)
        rec: dict = {"t": now, "x_W": hit.x, "y_W": hit.y, "ref_hole": i, "material": wp.material}
        if i >= 0:
            h = wp.holes[i]
            nominal = [(h.x + s * wp.nutplate_offset, h.y) for s in (+1, -1)]
            errs = [math.hypot(hit.x - nx, hit.y - ny) for nx, ny in nominal]
            k = int(np.argmin(errs))
            rec.update(nutplate=("+x", "-x")[k], nominal_x_W=nominal[k][0], nominal_y_W=nominal[k][1],
                       error_m=errs[k], error_x_m=hit.x - nominal[k][0], error_y_m=hit.y - nominal[k][1])
        self.drilled.append(rec)
        if self.world.ground_truth is not None:
            with open(self.world.ground_truth, "a") as f:
                f.write(json.dumps(rec) + "\n")

    # ---- life -------------------------------------------------------------------------------------
    def start(self) -> None:
        self._thread.start()

    def close(self) -> None:
        self._running = False
        os.write(self._wake_w, b"x")
        self._thread.join(timeout=2)
        for fd in (self._master, self._slave, self._wake_r, self._wake_w):
            try:
                os.close(fd)
            except OSError:
                pass

    def _run(self) -> None:
        buf = b""
        last_rx = 0.0
        next_tick = time.monotonic()
        while self._running:
            now = time.monotonic()
            timeout = max(0.0, next_tick - now)
            if buf:
                timeout = min(timeout, max(0.0, last_rx + SILENT_INTERVAL_S - now))
            r, _, _ = select.select([self._master, self._wake_r], [], [], timeout)
            now = time.monotonic()
            if self._master in r:
                try:
                    data = os.read(self._master, 1024)
                except OSError:
                    data = b""
                if data and not self._link_dead:
                    buf += data
                    last_rx = now
                    n = expected_request_length(buf)
                    if n is not None and len(buf) == n and crc_ok(buf):
                        self._frame(buf, now)
                        buf = b""
            if buf and now - last_rx >= SILENT_INTERVAL_S:
                self._frame(buf, now)
                buf = b""
            if now >= next_tick:
                with self.lock:
                    if not self._frozen:
                        self.model.step(now)
                next_tick = now + TICK_S

    def _frame(self, frame: bytes, now: float) -> None:
        with self.lock:
            if self._frozen and not self._frozen_answers:
                return
            c = self.counters
            if len(frame) < 4:
                c.too_short += 1
                return
            if not crc_ok(frame):
                c.bad_crc += 1
                return
            c.frames_ok += 1
            addr = frame[0]
            if addr not in (0, self.slave_id):
                c.other_address += 1
                return
            if not self._frozen:
                self.model.step(now)
            self.model.touch(now)
            answer = self._handle(frame[1:-2], now)
            if addr == 0:
                return  # broadcast: no answer
            out = with_crc(bytes([self.slave_id]) + answer)
            if self._corrupt_next > 0:
                self._corrupt_next -= 1
                c.corrupted_responses += 1
                out = out[:-1] + bytes([out[-1] ^ 0x5A])
            if self._garbage_next > 0:
                g = bytes(self._rng.randrange(256) for _ in range(self._garbage_next))
                c.garbage_sent += len(g)
                self._garbage_next = 0
                out = g + out
            c.responses += 1
        os.write(self._master, out)

    def _handle(self, pdu: bytes, now: float) -> bytes:
        fc = pdu[0]
        try:
            if fc in (3, 4):
                if len(pdu) != 5:
                    raise ModbusError(3, "bad length")
                addr, count = struct.unpack(">HH", pdu[1:5])
                if not 1 <= count <= 125:
                    raise ModbusError(3, f"count {count}")
                vals = self.model.read_holding(addr, count) if fc == 3 else self.model.read_input(addr, count, now)
                return bytes([fc, 2 * count]) + struct.pack(f">{count}H", *vals)
            if fc == 6:
                addr, value = struct.unpack(">HH", pdu[1:5])
                self.model.write(addr, [value])
                return pdu[:5]
            if fc == 16:
                addr, count, nbytes = struct.unpack(">HHB", pdu[1:6])
                if not 1 <= count <= 123 or nbytes != 2 * count or len(pdu) != 6 + nbytes:
                    raise ModbusError(3, "bad count")
                vals = list(struct.unpack(f">{count}H", pdu[6:6 + nbytes]))
                self.model.write(addr, vals)
                return pdu[:5]
            raise ModbusError(1, f"function {fc}")
        except ModbusError as e:
            self.counters.exceptions += 1
            return bytes([fc | 0x80, e.code])

    # ---- hooks ------------------------------------------------------------------------------------
    def hooks(self) -> dict:
        def status() -> dict:
            with self.lock:
                s = self.model.s
                return {"pty": self.pty_path, "rpm": s.rpm, "feed_pos_m": s.feed_pos, "current_a": s.current,
                        "thrust_n": s.thrust, "fault": s.fault, "control": s.control,
                        "status": self.model._status(), "comm_timeout_ms": s.comm_timeout,
                        "current_limit": s.current_limit, "counters": asdict(self.counters),
                        "now": time.monotonic()}

        def events() -> list:
            with self.lock:
                return list(self.model.s.events)

        def stall(on: bool = True) -> float:
            with self.lock:
                self.model.s.stalled = bool(on)
                return time.monotonic()

        def blunt(factor: float = 1.0, rpm: float | None = None, feed_m_s: float | None = None) -> dict:
            """A worn drill: the cutting torque, and with it the spindle current, x ``factor`` (1: sharp again;
            it survives a fault reset: the drill is still worn).  Returns the hook's time and the factors
            between which the unit's over-current trip (fault 1) fires during the feed without the spindle
            seizing, at ``rpm``/``feed_m_s`` or the set-points now (``DrillModel.blunt_window``)."""
            if not 0 < float(factor) <= 1000:
                raise ValueError(f"blunt: factor must be in (0, 1000], got {factor!r}")
            with self.lock:
                self.model.s.blunt = float(factor)
                return {"t": time.monotonic(), "factor": float(factor),
                        "window": self.model.blunt_window(rpm, feed_m_s)}

        def no_breakthrough(on: bool = True) -> float:
            """The workpiece goes on past the feed's depth (a stack thicker than planned): the lips never leave
            a far side, the thrust never drops, the feed reaches its depth with no BREAKTHROUGH."""
            with self.lock:
                self.model.s.no_breakthrough = bool(on)
                return time.monotonic()

        def freeze(on: bool = True, answer: bool = False) -> None:
            """The unit hangs: physics and heartbeat stop; ``answer``: its Modbus stack still answers."""
            with self.lock:
                self._frozen = bool(on)
                self._frozen_answers = bool(answer)

        def kill_link(on: bool = True) -> None:
            self._link_dead = bool(on)

        def corrupt_responses(n: int = 1) -> None:
            with self.lock:
                self._corrupt_next = int(n)

        def garbage_to_master(nbytes: int = 7) -> None:
            with self.lock:
                self._garbage_next = int(nbytes)

        def line_noise(hexdata: str) -> None:
            """Bytes arriving on the line as one frame (as if from a noisy bus)."""
            self._frame(bytes.fromhex(hexdata), time.monotonic())

        def estop(on: bool = True) -> None:
            with self.lock:
                self.model.s.estop = bool(on)

        def overtemp(on: bool = True) -> None:
            with self.lock:
                self.model.s.overtemp = bool(on)

        def set_material(name: str) -> None:
            with self.lock:
                if name not in MATERIALS:
                    raise ValueError(f"material {name!r}: expected one of {sorted(MATERIALS)}")
                self.model.material = MATERIALS[name]

        def place_tool(hole: int = 0, offset_m: list | None = None, standoff_m: float = 0.001) -> None:
            self.world.tool.place_at_hole(self.world.workpiece, hole, tuple(offset_m or (0.0, 0.0)), standoff_m)

        def place_drill(hole: int = 0, side: int = 1, error_m: list | None = None, standoff_m: float = 0.001) -> None:
            """Drill axis over the nominal nutplate hole ``side`` (±1) of ``hole``, off by ``error_m``."""
            wp, tool = self.world.workpiece, self.world.tool
            ex, ey = error_m or (0.0, 0.0)
            h_T_D = pose_to_matrix([side * wp.nutplate_offset + ex, ey, -standoff_m, 0, 0, 0])
            tool.set_flange_pose(wp.B_T_h(hole) @ h_T_D @ invert(tool.E_T_D))

        def set_flange_pose(pose: list) -> None:
            self.world.tool.set_flange_pose(pose_to_matrix(pose))

        def tool_pose() -> list:
            """The flange pose B_T_E the fake uses now (4x4)."""
            return self.world.tool.B_T_E.tolist()

        def reset() -> None:
            """Back to the state after start: fresh unit, hooks off, tool at its initial pose, counters and
            ground truth cleared (tests share one fake)."""
            with self.lock:
                self.model = self._new_model()
                self.counters = RtuCounters()
                self.drilled.clear()
                self._frozen = self._frozen_answers = self._link_dead = False
                self._corrupt_next = self._garbage_next = 0
                self.world.tool.set_flange_pose(self._initial_B_T_E)
                for fd in (self._slave, self._master):  # nothing of the previous client stays on the line
                    termios.tcflush(fd, termios.TCIOFLUSH)
                if self.world.ground_truth is not None:
                    self.world.ground_truth.write_text("")

        def drilled() -> list:
            with self.lock:
                return list(self.drilled)

        return {k: v for k, v in locals().items() if callable(v)}
