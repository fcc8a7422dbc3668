"""``python -m fakes.drill --world FILE [--hooks SOCK] [--link PATH]``: the simulated drill unit.

Prints one JSON line ``{"pty": ..., "hooks": ...}`` on stdout when it is ready, then serves until SIGTERM.
``--link`` makes a symlink to the pty (config/cell.yaml's ``drill.port``).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import tempfile
import threading

from fakes.hooks import HookServer
from .slave import DrillSlave
from .world import follow_flange, load_world


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m fakes.drill", description=__doc__)
    ap.add_argument("--world", help="world file (YAML, see fakes/drill/world.py); default: one hole")
    ap.add_argument("--hooks", help="Unix socket of the test hooks (default: a temp path)")
    ap.add_argument("--ur-host", help="follow the true flange pose of the fake UR controller at this address "
                                      "(fakes.ur); without it the tool pose comes from the world file and hooks")
    ap.add_argument("--link", help="make a symlink at this path to the pty")
    ap.add_argument("--slave-id", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    try:
        world = load_world(a.world)
        slave = DrillSlave(world, slave_id=a.slave_id, seed=a.seed)
    except (OSError, ValueError) as e:
        print(f"fakes.drill: {e}", file=sys.stderr)
        return 2
    hooks_path = a.hooks or os.path.join(tempfile.mkdtemp(prefix="fake-drill-"), "hooks.sock")
    hooks = HookServer(hooks_path, slave.hooks())
    if a.link:
        if os.path.lexists(a.link):
            os.unlink(a.link)
        os.symlink(slave.pty_path, a.link)
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    if a.ur_host:
        follow_flange(world.tool, a.ur_host)
    slave.start()
    hooks.start()
    print(json.dumps({"pty": slave.pty_path, "hooks": hooks_path, "link": a.link}), flush=True)
    stop.wait()
    hooks.close()
    slave.close()
    if a.link and os.path.islink(a.link):
        os.unlink(a.link)
    return 0


if __name__ == "__main__":
    sys.exit(main())
