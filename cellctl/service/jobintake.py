"""Job intake off the event loop: what a client sends that is too large to parse on the loop is parsed and
validated in a worker process, with limits on its size, depth, memory and time.

The operator socket parses a request line of at most :data:`LOOP_PARSE_BYTES` on the loop (``json.loads`` of
8 KiB is about 0.1 ms, and a job that fits in it validates in well under a millisecond in the controller's
planning thread).  A longer line, and a job file of more than that, go to one worker process (spawned on first
use, ``nice`` 10): it decodes the JSON (nesting at most :data:`MAX_DEPTH` levels), validates the job of a
``start`` (:func:`cellctl.fsm.job.parse_job` / :func:`~cellctl.fsm.job.load_job`) and sends back the message
with the job as a :class:`~cellctl.fsm.job.ValidatedJob`.  pydantic's validation holds the GIL for all of
its run (17 ms for a 2300-waypoint job file on this machine), so in a thread it would stall the loop; in the
worker it cannot.  The worker's address space is capped (``RLIMIT_AS``: what it needs after its imports plus
``memory_bytes``), each task has a time limit (``SIGALRM`` in the worker, and a hard wall limit here that
kills a stuck worker), at most ``max_pending`` tasks wait, and the worker dies with the daemon
(``PR_SET_PDEATHSIG``).
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import json
import multiprocessing as mp
import os
import signal
import time
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Callable

__all__ = ["JobIntake", "IntakeBusy", "IntakeFailed", "LOOP_PARSE_BYTES", "MAX_DEPTH", "decode_line", "load_path"]

LOOP_PARSE_BYTES = 8192  # a request line up to this is parsed on the loop; a longer one by the worker
MAX_DEPTH = 64  # nesting of a request decoded by the worker (a job needs about 8)


class IntakeBusy(Exception):
    """Too many large requests wait for the worker already."""


class IntakeFailed(Exception):
    """The worker did not answer in time or died (it is replaced)."""


# -- in the worker process ---------------------------------------------------------------------------------
def _init(memory_bytes: int, nice: int) -> None:
    try:
        import ctypes

        ctypes.CDLL(None).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG: never outlive the daemon
    except (OSError, AttributeError):
        pass
    try:
        os.nice(nice)
    except OSError:
        pass
    import cellctl.fsm.drill_job  # noqa: F401 — imported before the memory cap is measured
    import cellctl.fsm.job  # noqa: F401

    try:
        import resource

        cap = _vm_size() + memory_bytes
        resource.setrlimit(resource.RLIMIT_AS, (cap, cap))
    except (ImportError, OSError, ValueError):
        pass

    def alarm(signum: int, frame: Any) -> None:
        raise TimeoutError("time limit")

    signal.signal(signal.SIGALRM, alarm)


def _vm_size() -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmSize:"):
                return int(line.split()[1]) * 1024
    raise OSError("no VmSize")


def _depth_over(value: Any, limit: int) -> bool:
    stack = [(value, 1)]
    while stack:
        v, d = stack.pop()
        if isinstance(v, dict):
            items: Any = v.values()
        elif isinstance(v, list):
            items = v
        else:
            continue
        if d > limit:
            return True
        stack.extend((x, d + 1) for x in items)
    return False


def _timed(fn: Callable[[], Any], time_limit_s: float) -> Any:
    signal.setitimer(signal.ITIMER_REAL, time_limit_s)
    try:
        return fn()
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)


def _validated(fn: Callable[[], Any], source: str | None, time_limit_s: float) -> Any:
    from cellctl.config.loader import ConfigIssue
    from cellctl.fsm.job import JobError, ValidatedJob

    where = source or "<inline job>"
    try:
        return ValidatedJob(_timed(fn, time_limit_s), source=source)
    except JobError as exc:
        return ValidatedJob(None, exc.issues[:50], source)
    except MemoryError:
        return ValidatedJob(None, [ConfigIssue(where, "", None, "a job too large to validate (the intake's memory "
                                               "limit)", "a smaller job")], source)
    except TimeoutError:
        return ValidatedJob(None, [ConfigIssue(where, "", None, f"a job that takes more than {time_limit_s} s to "
                                               f"validate", "a smaller job")], source)


def decode_line(line: bytes, time_limit_s: float = 5.0) -> tuple[str, Any]:
    """``("ok", message)`` with a ``start``'s inline job validated, or ``("parse", why)``."""
    from cellctl.fsm.job import parse_job

    try:
        msg = _timed(lambda: json.loads(line), time_limit_s)
    except RecursionError:
        return "parse", "JSON nested too deeply"
    except ValueError as exc:  # JSONDecodeError, UnicodeDecodeError, an integer of > 4300 digits
        return "parse", f"not JSON ({str(exc)[:200]})"
    except MemoryError:
        return "parse", "a message too large to decode (the intake's memory limit)"
    except TimeoutError:
        return "parse", f"a message that takes more than {time_limit_s} s to decode"
    if _depth_over(msg, MAX_DEPTH):
        return "parse", "JSON nested too deeply"
    params = msg.get("params") if isinstance(msg, dict) else None
    if isinstance(msg, dict) and msg.get("method") == "start" and isinstance(params, dict) \
            and isinstance(params.get("job"), dict):
        source = params.get("source") if isinstance(params.get("source"), str) else None
        job = params["job"]
        params["job"] = _validated(lambda: parse_job(job, source or "<inline job>"), source, time_limit_s)
    return "ok", msg


def load_path(path: str, time_limit_s: float = 5.0) -> Any:
    """A job file read and validated: a :class:`~cellctl.fsm.job.ValidatedJob` (its model or its issues)."""
    from cellctl.fsm.job import load_job

    return _validated(lambda: load_job(path), path, time_limit_s)


# -- in the daemon -----------------------------------------------------------------------------------------
class JobIntake:
    """The daemon's side: one worker process, started on first use, replaced when it fails."""

    def __init__(self, memory_bytes: int = 512 << 20, time_limit_s: float = 5.0, max_pending: int = 4,
                 spawn_allowance_s: float = 30.0, max_tasks: int = 500):
        self.memory_bytes = memory_bytes
        self.time_limit_s = time_limit_s
        self.max_pending = max_pending
        self.spawn_allowance_s = spawn_allowance_s  # a task may wait for a (re)spawned worker's imports
        self.max_tasks = max_tasks
        self._ex: concurrent.futures.ProcessPoolExecutor | None = None
        self._pending = 0
        self.counters = {"tasks": 0, "busy": 0, "failed": 0, "restarts": 0}
        self._worker: dict[str, Any] = {"worker_pid": None, "worker_rss_kb": None}
        self._info_at = -2.0

    def info(self) -> dict[str, Any]:
        """The counters, and the worker's pid and RSS (read from /proc at most once a second)."""
        now = time.monotonic()
        if now - self._info_at > 1.0:
            self._info_at = now
            pids = list(getattr(self._ex, "_processes", None) or {})
            rss = None
            if pids:
                try:
                    with open(f"/proc/{pids[0]}/status") as f:
                        rss = next((int(ln.split()[1]) for ln in f if ln.startswith("VmRSS:")), None)
                except OSError:
                    pass
            self._worker = {"worker_pid": pids[0] if pids else None, "worker_rss_kb": rss}
        return {**self.counters, **self._worker}

    async def decode(self, line: bytes) -> tuple[str, Any]:
        return await self._run(decode_line, line, self.time_limit_s)

    async def load(self, path: str) -> Any:
        return await self._run(load_path, path, self.time_limit_s)

    def _executor(self) -> concurrent.futures.ProcessPoolExecutor:
        if self._ex is None:
            # a fresh worker every max_tasks tasks: what a long run of large parses leaves in its heap (its RSS
            # went 68 → 84 MB over 756 tasks in bench/soak.py) is returned to the system
            self._ex = concurrent.futures.ProcessPoolExecutor(
                max_workers=1, mp_context=mp.get_context("spawn"), initializer=_init,
                initargs=(self.memory_bytes, 10), max_tasks_per_child=self.max_tasks)
        return self._ex

    def _submit(self, fn: Callable[..., Any], *args: Any) -> concurrent.futures.Future[Any]:
        return self._executor().submit(fn, *args)

    async def _run(self, fn: Callable[..., Any], *args: Any) -> Any:
        if self._pending >= self.max_pending:
            self.counters["busy"] += 1
            raise IntakeBusy(f"{self._pending} large requests are being parsed already")
        self._pending += 1
        self.counters["tasks"] += 1
        try:
            # the first submit spawns the worker (fork/exec: milliseconds): never on the loop
            try:
                fut = await asyncio.to_thread(self._submit, fn, *args)
            except (BrokenProcessPool, RuntimeError):  # it died since the last task (or is shut down)
                self.counters["failed"] += 1
                await asyncio.to_thread(self._kill)
                raise IntakeFailed("the job intake's worker had died (it is replaced)") from None
            limit = self.time_limit_s + 2.0 + self.spawn_allowance_s
            try:
                async with asyncio.timeout(limit):  # not wait_for (gh-86296)
                    out = await asyncio.wrap_future(fut)
            except asyncio.TimeoutError:
                self.counters["failed"] += 1
                await asyncio.to_thread(self._kill)
                raise IntakeFailed(f"the job intake did not answer within {limit:.0f} s (its worker is "
                                   f"replaced)") from None
            except BrokenProcessPool:
                self.counters["failed"] += 1
                await asyncio.to_thread(self._kill)
                raise IntakeFailed("the job intake's worker died (it is replaced)") from None
            return out
        finally:
            self._pending -= 1

    def _kill(self) -> None:
        ex, self._ex = self._ex, None
        if ex is None:
            return
        self.counters["restarts"] += 1
        for p in list(getattr(ex, "_processes", {}).values()):
            try:
                p.kill()
            except (OSError, AttributeError):
                pass
        ex.shutdown(wait=False, cancel_futures=True)

    async def close(self) -> None:
        if self._ex is not None:
            await asyncio.to_thread(self._kill)
