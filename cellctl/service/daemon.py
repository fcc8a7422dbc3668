"""The service: ``cellctl daemon --config FILE``.

Start-up order: config validated (errors → exit 2), logging, journal opened (a corrupt or foreign file →
exit 2 with the reason), devices connected in the background (a missing device leaves the cell in
``fault`` with the reason while the daemon keeps serving), operator socket listening → ``READY=1``.
``STATUS=`` on every state change; ``WATCHDOG=1`` from the event loop only while its lag stays under the
limit; SIGTERM/SIGINT → ``STOPPING=1``, safe stop of whatever runs, clean exit within a bounded time.
"""

from __future__ import annotations

import asyncio
import gc
import os
import signal
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cellctl.config import CellConfig, ConfigError, load_cell_config
from cellctl.drivers.arm import Arm
from cellctl.drivers.base import Unavailable
from cellctl.drivers.registry import DeviceRegistry, default_registry
from cellctl.fsm.controller import CellController, ControllerSettings
from cellctl.journal import Journal, JournalError
from cellctl.foundation.logging import configure_logging, get_logger
from cellctl.service.notify import SdNotifier, watchdog_interval

__all__ = ["DaemonOptions", "Daemon", "run_daemon", "make_arm", "make_devices", "LoopMonitor"]

EXIT_OK, EXIT_FAILED, EXIT_CONFIG = 0, 1, 2


@dataclass(frozen=True)
class DaemonOptions:
    loop_lag_limit_s: float = 0.5  # WATCHDOG=1 is withheld while the loop lags more than this
    shutdown_timeout_s: float = 10.0  # SIGTERM → exit within this, safe stop included
    monitor_period_s: float = 0.05


class LoopMonitor:
    """Event-loop lag: how late a periodic timer fires (the loop's health, and what WATCHDOG=1 vouches for).

    ``own``: the part of each lateness bounded by the CPU time the loop's thread used meanwhile, i.e. what
    the daemon's own work can have caused; on a shared host the wall lag also holds the preemptions.  The
    loop thread's CPU clock at the moment the timer was due is bounded from below by the latest reading taken
    before it: the sampler thread's (every 2 ms — but on a loaded host that thread is itself preempted or
    waits for the GIL, and a stale reading charges the loop with work it did before the timer was due), and
    the loop's own reading each time it enters ``select()`` to wait (an idle loop's CPU clock is exact there).
    Time the loop waits for the GIL or in a blocking syscall (an fsync) is not CPU: it shows in the wall lag.
    """

    def __init__(self, period: float = 0.05, window: int = 200, history: int = 12000):
        self.period = period
        self.samples: deque[float] = deque(maxlen=window)
        #: (monotonic time, lag, the loop's own share of it: CPU-bounded), ~10 min of ticks
        self.history: deque[tuple[float, float, float]] = deque(maxlen=history)
        self.worst = 0.0

    async def run(self, on_tick: Any = None) -> None:
        loop = asyncio.get_running_loop()
        sampler = _CpuSampler(threading.get_ident())
        sampler.start()
        unmark = _mark_selects(loop, sampler)
        expected = loop.time() + self.period
        try:
            while True:
                await asyncio.sleep(max(0.0, expected - loop.time()))
                now = loop.time()
                lag = max(0.0, now - expected)
                # the loop's own share of the lateness: the CPU time its thread used since the sampler's last
                # reading before the timer was due (a host that preempts the process makes it late, not busy)
                try:
                    own = min(lag, max(0.0, time.thread_time() - sampler.cpu_at(expected))) if lag > 0 else 0.0
                except Exception:  # noqa: BLE001 — a measurement must never stop the monitor (and WATCHDOG=1)
                    own = lag
                self.samples.append(lag)
                self.history.append((now, lag, own))
                self.worst = max(self.worst, lag)
                expected = now + self.period
                if on_tick is not None:
                    on_tick(lag)
        finally:
            unmark()
            sampler.stop()

    def recent_max(self, n: int = 20) -> float:
        if not self.samples:
            return 0.0
        return max(list(self.samples)[-n:])

    def since(self, t: float) -> dict[str, float]:
        """Lag of the ticks after ``t`` (``time.monotonic()``, the same clock in every process)."""
        rows = [(lag, own) for ts, lag, own in self.history if ts > t]
        if not rows:
            return {"n": 0, "p50_ms": 0.0, "p99_ms": 0.0, "max_ms": 0.0, "own_p99_ms": 0.0, "own_max_ms": 0.0}
        arr = np.array(rows)

        def ms(v: float) -> float:
            return round(float(v) * 1e3, 3)

        return {"n": len(rows), "p50_ms": ms(np.percentile(arr[:, 0], 50)), "p99_ms": ms(np.percentile(arr[:, 0], 99)),
                "max_ms": ms(arr[:, 0].max()), "own_p99_ms": ms(np.percentile(arr[:, 1], 99)),
                "own_max_ms": ms(arr[:, 1].max())}

    def summary(self) -> dict[str, float]:
        """p50/p99/max of the last ``window`` ticks (in every ``status``: a sort of 200 floats, ~10 µs, where
        numpy's percentile costs ~100 µs a call)."""
        if not self.samples:
            return {"p50_ms": 0.0, "p99_ms": 0.0, "max_ms": 0.0}
        xs = sorted(self.samples)
        return {"p50_ms": round(_percentile(xs, 50) * 1e3, 3), "p99_ms": round(_percentile(xs, 99) * 1e3, 3),
                "max_ms": round(xs[-1] * 1e3, 3), "worst_ever_ms": round(self.worst * 1e3, 3)}


def _percentile(xs: list[float], q: float) -> float:
    """numpy's default (linear) percentile of the sorted ``xs``."""
    pos = (len(xs) - 1) * q / 100.0
    lo = int(pos)
    hi = min(lo + 1, len(xs) - 1)
    return xs[lo] + (xs[hi] - xs[lo]) * (pos - lo)


class _CpuSampler(threading.Thread):
    """Reads the loop thread's CPU clock every ``period`` s (a daemon thread; the reading needs no GIL-heavy
    work), so the loop monitor can tell its own stalls from the host's preemption."""

    def __init__(self, thread_id: int, period: float = 0.002, keep: int = 4096):
        super().__init__(name="loop-cpu-sampler", daemon=True)
        self._clock = time.pthread_getcpuclockid(thread_id)
        self.period = period
        self._samples: deque[tuple[float, float]] = deque(maxlen=keep)
        self._halt = threading.Event()

    def run(self) -> None:
        while not self._halt.wait(self.period):
            self._samples.append((time.monotonic(), time.clock_gettime(self._clock)))

    def cpu_at(self, t: float) -> float:
        """The loop thread's CPU clock at the last reading at or before ``t`` (the oldest kept if none)."""
        best = None
        # list() copies in one C call under the GIL: the sampler thread cannot append mid-iteration
        for ts, cpu in reversed(list(self._samples)):
            best = cpu
            if ts <= t:
                break
        return best if best is not None else 0.0

    def mark(self) -> None:
        """A reading taken by the loop thread itself (its own CPU clock): called as it enters ``select()``."""
        self._samples.append((time.monotonic(), time.thread_time()))

    def stop(self) -> None:
        self._halt.set()


def _mark_selects(loop: asyncio.AbstractEventLoop, sampler: _CpuSampler) -> Any:
    """Have the loop take a CPU-clock reading each time it is about to wait in ``select()`` (the selector event
    loop's; no-op for another loop); returns the undo."""
    sel = getattr(loop, "_selector", None)
    orig = getattr(sel, "select", None)
    if sel is None or orig is None:
        return lambda: None

    def select(timeout: float | None = None) -> Any:
        sampler.mark()
        return orig(timeout)

    sel.select = select

    def undo() -> None:
        if getattr(sel, "select", None) is select:
            sel.select = orig

    return undo


def _UnavailableArm(why: str) -> Unavailable:
    """The arm stand-in (kept for callers of the old name): connecting fails with ``why`` (→ fault)."""
    return Unavailable("arm", why)


def make_devices(cfg: CellConfig, registry: DeviceRegistry | None = None) -> dict[str, Any]:
    """Every device the config names, each from its section by the registry (backend by ``kind``); a
    driver that cannot be built is an :class:`Unavailable` stand-in with the reason."""
    return (registry or default_registry()).build_cell(cfg)


def make_arm(cfg: CellConfig) -> Arm:
    """The arm driver for the configured controller (``robot.kind``, default ``ur_rtde``)."""
    return default_registry().build("arm", cfg.robot)


def cell_logic(cfg: CellConfig, arm: Any, tools: dict[str, Any]) -> dict[str, Any]:
    """The job kinds this cell runs (motion, drilling), their steps, and the tool interlock, wired into
    the drivers: the arm refuses motion and the drill its spindle when the mandrel's state forbids it."""
    from cellctl.drivers.interlock import ToolInterlock
    from cellctl.fsm.drill_job import plan_drill_job
    from cellctl.fsm.drilling import DRILL_STEPS, resume_tool_cycle, unwind_tool
    from cellctl.fsm.steps import MOTION_STEPS

    interlock = None
    if "mandrel" in tools:
        interlock = ToolInterlock(tools["mandrel"],
                                  spindle_min_clamp_n=0.5 * cfg.process.clamp.clamp_force_n)
        arm.interlock = interlock
        if "drill" in tools:
            getattr(tools["drill"], "driver", tools["drill"]).interlock = interlock
    return {"step_kinds": MOTION_STEPS.merged(DRILL_STEPS), "job_planners": {"drill": plan_drill_job},
            "extras": {"process": cfg.process, "hand_eye": cfg.hand_eye, "cell": cfg, "unwind_tool": unwind_tool,
                       "resume_tool_cycle": resume_tool_cycle},
            "interlock": interlock}


class Daemon:
    def __init__(self, cfg: CellConfig, journal: Journal, config_path: Path, options: DaemonOptions | None = None,
                 arm: Arm | None = None):
        self.cfg = cfg
        self.journal = journal
        self.config_path = config_path
        self.options = options or DaemonOptions()
        self.log = get_logger("cellctl.service.daemon")
        self.notifier = SdNotifier()
        self.monitor = LoopMonitor(self.options.monitor_period_s)
        devices = make_devices(cfg) if arm is None else {"arm": arm}
        self.arm = devices.pop("arm")
        self.tools = devices
        self._stop = asyncio.Event()
        self._last_watchdog = 0.0
        self._watchdog_interval: float | None = None
        self.watchdog_sent = 0
        self.watchdog_withheld = 0
        from cellctl.service.api import LogThrottle

        self._loop_errors = LogThrottle(10.0)
        self._proc: dict[str, int | None] = {}
        self._proc_at = -1.0
        self.loop_errors_suppressed = 0

    def _kinematics(self) -> Any:
        from cellctl.foundation.kinematics import UrKinematics

        return UrKinematics(self.cfg.robot.spec)

    def _on_state(self, state: str, reason: str | None) -> None:
        self.notifier.status(state if not reason else f"{state}: {reason}")

    def _extra_status(self, since: float | None = None) -> dict[str, Any]:
        out = {"pid": os.getpid(), "config": str(self.config_path), "journal": str(self.journal.path),
               "loop_lag": self.monitor.summary(), "notify": self.notifier.enabled,
               "watchdog_sent": self.watchdog_sent, "watchdog_withheld": self.watchdog_withheld,
               **self._proc_figures(), "cpu_s": round(time.process_time(), 3),
               "loop_errors_suppressed": self.loop_errors_suppressed}
        if since is not None:
            out["loop_lag_since"] = self.monitor.since(float(since))
        return {"daemon": out}

    def _proc_figures(self) -> dict[str, int | None]:
        """Open fds and RSS from /proc, read at most every 0.2 s (a flood of ``status`` must not become a
        flood of /proc reads on the loop)."""
        now = time.monotonic()
        if now - self._proc_at > 0.2:
            self._proc = {"open_fds": _open_fds(), "rss_kb": _rss_kb()}
            self._proc_at = now
        return self._proc

    def _loop_exception(self, loop: asyncio.AbstractEventLoop, context: dict[str, Any]) -> None:
        """asyncio's own error reports (e.g. accept() at EMFILE, retried after 1 s): one line per kind per
        10 s, never a traceback storm."""
        exc = context.get("exception")
        key = f"{context.get('message')}|{type(exc).__name__ if exc else ''}"
        n = self._loop_errors.allow(key)
        if n is None:
            self.loop_errors_suppressed += 1
            return
        self.log.error("event loop error", message=context.get("message"), error=repr(exc) if exc else None,
                       **({"suppressed_since_last": n} if n else {}))

    def _tick(self, lag: float) -> None:
        interval = self._watchdog_interval
        if interval is None:
            return
        now = time.monotonic()
        if now - self._last_watchdog < interval:
            return
        if self.monitor.recent_max() < self.options.loop_lag_limit_s:
            self.notifier.watchdog()
            self.watchdog_sent += 1
            self._last_watchdog = now
        else:
            self.watchdog_withheld += 1

    async def run(self) -> int:
        from cellctl.service.api import ApiStartError, OperatorApi
        from cellctl.service import OpcUaStartError, start_opcua

        loop = asyncio.get_running_loop()
        loop.set_exception_handler(self._loop_exception)
        # worker threads (job parsing, SDO transfers) give the GIL back to the loop every millisecond
        sys.setswitchinterval(0.001)
        for sig in (signal.SIGTERM, signal.SIGINT):
            loop.add_signal_handler(sig, self._stop.set)
        self._watchdog_interval = watchdog_interval()
        if self._watchdog_interval is not None:
            self._watchdog_interval = min(self._watchdog_interval, 5.0)
        r = self.cfg.robot
        settings = ControllerSettings(home_q=tuple(r.home_q), connect_timeout_s=r.connect_timeout_s,
                                      safe_stop_s=self.cfg.process.timeouts.safe_stop_s,
                                      stale_after_s=max(10 * r.state_timeout_s, 0.5))
        unsupported: list[str] = []  # every configured device is driven (the camera: tools["camera"])
        # built now, before any device link runs: pinocchio's import holds the GIL for a while
        kinematics = self._kinematics()
        controller = CellController(self.arm, self.journal, settings, profile=r.spec,
                                    kinematics_factory=lambda: kinematics, on_state=self._on_state,
                                    unsupported_devices=unsupported, tools=self.tools, **cell_logic(self.cfg, self.arm, self.tools))
        api = OperatorApi(controller, self.journal, self.cfg.api, extra_status=self._extra_status)
        from cellctl.report.hook import JobReports

        # each job's report, in a subprocess at its end (once the journal holds all its rows)
        reports = JobReports(controller.bus, self.journal.path, journal_ready=lambda: self.journal.writable)
        monitor = loop.create_task(self.monitor.run(self._tick), name="loop-monitor")
        code = EXIT_OK
        opcua = None
        try:
            try:  # before the statechart and devices: asyncua's start holds the GIL for long stretches
                opcua = await start_opcua(self.cfg, controller, self.journal)
            except OpcUaStartError as exc:
                self.log.error("cannot start the OPC UA server", error=str(exc))
                print(f"cellctl daemon: {exc}", file=sys.stderr)
                return EXIT_CONFIG
            await controller.start()
            reports.start([r["job_id"] for r in controller.recovered])
            try:
                await api.start()
            except ApiStartError as exc:
                self.log.error("cannot open the operator socket", error=str(exc))
                print(f"cellctl daemon: {exc}", file=sys.stderr)
                code = EXIT_CONFIG
                return code
            # what start-up built (modules, config, kinematics) never becomes garbage: keep it out of the
            # collector's full passes, which otherwise stall the loop for tens of ms under request load
            gc.collect()
            gc.freeze()
            self.notifier.ready(controller.state)
            self.log.info("daemon ready", socket=str(api.path), state=controller.state, pid=os.getpid(),
                          devices_not_driven=unsupported)
            await self._stop.wait()
        finally:
            self.notifier.stopping(f"stopping from {controller.state}")
            self.log.info("stopping", state=controller.state)
            try:
                async with asyncio.timeout(self.options.shutdown_timeout_s):  # not wait_for (gh-86296)
                    await controller.close(timeout=self.options.shutdown_timeout_s / 2)
            except asyncio.TimeoutError:
                self.log.error("safe stop did not finish in time", timeout=self.options.shutdown_timeout_s)
                code = EXIT_FAILED
            await api.close()
            await reports.close()
            if opcua is not None:
                await opcua.close()
            monitor.cancel()
            self.log.info("stopped", exit_code=code)
        return code


def run_daemon(config_path: str | Path, options: DaemonOptions | None = None) -> int:
    path = Path(config_path)
    from cellctl.config.startcheck import start_time_issues

    os.umask(os.umask(0o027) | 0o027)  # files the daemon creates: 0640 or stricter (the unit's UMask=0077 stays)
    try:
        cfg = load_cell_config(path)
        if issues := start_time_issues(cfg, str(path)):  # socket path, journal path, directories, group
            raise ConfigError(issues)
    except ConfigError as exc:
        for issue in exc.issues:
            print(issue, file=sys.stderr)
        print(f"cellctl daemon: {path}: {len(exc.issues)} config error(s); not starting", file=sys.stderr)
        return EXIT_CONFIG
    configure_logging(cfg.logging.level, cfg.logging.format)
    log = get_logger("cellctl.service.daemon")
    _raise_nofile_limit()
    # the single-instance lock comes first: a second daemon must not touch the journal or the socket
    try:
        lock = InstanceLock.acquire(Path(cfg.api.socket_path).parent / LOCK_NAME)
    except InstanceLockError as exc:
        log.error("not starting: another daemon holds the lock", error=str(exc))
        print(f"cellctl daemon: {exc}", file=sys.stderr)
        return EXIT_CONFIG
    try:
        try:
            journal = Journal(cfg.journal.path)
        except JournalError as exc:
            log.error("cannot open the journal", error=str(exc))
            print(f"cellctl daemon: {exc}", file=sys.stderr)
            return EXIT_CONFIG
        try:
            return asyncio.run(Daemon(cfg, journal, path, options).run())
        finally:
            for rec in journal.close():  # records its disk never took: the log is the last place they go
                log.error("journal record not written before exit (its disk would not take it)", **rec)
    finally:
        lock.release()


LOCK_NAME = "cellctl.lock"


class InstanceLockError(Exception):
    """Another daemon holds the lock (or the lock file cannot be opened)."""


class InstanceLock:
    """``flock`` on a file in the runtime directory (the socket's): held for the daemon's life, released by
    the kernel when the process dies, so a SIGKILLed daemon never leaves a stale lock.  The file holds the
    holder's pid (for the message only)."""

    def __init__(self, path: Path, fd: int):
        self.path, self.fd = path, fd

    @classmethod
    def acquire(cls, path: Path) -> "InstanceLock":
        import fcntl

        try:
            path.parent.mkdir(mode=0o750, exist_ok=True)  # the runtime directory only, never its parents
            fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC | os.O_NOFOLLOW, 0o640)
        except OSError as exc:
            raise InstanceLockError(f"cannot open the lock file {path}: {exc.strerror}") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            try:
                holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
            finally:
                os.close(fd)
            raise InstanceLockError(f"another cellctl daemon (pid {holder}) is running with this runtime "
                                    f"directory ({path} is locked); not starting") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        return cls(path, fd)

    def release(self) -> None:
        if self.fd >= 0:
            os.close(self.fd)  # the lock goes with the descriptor; the file stays (unlinking it would race)
            self.fd = -1


def _raise_nofile_limit(target: int = 4096) -> None:
    try:
        import resource

        soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
        want = target if hard == resource.RLIM_INFINITY else min(target, hard)
        if soft != resource.RLIM_INFINITY and soft < want:
            resource.setrlimit(resource.RLIMIT_NOFILE, (want, hard))
    except (ImportError, OSError, ValueError):
        pass


def _open_fds() -> int | None:
    try:
        return len(os.listdir("/proc/self/fd"))
    except OSError:
        return None


def _rss_kb() -> int | None:
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
    except OSError:
        return None
    return None
