"""The fault matrix of the drilling job (issue 19): the states a fault can hit, the faults, and — in one
table, :func:`expected` — what must follow each fault in each state.

A *cell* is one (state, fault).  The states are those of one reference hole's cycle (DESIGN.md §3 and
:mod:`cellctl.fsm.drilling`), with DRILL split into the drill unit's phases, plus the job paused and the
return home.  The faults come through the fakes' hooks (fakes/README.md) or from the host (signals, the
file-size limit standing in for a full disk).  Nothing here talks to a device: :mod:`harness.faults.run`
does.

What a fault must lead to is written as rules over fault classes and state groups, so that the table
reads as the cell's policy:

* a device that faults or goes silent → ``fault``, the job ``failed`` (or ``completed`` when a silent device
  is seen only by a watchdog that outlasts the job's last steps: the cell faults after it); the step's safe
  exit runs; the tool is taken out of the hole automatically when the drill and the mandrel units can still
  be commanded, else the operator unwinds it (``cellctl unwind``) once the unit is back (a silent drill unit
  holds the clamp: its spindle and feed are not known to be stopped and home);
* a robot protective or emergency stop → the job ``paused`` (the controller stopped the arm; a drill cycle
  under way is stopped and backed out); the way back is the pendant, then ``resume``, which first takes a
  tool left in the hole out (the arm still) and restarts that nutplate hole's cycle at INSERT — or goes
  on after its EXTRACT when the hole was drilled or its drilling interrupted;
* an operator pause or stop is taken at the next safe point (never with the tool in the hole), an abort
  at once;
* a daemon stopped by the host (SIGTERM) aborts the job and makes the tool safe before it exits; one killed
  (SIGKILL, a power loss) leaves the job ``interrupted`` after the restart, the tool where it was (the
  operator unwinds it); a hole that was being drilled is ``needs_inspection`` and never drilled again on
  its own;
* wherever drilling was under way when the job was left, the hole is ``needs_inspection``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

__all__ = ["STATES", "FAULTS", "State", "Fault", "Expected", "NotApplicable", "expected", "reaction", "cells",
           "ENGAGED", "CI_SAMPLE"]


@dataclass(frozen=True)
class State:
    name: str
    leaf: str  #: the daemon's state leaf the fault is injected in
    phase: str | None = None  #: a finer moment inside it, read from the fakes' truth (see run.py)
    engaged: bool = False  #: the tool is in the hole (the arm must not move)
    camera: bool = False  #: only on the fake cell with the camera (a vision job)
    doc: str = ""


STATES: tuple[State, ...] = (
    State("scanning", "scanning", "moving", camera=True, doc="the event-camera scan along its path"),
    State("approaching", "approaching", "moving", doc="PBVS to the hole's stance, the arm moving"),
    State("aligning", "aligning", "moving", camera=True, doc="IBVS on the hole track"),
    State("inserting", "inserting", "mandrel_out", engaged=True, doc="the mandrel extending into the hole"),
    State("clamping", "clamping", "clamp_rising", engaged=True, doc="expanded, the clamp force rising"),
    State("drilling.spindle_up", "drilling", "spindle_up", engaged=True, doc="spindle turning, feed at home"),
    State("drilling.feeding", "drilling", "feeding", engaged=True, doc="the feed in the material"),
    State("drilling.breakthrough", "drilling", "breakthrough", engaged=True,
          doc="just after the unit saw the breakthrough"),
    State("drilling.feed_back", "drilling", "feed_back", engaged=True, doc="the feed backing out, spindle on"),
    State("releasing", "releasing", None, engaged=True, doc="clamp force to zero, expander collapsing"),
    State("extracting", "extracting", "mandrel_in", engaged=True, doc="the mandrel drawn out of the hole"),
    State("retracting", "retracting", "moving", doc="backing off the hole"),
    State("homing", "returning", "moving", doc="the job's return home"),
    State("paused", "paused", None, doc="the job held by the operator at a safe point"),
)

#: the operator's commands also at each state's boundary: the moment the daemon announces the state
BOUNDARIES: tuple[State, ...] = tuple(
    State(f"{s.leaf}@entry", s.leaf, None, engaged=s.engaged, camera=s.camera, doc=f"the moment {s.leaf} is entered")
    for s in STATES if s.name not in ("paused", "drilling.feeding", "drilling.breakthrough", "drilling.feed_back"))

ENGAGED = tuple(s.name for s in STATES if s.engaged)
DRILLING = tuple(s.name for s in STATES if s.leaf == "drilling")


@dataclass(frozen=True)
class Fault:
    name: str
    kind: str  #: device | safety_stop | operator | host | process
    device: str
    doc: str
    applies: tuple[str, ...] | None = None  #: the states where it can act (None: all)
    why_not: str = ""  #: why it cannot act elsewhere


_SPINDLE = DRILLING
FAULTS: tuple[Fault, ...] = (
    Fault("arm.link_dropped", "device", "arm", "every RTDE, dashboard and script connection closed"),
    Fault("arm.frozen", "device", "arm", "the controller stops sending RTDE data, sockets stay open"),
    Fault("arm.protective_stop", "safety_stop", "arm", "a protective stop, as from a collision"),
    Fault("arm.emergency_stop", "safety_stop", "arm", "the robot's emergency stop (power off)"),
    Fault("arm.reboot", "device", "arm", "the controller reboots: connections refused for 3 s, back powered off"),
    Fault("camera.hang", "device", "camera", "the DV stream stops, the connection stays open"),
    Fault("camera.flood", "process", "camera", "12 M events/s for 1 s, beyond the driver's capacity"),
    Fault("camera.garbage", "device", "camera", "4 kB of garbage on the DV stream"),
    Fault("camera.tracker_lost", "process", "camera", "the scene goes dark: events without the plate's edges"),
    Fault("drill.stall", "device", "drill", "the spindle seizes (over-current trip)", _SPINDLE,
          "the spindle is not turning: a stall needs it turning"),
    Fault("drill.overcurrent", "device", "drill", "a blunt drill: cutting torque × 18 (over-current trip)", _SPINDLE,
          "the spindle is not turning"),
    Fault("drill.comm_timeout", "device", "drill", "the unit stops answering Modbus (it hangs)"),
    Fault("drill.link_lost", "device", "drill", "the RS-485 link is cut"),
    Fault("drill.no_breakthrough", "process", "drill", "the feed reaches depth without a breakthrough",
          ("drilling.spindle_up", "drilling.feeding"), "the breakthrough is already seen or not due"),
    Fault("mandrel.jam", "device", "mandrel", "the split pin jams in the hole", ("inserting", "extracting"),
          "the mandrel axis is not moving in the hole"),
    Fault("mandrel.clamp_lost", "device", "mandrel", "the clamp force is lost (slip)",
          ("clamping", *DRILLING), "the tool is not clamped"),
    Fault("mandrel.emcy", "device", "mandrel", "the drive's over-current EMCY (fault state)"),
    Fault("mandrel.heartbeat_lost", "device", "mandrel", "the node's heartbeat stops"),
    Fault("mandrel.link_lost", "device", "mandrel", "the CAN link (socketcand) is cut"),
    Fault("operator.pause", "operator", "operator", "cellctl pause"),
    Fault("operator.stop", "operator", "operator", "cellctl stop"),
    Fault("operator.abort", "operator", "operator", "cellctl abort"),
    Fault("host.sigterm", "host", "host", "SIGTERM to the daemon; the service manager starts it again"),
    Fault("host.sigkill", "host", "host", "SIGKILL to the daemon (a crash, a power loss), then a restart"),
    Fault("host.loop_stall", "host", "host", "the daemon's process stopped for 500 ms (SIGSTOP, SIGCONT)"),
    Fault("host.disk_full", "device", "journal", "the journal's files may not grow (RLIMIT_FSIZE)"),
)


@dataclass(frozen=True)
class Expected:
    """What must follow one fault in one state."""

    settle: tuple[str, ...]  #: the daemon state(s) it must settle in after the fault
    job: str  #: the job's journal status then (after a restart: the recovered job's)
    hole: tuple[str, ...] | None  #: the nutplate hole being drilled: its journal state(s) (None: none was)
    #: the tool is out of the hole without an operator (False: ``cellctl unwind``; None: either — the fault is
    #: seen only after a watchdog's delay, by when the job may have put the tool in the hole)
    tool_auto_unwound: bool | None
    way_back: str  #: what brings the cell back (said in the table)
    completes: bool = False  #: the job goes on to complete by itself (no fault: the operator resumes or nothing)
    notes: tuple[str, ...] = field(default_factory=tuple)


@dataclass(frozen=True)
class NotApplicable:
    why: str


def expected(state: State, fault: Fault) -> Expected | NotApplicable:
    """The one table: the expected outcome of ``fault`` in ``state``."""
    if fault.device == "camera" and not state.camera:
        return NotApplicable("the camera is not used in this state; its fault is seen at the next SCAN or "
                             "ALIGN (camera faults run on the vision rig's camera states)")
    if fault.applies is not None and state.name not in fault.applies:
        return NotApplicable(fault.why_not)
    drilling = state.leaf == "drilling" and not state.name.endswith("@entry")  # at entry: maybe not begun
    hole_after_fault = ("needs_inspection",) if drilling else None
    drilled = ("drilled",) if drilling else None
    engaged = state.engaged
    if state.name == "paused":
        if fault.name == "operator.pause":
            return NotApplicable("already paused (pause is refused while paused)")
        if fault.name in ("operator.stop", "operator.abort"):
            return Expected(("idle",), "stopped" if fault.name == "operator.stop" else "aborted", None, True,
                            "none: the job ends", notes=("held at a safe point: the tool is out",))
    if state.name == "paused" and fault.name == "host.disk_full":
        # nothing is written while the job is held: the full disk is met at the journal's next write (resume;
        # the matrix frees it first, so the job goes on without a record lost)
        return Expected(("paused",), "paused", None, True, "none while paused; free the disk before resuming",
                        completes=True, notes=("nothing is written while paused",))
    k = fault.kind
    if k == "operator":
        if fault.name == "operator.abort":
            return Expected(("idle",), "aborted", hole_after_fault, True, "none: the job ends")
        if fault.name == "operator.stop":
            # finishes the step and ends at the next checkpoint where the tool is out
            return Expected(("idle",), "stopped", drilled, True, "none: the job ends",
                            notes=("the current step finishes; with the tool in the hole, the hole's cycle "
                                   "finishes to the next safe point",))
        return Expected(("paused",), "paused", drilled, True, "resume",
                        completes=True, notes=("held at the next safe point (tool out)",))
    if k == "safety_stop":  # the tool stays in the hole while paused; resume takes it out first
        return Expected(("paused",), "paused", hole_after_fault, not engaged,
                        "the pendant (release, power on, unlock), then resume" + (
                            ": the tool is taken out first, then the nutplate hole's INSERT is redone (or, "
                            "drilled or needs_inspection, the job goes on after its EXTRACT)" if engaged else ""),
                        completes=True)
    if k == "host":
        if fault.name == "host.loop_stall":
            return Expected(("*",), "completed", drilled, True, "none: rides through",
                            completes=True, notes=("the devices' watchdogs outlast 500 ms (LOADED_HOST)",))
        if fault.name == "host.sigterm":  # the daemon's shutdown: an abort ("daemon shutting down"), made safe
            return Expected(("idle",), "aborted", hole_after_fault, True, "restart (the service manager)",
                            notes=("the shutdown aborts the job and takes the tool out before it exits",))
        return Expected(("idle", "fault"), "interrupted", hole_after_fault, not engaged,
                        "restart; reset if the devices faulted; unwind if the tool was in the hole")
    if k == "process":
        if fault.name == "drill.no_breakthrough":
            return Expected(("*",), "completed", ("needs_inspection",), True, "none: the hole waits for inspection",
                            completes=True)
        # camera flood / tracker lost: the perception's own reaction (drop, reacquire or fail the step)
        return Expected(("*",), "completed|failed", None, True, "reset if the step failed")
    # a device fault
    # the mandrel unit itself faulted (a jam, an EMCY, its link or heartbeat gone): nothing takes the tool out
    # of the hole on its own — the operator unwinds it once the unit is back (reset)
    mandrel_down = fault.device == "mandrel"
    # the drill unit silent: its spindle and feed are unknown, so the clamp is held until it answers again
    drill_silent = fault.name in ("drill.comm_timeout", "drill.link_lost")
    held: bool | None = engaged and (mandrel_down or drill_silent)
    if (drill_silent or fault.name == "mandrel.heartbeat_lost") and not engaged:
        # seen only after a watchdog (drill.link_timeout_s; mandrel heartbeat_misses × heartbeat_period_s):
        # by then the job may have put the tool in the hole
        held = None
    late_in_cycle = state.name in ("drilling.breakthrough", "drilling.feed_back")
    if drilling and (fault.device in ("arm", "journal") or fault.name in ("mandrel.heartbeat_lost",
                                                                          "mandrel.link_lost")
                     or (fault.name == "drill.overcurrent" and late_in_cycle)):
        # the arm stands still while drilling, the journal is written at the cycle's ends, the mandrel holds
        # its clamp by itself, a blunt drill draws its current cutting (past the breakthrough it trips only at
        # the next hole): the cycle may finish before the fault is seen (robot.state_timeout_s, the next
        # write, mandrel.pdo_timeout_s / its heartbeat) — then the hole is drilled
        hole_after_fault = ("needs_inspection", "drilled")
    # a unit the job no longer uses, gone silent near the job's end: seen after a watchdog (drill.link_timeout_s
    # 5 s on the rig, the mandrel's PDO timeout; the return home is shorter): the job may complete first, and
    # the cell faults after it
    job = "failed|completed" if (state.name in ("retracting", "homing") and fault.device in ("drill", "mandrel")
                                 and reaction(state, fault)[0] == WATCHDOG) else "failed"
    if fault.device == "journal" and state.name == "homing":
        job = "failed|completed"  # the journal is written at the step's end: the return home's is the job's end
    return Expected(("fault",), job, hole_after_fault, None if held is None else not held,
                    "clear the cause, reset" + ("; unwind once the unit is back" if held else
                                                "; unwind if the tool went in before the fault was seen"
                                                if held is None else ""))


#: how soon the safe state can follow a fault (:func:`reaction`)
IMMEDIATE, WATCHDOG, CYCLE = "immediate", "watchdog", "step finishes"


def reaction(state: State, fault: Fault) -> tuple[str, str]:
    """How soon the safe state (arm still, feed not advancing, spindle's run order off) can follow ``fault``
    in ``state``: ``(IMMEDIATE, why)`` where the device or the operator reports it at once — the issue's
    p99 ≤ 200 ms applies there; ``(WATCHDOG, which)`` where it is seen only when a watchdog expires (the
    figures of ``harness.demo.LOADED_HOST`` on the rig); ``(CYCLE, why)`` where the policy of
    :func:`expected` lets the step under way finish (the drill cycle is ~2 s on the fake unit)."""
    drilling = state.leaf == "drilling" and not state.name.endswith("@entry")
    n = fault.name
    if n in ("operator.pause", "operator.stop"):
        return CYCLE, "taken at the next safe point by design"
    if n == "host.loop_stall":
        return CYCLE, "rides through: the job goes on"
    if n == "drill.no_breakthrough":
        return CYCLE, "judged when the feed reaches depth"
    if n == "host.disk_full":
        return CYCLE, "seen at the journal's next write (the ends of a step; none while paused)"
    if n == "host.sigkill":
        return WATCHDOG, ("the devices' own: the drill unit's comm timeout (3 s on the rig), the mandrel's "
                          "heartbeat consumer")
    if n in ("arm.link_dropped", "arm.frozen", "arm.reboot"):
        if drilling:
            return CYCLE, "the arm stands still while drilling: the cycle may finish first"
        return WATCHDOG, "the arm driver's state timeout (robot.state_timeout_s, 3 s on the rig) or a closed socket"
    if n == "drill.link_lost":
        return WATCHDOG, ("nothing reaches the unit: its own comm timeout stops the spindle (comm_timeout_ms, 3 s on "
                          "the rig, 0.5 s in config/cell.yaml)")
    if n == "drill.comm_timeout":
        return WATCHDOG, ("a hung unit keeps its spindle as it was until it answers again (the fake's hang lasts "
                          "until the way back); seen after drill.link_timeout_s (5 s on the rig); on a cell only "
                          "the unit's hardware watchdog or the e-stop circuit stops it")
    if n in ("mandrel.heartbeat_lost", "mandrel.link_lost"):
        if drilling:
            return CYCLE, "the mandrel holds its clamp by itself: the cycle may finish first"
        return WATCHDOG, "heartbeat_misses × heartbeat_period_s (4 s on the rig) or mandrel.pdo_timeout_s"
    if n == "drill.overcurrent" and state.name in ("drilling.breakthrough", "drilling.feed_back"):
        return CYCLE, "past the breakthrough a blunt drill cuts nothing: it trips at the next hole"
    if n == "drill.overcurrent" and state.name == "drilling.spindle_up":
        return CYCLE, "a blunt drill trips only once it cuts: from the feed's entry into the material"
    if n == "camera.flood":
        return CYCLE, "the driver drops what it cannot take: the job goes on"
    if n == "camera.hang":
        return WATCHDOG, "camera.liveness_timeout_s (5 s on the rig)"
    if n == "camera.tracker_lost":
        return WATCHDOG, "the tracker's reacquire timeout"
    return IMMEDIATE, "the device reports it, or the operator or host orders it"


def cells(with_camera: bool = False) -> list[tuple[State, Fault, Expected | NotApplicable]]:
    """Every cell: each fault in each state, and the operator's commands at each state's boundary too."""
    out = []
    for s in STATES + BOUNDARIES:
        if s.camera and not with_camera:
            continue
        for f in FAULTS:
            if f.device == "camera" and not with_camera:
                continue
            if s in BOUNDARIES and f.kind != "operator":
                continue
            out.append((s, f, expected(s, f)))
    return out


#: the fixed sample ``make test`` runs (tests/faults/test_matrix.py); bench/faults.py runs every cell
CI_SAMPLE: tuple[tuple[str, str], ...] = (
    ("drilling.feeding", "drill.stall"),  # a device fault with the spindle in the material
    ("drilling.feeding", "host.sigkill"),  # a crash mid-drill, the restart, the operator's unwind
    ("drilling.feeding", "arm.protective_stop"),  # a robot safety stop mid-drill: paused, the pendant, resume
)


def find(state: str, fault: str) -> tuple[State, Fault, Expected | NotApplicable]:
    s = next(x for x in STATES + BOUNDARIES if x.name == state)
    f = next(x for x in FAULTS if x.name == fault)
    return s, f, expected(s, f)
