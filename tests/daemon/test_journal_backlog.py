"""The journal when its disk cannot take a write (issue 19, host fault "the journal's disk full"): the
write is a typed error naming the file and SQLite's error, its record waits in a bounded in-memory
backlog and is written in order once the journal writes again; the controller faults on device
``journal``, a step whose record cannot be written does not act, ``start`` and ``reset`` wait for it.

Two cheap ways to make the journal's own connection fail: ``PRAGMA max_page_count`` (SQLITE_FULL, what a
full disk gives) for one large write, ``PRAGMA query_only`` (SQLITE_READONLY, a disk remounted read-only)
for every write.  The real thing (RLIMIT_FSIZE → EFBIG → SQLITE_IOERR_WRITE) is in test_disk_full.py."""

from __future__ import annotations

import asyncio
import os
import subprocess
import sys
import textwrap
from types import SimpleNamespace
from typing import Any

import pytest

import cellctl.journal as journal_mod
from cellctl.drivers.base import DeviceError
from cellctl.fsm.controller import Refused
from cellctl.fsm.drilling import DrillStep
from cellctl.journal import Journal, JournalUnwritable

from .conftest import motion_job, until


def _full(j: Journal) -> None:
    """The database may not grow by a page (SQLITE_FULL for a write that needs one)."""
    j._db.execute(f"PRAGMA max_page_count = {j.pragma('page_count')}")


def _readonly(j: Journal, on: bool = True) -> None:
    j._db.execute(f"PRAGMA query_only = {'ON' if on else 'OFF'}")


def test_a_full_disk_is_one_typed_error_and_the_records_wait_in_order(tmp_path):
    j = Journal(tmp_path / "j.sqlite")
    job = j.create_job("sweep", "motion", {}, 3)
    s0 = j.start_step(job, 0, "move", {})
    _full(j)
    with pytest.raises(JournalUnwritable) as exc:
        j.record_command("start", {"blob": "x" * 20000}, None, "ok")  # needs new pages: SQLITE_FULL
    e = exc.value
    assert isinstance(e, DeviceError) and e.device == "journal" and e.kept and e.pending == 1
    assert str(tmp_path / "j.sqlite") in str(e) and "SQLITE_FULL" in str(e)
    # later writes wait behind it, even those that would fit: never written ahead of an older record
    with pytest.raises(JournalUnwritable):
        j.finish_step(s0, "done", {"joint_error_rad": 1e-4})
    with pytest.raises(JournalUnwritable) as exc:
        j.start_step(job, 1, "dwell", {"seconds": 0.1})
    s1 = exc.value.row_id
    assert s1 == s0 + 1  # a waiting insert knows the id its row will have
    for state, measured in (("planned", None), ("drilling", {"a": 1}), ("needs_inspection", {"b": 2})):
        with pytest.raises(JournalUnwritable):
            j.set_hole("w1", 0, 1, state, job_id=job, measured=measured)
    with pytest.raises(JournalUnwritable):
        j.finish_step(s1, "failed", {"event": "fault_detected"})
    with pytest.raises(JournalUnwritable):
        j.set_job_status(job, "failed", "journal: disk full")
    assert not j.writable and "SQLITE_FULL" in j.unwritable_reason()
    # reads answer from what is committed, and say what waits
    assert j.job(job)["status"] == "running" and len(j.job(job)["steps"]) == 1
    assert j.backlog_info()["pending"] == 8 and j.holes() == []
    assert j.flush() is False and j.backlog_info()["pending"] == 8  # still full: all still wait
    j._db.execute("PRAGMA max_page_count = 1073741823")
    assert j.flush() is True and j.writable
    rec = j.job(job)
    assert rec["status"] == "failed" and rec["last_finished_step"] == 0
    assert [(s["idx"], s["outcome"]) for s in rec["steps"]] == [(0, "done"), (1, "failed")]
    hole = j.hole("w1", 0, 1)
    assert hole["state"] == "needs_inspection" and hole["measured"] == {"a": 1, "b": 2}  # merged in order
    assert j.commands()[-1]["method"] == "start"
    assert j.create_job("next", "motion", {}, 1) == job + 1  # writes go straight to the disk again
    j.close()


def test_past_the_bound_a_record_is_refused_not_kept_and_the_loss_is_journalled(tmp_path, monkeypatch):
    monkeypatch.setattr(journal_mod, "MAX_BACKLOG_RECORDS", 3)
    j = Journal(tmp_path / "j.sqlite")
    _readonly(j)
    kept = []
    for i in range(5):
        with pytest.raises(JournalUnwritable) as exc:
            j.record_fault("arm", f"fault {i}", "idle")
        kept.append(exc.value.kept)
    assert kept == [True, True, True, False, False]
    assert "NOT kept" in str(exc.value) and j.backlog_full
    assert j.backlog_info()["not_kept"] == {"fault": 2} and "2 not kept" in j.unwritable_reason()
    _readonly(j, False)
    assert j.flush_all()
    faults = [r["reason"] for r in j._db.execute("SELECT reason FROM faults ORDER BY id")]
    assert faults == ["fault 0", "fault 1", "fault 2"]
    lost = j.commands()[-1]
    assert lost["method"] == "journal.backlog_overflow" and "2 record(s) not kept" in lost["outcome"]
    j.close()


def test_a_record_sqlite_refuses_for_another_reason_does_not_block_the_others(tmp_path):
    j = Journal(tmp_path / "j.sqlite")
    _readonly(j)
    with pytest.raises(JournalUnwritable):
        j.record_fault("arm", "first", "idle")
    with pytest.raises(JournalUnwritable):
        j._tx([("INSERT INTO no_such_table (x) VALUES (?)", (1,))])
    with pytest.raises(JournalUnwritable):
        j.record_fault("arm", "third", "idle")
    _readonly(j, False)
    assert j.flush()
    assert [r["reason"] for r in j._db.execute("SELECT reason FROM faults ORDER BY id")] == ["first", "third"]
    assert j.rejected and "no such table" in j.rejected[0][1]
    with pytest.raises(ValueError):  # a bad argument is still the caller's error, not the disk's
        j.set_job_status(1, "bogus")
    j.close()


def test_rlimit_fsize_makes_sqlite_report_an_io_error_and_the_journal_recovers(tmp_path):
    """What the daemon-level fault injection does, in a child process (the limit is per process)."""
    code = textwrap.dedent(f"""
        import resource, sys
        from cellctl.journal import Journal, JournalUnwritable
        j = Journal({str(tmp_path / 'j.sqlite')!r})
        jid = j.create_job("a", "motion", {{}}, 1)
        resource.prlimit(0, resource.RLIMIT_FSIZE, (0, resource.RLIM_INFINITY))
        try:
            j.start_step(jid, 0, "move", {{}})
        except JournalUnwritable as exc:
            sys.stderr.write("ERR " + exc.__cause__.sqlite_errorname + " " + str(exc.kept) + "\\n")
        sys.stderr.write("READ " + j.job(jid)["status"] + "\\n")
        resource.prlimit(0, resource.RLIMIT_FSIZE, (resource.RLIM_INFINITY, resource.RLIM_INFINITY))
        sys.stderr.write("FLUSH " + str(j.flush()) + " " + str(len(j.job(jid)["steps"])) + "\\n")
    """)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60,
                       env={**os.environ, "PYTHONPATH": os.getcwd()})
    assert r.returncode == 0, r.stderr
    assert r.stderr.splitlines()[-3:] == ["ERR SQLITE_IOERR_WRITE True", "READ running", "FLUSH True 1"]


async def test_a_drill_step_whose_drilling_record_fails_never_starts_the_spindle(tmp_path):
    j = Journal(tmp_path / "j.sqlite")
    job = j.create_job("d", "drill", {}, 1)
    j.set_hole("w1", 0, 1, "clamped", job_id=job)
    calls: list[str] = []

    class Drill:
        async def drill(self, *args: Any) -> Any:
            calls.append("drill")

        async def stop(self) -> None:
            calls.append("stop")

    running = SimpleNamespace(spec=SimpleNamespace(workpiece="w1"), holes_by_ref={0: SimpleNamespace(ref=0)},
                              job_id=job, notes={})
    ctx = SimpleNamespace(job=running, extras={"journal": j, "interlock": None}, drill=Drill())
    step = DrillStep(SimpleNamespace(hole=0, side=1, index=7), ctx)
    await step.setup()
    _readonly(j)
    with pytest.raises(JournalUnwritable):
        await step.run()
    await step.safe_exit(True)
    assert calls == ["stop"]  # the spindle never started; the safe exit ran all the same
    _readonly(j, False)
    assert j.flush()
    assert j.hole("w1", 0, 1)["state"] == "drilling"  # its record said so before the spindle: kept
    j.holes_left_drilling("drilling was under way when the journal could not write")  # what reset does
    assert j.hole("w1", 0, 1)["state"] == "needs_inspection"  # never drilled twice
    j.close()


async def test_the_journal_failing_mid_job_faults_the_cell_and_reset_waits_for_the_backlog(cell):
    ctl = await cell()
    j = ctl.journal
    res = await ctl.command("start", {"job": motion_job(n=3, dwell=0.4)})
    job = res["job_id"]
    await until(lambda: ctl.state == "job.dwelling", 5.0, "the first dwell")
    _readonly(j)
    await until(lambda: ctl.state == "fault", 5.0, "fault")
    assert ctl.fault_device == "journal" and "journal" in ctl.reason and "SQLITE_READONLY" in ctl.reason
    st = ctl.status()
    assert st["journal"]["writable"] is False and st["journal"]["pending"] > 0
    assert st["last_job"]["status"] == "failed" and st["last_job"]["journal_pending"]
    with pytest.raises(Refused) as exc:
        await ctl.command("start", {"job": motion_job()})
    assert "journal" in exc.value.reason and "cannot write" in exc.value.reason
    with pytest.raises(Refused) as exc:
        await ctl.command("reset", {})
    assert "journal" in exc.value.reason
    assert ctl.state == "fault"
    await asyncio.sleep(0.2)  # probes at the supervision period fail cheaply: the cell stays in fault
    assert ctl.state == "fault" and not j.writable
    _readonly(j, False)
    await ctl.command("reset", {})
    await until(lambda: ctl.state == "idle", 3.0, "idle")
    assert j.writable
    rec = j.job(job)
    assert rec["status"] == "failed" and "journal" in rec["reason"]
    assert rec["steps"][-1]["outcome"] == "failed"
    assert [f["device"] for f in rec["faults"]] == ["journal"]
    trans = [(t["source"], t["target"]) for t in j.transitions(200) if t["job_id"] == job]
    assert trans[0] == ("idle", "job") and ("job", "fault") in trans
    ids = [r[0] for r in j._db.execute("SELECT id FROM transitions ORDER BY t, id")]
    assert ids == sorted(ids)  # written in the order they happened
    res = await ctl.command("start", {"job": motion_job(n=1, dwell=0.0)})  # the cell works again
    await until(lambda: ctl.state == "idle", 10.0, "the next job done")
    assert j.job(res["job_id"])["status"] == "completed"


async def test_a_failed_command_record_in_idle_faults_the_cell_and_it_recovers_by_itself(cell):
    ctl = await cell()
    _readonly(ctl.journal)
    with pytest.raises(JournalUnwritable) as exc:
        ctl.journal.record_command("home", {}, None, "ok")
    ctl.journal_failed(exc.value)  # what the operator API does with a command record that fails
    await until(lambda: ctl.state == "fault", 3.0, "fault")
    assert ctl.fault_device == "journal"
    _readonly(ctl.journal, False)  # an idle fault whose cause is gone: back to idle after a second
    await until(lambda: ctl.state == "idle", 5.0, "idle again")
    assert ctl.journal.writable and ctl.auto_resets == 1
    assert [c["method"] for c in ctl.journal.commands()][-2:] == ["home", "reset"]  # the record kept, then the reset


def test_closing_with_records_still_waiting_returns_them_for_the_log(tmp_path):
    j = Journal(tmp_path / "j.sqlite")
    _readonly(j)
    with pytest.raises(JournalUnwritable):
        j.record_fault("drill", "stall", "job.hole.drilling", 3)
    left = j.close()  # the daemon's last act: it logs these (stdout is journald's socket under systemd)
    assert [r["what"] for r in left] == ["fault"] and "stall" in left[0]["statements"][0][1]
    j = Journal(tmp_path / "j.sqlite")
    assert j.close() == []
