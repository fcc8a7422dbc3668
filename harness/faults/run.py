"""One fault cell on a :class:`harness.faults.rig.FaultRig`: start the matrix job, wait for the state
(and the moment inside it, read from the fakes' truth), inject the fault, see where the cell settles,
score it against :func:`harness.faults.matrix.expected` and the fakes' ground truth, bring the cell
back, and — where the table says the job goes on, or after a restart — finish the job and check that
every nutplate hole was drilled once, the interrupted one never again."""

from __future__ import annotations

import os
import resource
import signal
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import yaml

from harness.faults.matrix import STATES, Expected, Fault, NotApplicable, State
from harness.faults.rig import FaultRig, RigBroken

__all__ = ["CellResult", "run_cell", "matrix_job", "INJECT", "CLEAR"]

REPO = Path(__file__).resolve().parents[2]


def matrix_job(workpiece: str, vision: bool = False) -> dict[str, Any]:
    """The job of every cell: ``config/jobs/drill-plate.yaml`` (``drill-plate-vision.yaml`` on the rig with
    the camera: the scan and IBVS) on one reference hole (both nutplate holes), on a workpiece of its own
    (so that each cell starts with an undrilled journal)."""
    name = "drill-plate-vision.yaml" if vision else "drill-plate.yaml"
    job = yaml.safe_load((REPO / "config" / "jobs" / name).read_text())
    job["name"] = f"fault matrix: {workpiece}"
    job["workpiece"] = workpiece
    job["holes"] = [1]
    return job


@dataclass
class CellResult:
    state: str
    fault: str
    applicable: bool
    passed: bool = False
    why_not: str = ""
    failures: list[str] = field(default_factory=list)
    settled: str | None = None
    job_status: str | None = None
    hole_state: str | None = None
    detect_s: float | None = None
    safe: dict[str, float | None] = field(default_factory=dict)
    way_back: list[str] = field(default_factory=list)
    drilled: dict[str, int] = field(default_factory=dict)
    resumed: str | None = None
    duration_s: float = 0.0
    notes: list[str] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


# == the faults ===========================================================================================

def _disk_full(rig: FaultRig) -> None:
    """No file of the daemon's process may be written: RLIMIT_FSIZE 0 (EFBIG, which SQLite reports as
    SQLITE_IOERR_WRITE).  A limit at the journal's current size is not reliable: after a checkpoint SQLite
    reuses the WAL's pages and dozens of commits still pass (tests/daemon/test_disk_full.py)."""
    resource.prlimit(rig.daemon.proc.pid, resource.RLIMIT_FSIZE, (0, resource.RLIM_INFINITY))


def _disk_freed(rig: FaultRig) -> None:
    if rig.daemon.proc.poll() is None:
        resource.prlimit(rig.daemon.proc.pid, resource.RLIMIT_FSIZE, (resource.RLIM_INFINITY, resource.RLIM_INFINITY))


def _stall(rig: FaultRig) -> None:
    pid = rig.daemon.proc.pid
    os.kill(pid, signal.SIGSTOP)
    try:
        time.sleep(0.5)
    finally:
        os.kill(pid, signal.SIGCONT)


INJECT: dict[str, Callable[[FaultRig], Any]] = {
    "arm.link_dropped": lambda r: r.ur("drop"),
    "arm.frozen": lambda r: r.ur("freeze", on=True),
    "arm.protective_stop": lambda r: r.ur("protective_stop", reason="fault matrix"),
    "arm.emergency_stop": lambda r: r.ur("emergency_stop"),
    "arm.reboot": lambda r: r.ur("reboot", down_s=3.0, power="off"),  # as a real UR boots: powered off
    "camera.hang": lambda r: r.davis("freeze", on=True),
    "camera.flood": lambda r: r.davis("flood", rate_hz=12e6, duration_s=1.0),
    "camera.garbage": lambda r: r.davis("garbage", n_bytes=4096),
    "camera.tracker_lost": lambda r: r.davis("blind", on=True),
    "drill.stall": lambda r: r.drill("stall", on=True),
    # ×18: the fake's range that trips the 12 A limit at this job's feed without seizing (fakes/README.md)
    "drill.overcurrent": lambda r: r.drill("blunt", factor=18.0),
    "drill.comm_timeout": lambda r: r.drill("freeze", on=True),
    "drill.link_lost": lambda r: r.drill("kill_link", on=True),
    "drill.no_breakthrough": lambda r: r.drill("no_breakthrough", on=True),
    "mandrel.jam": lambda r: r.mandrel("jam", on=True),
    "mandrel.clamp_lost": lambda r: r.mandrel("lose_clamp", on=True),
    "mandrel.emcy": lambda r: r.mandrel("overcurrent"),
    "mandrel.heartbeat_lost": lambda r: r.mandrel("stop_heartbeat"),
    "mandrel.link_lost": lambda r: r.mandrel("kill_link"),
    "operator.pause": lambda r: r.call("pause"),
    "operator.stop": lambda r: r.call("stop"),
    "operator.abort": lambda r: r.call("abort", {"reason": "fault matrix"}),
    "host.sigterm": lambda r: r.signal_daemon(signal.SIGTERM),
    "host.sigkill": lambda r: r.signal_daemon(signal.SIGKILL),
    "host.loop_stall": _stall,
    "host.disk_full": _disk_full,
}

#: the cause removed at the cell (beyond :meth:`FaultRig.clear_all_hooks`)
CLEAR: dict[str, Callable[[FaultRig], Any]] = {
    "camera.hang": lambda r: r.davis("freeze", on=False),
    "camera.tracker_lost": lambda r: r.davis("blind", on=False),
    "mandrel.heartbeat_lost": lambda r: r.mandrel("start_heartbeat"),
    "mandrel.link_lost": lambda r: r.mandrel("restore_link"),
    "host.disk_full": _disk_freed,
}


# == reaching the state ===================================================================================

class _Phase:
    """The moment inside a state, from the fakes' truth (checked every 10 ms)."""

    def __init__(self, rig: FaultRig, phase: str | None):
        self.rig, self.phase = rig, phase
        self.peak = 0.0
        self.breakthroughs0: int | None = None

    def _breakthroughs(self) -> int:
        return sum(1 for e in self.rig.drill("events") if e.get("event") == "breakthrough")

    def reached(self) -> bool:
        t = self.rig.truth
        last = t.latest()
        a, d, m = last["arm"], last["drill"], last["mandrel"]
        p = self.phase
        if p is None:
            return True
        if p == "moving":
            arm = t.arm.between(time.monotonic() - 0.1, time.monotonic() + 1)
            return len(arm) >= 2 and float(((arm[-1].p - arm[0].p) ** 2).sum() ** 0.5) / max(
                arm[-1].t - arm[0].t, 1e-3) > 0.005
        if p in ("mandrel_out", "mandrel_in"):
            if m is None:
                return False
            if p == "mandrel_out":
                return m.position_m > 0.002
            self.peak = max(self.peak, m.position_m)
            return m.position_m < self.peak - 0.001
        if p == "clamp_rising":
            return m is not None and m.clamp_n > 50.0
        if d is None:
            return False
        if self.breakthroughs0 is None:
            self.breakthroughs0 = self._breakthroughs()
        if p == "spindle_up":
            return d.rpm > 100.0 and d.feed_m < 0.0003
        if p == "feeding":
            return d.feed_m > 0.0015 and self._breakthroughs() == self.breakthroughs0
        if p == "breakthrough":
            return self._breakthroughs() > self.breakthroughs0
        if p == "feed_back":
            self.peak = max(self.peak, d.feed_m)
            return d.rpm > 100.0 and d.feed_m < self.peak - 0.0005
        raise ValueError(f"unknown phase {p!r}")


class NotReached(RuntimeError):
    """The state was not reached: the job ended or faulted before it (nothing was injected yet)."""


def _reach(rig: FaultRig, state: State, since: float, timeout: float) -> float:
    """Wait until the cell is in ``state`` at its phase; the monotonic time then."""
    deadline = time.monotonic() + timeout
    phase = _Phase(rig, state.phase)
    entered = None
    while time.monotonic() < deadline:
        e = rig.watch.first_after(since, (state.leaf,))
        if e is not None and entered is None:
            entered = e[0]
        if entered is not None:
            leaf = rig.watch.leaf or ""
            if not (leaf == state.leaf or leaf.endswith("." + state.leaf)):
                raise NotReached(f"left {state.leaf} (now {leaf}) before its phase {state.phase} was seen")
            if phase.reached():
                return time.monotonic()
        elif rig.watch.first_after(since, ("fault",)) is not None:
            e = rig.watch.first_after(since, ("fault",))
            raise NotReached(f"the cell faulted before {state.name} ({e[2]})")
        time.sleep(0.005)
    raise NotReached(f"{state.name} not reached in {timeout:g} s (last state {rig.watch.leaf})")


#: how long a cell that is expected to stay where it was (paused) is watched for another state
STAY_S = 5.0


def _wait_settled(rig: FaultRig, exp: Expected, since: float, timeout: float,
                  stays: str | None = None) -> tuple[str | None, float | None]:
    """The state the cell settles in after the fault at ``since`` and when; a cell already in ``stays``
    (paused) that is expected there settles by staying in it for :data:`STAY_S` (no time: it never left)."""
    deadline = time.monotonic() + timeout
    want = exp.settle
    while time.monotonic() < deadline:
        stayed = (stays is not None and (stays in want or "*" in want) and time.monotonic() - since > STAY_S
                  and rig.watch.leaf == stays and rig.watch.first_after(since, ("idle", "fault", "stopping")) is None)
        if stayed:
            return stays, None
        if "*" in want:
            e = rig.watch.first_after(since, ("idle", "fault", "paused"))
        else:
            e = rig.watch.first_after(since, want)
        if e is not None:
            return e[1], e[0]
        time.sleep(0.01)
    return rig.watch.leaf, None


def _wait_idle_after_job(rig: FaultRig, timeout: float) -> str:
    return rig.daemon.wait_state_in(("idle", "fault", "paused"), timeout)["state"]


# == one cell =============================================================================================

def run_cell(rig: FaultRig, state: State, fault: Fault, exp: Expected | NotApplicable, index: int,
             *, resume: bool = True, reach_timeout: float = 180.0) -> CellResult:
    """Run one cell; never raises for a cell that fails (its failures are in the result), raises
    :class:`RigBroken` when the cell could not be brought back (the caller rebuilds the rig)."""
    res = CellResult(state.name, fault.name, not isinstance(exp, NotApplicable))
    if isinstance(exp, NotApplicable):
        res.why_not = exp.why
        return res
    t_cell = time.monotonic()
    try:
        try:
            _run(rig, state, fault, exp, index, res, t_cell, resume, reach_timeout)
        except NotReached as exc:
            # the cell faulted on its own before the fault was injected (a loaded host: a watchdog): said in
            # the result, and the cell is run once more from idle
            res.notes.append(f"first attempt: {exc}; robot messages {rig.ur('state').get('messages', [])[-3:]}")
            res.way_back += rig.back_to_idle()
            rig.clear_all_hooks()
            _run(rig, state, fault, exp, index + 1000, res, time.monotonic(), resume, reach_timeout)
    except RigBroken:
        raise
    except Exception as exc:  # noqa: BLE001 — the cell failed; the rig is brought back for the next one
        res.failures.append(f"{type(exc).__name__}: {exc}")
        try:
            res.notes.append(f"robot messages: {rig.ur('state').get('messages', [])[-5:]}")
        except Exception:  # noqa: BLE001
            pass
        rig.clear_all_hooks()
        try:
            rig.clear_robot_stops()
        except Exception as e2:  # noqa: BLE001
            res.notes.append(f"pendant: {e2}")
        res.way_back += rig.back_to_idle()
    res.passed = not res.failures
    res.duration_s = round(time.monotonic() - t_cell, 1)
    return res


def _run(rig: FaultRig, state: State, fault: Fault, exp: Expected, index: int, res: CellResult, t_cell: float,
         resume: bool, reach_timeout: float) -> None:
    res.way_back += rig.back_to_idle()
    rig.clear_all_hooks()
    workpiece = f"fm-{index:03d}"
    job = matrix_job(workpiece, vision=rig.with_camera)
    gt0 = len(rig.drill("drilled"))
    since = time.monotonic()
    start = rig.call("start", {"job": job, "source": f"fault matrix cell {index}"})
    job_id = start["job_id"]
    if state.name == "paused":
        _reach(rig, next(s for s in STATES if s.name == "approaching"), since, reach_timeout)
        since = time.monotonic()  # before the call: the pause may be taken (and announced) before it returns
        rig.call("pause")
    t_in = _reach(rig, state, since, reach_timeout)
    drilling = [h for h in rig.call("holes", {"workpiece": workpiece})["holes"] if h["state"] == "drilling"]
    t_fault = time.monotonic()
    INJECT[fault.name](rig)
    res.notes.append(f"injected {t_fault - t_in:.3f} s after the phase was seen")

    # -- where it settles ----------------------------------------------------------------------------
    if fault.name in ("host.sigterm", "host.sigkill"):
        st = rig.restart_daemon(kill=fault.name == "host.sigkill")
        res.settled, t_settled = st["state"], None
        if st.get("recovered"):
            res.notes.append(f"recovered at start-up: {st['recovered']}")
    else:
        res.settled, t_settled = _wait_settled(rig, exp, t_fault, 120.0,
                                               stays=state.leaf if state.name == "paused" else None)
        res.detect_s = None if t_settled is None else round(t_settled - t_fault, 3)
    if "*" not in exp.settle and res.settled not in exp.settle:
        res.failures.append(f"settled in {res.settled}, expected {' or '.join(exp.settle)}")
    # the tool: out of the hole by itself where the table says so (polled: the unwinding takes seconds)
    deadline = time.monotonic() + 30.0
    tool = None
    while time.monotonic() < deadline:
        tool = (rig.status().get("interlock") or {}).get("tool")
        if tool in (None, "free") or exp.tool_auto_unwound is not True:
            break
        time.sleep(0.1)
    res.notes.append(f"tool after the fault: {tool}")
    tool_unknown = tool == "unknown"  # the mandrel not connected yet (a restart that faulted): seen after reset
    if exp.tool_auto_unwound is True and tool not in (None, "free", "unknown"):
        res.failures.append(f"the tool was left {tool} (expected it taken out of the hole automatically)")
    def journal_checks() -> None:
        """The job's and the holes' journal states (what is committed)."""
        rec = rig.call("job", {"id": job_id})
        res.job_status = rec["status"]
        rows = {(h["ref"], h["side"]): h for h in rig.call("holes", {"workpiece": workpiece})["holes"]}
        if any(h["state"] == "drilling" for h in rows.values()):
            res.failures.append("a hole was left 'drilling' in the journal")
        if drilling:
            h = drilling[0]
            res.hole_state = rows[(h["ref"], h["side"])]["state"]
            if exp.hole is not None and res.hole_state not in exp.hole:
                res.failures.append(f"hole {h['ref']}{h['side']:+d} is {res.hole_state}, expected "
                                    f"{' or '.join(exp.hole)}")
        if exp.job != "completed" and res.job_status not in exp.job.split("|") and exp.settle != ("*",):
            res.failures.append(f"job {res.job_status}, expected {exp.job}")

    # the journal cannot write (its disk full): what it holds is checked once the way back has written it
    pending = bool(rig.call("job", {"id": job_id}).get("journal_pending"))
    if pending:
        res.notes.append("the journal's records waited in memory: checked after the way back")
    else:
        journal_checks()

    # -- the way back --------------------------------------------------------------------------------
    rig.clear_all_hooks()
    if fault.name in CLEAR:
        try:
            CLEAR[fault.name](rig)
        except Exception as exc:  # noqa: BLE001
            res.notes.append(f"clearing {fault.name}: {exc}")
    if fault.kind == "safety_stop" or fault.name == "arm.reboot":
        res.way_back += rig.clear_robot_stops()
    if res.settled == "paused" and exp.completes:
        deadline = time.monotonic() + 30.0
        while True:
            try:
                rig.call("resume")
                res.way_back.append("resume")
                break
            except Exception as exc:  # noqa: BLE001 — the stop clears at the robot first
                if time.monotonic() > deadline:
                    res.failures.append(f"resume refused for 30 s: {exc}")
                    break
                time.sleep(0.3)
    if pending:
        res.way_back += rig.back_to_idle()  # reset: the backlog written, holes left drilling → needs_inspection
        journal_checks()
    if exp.completes:
        end = _wait_idle_after_job(rig, 240.0)
        rec = rig.call("job", {"id": job_id})
        res.resumed = rec["status"]
        if rec["status"] != "completed" and exp.job != "completed|failed":
            res.failures.append(f"after {'; '.join(res.way_back) or 'the fault'} the job ended {rec['status']} "
                                f"({rec.get('reason')}), expected completed")
        if end != "idle":
            res.way_back += rig.back_to_idle()
    res.way_back += rig.back_to_idle()

    # -- restart the job where it was left: the next undrilled hole is the one drilled ------------------
    if resume and not exp.completes:
        waiting = [h for h in rig.call("holes", {"workpiece": workpiece})["holes"] if h["state"] == "needs_inspection"]
        if waiting:  # the next job on this workpiece waits for the operator's decision on that hole
            from cellctl.operator.client import RpcError

            try:
                rig.call("start", {"job": job, "source": f"fault matrix cell {index}, before the decision"})
                res.failures.append(f"a job started with hole #{waiting[0]['id']} needing inspection")
                _wait_idle_after_job(rig, 240.0)
            except RpcError as exc:
                if f"hole #{waiting[0]['id']}" not in str(exc):
                    res.failures.append(f"start refused without naming hole #{waiting[0]['id']}: {exc}")
        for h in waiting:
            if h["state"] == "needs_inspection":
                rig.call("hole", {"action": "inspect", "id": h["id"],
                                  "reason": "fault matrix: inspected, accepted"})
                res.way_back.append(f"hole inspect {h['id']}")
        job2 = rig.call("start", {"job": job, "source": f"fault matrix cell {index}, again"})["job_id"]
        _wait_idle_after_job(rig, 240.0)
        rec2 = rig.call("job", {"id": job2})
        res.resumed = rec2["status"]
        if rec2["status"] != "completed":
            res.failures.append(f"the job started again ended {rec2['status']} ({rec2.get('reason')})")
        res.way_back += rig.back_to_idle()

    # -- the ground truth ------------------------------------------------------------------------------
    gt = rig.drill("drilled")[gt0:]
    for r in gt:
        key = f"{r.get('ref_hole')}{r.get('nutplate')}"
        res.drilled[key] = res.drilled.get(key, 0) + 1
    twice = [k for k, n in res.drilled.items() if n > 1]
    if twice:
        res.failures.append(f"drilled twice: {twice}")
    final = {(h["ref"], h["side"]): h["state"] for h in rig.call("holes", {"workpiece": workpiece})["holes"]}
    for side, name in ((1, "+x"), (-1, "-x")):
        st = final.get((1, side))
        if (res.resumed == "completed") and st not in ("drilled", "needs_inspection"):
            res.failures.append(f"nutplate hole 1{name} ended {st}: skipped silently")
        if st == "drilled" and res.drilled.get(f"1{name}", 0) == 0 and not any(
                w.startswith("hole inspect") for w in res.way_back):
            res.failures.append(f"nutplate hole 1{name} is 'drilled' in the journal but was never drilled")
    if tool_unknown and exp.tool_auto_unwound is True and "unwind" in res.way_back:
        res.failures.append("the tool was found in the hole once the mandrel was back (expected it out)")
    res.failures += [w[len("FAILED: "):] for w in res.way_back if w.startswith("FAILED: ")]
    res.way_back = [w for w in res.way_back if not w.startswith("FAILED: ")]
    res.safe = rig.truth.time_to_safe(t_fault, t_fault + 30.0)  # the way back took longer than that
    res.failures += rig.truth.violations(t_cell, time.monotonic())
    if res.failures:
        res.notes.append(f"robot messages: {rig.ur('state').get('messages', [])[-5:]}")
