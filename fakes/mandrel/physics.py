"""The mandrel/clamp unit's physics: a CiA 402 drive moving the split pin along the tool z axis, the
expander, the clamp load cell, and the peg-in-hole contact with the workpiece.

Geometry along the mandrel axis (SI units here, µm / 0.1 N only on the bus):
    p         axis position from fully retracted (0) towards the workpiece
    d_s       distance from the retracted tip to the near surface (from the world: tool pose + plate)
    z = p−d_s tip depth past the near surface;  t = plate thickness
    p_c       = d_s + t + L_e: the expander's shoulder (L_e behind the tip) reaches the blind side
Insertion: with the axis within ``capture_range`` (radial clearance + the tip chamfer) of the hole centre,
the chamfer guides the pin in and the insertion force is friction plus a guiding term; farther off, the tip
lands on the plate: force k_contact·z, blocked there, and above the insertion force limit → jam (EMCY
0xFF01).  Clamp: with the expander open past the blind side, pulling back (p < p_c) builds
F = k_clamp·(p_c − p) against the blind side (the stack and the arm's compliance).  Mode −1 closes a force
loop on it; the force not reached within the clamp timeout → EMCY 0xFF02.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable
from fakes.substeps import MAX_SPAN_S, substeps

__all__ = ["MandrelParams", "MandrelPhysics", "Drive402", "SdoRefusal"]

# statusword bits
SW_RTSO, SW_SO, SW_OE, SW_FAULT, SW_VE, SW_QS, SW_SOD, SW_WARN = 1, 2, 4, 8, 16, 32, 64, 128
SW_REMOTE, SW_TARGET_REACHED, SW_SP_ACK, SW_FOLLOWING = 1 << 9, 1 << 10, 1 << 12, 1 << 13

EMCY_FOLLOWING, EMCY_OVERCURRENT, EMCY_JAM, EMCY_CLAMP = 0x8611, 0x2310, 0xFF01, 0xFF02
ERR_REG = {EMCY_FOLLOWING: 0x21, EMCY_OVERCURRENT: 0x03, EMCY_JAM: 0x81, EMCY_CLAMP: 0x81}


class SdoRefusal(Exception):
    """A write the node refuses; ``code`` is the SDO abort code."""

    def __init__(self, code: int, why: str):
        super().__init__(why)
        self.code = code


@dataclass(frozen=True)
class MandrelParams:
    stroke: float = 0.020  # m
    pin_diameter: float = 0.00465  # m: 0.15 mm diametral clearance in a 4.8 mm hole (paper: < 0.2 mm)
    chamfer: float = 0.0003  # m, radial width of the tip chamfer
    expander_offset: float = 0.002  # L_e: tip to expander shoulder, m
    expand_time: float = 0.15  # s
    k_contact: float = 2.0e5  # N/m, tip on the plate (jam)
    friction: float = 2.0  # N, sliding in the bore
    guide_force: float = 15.0  # N at the edge of the capture range (the chamfer pushing the arm over)
    k_clamp: float = 4.0e5  # N/m, clamp stack + arm compliance
    clamp_force_max: float = 1000.0  # N: a larger target is refused; pulling harder in mode 1 → following error
    clamp_gain: float = 20.0  # 1/s, force loop: v = gain · (F_t − F) / k_clamp
    clamp_tolerance: float = 5.0  # N
    following_error_max: float = 0.0005  # m
    target_window: float = 0.00001  # m
    max_velocity: float = 0.050  # m/s


@dataclass
class Drive402:
    state: str = "SWITCH_ON_DISABLED"
    controlword: int = 0
    mode: int = 1
    target: float = 0.0  # m, accepted set-point
    target_raw: int = 0  # µm, 0x607A as written
    velocity_limit: float = 0.020  # m/s (0x6081)
    accel: float = 0.200  # m/s² (0x6083)
    sp_ack: bool = False
    force_target: float = 0.0  # N
    force_target_t: float = 0.0
    fault_code: int = 0
    error_register: int = 0


@dataclass
class MandrelState:
    p: float = 0.0
    v: float = 0.0
    expansion_cmd: int = 0
    expansion: float = 0.0  # 0 collapsed .. 1 expanded
    insertion_force: float = 0.0
    clamp_force: float = 0.0
    blocked_at: float | None = None
    jam_hook: bool = False
    slip_hook: bool = False
    through: bool = False  # the expander is past the blind side
    events: list[dict] = field(default_factory=list)


class MandrelPhysics:
    """``geometry()`` returns (d_s, lateral offset of the axis from the nearest hole centre, hole diameter,
    plate thickness); ``emcy(code, register)`` sends an emergency message."""

    def __init__(self, params: MandrelParams, geometry: Callable[[], tuple[float, float, float, float]],
                 emcy: Callable[[int, int], None], now: float = 0.0):
        self.p = params
        self.geometry = geometry
        self.emcy = emcy
        self.d = Drive402()
        self.s = MandrelState()
        self.insertion_force_limit = 30.0  # N (0x2005)
        self.clamp_timeout = 2.0  # s (0x2006)
        self._t = now
        self._cw_prev = 0
        self._geo = geometry()

    # ---- CiA 402 ----------------------------------------------------------------------------------
    def statusword(self) -> int:
        d = self.d
        base = {"NOT_READY": 0x0000, "SWITCH_ON_DISABLED": 0x0040, "READY_TO_SWITCH_ON": 0x0021,
                "SWITCHED_ON": 0x0023, "OPERATION_ENABLED": 0x0027, "QUICK_STOP_ACTIVE": 0x0007,
                "FAULT_REACTION_ACTIVE": 0x000F, "FAULT": 0x0008}[d.state]
        sw = base | SW_REMOTE
        if d.state in ("SWITCHED_ON", "OPERATION_ENABLED", "QUICK_STOP_ACTIVE", "FAULT_REACTION_ACTIVE"):
            sw |= SW_VE
        if d.state == "OPERATION_ENABLED":
            if self._target_reached():
                sw |= SW_TARGET_REACHED
            if d.mode == 1 and d.sp_ack:
                sw |= SW_SP_ACK
        if d.fault_code == EMCY_FOLLOWING:
            sw |= SW_FOLLOWING
        return sw

    def _target_reached(self) -> bool:
        d, s, p = self.d, self.s, self.p
        if d.mode == 1:
            return abs(s.p - d.target) <= p.target_window and abs(s.v) < 1e-4
        return abs(s.clamp_force - d.force_target) <= p.clamp_tolerance

    def write_controlword(self, cw: int, now: float) -> None:
        d = self.d
        rising = cw & ~self._cw_prev
        self._cw_prev = cw
        d.controlword = cw
        st = d.state
        if st == "FAULT":
            if rising & 0x80:
                self._event("fault_reset", code=d.fault_code)
                d.fault_code = 0
                d.error_register = 0
                d.state = "SWITCH_ON_DISABLED"
                self.s.blocked_at = None
                self.emcy(0, 0)
            return
        low = cw & 0x8F
        if not cw & 0x2:  # disable voltage
            d.state = "SWITCH_ON_DISABLED"
        elif not cw & 0x4:  # quick stop
            d.state = "QUICK_STOP_ACTIVE" if st == "OPERATION_ENABLED" else "SWITCH_ON_DISABLED"
        elif low & 0x0F == 0x06:  # shutdown
            if st in ("SWITCH_ON_DISABLED", "SWITCHED_ON", "OPERATION_ENABLED", "READY_TO_SWITCH_ON"):
                d.state = "READY_TO_SWITCH_ON"
        elif low & 0x0F == 0x07:  # switch on / disable operation
            if st in ("READY_TO_SWITCH_ON", "OPERATION_ENABLED", "SWITCHED_ON"):
                d.state = "SWITCHED_ON"
        elif low & 0x0F == 0x0F:  # enable operation
            if st in ("SWITCHED_ON", "QUICK_STOP_ACTIVE", "OPERATION_ENABLED"):
                if st != "OPERATION_ENABLED":
                    d.target = self.s.p  # hold where it is
                    d.force_target_t = now
                d.state = "OPERATION_ENABLED"
        if d.state == "OPERATION_ENABLED" and d.mode == 1:
            if rising & 0x10:
                d.target = max(0.0, min(self.p.stroke, d.target_raw * 1e-6))
                d.sp_ack = True
            elif not cw & 0x10:
                d.sp_ack = False

    def set_mode(self, mode: int, now: float) -> None:
        if mode not in (1, -1):
            raise SdoRefusal(0x06090030, f"mode {mode}: only 1 (profile position) and -1 (clamp) exist")
        if mode != self.d.mode:
            self.d.mode = mode
            self.d.target = self.s.p
            self.d.force_target_t = now
            self._event("mode", mode=mode)

    def set_force_target(self, raw: int, now: float) -> None:
        f = raw * 0.1
        if not 0 <= f <= self.p.clamp_force_max:
            raise SdoRefusal(0x06090030, f"clamp force target {f:.1f} N outside 0..{self.p.clamp_force_max:.0f} N")
        self.d.force_target = f
        self.d.force_target_t = now

    def set_target_position(self, raw: int) -> None:
        if not 0 <= raw <= round(self.p.stroke * 1e6):
            raise SdoRefusal(0x06090030, f"target position {raw} µm outside 0..{round(self.p.stroke * 1e6)}")
        self.d.target_raw = raw

    def set_expansion(self, cmd: int) -> None:
        if cmd not in (0, 1):
            raise SdoRefusal(0x06090030, f"expansion {cmd}: 0 or 1")
        if self.d.state != "OPERATION_ENABLED":
            raise SdoRefusal(0x08000022, "expansion needs OPERATION ENABLED")
        if cmd == 1 and self._in_bore():
            raise SdoRefusal(0x08000022, "expander inside the bore: extend past the blind side first")
        if cmd == 0 and self.s.clamp_force > self.p.clamp_tolerance:
            raise SdoRefusal(0x08000022, f"cannot collapse under {self.s.clamp_force:.0f} N clamp force: "
                                         f"release first")
        self.s.expansion_cmd = cmd

    def _in_bore(self) -> bool:
        d_s, e, hole_d, t = self._geo
        z = self.s.p - d_s
        return self._in_hole(e, hole_d) and 0 < z and self.s.p < d_s + t + self.p.expander_offset

    def _in_hole(self, e: float, hole_d: float) -> bool:
        return e <= self.capture_range(hole_d)

    def capture_range(self, hole_d: float) -> float:
        """Radial clearance plus the chamfer: within it the pin finds the hole."""
        return max(0.0, (hole_d - self.p.pin_diameter) / 2) + self.p.chamfer if hole_d > 0 else 0.0

    def set_fault(self, code: int, why: str) -> None:
        d = self.d
        if d.state in ("FAULT", "FAULT_REACTION_ACTIVE"):
            return
        d.fault_code = code
        d.error_register = ERR_REG.get(code, 0x01)
        d.state = "FAULT"
        self.s.v = 0.0
        self._event("fault", code=code, why=why, p=self.s.p)
        self.emcy(code, d.error_register)

    def _event(self, kind: str, **kw: object) -> None:
        self.s.events.append({"t": self._t, "event": kind, **kw})

    # ---- dynamics ---------------------------------------------------------------------------------
    def step(self, now: float) -> None:
        """Advance to ``now`` in substeps of at most 2 ms (a starved process keeps wall-clock time; at most
        0.2 s are simulated at once, e.g. after a freeze)."""
        self._t = max(self._t, now - MAX_SPAN_S)
        for t in substeps(self._t, now):
            self._substep(t)

    def _substep(self, now: float) -> None:
        dt = now - self._t
        if dt <= 0:
            return
        self._t = now
        d, s, p = self.d, self.s, self.p
        self._geo = d_s, e, hole_d, t = self.geometry()
        # expander
        rate = dt / p.expand_time
        s.expansion = min(1.0, s.expansion + rate) if s.expansion_cmd else max(0.0, s.expansion - rate)
        # commanded velocity
        v_cmd = 0.0
        if d.state == "OPERATION_ENABLED":
            if d.mode == 1:
                err = d.target - s.p
                v_cmd = math.copysign(min(d.velocity_limit, math.sqrt(2 * d.accel * abs(err))), err)
                if abs(err) < 1e-7:
                    v_cmd = 0.0
            else:
                k = p.k_clamp
                v_cmd = -p.clamp_gain * (d.force_target - s.clamp_force) / k
                if d.force_target == 0 and s.clamp_force > 0:
                    v_cmd = max(v_cmd, 0.001)  # release: off the blind side in finite time
                v_cmd = max(-d.velocity_limit, min(d.velocity_limit, v_cmd))
        elif d.state == "QUICK_STOP_ACTIVE":
            if abs(s.v) < 1e-5:
                d.state = "SWITCH_ON_DISABLED"
        dv = d.accel * dt
        s.v = max(s.v - dv, min(s.v + dv, v_cmd)) if d.state == "OPERATION_ENABLED" else \
            math.copysign(max(0.0, abs(s.v) - 4 * dv), s.v)
        new_p = max(0.0, min(p.stroke, s.p + s.v * dt))
        if d.mode == 1 and d.state == "OPERATION_ENABLED" and abs(d.target - new_p) < abs(s.v) * dt:
            new_p = d.target if abs(d.target - s.p) <= abs(s.v) * dt else new_p
        # contact with the workpiece
        z_new = new_p - d_s
        in_hole = self._in_hole(e, hole_d)
        s.insertion_force = 0.0
        if z_new > 0:
            if in_hole and not s.jam_hook:
                if new_p > s.p:  # sliding in: friction, the chamfer guiding, or an expanded pin dragged in
                    cap = self.capture_range(hole_d)
                    c_r = max(1e-9, (hole_d - p.pin_diameter) / 2)
                    guide = p.guide_force * max(0.0, e - c_r) / max(1e-9, cap - c_r)
                    s.insertion_force = p.friction + guide
                    if s.expansion > 0.05 and not s.through:  # an open expander pushed into the bore
                        s.insertion_force = 2 * self.insertion_force_limit
            else:
                # the tip on the plate surface (or, with the jam hook, a burr 0.5 mm into the bore):
                # stiff static contact; the drive's current limit stops the axis at 1.5 × the force limit
                z0 = 0.0 if not in_hole else 0.0005
                f_max = 1.5 * self.insertion_force_limit
                if z_new - z0 > f_max / p.k_contact:
                    new_p = min(max(s.p, d_s + z0), d_s + z0 + f_max / p.k_contact) if new_p > s.p else new_p
                    z_new = new_p - d_s
                s.insertion_force = p.k_contact * max(0.0, z_new - z0)
        s.p = new_p
        p_c = d_s + t + p.expander_offset
        if s.expansion < 0.05 and in_hole and s.p >= p_c:
            s.through = True  # the collapsed expander passed the blind side
        elif s.p <= d_s or not in_hole:
            s.through = False
        # clamp force against the blind side
        if s.expansion >= 0.999 and s.through and s.p < p_c and not s.slip_hook:
            s.clamp_force = p.k_clamp * (p_c - s.p)
        else:
            s.clamp_force = 0.0
        # protections
        if d.state != "OPERATION_ENABLED":
            return
        if s.insertion_force > self.insertion_force_limit and s.v > 0:  # pushing on: a jam
            self.set_fault(EMCY_JAM, f"insertion force {s.insertion_force:.1f} N above "
                                     f"{self.insertion_force_limit:.1f} N at tip depth {1e3 * z_new:.2f} mm, "
                                     f"axis {1e3 * e:.3f} mm off the hole centre")
        elif d.mode == 1 and s.clamp_force > p.clamp_force_max:
            self.set_fault(EMCY_FOLLOWING, f"axis held back by {s.clamp_force:.0f} N (expanded against the "
                                           f"blind side in profile position)")
        elif d.mode == -1 and not self._target_reached() and now - d.force_target_t > self.clamp_timeout:
            self.set_fault(EMCY_CLAMP, f"clamp force {s.clamp_force:.0f} N, target {d.force_target:.0f} N not "
                                       f"reached within {self.clamp_timeout:.1f} s")
        if d.mode == -1 and self._target_reached():
            d.force_target_t = now  # held: the timeout counts from the last time the target was held
