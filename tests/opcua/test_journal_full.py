"""A command over OPC UA while the journal cannot write: the command's answer still reaches the client, the
record waits in the backlog (or is logged as not kept) and the cell is told — as on the operator socket."""

from __future__ import annotations

import asyncio
from pathlib import Path

import pytest

from cellctl.fsm.controller import Refused
from cellctl.journal import JournalUnwritable
from cellctl.service.opcua import OpcUaService


class _FullJournal:
    def __init__(self, kept: bool):
        self.kept, self.records = kept, []

    def record_command(self, method, params, peer, outcome):
        self.records.append((method, outcome))
        raise JournalUnwritable(Path("/var/lib/cellctl/journal.sqlite"), "database or disk is full",
                                kept=self.kept, pending=3)


class _Controller:  # the statechart's command entry, stubbed: this tests the OPC UA adapter only
    def __init__(self, refuse: bool):
        self.refuse, self.failed = refuse, []

    async def command(self, method, params):
        if self.refuse:
            raise Refused(method, "running", ["pause", "stop", "abort"], "not while running")
        return {"accepted": method}

    def journal_failed(self, exc):
        self.failed.append(exc)


@pytest.mark.parametrize("kept", [True, False])
@pytest.mark.parametrize("refuse", [False, True])
def test_the_command_is_answered_and_the_cell_told_of_the_journal(kept, refuse):
    journal, ctl = _FullJournal(kept), _Controller(refuse)
    svc = OpcUaService(None, ctl, journal)  # type: ignore[arg-type] — start() is not called
    if refuse:
        with pytest.raises(Refused):
            asyncio.run(svc.command("home", {}, "operator", None))
        assert journal.records == [("home", "refused: not while running")]
    else:
        assert asyncio.run(svc.command("home", {}, "operator", "WO-1")) == {"accepted": "home"}
        assert journal.records == [("home", "ok")]
    assert len(ctl.failed) == 1 and ctl.failed[0].kept is kept
