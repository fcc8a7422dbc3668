"""The journal: what the cell did, in SQLite (WAL, ``synchronous=FULL``), one transaction per step.

Tables (schema version in ``PRAGMA user_version``, ours marked by ``PRAGMA application_id``):
``jobs`` (one row per job and its outcome), ``steps`` (started, finished, outcome, measured values),
``transitions`` (every state change), ``faults``, ``commands`` (every operator command and its peer),
``holes`` (v2: each reference hole and nutplate hole of a workpiece: its state — planned, aligned,
inserted, clamped, drilling, drilled, needs_inspection, skipped with the reason — its estimate and the
forces measured on it), ``traces`` (v3: a step's measurements over time — the IBVS error, the drill
cycle's thrust and current, the scan's holes — written at the end of the step's run, read by the job
report :mod:`cellctl.report`; at most :data:`MAX_TRACE_BYTES` each).  A nutplate hole drilled is never drilled again: its row says so to every later job.

After a crash (SIGKILL, power loss) :meth:`Journal.recover` marks the jobs that were running as
``interrupted`` at their last finished step, and every nutplate hole whose drilling was under way
``needs_inspection``; the daemon then waits for the operator.  A file that is not
SQLite, or a SQLite database that is not ours, or ours from a newer version, is a :class:`JournalError`
at start-up — never silently replaced by a new database.

A write that cannot be committed (the disk full: SQLite's ``SQLITE_FULL``; a write refused by the OS —
``EFBIG`` past ``RLIMIT_FSIZE``, ``EIO`` — ``SQLITE_IOERR_*``; a file turned read-only) raises
:class:`JournalUnwritable` (a :class:`~cellctl.drivers.base.DeviceError` of device ``journal``) and its
record is kept, in order, in an in-memory backlog of at most :data:`MAX_BACKLOG_RECORDS` records and
:data:`MAX_BACKLOG_BYTES` bytes.  While records are pending, later writes join the backlog without
touching the disk (never written ahead of older ones); :meth:`Journal.flush` (the controller calls it at
its supervision period, and ``reset`` until it succeeds) commits them in order.  A record past the bound
is not kept: its :class:`JournalUnwritable` says so (``kept=False``), the count is journalled once the
backlog is written; long before, the cell is in fault and takes no work (``start``, ``home``, ``resume``
and hole decisions are refused while the journal cannot write).  Rows keep the
ids they were given when first written (an insert that waits knows its id).  Reads answer from what is
committed; :meth:`Journal.backlog_info` says what is pending.
"""

from __future__ import annotations

import json
import sqlite3
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, NoReturn

from cellctl.drivers.base import DeviceError

__all__ = ["Journal", "JournalError", "JournalUnwritable", "APPLICATION_ID", "SCHEMA_VERSION", "JOB_OUTCOMES",
           "HOLE_STATES", "MAX_TRACE_BYTES", "MAX_BACKLOG_RECORDS", "MAX_BACKLOG_BYTES"]

APPLICATION_ID = 0x43454C4C  # "CELL"
JOB_OUTCOMES = ("running", "paused", "completed", "stopped", "aborted", "failed", "interrupted")

_MIGRATIONS: list[str] = [
    # v1
    """
    CREATE TABLE jobs (
        id INTEGER PRIMARY KEY,
        name TEXT NOT NULL,
        kind TEXT NOT NULL,
        source TEXT,
        spec TEXT NOT NULL,
        total_steps INTEGER NOT NULL,
        status TEXT NOT NULL,
        reason TEXT,
        created REAL NOT NULL,
        finished REAL,
        last_finished_step INTEGER
    );
    CREATE TABLE steps (
        id INTEGER PRIMARY KEY,
        job_id INTEGER NOT NULL REFERENCES jobs(id),
        idx INTEGER NOT NULL,
        kind TEXT NOT NULL,
        params TEXT NOT NULL,
        started REAL NOT NULL,
        finished REAL,
        outcome TEXT NOT NULL,
        measured TEXT
    );
    CREATE INDEX steps_job ON steps(job_id, idx);
    CREATE TABLE transitions (
        id INTEGER PRIMARY KEY,
        t REAL NOT NULL,
        source TEXT NOT NULL,
        target TEXT NOT NULL,
        event TEXT,
        reason TEXT,
        job_id INTEGER
    );
    CREATE TABLE faults (
        id INTEGER PRIMARY KEY,
        t REAL NOT NULL,
        device TEXT NOT NULL,
        reason TEXT NOT NULL,
        state TEXT NOT NULL,
        job_id INTEGER
    );
    CREATE TABLE commands (
        id INTEGER PRIMARY KEY,
        t REAL NOT NULL,
        method TEXT NOT NULL,
        params TEXT,
        uid INTEGER,
        gid INTEGER,
        pid INTEGER,
        outcome TEXT NOT NULL
    );
    """,
    # v2: the holes of each workpiece (reference holes and their nutplate holes), whatever job touched them
    """
    CREATE TABLE holes (
        id INTEGER PRIMARY KEY,
        workpiece TEXT NOT NULL,
        ref INTEGER NOT NULL,
        side INTEGER NOT NULL,
        state TEXT NOT NULL,
        reason TEXT,
        job_id INTEGER,
        estimate TEXT,
        measured TEXT,
        updated REAL NOT NULL,
        UNIQUE (workpiece, ref, side)
    );
    CREATE INDEX holes_workpiece ON holes(workpiece, ref, side);
    """,
    # v3: what a step measured over time, for the job report (cellctl.report): the IBVS error, the drill
    # cycle's curves, the scan's holes with their uncertainty; one row per trace, bounded in size; and the
    # indexes the report reads a job's rows by
    """
    CREATE TABLE traces (
        id INTEGER PRIMARY KEY,
        job_id INTEGER NOT NULL,
        step_idx INTEGER,
        kind TEXT NOT NULL,
        ref INTEGER,
        side INTEGER,
        t REAL NOT NULL,
        data TEXT NOT NULL
    );
    CREATE INDEX traces_job ON traces(job_id, id);
    CREATE INDEX transitions_job ON transitions(job_id);
    CREATE INDEX faults_job ON faults(job_id);
    CREATE INDEX commands_t ON commands(t);
    """,
]
SCHEMA_VERSION = len(_MIGRATIONS)

#: the largest trace row (JSON text) :meth:`Journal.record_trace` accepts: the tracers decimate below it
MAX_TRACE_BYTES = 512 * 1024

#: the states of a hole (``side`` 0: the reference hole; ±1: its nutplate holes along ±x_h)
HOLE_STATES = ("planned", "aligned", "inserted", "clamped", "drilling", "drilled", "needs_inspection", "skipped")


#: the records kept in memory while the journal cannot write (beyond it, a write is refused: not kept)
MAX_BACKLOG_RECORDS = 10_000
#: and their size (SQL text and arguments; a trace counts its JSON)
MAX_BACKLOG_BYTES = 16 * 1024 * 1024
#: the records (and bytes) one :meth:`Journal.flush` commits in one transaction (one fsync on the event loop)
FLUSH_BATCH = 256
FLUSH_BYTES = 1024 * 1024

#: SQLite primary result codes of a write the disk or the OS refused (FULL, IOERR_*, READONLY_*, CANTOPEN)
_WRITE_FAILURES = {13, 10, 8, 14}

Statement = tuple[str, tuple[Any, ...]]


class JournalError(Exception):
    """The journal file cannot be used; the message names the file and why."""


class JournalUnwritable(DeviceError):
    """The journal cannot commit a write (its disk full, an I/O error): names the file and SQLite's error.
    ``kept``: the record waits in the in-memory backlog (written, in order, once the journal writes again);
    ``pending``: the records waiting; ``row_id``: the id the record's row will have (an insert), if known."""

    device = "journal"

    def __init__(self, path: Path, error: str, *, kept: bool, pending: int, row_id: int | None = None):
        self.path, self.error, self.kept, self.pending, self.row_id = path, error, kept, pending, row_id
        where = (f"{pending} record(s) kept in memory until it writes again" if kept else
                 f"the in-memory backlog is full ({pending} records): this record was NOT kept")
        super().__init__(f"journal {path}: cannot write ({error}); {where}")


def _is_write_failure(exc: sqlite3.Error) -> bool:
    code = getattr(exc, "sqlite_errorcode", None)
    if code is not None:
        return (int(code) & 0xFF) in _WRITE_FAILURES
    text = str(exc).lower()
    return isinstance(exc, sqlite3.OperationalError) and ("disk" in text or "readonly" in text or "i/o" in text)


def _describe(exc: sqlite3.Error) -> str:
    name = getattr(exc, "sqlite_errorname", None)
    return f"{exc} [{name}]" if name else str(exc)


Build = Callable[..., tuple[list[Statement], int | None]]


@dataclass
class _Pending:
    """A record that could not be committed: ``build`` makes its statements when it is written (a hole's
    update reads the row as the records before it left it) and returns them with the row id, if known;
    an insert's id (``row_id`` in ``table``) is fixed when the record is first written."""

    what: str
    build: Build
    size: int
    t: float
    table: str | None = None
    row_id: int | None = None


def build_with_id(build: Build, rid: int) -> Build:
    """An insert's builder with its row id fixed."""
    return lambda: build(rid)


@dataclass(frozen=True)
class Recovered:
    """A job found running at start-up, now marked interrupted."""

    job_id: int
    name: str
    last_finished_step: int | None
    interrupted_step: int | None


def _dumps(value: Any) -> str | None:
    return None if value is None else json.dumps(value, default=_jsonable, sort_keys=True)


def _size(statements: list[Statement]) -> int:
    return sum(len(sql) + sum(len(a) if isinstance(a, str) else 8 for a in args) for sql, args in statements)


def _hole_dict(row: sqlite3.Row) -> dict[str, Any]:
    d = dict(row)
    d["estimate"] = None if d["estimate"] is None else json.loads(d["estimate"])
    d["measured"] = None if d["measured"] is None else json.loads(d["measured"])
    return d


def _jsonable(value: Any) -> Any:
    tolist = getattr(value, "tolist", None)
    if tolist is not None:
        return tolist()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


class Journal:
    """The cell's journal.  Every write is its own transaction (committed and fsynced before return)."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        try:
            self.path.parent.mkdir(mode=0o750, exist_ok=True)  # its own directory only, never parents
        except OSError as exc:
            raise JournalError(f"journal {self.path}: cannot create its directory: {exc}") from exc
        fresh = not self.path.exists() or self.path.stat().st_size == 0
        try:
            self._db = sqlite3.connect(self.path, isolation_level=None, check_same_thread=False)
        except sqlite3.Error as exc:
            raise JournalError(f"journal {self.path}: cannot open: {exc}") from exc
        self._db.row_factory = sqlite3.Row
        self._backlog: list[_Pending] = []
        self._backlog_bytes = 0
        self._assigned: dict[str, int] = {}  # the largest row id given to a waiting insert, by table
        self._lost: dict[str, int] = {}  # records not kept (backlog full), by kind
        self._error: str | None = None
        self._since: float | None = None
        self._probe_failed = False  # the last flush failed on the disk
        #: records SQLite refused when the backlog was written (not a disk failure): what, and why
        self.rejected: list[tuple[str, str]] = []
        try:
            self._check_identity(fresh)
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute("PRAGMA synchronous=FULL")
            self._db.execute("PRAGMA foreign_keys=ON")
            self._migrate()
        except sqlite3.DatabaseError as exc:
            self._db.close()
            raise JournalError(f"journal {self.path}: not a usable SQLite database ({exc}); "
                               f"move it away or point journal.path elsewhere") from exc
        except JournalError:
            self._db.close()
            raise

    # -- opening -------------------------------------------------------------------------------------

    def _check_identity(self, fresh: bool) -> None:
        app_id = self._db.execute("PRAGMA application_id").fetchone()[0]
        version = self._db.execute("PRAGMA user_version").fetchone()[0]
        tables = [r[0] for r in self._db.execute("SELECT name FROM sqlite_master WHERE type='table'")]
        if fresh or (app_id == 0 and version == 0 and not tables):
            return
        if app_id != APPLICATION_ID:
            raise JournalError(f"journal {self.path}: a SQLite database that is not a cellctl journal "
                               f"(application_id {app_id:#x}, tables {tables}); refusing to use it")
        if version > SCHEMA_VERSION:  # a rollback after an upgrade: usable if the newer schema only adds
            from cellctl.journal_compat import newer_schema_refusal, refusal_message

            why = newer_schema_refusal(self._db, _MIGRATIONS)
            if why is not None:
                raise JournalError(refusal_message(self.path, version, SCHEMA_VERSION, why))

    def _migrate(self) -> None:
        version = self._db.execute("PRAGMA user_version").fetchone()[0]
        for v in range(version, SCHEMA_VERSION):
            self._db.execute("BEGIN IMMEDIATE")
            try:
                for statement in _MIGRATIONS[v].split(";"):
                    if statement.strip():
                        self._db.execute(statement)
                self._db.execute(f"PRAGMA application_id={APPLICATION_ID}")
                self._db.execute(f"PRAGMA user_version={v + 1}")
                if v > 0:  # an upgrade of existing data: recorded, in the same transaction
                    self._db.execute("INSERT INTO commands (t, method, params, outcome) VALUES (?, ?, ?, 'done')",
                                     (time.time(), "journal.migrate", _dumps({"from": v, "to": v + 1})))
                self._db.execute("COMMIT")
            except BaseException:
                self._db.execute("ROLLBACK")
                raise

    @property
    def schema_version(self) -> int:
        return int(self._db.execute("PRAGMA user_version").fetchone()[0])

    def pragma(self, name: str) -> Any:
        return self._db.execute(f"PRAGMA {name}").fetchone()[0]

    def close(self) -> list[dict[str, Any]]:
        """Write what waits (if the disk lets it) and close; returns the records that could not be written
        (what, when, their statements) — the daemon logs them, the last place they can go."""
        left: list[dict[str, Any]] = []
        try:
            self.flush_all()
        except sqlite3.Error:
            pass
        for rec in self._backlog:
            try:
                statements = rec.build()[0]
            except Exception as exc:  # noqa: BLE001 — said as such
                statements = [(f"(cannot be built: {exc!r})", ())]
            left.append({"what": rec.what, "t": rec.t, "statements": [[sql, list(args)] for sql, args in statements]})
        if self._lost:
            left.append({"what": "not kept (backlog full)", "t": time.time(), "statements": [], "count": dict(self._lost)})
        self._db.close()
        return left

    # -- writing -------------------------------------------------------------------------------------

    def _tx(self, statements: list[Statement]) -> int:
        """Several statements in one transaction; returns the last row id."""
        return self._write("statements", lambda: (statements, None), _size(statements))

    def _rollback(self) -> None:
        if self._db.in_transaction:  # an I/O error may have rolled it back already
            try:
                self._db.execute("ROLLBACK")
            except sqlite3.Error:
                pass

    def _write(self, what: str, build: Build, size: int, table: str | None = None) -> int:
        """One record, one transaction (committed and fsynced before return); returns its row id.  While
        records are pending, or when the commit fails on the disk, it joins the backlog and
        :class:`JournalUnwritable` is raised (the step that wrote it must not act on it)."""
        if self._backlog or self._lost:  # never written ahead of older records; the disk is not touched
            rid = self._new_id(table) if table is not None else None
            self._fail(_Pending(what, build if rid is None else build_with_id(build, rid), size, time.time(), table,
                                rid), self._error or "records pending")
        done: tuple[list[Statement], int | None] | None = None
        try:
            self._db.execute("BEGIN IMMEDIATE")
            done = build()
            last = 0
            for sql, args in done[0]:
                last = int(self._db.execute(sql, args).lastrowid or 0)
            self._db.execute("COMMIT")
        except sqlite3.Error as exc:
            self._rollback()
            if not _is_write_failure(exc):
                raise
            if done is None:  # nothing built yet (BEGIN failed): built when written, an insert's id fixed now
                rid = self._new_id(table) if table is not None else None
                rec = _Pending(what, build if rid is None else build_with_id(build, rid), size, time.time(), table, rid)
            else:  # what was built is what waits: the same statements, with the same ids
                frozen = done
                rec = _Pending(what, lambda: frozen, size, time.time(), table, done[1] if table else None)
            return self._fail(rec, _describe(exc), exc)
        except BaseException:
            self._rollback()
            raise
        return last if done[1] is None else done[1]

    def _fail(self, rec: _Pending, error: str, cause: BaseException | None = None) -> NoReturn:
        """Keep ``rec`` in the backlog (or count it not kept, past the bound); raise what the caller sees."""
        if self._error is None or cause is not None:
            self._error = error
            self._since = self._since or time.time()
        if len(self._backlog) >= MAX_BACKLOG_RECORDS or self._backlog_bytes + rec.size > MAX_BACKLOG_BYTES:
            self._lost[rec.what] = self._lost.get(rec.what, 0) + 1
            raise JournalUnwritable(self.path, self._error, kept=False, pending=len(self._backlog)) from cause
        self._backlog.append(rec)
        self._backlog_bytes += rec.size
        if rec.table is not None and rec.row_id is not None:
            self._assigned[rec.table] = max(self._assigned.get(rec.table, 0), rec.row_id)
        raise JournalUnwritable(self.path, self._error, kept=True, pending=len(self._backlog),
                                row_id=rec.row_id) from cause

    def _new_id(self, table: str) -> int:
        """The id of a new row: past what is committed and what waits in the backlog."""
        committed = self._db.execute(f"SELECT COALESCE(MAX(id), 0) FROM {table}").fetchone()[0]
        return max(int(committed), self._assigned.get(table, 0)) + 1

    def _insert(self, what: str, table: str, columns: tuple[str, ...], values: tuple[Any, ...]) -> int:
        """An insert whose row id is fixed when it is first written (a record that waits knows its id)."""
        sql = f"INSERT INTO {table} (id, {', '.join(columns)}) VALUES ({', '.join('?' * (len(columns) + 1))})"

        def build(rid: int | None = None) -> tuple[list[Statement], int | None]:
            rid = self._new_id(table) if rid is None else rid
            return [(sql, (rid, *values))], rid

        return self._write(what, build, _size([(sql, values)]), table)

    # -- the backlog -------------------------------------------------------------------------------------

    @property
    def writable(self) -> bool:
        """Nothing waits in the backlog (the last write, or flush, committed)."""
        return not self._backlog and not self._lost

    @property
    def backlog_full(self) -> bool:
        return len(self._backlog) >= MAX_BACKLOG_RECORDS or self._backlog_bytes >= MAX_BACKLOG_BYTES

    def unwritable_reason(self, named: bool = True) -> str | None:
        """Why the journal cannot write now (``named``: starting with the word "journal"), or None."""
        if self.writable:
            return None
        lost = sum(self._lost.values())
        return (("journal " if named else "") + f"{self.path} cannot write ({self._error}): {len(self._backlog)} record(s) wait in memory"
                + (f", {lost} not kept (backlog full)" if lost else "") + "; free space on its disk")

    def backlog_info(self) -> dict[str, Any]:
        """What waits to be written (the daemon's status shows it)."""
        return {"writable": self.writable, "pending": len(self._backlog), "pending_bytes": self._backlog_bytes,
                "max_records": MAX_BACKLOG_RECORDS, "max_bytes": MAX_BACKLOG_BYTES, "error": self._error,
                "since": self._since, "not_kept": dict(self._lost), "rejected": len(self.rejected)}

    def flush(self, max_records: int = FLUSH_BATCH) -> bool:
        """Commit up to ``max_records`` waiting records (and :data:`FLUSH_BYTES`), in order, in one
        transaction; True when nothing waits.  A failure on the disk leaves them all waiting, and the next
        call first probes with the oldest record alone (one small failed commit while the disk stays full).
        A record SQLite refuses for another reason (it can never be written) is set aside in
        :attr:`rejected`, the others go on."""
        if not self._backlog and not self._lost:
            return True
        if self._probe_failed:  # the disk refused the last time: probe cheaply, with the oldest record alone
            self._commit_batch(1)
            if self._probe_failed:
                return False
        return self._commit_batch(max_records)

    def _commit_batch(self, max_records: int) -> bool:
        """One transaction of the oldest waiting records; True when nothing waits after it."""
        if not self._backlog and not self._lost:
            return True
        n, size = 0, 0
        while n < min(max_records, len(self._backlog)) and (n == 0 or size + self._backlog[n].size <= FLUSH_BYTES):
            size += self._backlog[n].size
            n += 1
        batch = self._backlog[:n]
        rejected: list[tuple[_Pending, str]] = []
        try:
            self._db.execute("BEGIN IMMEDIATE")
            for i, rec in enumerate(batch):
                self._db.execute(f"SAVEPOINT r{i}")
                try:
                    for sql, args in rec.build()[0]:
                        self._db.execute(sql, args)
                except sqlite3.Error as exc:
                    if _is_write_failure(exc):
                        raise
                    self._db.execute(f"ROLLBACK TO r{i}")
                    rejected.append((rec, str(exc)))
                except Exception as exc:  # noqa: BLE001 — a record that cannot be built must not block the rest
                    self._db.execute(f"ROLLBACK TO r{i}")
                    rejected.append((rec, f"{type(exc).__name__}: {exc}"))
                self._db.execute(f"RELEASE r{i}")
            done_all = len(batch) == len(self._backlog)
            if done_all and self._lost:  # what was not kept is journalled itself, with the rest
                self._db.execute("INSERT INTO commands (t, method, params, outcome) VALUES (?, ?, ?, ?)",
                                 (time.time(), "journal.backlog_overflow", _dumps(dict(self._lost)),
                                  f"{sum(self._lost.values())} record(s) not kept: the backlog was full "
                                  f"({MAX_BACKLOG_RECORDS} records / {MAX_BACKLOG_BYTES} bytes)"))
            self._db.execute("COMMIT")
        except sqlite3.Error as exc:
            self._rollback()
            if not _is_write_failure(exc):
                raise
            self._error = _describe(exc)
            self._probe_failed = True
            return False
        except BaseException:
            self._rollback()
            raise
        self._probe_failed = False
        del self._backlog[:len(batch)]
        self._backlog_bytes = sum(r.size for r in self._backlog)
        self.rejected.extend((r.what, why) for r, why in rejected)
        if not self._backlog:
            self._lost.clear()
            self._assigned.clear()
            self._error = self._since = None
            return True
        return False

    @property
    def probe_failed(self) -> bool:
        """The last :meth:`flush` failed on the disk (records wait; the next one probes with one)."""
        return self._probe_failed

    def flush_all(self) -> bool:
        """:meth:`flush` until nothing waits or the disk refuses; True when nothing waits (on an event loop,
        flush batch by batch instead, yielding between them)."""
        while self._backlog or self._lost:
            if self.flush():
                return True
            if self._probe_failed:
                return False
        return True

    def create_job(self, name: str, kind: str, spec: dict[str, Any], total_steps: int,
                   source: str | None = None) -> int:
        return self._insert("job", "jobs", ("name", "kind", "source", "spec", "total_steps", "status", "created"),
                            (name, kind, source, _dumps(spec), total_steps, "running", time.time()))

    def set_job_status(self, job_id: int, status: str, reason: str | None = None) -> None:
        if status not in JOB_OUTCOMES:
            raise ValueError(f"job status {status!r} is not one of {JOB_OUTCOMES}")
        final = status in ("completed", "stopped", "aborted", "failed", "interrupted")
        self._tx([("UPDATE jobs SET status = ?, reason = ?, finished = ? WHERE id = ?",
                   (status, reason, time.time() if final else None, job_id))])

    def start_step(self, job_id: int, idx: int, kind: str, params: dict[str, Any]) -> int:
        return self._insert("step", "steps", ("job_id", "idx", "kind", "params", "started", "outcome"),
                            (job_id, idx, kind, _dumps(params), time.time(), "running"))

    def finish_step(self, step_id: int, outcome: str, measured: dict[str, Any] | None = None) -> None:
        """The step's outcome and measured values, and (if done) the job's progress: one transaction."""
        if not self._backlog and self._db.execute("SELECT 1 FROM steps WHERE id = ?", (step_id,)).fetchone() is None:
            raise KeyError(f"no step {step_id} in the journal")
        t, text = time.time(), _dumps(measured)

        def build() -> tuple[list[Statement], int | None]:  # the step's row as the records before left it
            statements: list[Statement] = [("UPDATE steps SET finished = ?, outcome = ?, measured = ? WHERE id = ?",
                                            (t, outcome, text, step_id))]
            if outcome == "done":
                statements.append(("UPDATE jobs SET last_finished_step = (SELECT idx FROM steps WHERE id = ?) "
                                   "WHERE id = (SELECT job_id FROM steps WHERE id = ?)", (step_id, step_id)))
            return statements, None

        self._write("step_finished", build, 64 + len(text or ""))

    def record_transition(self, source: str, target: str, event: str | None, reason: str | None = None,
                          job_id: int | None = None) -> None:
        self._insert("transition", "transitions", ("t", "source", "target", "event", "reason", "job_id"),
                     (time.time(), source, target, event, reason, job_id))

    def record_fault(self, device: str, reason: str, state: str, job_id: int | None = None) -> None:
        self._insert("fault", "faults", ("t", "device", "reason", "state", "job_id"),
                     (time.time(), device, reason, state, job_id))

    def record_command(self, method: str, params: Any, peer: tuple[int, int, int] | None, outcome: str) -> None:
        uid, gid, pid = peer if peer is not None else (None, None, None)
        self._insert("command", "commands", ("t", "method", "params", "uid", "gid", "pid", "outcome"),
                     (time.time(), method, _dumps(params), uid, gid, pid, outcome))

    def recover(self) -> list[Recovered]:
        """Mark jobs left running or paused by a crash as interrupted, and their open steps too."""
        found = []
        rows = self._db.execute("SELECT id, name, last_finished_step FROM jobs "
                                "WHERE status IN ('running', 'paused')").fetchall()
        for row in rows:
            open_step = self._db.execute("SELECT idx FROM steps WHERE job_id = ? AND outcome = 'running' "
                                         "ORDER BY idx DESC LIMIT 1", (row["id"],)).fetchone()
            last = row["last_finished_step"]
            where = "before its first step finished" if last is None else f"after step {last}"
            self._tx_kept([
                ("UPDATE steps SET outcome = 'interrupted', finished = ? WHERE job_id = ? AND outcome = 'running'",
                 (time.time(), row["id"])),
                ("UPDATE jobs SET status = 'interrupted', finished = ?, reason = ? WHERE id = ?",
                 (time.time(), f"daemon restarted: job interrupted {where}", row["id"])),
            ])
            found.append(Recovered(row["id"], row["name"], last, None if open_step is None else open_step["idx"]))
        self.holes_left_drilling("the daemon stopped while this hole was being drilled: inspect it "
                                 "(cellctl hole inspect|skip|redo)")
        return found

    def _tx_kept(self, statements: list[Statement]) -> None:
        """A write whose failure on the disk is not the caller's to handle: it waits in the backlog."""
        try:
            self._tx(statements)
        except JournalUnwritable as exc:
            if not exc.kept:
                raise

    def holes_left_drilling(self, reason: str) -> None:
        """Every hole whose row says ``drilling`` — none should, outside a drill step — becomes
        ``needs_inspection`` with ``reason`` (never drilled again without the operator)."""
        self._tx_kept([("UPDATE holes SET state = 'needs_inspection', updated = ?, reason = ? WHERE state = 'drilling'",
                        (time.time(), reason))])

    # -- holes ---------------------------------------------------------------------------------------

    def hole(self, workpiece: str, ref: int, side: int) -> dict[str, Any] | None:
        row = self._db.execute("SELECT * FROM holes WHERE workpiece = ? AND ref = ? AND side = ?",
                               (workpiece, ref, side)).fetchone()
        return None if row is None else _hole_dict(row)

    def hole_by_id(self, hole_id: int) -> dict[str, Any] | None:
        row = self._db.execute("SELECT * FROM holes WHERE id = ?", (hole_id,)).fetchone()
        return None if row is None else _hole_dict(row)

    def holes(self, workpiece: str | None = None, limit: int = 1000) -> list[dict[str, Any]]:
        if workpiece is None:
            rows = self._db.execute("SELECT * FROM holes ORDER BY id LIMIT ?", (limit,)).fetchall()
        else:
            rows = self._db.execute("SELECT * FROM holes WHERE workpiece = ? ORDER BY ref, side LIMIT ?",
                                    (workpiece, limit)).fetchall()
        return [_hole_dict(r) for r in rows]

    def set_hole(self, workpiece: str, ref: int, side: int, state: str, *, reason: str | None = None,
                 job_id: int | None = None, estimate: Any = None, measured: dict[str, Any] | None = None) -> int:
        """Create or update a hole's row (one transaction); ``measured`` is merged into what it had."""
        if state not in HOLE_STATES:
            raise ValueError(f"hole state {state!r} is not one of {HOLE_STATES}")
        t, est = time.time(), _dumps(estimate)

        def build() -> tuple[list[Statement], int | None]:  # the row as the records before this one left it
            old = self.hole(workpiece, ref, side)
            if old is None:
                return [("INSERT INTO holes (workpiece, ref, side, state, reason, job_id, estimate, measured, "
                         "updated) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
                         (workpiece, ref, side, state, reason, job_id, est, _dumps(measured or {}), t))], None
            merged = {**(old["measured"] or {}), **(measured or {})}
            return [("UPDATE holes SET state = ?, reason = ?, job_id = COALESCE(?, job_id), "
                     "estimate = COALESCE(?, estimate), measured = ?, updated = ? WHERE id = ?",
                     (state, reason, job_id, est, _dumps(merged), t, old["id"]))], int(old["id"])

        return self._write("hole", build, 256 + len(est or "") + len(_dumps(measured) or ""))

    def set_hole_state_by_id(self, hole_id: int, state: str, reason: str | None = None) -> None:
        if state not in HOLE_STATES:
            raise ValueError(f"hole state {state!r} is not one of {HOLE_STATES}")
        self._tx([("UPDATE holes SET state = ?, reason = ?, updated = ? WHERE id = ?",
                   (state, reason, time.time(), hole_id))])

    # -- traces (v3) ---------------------------------------------------------------------------------

    def record_trace(self, job_id: int, kind: str, data: dict[str, Any], *, step_idx: int | None = None,
                     ref: int | None = None, side: int | None = None) -> int:
        """One trace of a step (``kind``: ibvs, drill, scan …), its columns in ``data``; refused (ValueError)
        above :data:`MAX_TRACE_BYTES` — the caller decimates."""
        text = _dumps(data) or "{}"
        if len(text) > MAX_TRACE_BYTES:
            raise ValueError(f"trace {kind} of job {job_id}: {len(text)} bytes > {MAX_TRACE_BYTES}: decimate it")
        return self._insert("trace", "traces", ("job_id", "step_idx", "kind", "ref", "side", "t", "data"),
                            (job_id, step_idx, kind, ref, side, time.time(), text))

    def traces(self, job_id: int) -> list[dict[str, Any]]:
        rows = self._db.execute("SELECT step_idx, kind, ref, side, t, data FROM traces WHERE job_id = ? ORDER BY id",
                                (job_id,)).fetchall()
        return [{**dict(r), "data": json.loads(r["data"])} for r in rows]

    # -- reading -------------------------------------------------------------------------------------

    def jobs(self, limit: int = 50) -> list[dict[str, Any]]:
        rows = self._db.execute("SELECT id, name, kind, source, total_steps, status, reason, created, finished, "
                                "last_finished_step FROM jobs ORDER BY id DESC LIMIT ?", (limit,)).fetchall()
        return [dict(r) for r in rows]

    def job(self, job_id: int) -> dict[str, Any] | None:
        row = self._db.execute("SELECT * FROM jobs WHERE id = ?", (job_id,)).fetchone()
        if row is None:
            return None
        out = dict(row)
        out["spec"] = json.loads(out["spec"])
        out["steps"] = []
        for s in self._db.execute("SELECT idx, kind, params, started, finished, outcome, measured FROM steps "
                                  "WHERE job_id = ? ORDER BY id", (job_id,)):
            d = dict(s)
            d["params"] = json.loads(d["params"])
            d["measured"] = None if d["measured"] is None else json.loads(d["measured"])
            out["steps"].append(d)
        out["faults"] = [dict(f) for f in self._db.execute(
            "SELECT t, device, reason, state FROM faults WHERE job_id = ? ORDER BY id", (job_id,))]
        return out

    def transitions(self, limit: int = 100) -> list[dict[str, Any]]:
        rows = self._db.execute("SELECT t, source, target, event, reason, job_id FROM transitions "
                                "ORDER BY id DESC LIMIT ?", (limit,)).fetchall()
        return [dict(r) for r in reversed(rows)]

    def commands(self, limit: int = 100) -> list[dict[str, Any]]:
        rows = self._db.execute("SELECT t, method, params, uid, gid, pid, outcome FROM commands "
                                "ORDER BY id DESC LIMIT ?", (limit,)).fetchall()
        return [dict(r) for r in reversed(rows)]
