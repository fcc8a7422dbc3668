"""Structured logs (structlog): JSON lines when stdout is not a terminal (journald), console text on one.

Context binding is structlog's contextvars: ``bind_context(job=..., hole=..., state=...)`` once, and
every later log line of that task carries the keys.

A log line that cannot be written (stdout a file on a full disk: ``OSError`` ENOSPC/EFBIG; a closed pipe)
never raises into the daemon's code: it is counted (:class:`LostLines`, one per :func:`configure_logging`) and the next line that is written
says how many were lost before it.
"""

from __future__ import annotations

import json
import logging
import sys
from typing import Any, Literal, TextIO

import structlog

__all__ = ["configure_logging", "get_logger", "bind_context", "unbind_context", "clear_context", "SafePrintLogger",
           "LostLines"]

Format = Literal["auto", "json", "console"]


def configure_logging(level: str = "info", fmt: Format = "auto", stream: TextIO | None = None) -> "LostLines":
    """Set up structlog (and stdlib logging of the libraries) for the process; returns the counter of the
    lines that could not be written."""
    out = stream if stream is not None else sys.stdout
    lost = LostLines()
    use_json = fmt == "json" or (fmt == "auto" and not _isatty(out))
    lvl = logging.getLevelNamesMapping()[level.upper()]
    shared: list[Any] = [
        structlog.contextvars.merge_contextvars,
        structlog.processors.add_log_level,
        structlog.processors.TimeStamper(fmt="iso", utc=True),
        structlog.processors.StackInfoRenderer(),
    ]
    if use_json:
        renderer: Any = structlog.processors.JSONRenderer()
        shared.append(structlog.processors.format_exc_info)
    else:
        renderer = structlog.dev.ConsoleRenderer(colors=_isatty(out))
    structlog.configure(
        processors=shared + [renderer],
        wrapper_class=structlog.make_filtering_bound_logger(lvl),
        logger_factory=lambda *_args: SafePrintLogger(out, lost, use_json),
        cache_logger_on_first_use=False,
    )
    # libraries that log through stdlib logging (pymodbus, canopen, can) go through the same renderer, so the
    # journal gets one format; their chatter below warning level is dropped
    handler = _SafeStreamHandler(out, lost)
    handler.setFormatter(structlog.stdlib.ProcessorFormatter(
        foreign_pre_chain=[structlog.stdlib.add_logger_name] + shared,
        processors=[structlog.stdlib.ProcessorFormatter.remove_processors_meta, renderer],
    ))
    root = logging.getLogger()
    root.handlers[:] = [handler]
    root.setLevel(max(lvl, logging.WARNING))
    return lost


class LostLines:
    """How many log lines could not be written since the last one that was (``count``), and ever (``total``)."""

    def __init__(self) -> None:
        self.count = 0
        self.total = 0
        self.last_error: str | None = None

    def add(self, exc: BaseException) -> None:
        self.count += 1
        self.total += 1
        self.last_error = f"{type(exc).__name__}: {exc}"

    def note(self) -> str | None:
        """The note for the next line written after lines were lost (:meth:`written` clears it)."""
        if not self.count:
            return None
        return f"{self.count} log line(s) lost before this one (writing the log failed: {self.last_error})"

    def written(self) -> None:
        self.count = 0


class SafePrintLogger(structlog.PrintLogger):
    """structlog's PrintLogger whose failed write (``OSError``, ``ValueError`` on a closed file) is counted
    in ``lost``, never raised; the next line written is preceded by a note of how many were lost."""

    def __init__(self, file: TextIO | None = None, lost: LostLines | None = None, json_lines: bool = True):
        super().__init__(file)
        self.lost = lost if lost is not None else LostLines()
        self.json_lines = json_lines

    def msg(self, message: str) -> None:
        f = self._file if self._file is not sys.stdout else None
        try:
            with self._lock:
                note = self.lost.note()
                if note is not None:
                    print(json.dumps({"event": note, "level": "warning", "logger": "cellctl.logging"})
                          if self.json_lines else f"[warning] {note}", file=f)
                print(message, file=f, flush=True)
                self.lost.written()
        except (OSError, ValueError) as exc:
            self.lost.add(exc)

    log = debug = info = warn = warning = msg
    fatal = failure = err = error = critical = exception = msg


class _SafeStreamHandler(logging.StreamHandler):  # type: ignore[type-arg]
    """The libraries' stdlib logging: a failed write is counted, never printed to stderr (the same full disk)."""

    def __init__(self, stream: TextIO, lost: LostLines):
        super().__init__(stream)
        self.lost = lost

    def handleError(self, record: logging.LogRecord) -> None:
        self.lost.add(sys.exc_info()[1] or OSError("log write failed"))


def get_logger(name: str | None = None, **initial: Any) -> Any:
    """A bound logger; ``name`` becomes the ``logger`` key."""
    log = structlog.get_logger()
    if name:
        initial = {"logger": name, **initial}
    return log.bind(**initial) if initial else log


def bind_context(**values: Any) -> None:
    """Bind keys (``job``, ``hole``, ``state`` …) to every later log line of the current context."""
    structlog.contextvars.bind_contextvars(**values)


def unbind_context(*keys: str) -> None:
    structlog.contextvars.unbind_contextvars(*keys)


def clear_context() -> None:
    structlog.contextvars.clear_contextvars()


def _isatty(stream: TextIO) -> bool:
    try:
        return stream.isatty()
    except (AttributeError, ValueError):
        return False
