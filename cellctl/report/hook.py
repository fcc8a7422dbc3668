"""The daemon's side of the job report: written at the end of every job (completed, stopped, aborted,
failed — and, at start-up, the jobs a crash interrupted), from the journal alone, by a subprocess
(``python -m cellctl.report``) so that drawing never runs on the event loop nor holds its GIL.

A job's report is started once the job is over *and* the cell has left it (the notification of the state
the job's last transition entered: idle, fault …), so that every row of the job is in the journal: the
report made now is the one ``cellctl report`` rebuilds later.  One report at a time (others queue, at most
:attr:`JobReports.max_queue`); each is killed past ``timeout_s``; its error output is read from a file, the
last 4 kB kept.  A report that
fails or times out is logged — never a fault of the cell, never an exception out of here.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import subprocess
import sys
import tempfile
import time
from collections import deque
from pathlib import Path
from typing import Any, Callable

from cellctl.foundation.logging import get_logger

__all__ = ["JobReports", "FINAL_STATUSES"]

FINAL_STATUSES = ("completed", "stopped", "aborted", "failed")
_BUSY = ("paused", "stopping")  # states in which the job is not over yet


class JobReports:
    """Subscribes to the controller's bus and writes each ended job's report under ``reports_dir``."""

    def __init__(self, bus: Any, journal_path: str | Path, reports_dir: str | Path | None = None, *,
                 timeout_s: float = 120.0, max_queue: int = 16, command: list[str] | None = None,
                 journal_ready: Callable[[], bool] | None = None):
        self.bus = bus
        #: False while the journal's records wait in memory (its disk full): a report waits for them
        self.journal_ready = journal_ready
        self.journal_path = Path(journal_path)
        self.reports_dir = Path(reports_dir) if reports_dir is not None else self.journal_path.parent / "reports"
        self.timeout_s = timeout_s
        self.max_queue = max_queue
        self.command = command or [sys.executable, "-m", "cellctl.report"]
        self.poll_s = 0.05
        self.log = get_logger("cellctl.report")
        self.written: list[int] = []
        self.failed: dict[int, str] = {}
        self._queue: deque[int] = deque()
        self._wake = asyncio.Event()
        self._ended: set[int] = set()
        self._tasks: list[asyncio.Task[Any]] = []
        self._sub: Any = None

    def start(self, recovered: list[int] | None = None) -> None:
        """Begin listening (and queue the reports of jobs a crash interrupted)."""
        self._sub = self.bus.subscribe(1024)
        loop = asyncio.get_running_loop()
        self._tasks = [loop.create_task(self._listen(), name="reports-listen"),
                       loop.create_task(self._work(), name="reports-work")]
        for job in recovered or []:
            self.submit(job)

    async def close(self) -> None:
        if self._sub is not None:
            self._sub.close()
        for t in self._tasks:
            t.cancel()
        for t in self._tasks:
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await t

    def submit(self, job_id: int) -> None:
        if job_id in self._queue:
            return
        if len(self._queue) >= self.max_queue:
            self.failed[job_id] = "queue full"
            self.log.error("job report not written: too many queued", job_id=job_id, queued=len(self._queue))
            return
        self._queue.append(job_id)
        self._wake.set()

    def directory(self, job_id: int) -> Path:
        return self.reports_dir / f"job-{job_id}"

    async def _listen(self) -> None:
        while True:
            note = (await self._sub.get()).as_dict()
            try:
                kind = note.get("kind")
                if kind == "job" and note.get("status") in FINAL_STATUSES and note.get("job_id") is not None:
                    self._ended.add(int(note["job_id"]))
                elif kind == "state" and self._ended:
                    state = str(note.get("state") or "")
                    if not state.startswith("job") and state not in _BUSY:
                        for job in sorted(self._ended):
                            self.submit(job)
                        self._ended.clear()
            except Exception as exc:  # noqa: BLE001 — a bad note must not end the listener
                self.log.error("job report listener", error=repr(exc))

    async def _work(self) -> None:
        while True:
            await self._wake.wait()
            self._wake.clear()
            while self._queue:
                while self.journal_ready is not None and not self.journal_ready():
                    await asyncio.sleep(10 * self.poll_s)  # the job's rows are not all in the file yet
                job = self._queue.popleft()
                try:
                    await self._write(job)
                except asyncio.CancelledError:
                    raise
                except Exception as exc:  # noqa: BLE001 — logged, the cell goes on
                    self.failed[job] = repr(exc)
                    self.log.error("job report failed", job_id=job, error=repr(exc))

    async def _write(self, job: int) -> None:
        """One report in its own process (a new session, nice +10), polled until it exits or times out.
        At the daemon's shutdown a report still running is left to finish (never waited for, never killed
        here); under systemd, the service's stop ends it with the rest of its cgroup."""
        out = self.directory(job)
        args = [*self.command, "--journal", str(self.journal_path), "--job", str(job), "-o", str(out)]
        with tempfile.TemporaryFile() as err:
            proc = subprocess.Popen(args, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=err,
                                    start_new_session=True, close_fds=True)
            with contextlib.suppress(OSError):
                os.setpriority(os.PRIO_PROCESS, proc.pid, 10)  # below the daemon: it keeps its cores for the cell
            deadline = time.monotonic() + self.timeout_s
            while proc.poll() is None:
                if time.monotonic() > deadline:
                    proc.kill()
                    proc.wait()
                    self.failed[job] = f"timed out after {self.timeout_s:g} s"
                    self.log.error("job report timed out: killed", job_id=job, timeout_s=self.timeout_s)
                    return
                await asyncio.sleep(self.poll_s)
            if proc.returncode != 0:
                err.seek(0)
                why = err.read()[-4000:].decode(errors="replace").strip() or f"exit {proc.returncode}"
                self.failed[job] = why
                self.log.error("job report failed", job_id=job, exit=proc.returncode, error=why)
                return
        self.written.append(job)
        self.log.info("job report written", job_id=job, path=str(out / "report.html"))
