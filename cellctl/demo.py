"""``make demo``: the fake cell, the daemon on ``config/cell.yaml`` (a temp copy with temp journal and
socket paths), a motion job over ``config/jobs/*.yaml`` through the operator socket, its progress and its
journal record; then everything is stopped cleanly.

The fake cell is run as a subprocess (``python -m fakes`` with ``--world config/sim/cell.yaml`` when that
entry point exists, else the fake UR controller ``python -m fakes.ur``); ``cellctl`` never imports it.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import yaml

from cellctl.client import OperatorClient, Unreachable
from cellctl.config import load_cell_config
from cellctl.config.cell import profile_path

__all__ = ["temp_cell_config", "FakeCellProcess", "DaemonProcess", "main"]

REPO = Path(__file__).resolve().parents[1]


def temp_cell_config(src: Path, tmp: Path, *, host: str | None = None, profile: str | None = None,
                     logging_format: str = "json") -> Path:
    """A copy of ``src`` whose journal and socket live in ``tmp`` and whose relative paths are absolute."""
    data: dict[str, Any] = yaml.safe_load(src.read_text())
    base = src.resolve().parent
    robot = data["robot"]
    robot["profile"] = str(profile_path(profile or robot["profile"], base).resolve())
    if host is not None:
        robot["host"] = host
    if isinstance(data.get("camera"), dict) and "calibration" in data["camera"]:
        data["camera"]["calibration"] = str((base / data["camera"]["calibration"]).resolve())
    if isinstance(data.get("mandrel"), dict) and "eds" in data["mandrel"]:
        data["mandrel"]["eds"] = str((base / data["mandrel"]["eds"]).resolve())
    data["journal"] = {**data.get("journal", {}), "path": str(tmp / "journal.sqlite")}
    data["api"] = {**data.get("api", {}), "socket_path": str(tmp / "cellctl.sock")}
    data["logging"] = {**data.get("logging", {}), "format": logging_format}
    out = tmp / "cell.yaml"
    out.write_text(yaml.safe_dump(data, sort_keys=False))
    load_cell_config(out)  # the copy must be as valid as the original
    return out


def _terminate(proc: subprocess.Popen, grace_s: float = 10.0) -> None:
    """SIGTERM, then SIGKILL if the process has not exited within ``grace_s``."""
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(grace_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)


class FakeCellProcess:
    """The fake cell (or just the fake UR controller) as a subprocess; ``stop()`` always cleans up."""

    def __init__(self, host: str, profile: str, log_path: Path, world: Path | None = None):
        self.log_path = log_path
        self._log = open(log_path, "wb")
        if world is not None and (REPO / "fakes" / "__main__.py").exists():
            cmd = [sys.executable, "-m", "fakes", "--world", str(world)]
            self.ready_marker = None  # the whole cell: wait for the arm's RTDE port instead
        else:
            cmd = [sys.executable, "-m", "fakes.ur", "--host", host, "--profile", profile]
            self.ready_marker = b"fakes.ur ready"
        self.cmd = cmd
        self.host = host
        self.proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=self._log)

    def wait_ready(self, timeout: float = 30.0) -> None:
        import socket

        deadline = time.monotonic() + timeout
        assert self.proc.stdout is not None
        if self.ready_marker is not None:
            while time.monotonic() < deadline:
                line = self.proc.stdout.readline()
                if line.startswith(self.ready_marker):
                    return
                if self.proc.poll() is not None:
                    break
            raise RuntimeError(f"the fake did not start: {self.log_path.read_text(errors='replace')[-2000:]}")
        while time.monotonic() < deadline:
            try:
                socket.create_connection((self.host, 30004), timeout=0.5).close()
                return
            except OSError:
                if self.proc.poll() is not None:
                    break
                time.sleep(0.1)
        raise RuntimeError(f"the fake cell did not start: {self.log_path.read_text(errors='replace')[-2000:]}")

    def stop(self) -> None:
        _terminate(self.proc)
        self._log.close()


class FakeToolProcess:
    """``python -m fakes.drill`` / ``python -m fakes.mandrel``: ready when it prints its JSON line."""

    def __init__(self, module: str, args: list[str], log_path: Path):
        self.module = module
        self.log_path = log_path
        self._log = open(log_path, "wb")
        self.proc = subprocess.Popen([sys.executable, "-m", module, *args], cwd=REPO, stdout=subprocess.PIPE,
                                     stderr=self._log)

    def wait_ready(self) -> None:
        assert self.proc.stdout is not None
        line = self.proc.stdout.readline()
        if not line.startswith(b"{"):
            raise RuntimeError(f"{self.module} did not start: {self.log_path.read_text(errors='replace')[-2000:]}")

    def stop(self) -> None:
        _terminate(self.proc)
        self._log.close()


class DaemonProcess:
    """``cellctl daemon --config FILE`` as a subprocess."""

    def __init__(self, config: Path, log_path: Path, env: dict[str, str] | None = None):
        self.config = config
        self.socket = yaml.safe_load(config.read_text())["api"]["socket_path"]
        self.log_path = log_path
        self._log = open(log_path, "wb")
        self.proc = subprocess.Popen([sys.executable, "-m", "cellctl.cli", "daemon", "--config", str(config)],
                                     cwd=REPO, stdout=self._log, stderr=subprocess.STDOUT,
                                     env={**os.environ, **(env or {})})

    def client(self, timeout: float = 30.0) -> OperatorClient:
        c = OperatorClient(self.socket, timeout=timeout)
        c.connect()
        return c

    def wait_state(self, state: str, timeout: float = 30.0) -> dict[str, Any]:
        deadline = time.monotonic() + timeout
        last: dict[str, Any] = {}
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"the daemon exited ({self.proc.returncode}): {self.log()[-2000:]}")
            try:
                with self.client(5.0) as c:
                    last = c.call("status")
                if last["state"] == state:
                    return last
            except Unreachable:
                pass
            time.sleep(0.05)
        raise RuntimeError(f"the daemon did not reach {state} in {timeout} s (state {last.get('state')}, "
                           f"reason {last.get('reason')})")

    def log(self) -> str:
        return self.log_path.read_text(errors="replace")

    def stop(self, timeout: float = 20.0) -> int | None:
        code = None
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                code = self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        else:
            code = self.proc.returncode
        self._log.close()
        return code


def _wait_tool_links(cfg: Any, timeout: float) -> None:
    """With the whole fake cell: wait until the drill's pty and the mandrel's socketcand port exist."""
    import socket

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        ok = cfg.drill is None or Path(cfg.drill.port).exists()
        if ok and cfg.mandrel is not None and cfg.mandrel.interface == "socketcand":
            try:
                socket.create_connection((cfg.mandrel.host, cfg.mandrel.port), timeout=0.5).close()
            except OSError:
                ok = False
        if ok:
            return
        time.sleep(0.1)
    raise RuntimeError("the fake cell's drill or mandrel unit did not come up")


def _bar(fraction: float, width: int = 30) -> str:
    n = int(round(fraction * width))
    return "[" + "#" * n + "." * (width - n) + f"] {fraction * 100:5.1f}%"


def run_job(d: DaemonProcess, job_path: Path, out: Any = sys.stdout) -> dict[str, Any]:
    """Start the job through the socket, print its progress from a watch subscription, return its record."""
    from cellctl.fsm.job import load_job

    job = load_job(job_path)
    watch = d.client(timeout=120.0)
    watch.call("watch")
    with d.client() as c:
        job_id = c.call("start", {"job": job.model_dump(mode="json"), "source": str(job_path)})["job_id"]
    print(f"job #{job_id} {job.name!r}: {len(job.waypoints)} waypoints", file=out)
    ended = None
    while True:
        msg = watch.read_message()
        if msg.get("method") != "notify":
            continue
        n = msg["params"]
        if n["kind"] == "progress" and n.get("id") == job_id:
            step = n.get("step") or {}
            print(f"  {_bar(n['fraction'])}  step {n['cursor']}/{n['total_steps']} {step.get('kind', 'done'):<6} "
                  f"waypoint {step.get('waypoint', '-')}", file=out)
        elif n["kind"] == "state" and n["state"] not in ("job.next_step", "job.completed"):
            print(f"  state {n['state']}" + (f" ({n['reason']})" if n.get("reason") else ""), file=out)
        elif n["kind"] == "job" and n.get("job_id") == job_id and n.get("status") in (
                "completed", "stopped", "aborted", "failed"):
            ended = n["status"]
        if ended and n["kind"] == "state" and n["state"] in ("idle", "fault"):
            break
    watch.close()
    with d.client() as c:
        return c.call("job", {"id": job_id})


def print_record(rec: dict[str, Any], out: Any = sys.stdout) -> None:
    print(f"\njob #{rec['id']} {rec['name']!r}: {rec['status']}" + (f" ({rec['reason']})" if rec.get("reason") else ""),
          file=out)
    print(f"  {'step':>4}  {'kind':<6} {'wp':>3}  {'outcome':<11} {'duration s':>10}  {'arrival error rad':>17}", file=out)
    for s in rec["steps"]:
        m = s.get("measured") or {}
        dur = m.get("duration_s", m.get("dwell_s"))
        err = m.get("joint_error_rad")
        print(f"  {s['idx']:>4}  {s['kind']:<6} {s['params'].get('waypoint'):>3}  {s['outcome']:<11} "
              f"{'' if dur is None else f'{dur:.3f}':>10}  {'' if err is None else f'{err:.2e}':>17}", file=out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m cellctl.demo", description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", default=str(REPO / "config" / "cell.yaml"))
    ap.add_argument("--job", default=None, help="a job file (default: every config/jobs/*.yaml, in order)")
    ap.add_argument("--keep", action="store_true", help="keep the temp directory (journal, logs)")
    args = ap.parse_args(argv)
    jobs = [Path(args.job)] if args.job else sorted((REPO / "config" / "jobs").glob("*.yaml"))
    tmp = Path(tempfile.mkdtemp(prefix="cellctl-demo-"))
    cfg_path = temp_cell_config(Path(args.config), tmp)
    cfg = load_cell_config(cfg_path)
    world = REPO / "config" / "sim" / "cell.yaml"
    fake = FakeCellProcess(cfg.robot.host, str(cfg.robot.profile), tmp / "fake.log",
                           world if world.exists() else None)
    daemon: DaemonProcess | None = None
    tools: list[FakeToolProcess] = []
    code = 1
    try:
        print(f"fake cell: {' '.join(fake.cmd[1:])}")
        if fake.ready_marker is not None:  # no whole-cell entry point: the end-effector fakes one by one
            if cfg.drill is not None:
                tools.append(FakeToolProcess("fakes.drill", ["--link", cfg.drill.port, "--ur-host", cfg.robot.host],
                                             tmp / "drill.log"))
            if cfg.mandrel is not None and cfg.mandrel.interface == "socketcand":
                tools.append(FakeToolProcess("fakes.mandrel", ["--host", str(cfg.mandrel.host), "--port",
                                                               str(cfg.mandrel.port), "--eds", str(cfg.mandrel.eds),
                                                               "--ur-host", cfg.robot.host], tmp / "mandrel.log"))
            for t in tools:
                print(f"           {t.module} ({' '.join(t.proc.args[3:])})")
        fake.wait_ready()
        for t in tools:
            t.wait_ready()
        if fake.ready_marker is None:
            _wait_tool_links(cfg, 30.0)
        daemon = DaemonProcess(cfg_path, tmp / "daemon.log")
        st = daemon.wait_state("idle", 40.0)
        devices = ", ".join(f"{n} {'connected' if d['connected'] else 'NOT connected'}"
                            for n, d in st["devices"].items())
        print(f"daemon pid {st['daemon']['pid']}: {st['state']}; {devices}; socket {daemon.socket}")
        if st.get("unsupported_devices"):
            print(f"configured but not driven by the daemon yet: {', '.join(st['unsupported_devices'])}")
        ok = True
        for job in jobs:
            rec = run_job(daemon, job)
            print_record(rec)
            ok = ok and rec["status"] == "completed"
        with daemon.client() as c:
            st = c.call("status")
        lag = st["daemon"]["loop_lag"]
        print(f"\nevent-loop lag over the last {len(jobs)} job(s): p50 {lag['p50_ms']} ms, p99 {lag['p99_ms']} ms, "
              f"max {lag['max_ms']} ms")
        code = 0 if ok else 1
    finally:
        if daemon is not None:
            rc = daemon.stop()
            print(f"daemon stopped (exit {rc})")
        for t in tools:
            t.stop()
        fake.stop()
        print("fake cell stopped")
        if args.keep:
            print(f"kept {tmp}")
        else:
            import shutil

            shutil.rmtree(tmp, ignore_errors=True)
    return code


if __name__ == "__main__":
    sys.exit(main())
