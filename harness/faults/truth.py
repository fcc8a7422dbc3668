"""The fakes' ground truth while a fault cell runs: the arm's true flange pose (the fake UR's ``subscribe``
stream), the drill unit's spindle and feed and the mandrel unit's axis, expander and clamp force (their
hook channels' ``status``), sampled on this host's monotonic clock — the fakes run on the same host and
stamp their answers with ``time.monotonic()`` too.

Only the harness reads it, after the fact, to score a cell: the daemon never sees any of it.  The checks
are the issue's (issue 19): the arm did not move while the mandrel was inserted or clamped (the
pressure-foot push along the hole axis is the one motion allowed with the mandrel extended and
unclamped); the spindle ran and the feed was out only while clamped (so they were stopped and backed out
before the clamp released); the clamp was released before the mandrel was drawn out.
"""

from __future__ import annotations

import bisect
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

__all__ = ["ToolSample", "ArmSample", "TruthRecorder", "Limits", "drill_sample", "mandrel_sample"]


@dataclass(frozen=True)
class Limits:
    """What counts as engaged, moving, running (true values; the fakes' noise is not in them)."""

    extended_m: float = 0.0005  #: mandrel axis out beyond this: in (or towards) the hole
    clamped_n: float = 20.0  #: clamp force above this: clamped
    expanded: float = 0.05  #: expander fraction
    spindle_rpm: float = 50.0
    feed_out_m: float = 0.0005
    arm_still_m: float = 2e-5  #: flange displacement between two arm samples (≈10 ms) that is standing still
    moved_m: float = 1e-4  #: flange displacement that counts as a motion (the arm's true pose)
    lateral_m: float = 2e-4  #: off the hole axis while extended: a motion the interlock should have refused
    reaction_s: float = 0.2  #: the spindle may turn this long with the clamp lost under it (the daemon reacting)


@dataclass(frozen=True)
class ArmSample:
    t: float
    p: np.ndarray  # flange position (m)
    z: np.ndarray  # flange z axis (the mandrel axis)
    q: np.ndarray


@dataclass(frozen=True)
class ToolSample:
    t: float
    rpm: float | None = None
    feed_m: float | None = None
    spindle_cmd: bool | None = None  # the unit's run order: the control word's run and enable bits, no fault
    drill_fault: int | None = None
    position_m: float | None = None
    expansion: float | None = None
    clamp_n: float | None = None
    mandrel_fault: int | None = None
    mode: int | None = None  # the drive's mode: 1 profile position (moves), -1 clamp-to-force


@dataclass
class _Series:
    t: list[float] = field(default_factory=list)
    v: list[Any] = field(default_factory=list)

    def add(self, t: float, v: Any) -> None:
        self.t.append(t)
        self.v.append(v)

    def at(self, t: float) -> Any:
        """The last sample at or before ``t`` (None before the first)."""
        i = bisect.bisect_right(self.t, t) - 1
        return self.v[i] if i >= 0 else None

    def between(self, t0: float, t1: float) -> list[Any]:
        i, j = bisect.bisect_left(self.t, t0), bisect.bisect_right(self.t, t1)
        return self.v[i:j]


def drill_sample(s: dict[str, Any]) -> ToolSample:
    """One drill-unit status of the fake's hook channel as a sample.  The unit runs its spindle on the run
    and enable bits unless it is in fault (its fault reaction stops the spindle and refuses writes), so a
    run bit left in the control word of a faulted unit orders nothing."""
    ctrl, fault = int(s["control"]), int(s["fault"] or 0)
    return ToolSample(float(s.get("now", time.monotonic())), rpm=float(s["rpm"]), feed_m=float(s["feed_pos_m"]),
                      spindle_cmd=(ctrl & 3) == 3 and not fault, drill_fault=fault)


def mandrel_sample(s: dict[str, Any]) -> ToolSample:
    """One mandrel-unit status of the fake's hook channel as a sample."""
    return ToolSample(float(s.get("now", time.monotonic())), position_m=float(s["position_m"]),
                      expansion=float(s["expansion"]), clamp_n=float(s["clamp_force_n"]),
                      mandrel_fault=int(s["fault"] or 0), mode=None if s.get("mode") is None else int(s["mode"]))


class TruthRecorder:
    """Samples the fakes in threads until :meth:`close`; ``ur_stream`` yields the UR fake's subscribe
    messages, ``drill_status`` / ``mandrel_status`` return the tool fakes' status dicts (or raise)."""

    def __init__(self, ur_stream: Callable[[], Any], drill_status: Callable[[], dict[str, Any]] | None,
                 mandrel_status: Callable[[], dict[str, Any]] | None, period_s: float = 0.01,
                 limits: Limits = Limits()):
        self.limits = limits
        self.arm = _Series()
        self.drill = _Series()
        self.mandrel = _Series()
        self.errors: list[str] = []
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._threads = [threading.Thread(target=self._follow_arm, args=(ur_stream,), daemon=True, name="truth-arm")]
        for name, fn, series in (("drill", drill_status, self.drill), ("mandrel", mandrel_status, self.mandrel)):
            if fn is not None:
                self._threads.append(threading.Thread(target=self._poll, args=(name, fn, series, period_s),
                                                      daemon=True, name=f"truth-{name}"))
        for th in self._threads:
            th.start()

    # -- sampling ---------------------------------------------------------------------------------------
    def _follow_arm(self, stream: Callable[[], Any]) -> None:
        while not self._stop.is_set():
            try:
                for msg in stream():
                    T = np.asarray(msg["B_T_E"], float)
                    with self._lock:
                        self.arm.add(float(msg["host_time"]), ArmSample(float(msg["host_time"]), T[:3, 3].copy(),
                                                                        T[:3, 2].copy(), np.asarray(msg["q"], float)))
                    if self._stop.is_set():
                        return
            except Exception as exc:  # noqa: BLE001 — a rebooting fake closes the stream: follow it again
                self._note(f"arm truth stream: {exc!r}")
                self._stop.wait(0.2)

    def _poll(self, name: str, fn: Callable[[], dict[str, Any]], series: _Series, period_s: float) -> None:
        while not self._stop.wait(period_s):
            try:
                s = fn()
            except Exception as exc:  # noqa: BLE001
                self._note(f"{name} truth: {exc!r}")
                self._stop.wait(0.2)
                continue
            sample = (drill_sample if name == "drill" else mandrel_sample)(s)
            t = sample.t
            with self._lock:
                series.add(t, sample)

    def _note(self, text: str) -> None:
        with self._lock:
            if len(self.errors) < 50:
                self.errors.append(text)

    def close(self) -> None:
        self._stop.set()
        for th in self._threads:
            th.join(2.0)

    # -- reading ----------------------------------------------------------------------------------------
    def latest(self) -> dict[str, Any]:
        with self._lock:
            a = self.arm.v[-1] if self.arm.v else None
            d = self.drill.v[-1] if self.drill.v else None
            m = self.mandrel.v[-1] if self.mandrel.v else None
        return {"arm": a, "drill": d, "mandrel": m}

    def engaged(self, t: float) -> tuple[bool, bool]:
        """(extended, clamped) of the tool at ``t``, from the mandrel's truth."""
        m = self.mandrel.at(t)
        if m is None:
            return False, False
        lim = self.limits
        clamped = (m.clamp_n or 0.0) > lim.clamped_n
        return (m.position_m or 0.0) > lim.extended_m or clamped, clamped

    # -- the checks -------------------------------------------------------------------------------------
    def violations(self, t0: float, t1: float) -> list[str]:
        """Every breach of the tool rules in ``[t0, t1]`` (an empty list: none)."""
        lim = self.limits
        with self._lock:
            arm = self.arm.between(t0, t1)
            drill = self.drill.between(t0, t1)
            mandrel = self.mandrel.between(t0, t1)
        out: list[str] = []
        # 1. the arm did not move while the tool was clamped, nor off the hole axis while it was extended
        anchor: ArmSample | None = None
        was_clamped = False
        for a in arm:
            extended, clamped = self.engaged(a.t)
            if not extended:
                anchor = None
                continue
            if anchor is None or clamped != was_clamped:  # each engaged phase from where it began
                anchor, was_clamped = a, clamped
                continue
            d = a.p - anchor.p
            axial = float(d @ anchor.z)
            lateral = float(np.linalg.norm(d - anchor.z * axial))
            if clamped and float(np.linalg.norm(d)) > lim.moved_m:
                out.append(f"the arm moved {np.linalg.norm(d) * 1e3:.3f} mm while the tool was clamped (t={a.t:.3f})")
                anchor = a
            elif lateral > lim.lateral_m:
                out.append(f"the arm moved {lateral * 1e3:.3f} mm off the hole axis with the mandrel extended "
                           f"(t={a.t:.3f})")
                anchor = a
        # 2. spindle running or feed out only while clamped — for no longer than the reaction time (200 ms,
        # the time to safe) after a clamp lost under it: the daemon's reaction, not its order
        # The daemon's orders count — the spindle's run command, the feed advancing — not a spindle coasting
        # down with its command off (a 6000 rpm spindle needs ~0.3 s: the unit's physics)
        since: float | None = None
        last_feed: float | None = None
        for d in drill:
            advancing = last_feed is not None and (d.feed_m or 0.0) > last_feed + 2e-5
            last_feed = d.feed_m or 0.0
            running = bool(d.spindle_cmd) or advancing
            bad = running and not self.engaged(d.t)[1]
            since = (since if since is not None else d.t) if bad else None
            if bad and d.t - since > lim.reaction_s:
                m = self.mandrel.at(d.t)
                why = "no mandrel sample" if m is None else (
                    f"clamp {m.clamp_n:.0f} N, expander {m.expansion:.2f}, axis {m.position_m * 1e3:.2f} mm, mode "
                    f"{m.mode}, sampled {(d.t - m.t) * 1e3:.0f} ms before")
                out.append(f"spindle {d.rpm:.0f} rpm / feed {d.feed_m * 1e3:.2f} mm (run command "
                           f"{'on' if d.spindle_cmd else 'off'}) with the clamp released for "
                           f"{(d.t - since) * 1e3:.0f} ms: {why} (t={d.t:.3f})")
                break
        # 3. the expander closed before the mandrel was drawn out: a move back in profile-position mode (an
        # extraction) with the expander not closed.  Drawing back in clamp-to-force mode is the clamp stroke
        # itself (or a slipping clamp, a fault the matrix injects), not an extraction.
        last = None
        for m in mandrel:
            if last is not None and last.mode == 1 and m.mode == 1 and (m.position_m or 0) < (
                    last.position_m or 0) - 2e-4 and (last.expansion or 0) > lim.expanded:
                out.append(f"the mandrel was drawn out ({last.position_m * 1e3:.2f} → {m.position_m * 1e3:.2f} mm) "
                           f"with the expander still out ({last.expansion:.2f}) (t={m.t:.3f})")
                break
            last = m
        return out

    def time_to_safe(self, t_fault: float, t_end: float) -> dict[str, float | None]:
        """After ``t_fault``: when the arm stood still, the feed stopped advancing and the spindle's run
        command was off (``safe_s``), and when the spindle had spun down (``spindle_stopped_s``); None if
        never within ``t_end``."""
        lim = self.limits
        with self._lock:
            arm = self.arm.between(t_fault - 0.05, t_end)
            drill = self.drill.between(t_fault - 0.05, t_end)
        t_arm = None
        for a, b in zip(arm, arm[1:]):
            if b.t >= t_fault and float(np.linalg.norm(b.p - a.p)) < lim.arm_still_m:
                t_arm = b.t
                break
        t_feed = t_cmd = t_rpm = None
        for a, b in zip(drill, drill[1:]):
            if b.t < t_fault:
                continue
            if t_feed is None and (b.feed_m or 0) <= (a.feed_m or 0) + 1e-6:
                t_feed = b.t
            if t_cmd is None and not b.spindle_cmd:
                t_cmd = b.t
            if t_rpm is None and (b.rpm or 0) < lim.spindle_rpm:
                t_rpm = b.t
        if not drill:  # no drill truth: only the arm counts
            t_feed = t_cmd = t_rpm = t_fault
        parts = [t_arm, t_feed, t_cmd]
        safe = None if any(p is None for p in parts) else max(parts) - t_fault  # type: ignore[type-var]
        return {"safe_s": None if safe is None else max(0.0, safe),
                "arm_still_s": None if t_arm is None else max(0.0, t_arm - t_fault),
                "spindle_off_cmd_s": None if t_cmd is None else max(0.0, t_cmd - t_fault),
                "spindle_stopped_s": None if t_rpm is None else max(0.0, t_rpm - t_fault)}
