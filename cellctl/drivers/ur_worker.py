"""The arm worker: a process that owns ``ur_rtde`` and runs the servo loop at the controller's rate.

``ur_rtde``'s constructors hold the GIL while they wait for the controller, and the servo stream must not
be starved by the daemon or perception, so everything that touches ``ur_rtde`` lives here, in its own
process (:class:`cellctl.drivers.ur_arm.UrArm` spawns it).

Loop (one thread): wait for the next RTDE state (polled every 0.5 ms), send it to the parent, take new
commands, step the active job (a generator stepped once per state: servo stream, move monitor, contact
watch).  Calls that block inside ``ur_rtde`` (script upload, dashboard, zeroing the sensor) run on a
helper thread while the loop keeps publishing states; ``ur_rtde`` releases the GIL inside them.

Pipes: ``cmd`` (duplex) carries ``(id, name, kwargs)`` requests and ``(id, "ok", result)`` /
``(id, "error", kind, message)`` replies; ``state`` carries packed states (:data:`STATE`).
"""

from __future__ import annotations

import os
import queue
import struct
import threading
import time
import traceback
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any, Callable, Generator

import numpy as np

__all__ = ["STATE", "worker_main", "WorkerSettings", "WorkerLimits"]

# controller_time, host_time, q, qd, tcp_pose, tcp_force, robot_mode, safety_mode, safety_bits, runtime_state,
# program_running, servo period p (last cycle, s)
STATE = struct.Struct("<dd6d6d6d6diiII?d")
PROTECTIVE_BITS = 1 << 2
EMERGENCY_BITS = (1 << 5) | (1 << 6) | (1 << 7)


class WorkerError(Exception):
    kind = "fault"


class Refused(WorkerError):
    kind = "refused"


class Stopped(WorkerError):
    kind = "protective_stop"


class Superseded(WorkerError):
    kind = "superseded"


@dataclass(frozen=True)
class WorkerLimits:
    """The servo stream's joint limits (rad, rad/s, rad/s², rad/s³; the profile's scaled by
    ``robot.servo_limit_scale``)."""

    position_min: tuple[float, ...]
    position_max: tuple[float, ...]
    velocity: tuple[float, ...]
    acceleration: tuple[float, ...]
    jerk: tuple[float, ...]


@dataclass(frozen=True)
class WorkerSettings:
    """What the worker process is given (picklable across ``spawn``): every value comes from the cell's
    ``robot`` section (:meth:`cellctl.drivers.ur_arm.UrArm.worker_settings`); none has a default here."""

    host: str
    rate_hz: float
    servo_lookahead_s: float
    servo_gain: float
    servo_arrival_tolerance: float  # rad
    velocity_target_timeout_s: float
    controller_watchdog_hz: float  # 0: no RTDE input watchdog
    nice: int
    rt_priority: int  # 0: normal scheduling
    cpu: int | None  # pinned to this CPU, or not pinned
    limits: WorkerLimits


Job = Generator[None, None, Any]

#: how long a refused command waits for the state stream to say why (a safety stop shows a cycle or two late)
REFUSAL_SETTLE_S = 0.05


class ArmWorker:
    def __init__(self, settings: WorkerSettings, cmd_conn, state_conn):
        import rtde_control
        import rtde_receive

        from cellctl.control.servo import JointServo, ServoLimits

        self.s = settings
        self.cmd = cmd_conn
        self.state_conn = state_conn
        self.host = settings.host
        self.rate = float(settings.rate_hz)
        self.dt = 1.0 / self.rate
        self.r = rtde_receive.RTDEReceiveInterface(self.host, self.rate)
        self.c = rtde_control.RTDEControlInterface(self.host, self.rate)
        lim = settings.limits
        self.limits = ServoLimits(*(np.array(getattr(lim, k)) for k in ("position_min", "position_max", "velocity",
                                                                         "acceleration", "jerk")))
        self.servo = JointServo(self.limits, self.dt)
        self.inbox: queue.Queue = queue.Queue()
        self.executor = ThreadPoolExecutor(1, thread_name_prefix="ur-blocking")
        self.blocking: Future | None = None
        self.motion: tuple[int, str, Job] | None = None  # (request id, name, job)
        self.others: list[tuple[int, str, Job]] = []
        self.state: dict[str, Any] = {}
        self.last_ts = -1.0
        self.last_cycle = time.monotonic()
        self.servo_request: int | None = None
        self.velocity_deadline = 0.0
        self.exiting = False
        self.send_lock = threading.Lock()
        self.slow_cycle_s = 2.0 * self.dt
        self.slow_cycles = 0
        self._sent = False
        self._servo_ts: float | None = None
        self.late_steps = 0
        self._last_sample = None
        self.twist = np.zeros(6)  # stream_twist: the newest twist (base frame), its ramp and its deadline
        self.twist_acc = 0.5
        self.twist_stop_dec = 3.0
        self.twist_deadline = 0.0
        self.twist_expiries = 0
        self.twist_error: tuple[str, str] | None = None  # why the last stream ended, for the next call

    # -- plumbing ---------------------------------------------------------------------------------------------
    def reply(self, rid: int, ok: bool, payload: Any = None, kind: str = "fault") -> None:
        if rid < 0:
            return
        with self.send_lock:
            try:
                self.cmd.send((rid, "ok", payload) if ok else (rid, "error", kind, str(payload)))
            except (OSError, EOFError, BrokenPipeError):
                self.exiting = True

    def reader(self) -> None:
        while True:
            try:
                msg = self.cmd.recv()
            except (EOFError, OSError):
                self.exiting = True  # the parent is gone: stop the arm and exit
                return
            self.inbox.put(msg)

    def read_state(self) -> bool:
        r = self.r
        ts = r.getTimestamp()
        if ts == self.last_ts:
            return False
        self.last_ts = ts
        now = time.monotonic()
        st = self.state
        st["controller_time"] = ts
        st["host_time"] = now
        st["q"] = np.array(r.getActualQ())
        st["qd"] = np.array(r.getActualQd())
        st["pose"] = r.getActualTCPPose()
        st["force"] = np.array(r.getActualTCPForce())
        st["robot_mode"] = r.getRobotMode()
        st["safety_mode"] = r.getSafetyMode()
        st["safety_bits"] = r.getSafetyStatusBits()
        st["runtime_state"] = r.getRuntimeState()
        st["program_running"] = st["runtime_state"] == 2
        period = now - self.last_cycle
        self.last_cycle = now
        try:
            self.state_conn.send_bytes(STATE.pack(ts, now, *st["q"], *st["qd"], *st["pose"], *st["force"],
                                                  st["robot_mode"], st["safety_mode"], st["safety_bits"],
                                                  st["runtime_state"], st["program_running"], period))
        except (OSError, BrokenPipeError):
            self.exiting = True
        return True

    def stopped_reason(self) -> str | None:
        bits = self.state.get("safety_bits", 0)
        if bits & EMERGENCY_BITS:
            return f"emergency stop on the controller at {self.host} (safety mode {self.state['safety_mode']})"
        if bits & PROTECTIVE_BITS:
            return f"protective stop on the controller at {self.host}"
        return None

    def run_blocking(self, fn: Callable[[], Any]) -> Job:
        """Run a blocking ``ur_rtde`` call on the helper thread; yields until it returns."""
        while self.blocking is not None:
            yield
        fut = self.executor.submit(fn)
        self.blocking = fut
        try:
            while not fut.done():
                yield
        finally:
            self.blocking = None
        return fut.result()

    def ensure_program(self) -> Job:
        """Make sure the control script runs (after a protective stop was unlocked, or a watchdog stop)."""
        reason = self.stopped_reason()
        if reason:
            raise Stopped(f"{reason}: commands are refused until it is cleared")
        if self.state.get("program_running"):
            return
        ok = yield from self.run_blocking(self.c.reuploadScript)
        deadline = time.monotonic() + 5.0
        while not self.state.get("program_running"):
            if time.monotonic() > deadline:
                raise WorkerError(f"the control script does not run on {self.host} after re-upload "
                                  f"(reuploadScript returned {ok})")
            yield
        yield from self.setup_watchdog()

    def setup_watchdog(self) -> Job:
        hz = float(self.s.controller_watchdog_hz)
        if hz > 0:
            yield from self.run_blocking(lambda: self.c.setWatchdog(hz))

    # -- jobs -------------------------------------------------------------------------------------------------
    def wait_async(self, started: Callable[[], bool], what: str, target_q: np.ndarray | None,
                   target_pose: np.ndarray | None, budget: float) -> Job:
        yield from self.free()
        before = self.c.getAsyncOperationProgressEx()
        op0 = before.operationId()
        self._sent = True
        if not started():
            raise (yield from self.refused(what))
        deadline = time.monotonic() + budget
        seen = False
        while True:
            yield
            reason = self.stopped_reason()
            if reason:
                raise Stopped(f"{what} interrupted: {reason}")
            if not self.state.get("program_running"):
                raise WorkerError(f"{what}: the control script stopped on {self.host}")
            st = self.c.getAsyncOperationProgressEx()
            if st.isAsyncOperationRunning() or st.operationId() != op0:
                seen = True
            if seen and not st.isAsyncOperationRunning():
                break
            if time.monotonic() > deadline:
                raise WorkerError(f"{what} did not finish within {budget:.1f} s")
        q = self.state["q"]
        return {"q": q.tolist()}

    def refused(self, what: str) -> Job:
        """Why the controller did not accept ``what``: it refuses at once when a safety stop (or the script's
        end) comes, while the state stream shows it a cycle or two later — so fresh states are read for up
        to :data:`REFUSAL_SETTLE_S` before the refusal is classified (the fault matrix's return home × e-stop
        faulted the cell on a "not accepted" that was the e-stop)."""
        deadline = time.monotonic() + REFUSAL_SETTLE_S
        while not self.stopped_reason() and self.state.get("program_running") and time.monotonic() < deadline:
            yield
        return self.failure(what)

    def failure(self, what: str) -> WorkerError:
        reason = self.stopped_reason()
        if reason:
            return Stopped(f"{what} refused: {reason}")
        if not self.state.get("program_running"):
            return WorkerError(f"{what} refused: the control script is not running on {self.host}")
        return WorkerError(f"{what} was not accepted by the controller at {self.host}")

    def job_move_joints(self, q, speed, acceleration) -> Job:
        yield from self.ensure_program()
        q = self.limits.check(q, "move_joints target")
        dist = float(np.max(np.abs(q - self.state["q"])))
        budget = 3.0 + 2.0 * (dist / max(speed, 1e-3) + speed / max(acceleration, 1e-3))
        return (yield from self.wait_async(lambda: self.c.moveJ(q.tolist(), speed, acceleration, True),
                                           "move_joints", q, None, budget))

    def job_move_linear(self, pose, speed, acceleration) -> Job:
        yield from self.ensure_program()
        dist = float(np.linalg.norm(np.asarray(pose[:3]) - np.asarray(self.state["pose"][:3])))
        budget = 3.0 + 2.0 * (dist / max(speed, 1e-3) + speed / max(acceleration, 1e-3)) + 5.0
        return (yield from self.wait_async(lambda: self.c.moveL(list(pose), speed, acceleration, True),
                                           "move_linear", None, np.asarray(pose), budget))

    def servo_cycle(self) -> None:
        """One servoJ setpoint, aligned to the controller's clock: when states were missed (this process
        was late), the trajectory advances by as many periods as the controller did."""
        ts = self.state["controller_time"]
        steps = 1 if self._servo_ts is None else int(round((ts - self._servo_ts) / self.dt))
        self._servo_ts = ts
        sample = None
        for _ in range(min(max(steps, 0), 10)):
            sample = self.servo.step()
        if sample is None:
            return  # the same controller cycle again: its setpoint is already sent
        self.late_steps += max(steps - 1, 0)
        self._sent = True
        self.c.servoJ(sample.q.tolist(), 0.0, 0.0, self.dt, self.s.servo_lookahead_s, self.s.servo_gain)
        self._last_sample = sample

    def job_servo(self) -> Job:
        """The servo stream: runs while a servo target (position, velocity, stop) is active."""
        yield from self.ensure_program()
        tol = float(self.s.servo_arrival_tolerance)
        while True:
            reason = self.stopped_reason()
            if reason:
                self.servo.reset(self.state["q"])
                raise Stopped(f"servo stream interrupted: {reason}")
            if not self.state.get("program_running") and self.blocking is None:
                self.servo.reset(self.state["q"])
                raise WorkerError(f"servo stream: the control script stopped on {self.host} "
                                  "(controller watchdog or a runtime error; see its log)")
            if self.servo.mode == "velocity" and time.monotonic() > self.velocity_deadline:
                self.servo.stop()  # no fresh velocity target: the stream stops itself (stalled caller)
            if self.blocking is not None:
                yield
                continue
            self.servo_cycle()
            sample = self._last_sample
            if sample is not None and sample.finished:
                err = float(np.max(np.abs(self.state["q"] - sample.q)))
                if self.servo.mode == "stopping" or err < tol:
                    yield from self.run_blocking(lambda: self.c.servoStop(4.0))
                    mode = self.servo.mode
                    self.servo.reset(self.state["q"])
                    return {"q": self.state["q"].tolist(), "mode": mode}
            yield

    def job_speed_linear(self, twist, frame, acceleration, rid: int = -1) -> Job:
        """speedL, re-sent every cycle (that stream is also the controller watchdog's kick)."""
        yield from self.ensure_program()
        v = np.asarray(twist, dtype=float)
        yield from self.free()
        if frame == "tool":
            from scipy.spatial.transform import Rotation
            R = Rotation.from_rotvec(self.state["pose"][3:]).as_matrix()
            v = np.concatenate([R @ v[:3], R @ v[3:]])
        self._sent = True
        if not self.c.speedL(v.tolist(), acceleration, 0.0):
            raise (yield from self.refused("speed_linear"))
        self.reply(rid, True, {"twist_base": v.tolist()})
        while True:
            yield
            reason = self.stopped_reason()
            if reason:
                raise Stopped(f"speed_linear interrupted: {reason}")
            if self.blocking is None:
                self._sent = True
                self.c.speedL(v.tolist(), acceleration, 0.0)

    def job_stream_twist(self) -> Job:
        """speedL re-sent every cycle with the newest twist of :meth:`handle`'s ``stream_twist`` (visual
        servoing at the controller's rate).  Watchdog: no update for ``timeout_s`` → the twist becomes zero
        with the stop deceleration, the arm comes to rest and the stream ends (the caller stalled or died)."""
        try:
            return (yield from self._stream_twist())
        except WorkerError as exc:  # nobody awaits this job: the next stream_twist call gets the error
            self.twist_error = (exc.kind, str(exc))
            raise

    def _stream_twist(self) -> Job:
        yield from self.ensure_program()
        yield from self.free()
        expired = False
        while True:
            reason = self.stopped_reason()
            if reason:
                raise Stopped(f"stream_twist interrupted: {reason}")
            if not self.state.get("program_running") and self.blocking is None:
                raise WorkerError(f"stream_twist: the control script stopped on {self.host} "
                                  "(controller watchdog or a runtime error; see its log)")
            if not expired and time.monotonic() > self.twist_deadline:
                expired = True
                self.twist_expiries += 1
                self.twist = np.zeros(6)
                self.twist_acc = self.twist_stop_dec
            if self.blocking is None:
                self._sent = True
                self.c.speedL(self.twist.tolist(), self.twist_acc, 0.0)
                if expired and float(np.max(np.abs(self.state["qd"]))) < 1e-3:
                    yield from self.run_blocking(lambda: self.c.speedStop(max(self.twist_stop_dec, 0.05)))
                    return {"expired": True}
            yield

    def free(self) -> Job:
        """Yield until no blocking call is in flight (ur_rtde's control interface is used by one thread at a time)."""
        while self.blocking is not None:
            yield

    def job_stop(self, deceleration) -> Job:
        kind = self.motion[1] if self.motion else None
        if kind == "servo":
            if self.servo_request is not None:
                self.reply(self.servo_request, False, "servo_to stopped by stop()", Superseded.kind)
                self.servo_request = None
            self.servo.stop(deceleration)
            while self.motion is not None and self.motion[1] == "servo":
                yield
            return {"q": self.state["q"].tolist()}
        self.cancel_motion("stop requested")
        if not self.state.get("program_running"):
            return {"q": self.state["q"].tolist()}
        yield from self.free()
        speed_mode = kind in ("speed_linear", "move_until_contact", "stream_twist")
        self._sent = True
        if speed_mode:
            self.c.speedL([0.0] * 6, max(deceleration, 0.05), 0.0)
        else:
            self.c.stopJ(deceleration, True)
        deadline = time.monotonic() + 2.0 + 10.0 / max(deceleration, 0.05)
        while float(np.max(np.abs(self.state["qd"]))) > 1e-3:
            if self.stopped_reason() or time.monotonic() > deadline:
                break
            yield
            if speed_mode and self.blocking is None:
                self._sent = True
                self.c.speedL([0.0] * 6, max(deceleration, 0.05), 0.0)
        if kind in ("speed_linear", "move_until_contact", "stream_twist"):
            yield from self.run_blocking(lambda: self.c.speedStop(max(deceleration, 0.05)))
        return {"q": self.state["q"].tolist()}

    def job_move_until_contact(self, twist, force_n, acceleration, timeout_s) -> Job:
        yield from self.ensure_program()
        v = np.asarray(twist, dtype=float)
        speed = float(np.linalg.norm(v[:3]))
        if speed <= 0:
            raise Refused("move_until_contact needs a non-zero linear velocity")
        direction = v[:3] / speed
        yield from self.free()
        if not self.c.speedL(v.tolist(), acceleration, 0.0):
            raise (yield from self.refused("move_until_contact"))
        deadline = time.monotonic() + timeout_s
        while True:
            yield
            reason = self.stopped_reason()
            if reason:
                raise Stopped(f"move_until_contact interrupted: {reason}")
            push = -float(self.state["force"][:3] @ direction)  # reaction along the motion
            if push >= force_n:
                contact = self.packed_state()
                while float(np.max(np.abs(self.state["qd"]))) > 1e-3:
                    self._sent = True
                    self.c.speedL([0.0] * 6, 10.0, 0.0)
                    yield
                yield from self.run_blocking(lambda: self.c.speedStop(10.0))
                return {"contact_state": contact, "force_along": push}
            if self.blocking is None:
                self._sent = True
                self.c.speedL(v.tolist(), acceleration, 0.0)
            if time.monotonic() > deadline:
                while float(np.max(np.abs(self.state["qd"]))) > 1e-3:
                    self._sent = True
                    self.c.speedL([0.0] * 6, 1.0, 0.0)
                    yield
                yield from self.run_blocking(lambda: self.c.speedStop(1.0))
                raise WorkerError(f"move_until_contact: no contact force of {force_n:g} N within {timeout_s:g} s")

    def packed_state(self) -> bytes:
        st = self.state
        return STATE.pack(st["controller_time"], st["host_time"], *st["q"], *st["qd"], *st["pose"], *st["force"],
                          st["robot_mode"], st["safety_mode"], st["safety_bits"], st["runtime_state"],
                          st["program_running"], 0.0)

    def job_zero_force_sensor(self) -> Job:
        yield from self.ensure_program()
        ok = yield from self.run_blocking(self.c.zeroFtSensor)
        if not ok:
            raise (yield from self.refused("zero_force_sensor"))

    def job_unlock_protective_stop(self) -> Job:
        def unlock() -> str:
            import dashboard_client
            db = dashboard_client.DashboardClient(self.host)
            db.connect(2000)
            try:
                db.unlockProtectiveStop()
                return "Protective stop releasing"
            finally:
                db.disconnect()
        try:
            msg = yield from self.run_blocking(unlock)
        except Exception as exc:  # ur_rtde raises when the controller refuses (e.g. before 5 s)
            raise Refused(f"unlock protective stop refused by the controller at {self.host}: {exc}") from None
        deadline = time.monotonic() + 2.0
        while self.state.get("safety_bits", 0) & PROTECTIVE_BITS:
            if time.monotonic() > deadline:
                raise WorkerError("the controller accepted the unlock but still reports a protective stop")
            yield
        yield from self.ensure_program()
        return msg

    def job_trigger_protective_stop(self) -> Job:
        ok = yield from self.run_blocking(self.c.triggerProtectiveStop)
        return bool(ok)

    # -- dispatch ---------------------------------------------------------------------------------------------
    def cancel_motion(self, why: str) -> None:
        if self.motion is not None:
            rid, name, job = self.motion
            self.motion = None
            job.close()
            self.reply(rid, False, f"{name} cancelled: {why}", Superseded.kind)

    def handle(self, rid: int, name: str, kw: dict) -> None:
        if name == "servo_to" or name == "servo_velocity":
            try:
                if name == "servo_to":
                    self.limits.check(kw["q"], "servo_to target")
            except ValueError as exc:
                self.reply(rid, False, exc, "value")
                return
            if self.motion is None or self.motion[1] != "servo":
                self.cancel_motion(f"superseded by {name}")
                q = self.state["q"]
                self.servo.reset(q)
                self._servo_ts = None
                self.motion = (-1, "servo", self.job_servo())
            if name == "servo_to":
                self.servo.set_position_target(kw["q"], kw.get("velocity_scale", 1.0))
                if self.servo_request is not None:
                    self.reply(self.servo_request, True, {"superseded": True})
                self.servo_request = rid
            else:
                self.servo.set_velocity_target(kw["qd"])
                self.velocity_deadline = time.monotonic() + float(self.s.velocity_target_timeout_s)
                if self.servo_request is not None:
                    self.reply(self.servo_request, True, {"superseded": True})
                    self.servo_request = None
                self.reply(rid, True, None)
            return
        if name == "stream_twist":
            try:
                twist = np.asarray(kw["twist"], dtype=float).reshape(6)
                if not np.all(np.isfinite(twist)):
                    raise ValueError(f"stream_twist twist must be finite, got {twist.tolist()}")
            except (ValueError, KeyError) as exc:
                self.reply(rid, False, exc, "value")
                return
            if self.twist_error is not None:
                kind, msg = self.twist_error
                self.twist_error = None
                self.reply(rid, False, msg, kind)
                return
            if self.motion is None or self.motion[1] != "stream_twist":
                self.cancel_motion("superseded by stream_twist")
                if self.servo_request is not None:
                    self.reply(self.servo_request, False, "servo_to superseded by stream_twist", Superseded.kind)
                    self.servo_request = None
                self.motion = (-1, "stream_twist", self.job_stream_twist())
            self.twist = twist
            self.twist_acc = float(kw.get("acceleration", 0.5))
            self.twist_stop_dec = float(kw.get("stop_deceleration", 3.0))
            self.twist_deadline = time.monotonic() + float(kw.get("timeout_s", 0.05))
            self.reply(rid, True, {"expiries": self.twist_expiries})
            return
        if name == "stop":
            self.others.append((rid, name, self.job_stop(**kw)))
            return
        factory = getattr(self, f"job_{name}", None)
        if factory is None:
            self.reply(rid, False, f"unknown arm worker command {name!r}", "value")
            return
        try:
            job = factory(**kw)
        except TypeError as exc:
            self.reply(rid, False, f"{name}: {exc}", "value")
            return
        if name in ("move_joints", "move_linear", "speed_linear", "move_until_contact"):
            self.cancel_motion(f"superseded by {name}")
            if self.servo_request is not None:
                self.reply(self.servo_request, False, f"servo_to superseded by {name}", Superseded.kind)
                self.servo_request = None
            if name == "speed_linear":
                job = self.job_speed_linear(rid=rid, **kw)
                self.motion = (-1, name, job)
            else:
                self.motion = (rid, name, job)
        else:
            self.others.append((rid, name, job))

    def step_job(self, rid: int, name: str, job: Job) -> bool:
        """Advance a job one cycle; True when it has finished (its reply sent)."""
        try:
            next(job)
            return False
        except StopIteration as done:
            if name == "servo" and self.servo_request is not None:
                self.reply(self.servo_request, True, done.value)
                self.servo_request = None
            self.reply(rid, True, done.value)
        except WorkerError as exc:
            if name == "servo" and self.servo_request is not None:
                self.reply(self.servo_request, False, exc, exc.kind)
                self.servo_request = None
            self.reply(rid, False, exc, exc.kind)
        except ValueError as exc:
            self.reply(rid, False, exc, "value")
            if name == "servo":
                self.servo.reset(self.state["q"])
                if self.servo_request is not None:
                    self.reply(self.servo_request, False, exc, "value")
                    self.servo_request = None
        except Exception as exc:  # anything unexpected is reported, never swallowed
            self.reply(rid, False, f"{name}: {type(exc).__name__}: {exc}\n{traceback.format_exc(limit=3)}")
        return True

    def run(self) -> None:
        threading.Thread(target=self.reader, daemon=True, name="ur-cmd-reader").start()
        self.others.append((-1, "setup_watchdog", self.setup_watchdog()))
        stale_since = time.monotonic()
        while not self.exiting:
            if not self.read_state():
                if time.monotonic() - stale_since > 3.0 and not self.r.isConnected():
                    return  # the receive link is gone: exit, the parent reconnects
                time.sleep(0.0005)
                continue
            t_loop = stale_since = time.monotonic()
            self._sent = False
            while True:
                try:
                    rid, name, kw = self.inbox.get_nowait()
                except queue.Empty:
                    break
                self.handle(rid, name, kw)
            if self.motion is not None:
                rid, name, job = self.motion
                if self.step_job(rid, name, job) and self.motion is not None and self.motion[2] is job:
                    self.motion = None
            if self.others:
                current = list(self.others)
                finished = [item for item in current if self.step_job(*item)]
                self.others = [o for o in self.others if o not in finished]
            spent = time.monotonic() - t_loop
            if spent > self.slow_cycle_s:
                self.slow_cycles += 1
                if os.environ.get("CELLCTL_ARM_DEBUG"):
                    import sys
                    print(f"arm worker: slow cycle {spent * 1e3:.1f} ms (motion {self.motion and self.motion[1]}, "
                          f"others {[o[1] for o in self.others]})", file=sys.stderr, flush=True)
            if not self._sent and self.blocking is None and self.state.get("program_running") \
                    and self.s.controller_watchdog_hz > 0:
                self.c.kickWatchdog()  # only in cycles without a command: a kick overwrites the command register
        self.shutdown()

    def shutdown(self) -> None:
        try:
            if self.motion is not None and self.motion[1] == "servo":
                self.c.servoStop(4.0)
            elif self.state.get("program_running"):
                self.c.stopJ(2.0, False)
            self.c.stopScript()
        except Exception:
            pass
        for obj in (self.c, self.r):
            try:
                obj.disconnect()
            except Exception:
                pass


def worker_main(settings: WorkerSettings, cmd_conn, state_conn) -> None:
    """Entry point of the worker process."""
    try:
        os.nice(int(settings.nice))
    except (OSError, ValueError):
        pass
    import sys

    from cellctl.drivers.realtime import apply_realtime  # SCHED_FIFO + CPU pinning; refused → a warning

    for warning in apply_realtime(int(settings.rt_priority), settings.cpu).warnings:
        print(f"cellctl arm worker: warning: {warning}", file=sys.stderr, flush=True)
    try:
        worker = ArmWorker(settings, cmd_conn, state_conn)
    except Exception as exc:
        try:
            cmd_conn.send((0, "error", "fault", f"cannot connect to the controller at {settings.host}: "
                                                 f"{type(exc).__name__}: {exc}"))
        except Exception:
            pass
        return
    cmd_conn.send((0, "ok", {"pid": os.getpid()}))
    worker.run()
