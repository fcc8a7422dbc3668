"""A log line that cannot be written (stdout a file on a full disk) never raises into the daemon's code:
it is counted, and the next line written says how many were lost."""

from __future__ import annotations

import errno
import io
import json
import logging
import os
import subprocess
import sys
import textwrap

from cellctl.foundation.logging import configure_logging, get_logger


class FullDisk(io.StringIO):
    """A stream whose writes fail as on a full disk until ``full`` is cleared."""

    def __init__(self) -> None:
        super().__init__()
        self.full = True

    def write(self, s: str) -> int:
        if self.full:
            raise OSError(errno.ENOSPC, "No space left on device")
        return super().write(s)


def test_a_failing_log_write_is_counted_never_raised_and_the_next_line_says_so() -> None:
    out = FullDisk()
    lost = configure_logging("info", "json", stream=out)
    log = get_logger("test")
    for i in range(3):
        log.error("fault", device="journal", i=i)  # would raise OSError with structlog's PrintLogger
    logging.getLogger("pymodbus.logging").warning("no response")  # the libraries' stdlib logging too
    assert (lost.count, lost.total) == (4, 4) and "No space left" in lost.last_error
    out.full = False
    log.info("journal writes again")
    lines = [json.loads(ln) for ln in out.getvalue().splitlines()]
    assert [ln["event"] for ln in lines] == [
        "4 log line(s) lost before this one (writing the log failed: OSError: [Errno 28] No space left on device)",
        "journal writes again"]
    assert lost.count == 0 and lost.total == 4


def test_a_closed_stream_is_no_crash_either() -> None:
    out = io.StringIO()
    lost = configure_logging("info", "console", stream=out)
    out.close()
    get_logger("test").warning("after close")
    assert lost.total == 1


def test_rlimit_fsize_on_a_log_file_is_efbig_counted() -> None:
    """The daemon-level injection (RLIMIT_FSIZE) makes stdout's writes fail with EFBIG: in a child process."""
    code = textwrap.dedent("""
        import resource, sys
        from cellctl.foundation.logging import configure_logging, get_logger
        lost = configure_logging("info", "json")
        resource.prlimit(0, resource.RLIMIT_FSIZE, (0, resource.RLIM_INFINITY))
        get_logger("t").error("disk full")
        resource.prlimit(0, resource.RLIMIT_FSIZE, (resource.RLIM_INFINITY, resource.RLIM_INFINITY))
        sys.stderr.write(f"{lost.total} {lost.last_error}\\n")
        get_logger("t").info("back")
    """)
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "out.log")
        with open(path, "w") as f:  # stdout a regular file, as systemd's StandardOutput=file: would make it
            r = subprocess.run([sys.executable, "-c", code], stdout=f, stderr=subprocess.PIPE, text=True, timeout=60)
        assert r.returncode == 0, r.stderr
        assert r.stderr.strip().startswith("1 OSError: [Errno 27] File too large")
        lines = [json.loads(ln) for ln in open(path).read().splitlines()]
        assert lines[0]["event"].startswith("1 log line(s) lost") and lines[1]["event"] == "back"
