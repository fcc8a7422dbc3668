"""``python -m fakes --world config/sim/cell.yaml``: the whole fake cell, one process per fake.

Starts the fake UR controller (``fakes.ur``) on the world's ``arm.host`` and then every other fake whose
package exists — ``fakes.davis``, ``fakes.drill``, ``fakes.mandrel`` — each as
``python -m fakes.<name> --world FILE [--ur-host HOST] [world.<name>.args …]`` (``--ur-host`` for the
fakes that follow the arm's true flange pose).  Prints one JSON line when everything is up, then runs
until SIGTERM/SIGINT and stops every fake it started.  Exits non-zero if a fake fails to start or dies.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from fakes.world import WorldError, load_world

ROOT = Path(__file__).resolve().parents[1]
FOLLOWERS = ("davis", "drill", "mandrel")  # fakes that take --ur-host to follow the flange pose
OTHERS = ("davis", "drill", "mandrel")


def _has_main(name: str) -> bool:
    try:
        return importlib.util.find_spec(f"fakes.{name}.__main__") is not None
    except ModuleNotFoundError:
        return False


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m fakes", description=__doc__)
    ap.add_argument("--world", required=True, help="world file (fakes/world.py), e.g. config/sim/cell.yaml")
    ap.add_argument("--only", nargs="*", default=None, help="start only these fakes (ur davis drill mandrel)")
    args = ap.parse_args(argv)
    try:
        world = load_world(args.world)
    except WorldError as exc:
        print(f"fakes: {exc}", file=sys.stderr)
        return 2
    wanted = set(args.only) if args.only is not None else {"ur", *OTHERS}
    procs: dict[str, subprocess.Popen] = {}
    ready: dict[str, str] = {}
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())

    def launch(name: str, cmd: list[str]) -> bool:
        p = subprocess.Popen([sys.executable, "-m", *cmd], cwd=ROOT, stdout=subprocess.PIPE)
        procs[name] = p
        line = p.stdout.readline().decode(errors="replace").strip()
        if p.poll() is not None or not line:
            print(f"fakes: {name} did not start (exit code {p.poll()})", file=sys.stderr)
            return False
        ready[name] = line
        threading.Thread(target=lambda: [None for _ in p.stdout], daemon=True).start()  # keep its pipe drained
        return True

    ok = True
    try:
        if "ur" in wanted:
            ok = launch("ur", ["fakes.ur", "--world", args.world])
        for name in OTHERS:
            if not ok or name not in wanted:
                continue
            if not _has_main(name):
                ready[name] = "not available (no fakes/%s/__main__.py yet)" % name
                continue
            extra = []
            section = getattr(world, name, None) or (world.model_extra or {}).get(name) or {}
            if isinstance(section, dict):
                extra = [str(a) for a in section.get("args", [])]
            cmd = [f"fakes.{name}", "--world", args.world]
            if name in FOLLOWERS and "ur" in procs:
                cmd += ["--ur-host", world.arm.host]
            ok = launch(name, cmd + extra)
        if ok:
            print(json.dumps({"fakes": ready, "arm_host": world.arm.host}), flush=True)
            while not stop.is_set():
                dead = [n for n, p in procs.items() if p.poll() is not None]
                if dead:
                    print(f"fakes: {', '.join(dead)} exited; stopping the fake cell", file=sys.stderr)
                    ok = False
                    break
                stop.wait(0.2)
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.terminate()
        deadline = time.monotonic() + 5.0
        for p in procs.values():
            try:
                p.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
