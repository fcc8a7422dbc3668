"""Issue 19's host fault "the journal's disk full", on the daemon as a subprocess against the fake UR: the
disk fills (RLIMIT_FSIZE on the daemon's process) during a motion job → the cell faults naming the
journal, the daemon keeps answering, ``start`` and ``reset`` are refused while it lasts; the limit lifted,
``reset`` brings the cell back to idle and every record (job, steps, transitions, fault, commands) is in
the SQLite file, in order.  :func:`fill_disk` / :func:`free_disk` are the injection the fault matrix uses."""

from __future__ import annotations

import json
import resource
import sqlite3
import time
from pathlib import Path

import pytest

from cellctl.operator.client import RpcError

from .proc import DaemonProcess, FakeController, cli, wait_status
from .test_motion_job import job_file, loaded_config, start, still


def fill_disk(pid: int, journal: Path | None = None, *, growth_only: bool = False) -> tuple[int, int]:
    """The daemon's disk is full from now on: ``RLIMIT_FSIZE`` on process ``pid`` (Linux ``prlimit``; Python
    ignores SIGXFSZ, so a write past the limit returns EFBIG and SQLite reports ``SQLITE_IOERR_WRITE``).

    Default (deterministic): the limit is 0 — every write to a regular file fails, the journal's next commit
    too, whatever its WAL does (after a checkpoint SQLite restarts the WAL and overwrites its old frames: a
    limit at the files' size would let those writes through), and the daemon's log file if stdout is one.
    ``growth_only``: the limit is the size of the journal's largest file (db, -wal), as a full disk lets
    in-place writes through; the next commit fails only if the WAL must grow.  Returns the previous
    (soft, hard) limit, for :func:`free_disk`."""
    old = resource.prlimit(pid, resource.RLIMIT_FSIZE)
    limit = 0
    if growth_only and journal is not None:
        limit = max((Path(f"{journal}{s}").stat().st_size for s in ("", "-wal") if Path(f"{journal}{s}").exists()),
                    default=0)
    resource.prlimit(pid, resource.RLIMIT_FSIZE, (limit, old[1]))
    return old


def free_disk(pid: int, old: tuple[int, int] = (resource.RLIM_INFINITY, resource.RLIM_INFINITY)) -> None:
    """Space again: the limit :func:`fill_disk` replaced (default: none)."""
    resource.prlimit(pid, resource.RLIMIT_FSIZE, old)


def test_the_journals_disk_full_mid_job_faults_the_cell_and_nothing_is_lost(tmp_path):
    fake = FakeController(tmp_path)
    d = None
    try:
        cfg = loaded_config(tmp_path, fake.host)
        journal = tmp_path / "journal.sqlite"
        d = DaemonProcess(cfg, tmp_path)
        d.wait_ready()
        wait_status(d, lambda s: s["state"] == "idle", 45.0)
        job_id = start(d, job_file(tmp_path, n=4, delta=0.2, dwell=0.3, scale=0.5))
        wait_status(d, lambda s: s["state"].startswith("job.") and s["job"]["cursor"] >= 1, 30.0)
        old = fill_disk(d.proc.pid, journal)
        try:
            st = wait_status(d, lambda s: s["state"] == "fault", 10.0)  # the daemon still answers
            assert "journal" in st["reason"] and str(journal) in st["reason"], st["reason"]
            assert "SQLITE_IOERR" in st["reason"] or "SQLITE_FULL" in st["reason"], st["reason"]
            assert st["journal"]["writable"] is False and st["journal"]["pending"] > 0
            assert st["last_job"]["id"] == job_id and st["last_job"]["status"] == "failed"
            assert d.call("jobs")["journal_pending"]["pending"] > 0  # reads say plainly what waits
            with d.client() as c:
                with pytest.raises(RpcError) as exc:
                    c.call("start", {"job": {"name": "x", "waypoints": [{"joints": [0, -1.5708, 1.5708, -1.5708,
                                                                                    -1.5708, 0]}]}})
                assert "journal" in exc.value.message and "cannot write" in exc.value.message
                with pytest.raises(RpcError) as exc:
                    c.call("reset")
                assert "journal" in exc.value.message
            assert d.call("status")["state"] == "fault"
        finally:
            free_disk(d.proc.pid, old)
        r = cli("reset", "--socket", d.socket)
        assert r.returncode == 0, r.stdout + r.stderr
        st = wait_status(d, lambda s: s["state"] == "idle", 10.0)
        assert st["journal"]["writable"] and st["journal"]["pending"] == 0
        deadline = time.monotonic() + 10  # the log lines the full disk refused are counted, not raised
        while "log line(s) lost before this one" not in d.log():
            assert time.monotonic() < deadline, d.log()[-3000:]
            time.sleep(0.05)
        report = tmp_path / "reports" / f"job-{job_id}" / "report.json"  # made once its rows are all written
        while not report.exists():
            assert time.monotonic() < deadline + 30, d.log()[-3000:]
            time.sleep(0.05)
        assert json.loads(report.read_text())["job"]["status"] == "failed"
        assert d.proc.poll() is None
        assert still(fake)  # nothing moved on (the fake's truth, for scoring only)
    finally:
        if d is not None:
            d.terminate()
        fake.stop()
    # everything is in the file, in order
    db = sqlite3.connect(f"file:{journal}?mode=ro", uri=True)
    db.row_factory = sqlite3.Row
    job = db.execute("SELECT * FROM jobs WHERE id = ?", (job_id,)).fetchone()
    assert job["status"] == "failed" and "journal" in job["reason"]
    steps = db.execute("SELECT idx, outcome FROM steps WHERE job_id = ? ORDER BY id", (job_id,)).fetchall()
    assert [s["idx"] for s in steps] == list(range(len(steps))) and len(steps) >= 2
    assert all(s["outcome"] == "done" for s in steps[:-1]) and steps[-1]["outcome"] == "failed"
    assert job["last_finished_step"] == len(steps) - 2
    faults = db.execute("SELECT device, reason FROM faults WHERE job_id = ?", (job_id,)).fetchall()
    assert [f["device"] for f in faults] == ["journal"] and str(journal) in faults[0]["reason"]
    trans = db.execute("SELECT id, t, source, target, event FROM transitions ORDER BY id").fetchall()
    assert [r["t"] for r in trans] == sorted(r["t"] for r in trans)  # ids follow time: written in order
    path = [(r["source"], r["target"]) for r in trans]
    i = path.index(("idle", "job"))
    assert ("job", "fault") in path[i:] and path[-1][1] == "idle"
    fault_at = path.index(("job", "fault"), i)
    assert [r["event"] for r in trans][path.index(("fault", "idle"), fault_at)] == "reset"
    cmds = db.execute("SELECT id, t, method, outcome FROM commands ORDER BY id").fetchall()
    assert [r["t"] for r in cmds] == sorted(r["t"] for r in cmds)
    seq = [(r["method"], r["outcome"].split(":")[0]) for r in cmds if r["method"] in ("start", "reset")]
    assert seq == [("start", "ok"), ("start", "refused"), ("reset", "refused"), ("reset", "ok")], seq
    assert db.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    db.close()
    log = [json.loads(ln) for ln in (tmp_path / "daemon.log").read_text().splitlines() if ln.startswith("{")]
    assert not any(ln.get("event") == "fault" and ln.get("device") == "controller" for ln in log)
