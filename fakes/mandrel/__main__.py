"""``python -m fakes.mandrel --world FILE [--port N] [--hooks SOCK]``: the simulated mandrel/clamp unit.

Serves socketcand on ``--host``/``--port`` (0: any free port) with channel ``--channel``; prints one JSON
line ``{"host": ..., "port": ..., "hooks": ...}`` when ready, then serves until SIGTERM.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import tempfile
import threading
from pathlib import Path

from fakes.hooks import HookServer
from fakes.drill.world import follow_flange, load_world

from .node import MandrelNode

DEFAULT_EDS = Path(__file__).resolve().parents[2] / "config" / "eds" / "mandrel.eds"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m fakes.mandrel", description=__doc__)
    ap.add_argument("--world", help="world file (YAML, see fakes/drill/world.py); default: one hole")
    ap.add_argument("--eds", default=str(DEFAULT_EDS))
    ap.add_argument("--node-id", type=lambda s: int(s, 0), default=0x21)
    ap.add_argument("--host", default="127.0.0.1")
    ap.add_argument("--port", type=int, default=29536)
    ap.add_argument("--channel", default="can0")
    ap.add_argument("--hooks", help="Unix socket of the test hooks (default: a temp path)")
    ap.add_argument("--ur-host", help="follow the true flange pose of the fake UR controller at this address "
                                      "(fakes.ur); without it the tool pose comes from the world file and hooks")
    a = ap.parse_args(argv)
    try:
        world = load_world(a.world)
        node = MandrelNode(world, a.eds, a.node_id, a.host, a.port, a.channel)
    except (OSError, ValueError) as e:
        print(f"fakes.mandrel: {e}", file=sys.stderr)
        return 2
    hooks_path = a.hooks or os.path.join(tempfile.mkdtemp(prefix="fake-mandrel-"), "hooks.sock")
    hooks = HookServer(hooks_path, node.hooks())
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    if a.ur_host:
        follow_flange(world.tool, a.ur_host)
    node.start()
    hooks.start()
    host, port = node.address
    print(json.dumps({"host": host, "port": port, "hooks": hooks_path}), flush=True)
    stop.wait()
    hooks.close()
    node.server.kill()  # close the TCP clients: they see the server die
    # everything else lives in this process (virtual bus, threads): exit without waiting for python-can's
    # notifier threads (up to 1 s each)
    sys.stdout.flush()
    os._exit(0)


if __name__ == "__main__":
    sys.exit(main())
