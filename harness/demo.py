"""``make demo``: the fake cell drills a plate.  Starts the fake cell (``python -m fakes`` on a temp copy of
``config/sim/cell.yaml`` whose ground-truth file is in a temp directory) and the daemon on a temp copy of
``config/cell.yaml``, runs ``config/jobs/drill-plate-vision.yaml`` (the event-camera scan registered to the
plate's drawing, PBVS, IBVS, both nutplate holes of two reference holes; ``--job`` another) through the
operator socket with live progress (hole, step, holes done of total), prints the journal's hole table, the cycle time per hole and
the result table of the paper's Table 3 — the true position error of every nutplate hole, from the drill
fake's ground truth (read here, after the job; the daemon never sees it) — then stops everything.

It refuses to start on top of stale fakes (something already listening on the fake cell's addresses) and
cleans up on Ctrl-C, SIGTERM or a closed output pipe.  ``cellctl`` never imports ``fakes``: the fakes are
subprocesses.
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

from cellctl.operator.client import OperatorClient, Unreachable
from cellctl.config import load_cell_config
from cellctl.config.cell import profile_path

__all__ = ["temp_cell_config", "FakeCellProcess", "DaemonProcess", "DrillCell", "StaleFakes", "main",
           "table3", "hole_cycle_times"]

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


def _terminate(proc: subprocess.Popen, grace_s: float = 10.0, group: bool = False) -> None:
    """SIGTERM, then SIGKILL if the process has not exited within ``grace_s`` — with ``group``, to its whole
    process group (the fake cell's launcher and every fake it started: a launcher killed alone would leave
    its fakes running, holding their ports)."""
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(grace_s)
        except subprocess.TimeoutExpired:
            if group:
                try:
                    os.killpg(proc.pid, signal.SIGKILL)  # the launcher and the fakes it could not stop
                except (ProcessLookupError, PermissionError):
                    pass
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
        self.proc = subprocess.Popen([sys.executable, "-m", "cellctl.operator.cli", "daemon", "--config", str(config)],
                                     cwd=REPO, stdout=self._log, stderr=subprocess.STDOUT,
                                     env={**os.environ, **(env or {})})

    def client(self, timeout: float = 30.0) -> OperatorClient:
        c = OperatorClient(self.socket, timeout=timeout)
        c.connect()
        return c

    def wait_state(self, state: str, timeout: float = 30.0) -> dict[str, Any]:
        return self.wait_state_in((state,), timeout)

    def wait_state_in(self, states: tuple[str, ...], timeout: float = 30.0) -> dict[str, Any]:
        """The status once the cell is in one of ``states`` (polled with a deadline)."""
        deadline = time.monotonic() + timeout
        last: dict[str, Any] = {}
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"the daemon exited ({self.proc.returncode}): {self.log()[-2000:]}")
            try:
                with self.client(5.0) as c:
                    last = c.call("status")
                if last["state"] in states:
                    return last
            except Unreachable:
                pass
            time.sleep(0.05)
        raise RuntimeError(f"the daemon did not reach {' or '.join(states)} in {timeout} s (state "
                           f"{last.get('state')}, reason {last.get('reason')})")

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


#: the demo's departures from config/cell.yaml: this machine's 2 cores are shared by many test suites, and a
#: Python fake controller can take seconds to answer its first connection under that load
LOADED_HOST: dict[str, dict[str, Any]] = {"robot": {"connect_timeout_s": 20.0, "state_timeout_s": 3.0,
                                                     "controller_watchdog_hz": 0.5},
                                           "drill": {"link_timeout_s": 5.0, "comm_timeout_ms": 8000, "request_timeout_s": 0.3},
                                           "mandrel": {"pdo_timeout_s": 5.0, "heartbeat_period_s": 0.4, "heartbeat_misses": 10, "sdo_timeout_s": 1.0},
                                           # the simulated camera's stream stalls while its renderer catches up
                                           "camera": {"liveness_timeout_s": 5.0}}


#: with the camera in the loop: the simulator runs slower than real time at the hole stance on a shared
#: 2-core host (docs/camera.md: real time up to 100 mm/s of image motion), so its stream arrives late —
#: events up to 3 s old are still used, IBVS accepts estimates up to 4 s old (its latency compensation
#: carries them to now, tests/control/test_event_loop.py) and judges convergence on fresh ones only
LAGGING_CAMERA: dict[str, dict[str, Any]] = {
    "vision": {"track": {"acquire_timeout_s": 15.0, "max_queue_s": 3.0}},
    "servoing": {"ibvs": {"max_estimate_age_s": 4.0, "timeout_s": 60.0, "dwell_s": 0.3,
                          "converge_max_estimate_age_s": 0.15, "reacquire_timeout_s": 5.0,
                          "gain": {"at_zero": 2.0, "at_infinity": 2.0, "slope_at_zero": 0.0}}},
    "process": {"timeouts": {"align_s": 120.0}},  # the acquisition sweeps and IBVS on the lagging stream
}


def host_overrides(with_camera: bool) -> dict[str, dict[str, Any]]:
    """The loosened watchdogs (and, with the camera, the lagging-stream settings) of a shared test host."""
    out: dict[str, dict[str, Any]] = {k: dict(v) for k, v in LOADED_HOST.items()}
    if with_camera:
        for k, v in LAGGING_CAMERA.items():
            _merge(out.setdefault(k, {}), v)
    return out


class StaleFakes(RuntimeError):
    """Something already listens where the fake cell would (a fake cell left from an earlier run)."""


def _merge(into: dict[str, Any], values: dict[str, Any]) -> None:
    """``values`` merged into ``into``, nested sections key by key (a partial override keeps the rest)."""
    for k, v in values.items():
        if isinstance(v, dict) and isinstance(into.get(k), dict):
            _merge(into[k], v)
        else:
            into[k] = v


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port nothing listens on now (for a fake cell beside another one)."""
    import socket

    with socket.socket() as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def _listening(host: str, port: int) -> bool:
    import socket

    try:
        socket.create_connection((host, port), timeout=0.3).close()
        return True
    except OSError:
        return False


class DrillCell:
    """The whole fake cell (arm, drill, mandrel; the camera when ``with_camera``) on a temp world file, and
    the daemon on a temp cell config that points at it.  ``stop()`` always cleans up."""

    def __init__(self, tmp: Path, *, host: str | None = None, can_port: int | None = None,
                 config: Path = REPO / "config" / "cell.yaml", world: Path = REPO / "config" / "sim" / "cell.yaml",
                 with_camera: bool = False, logging_format: str = "json",
                 overrides: dict[str, dict[str, Any]] | None = None):
        self.tmp = tmp
        base = yaml.safe_load(config.read_text())
        self.host = host or base["robot"]["host"]
        self.can_port = can_port or int(base["mandrel"]["port"])
        self.drill_link = tmp / "drill.pty"
        self.ground_truth_path = tmp / "drilled.jsonl"
        stale = [f"{h}:{p}" for h, p in ((self.host, 30004), (self.host, 29999), ("127.0.0.1", self.can_port))
                 if _listening(h, p)]
        if stale:
            raise StaleFakes(f"something already listens on {', '.join(stale)} (a fake cell or daemon from an earlier "
                             "run?): stop it first; this demo does not start a second cell on top of it")
        w = yaml.safe_load(world.read_text())
        w["arm"]["host"] = self.host
        w["ground_truth"] = str(self.ground_truth_path)
        w["drill"] = {"args": ["--link", str(self.drill_link)]}
        w["mandrel"] = {"args": ["--port", str(self.can_port)]}
        self.camera_port = free_port() if with_camera else None  # the DV stream on its own port
        if with_camera:
            w["davis"] = {"args": ["--port", str(self.camera_port)]}
        self.world_path = tmp / "world.yaml"
        self.world_path.write_text(yaml.safe_dump(w, sort_keys=False))
        cfg_path = temp_cell_config(config, tmp, host=self.host, logging_format=logging_format)
        data = yaml.safe_load(cfg_path.read_text())
        data["drill"]["port"] = str(self.drill_link)
        data["mandrel"]["port"] = self.can_port
        if not with_camera:  # the job plans from the nominal model: no camera fake, so no camera in the cell
            data.pop("camera", None)
        else:
            data["camera"]["link"] = {"kind": "network", "host": "127.0.0.1", "port": self.camera_port}
        for section, values in (overrides or {}).items():
            if section in ("camera", "vision") and not with_camera:
                continue  # no camera in this cell: nothing to loosen
            _merge(data.setdefault(section, {}), values)
        cfg_path.write_text(yaml.safe_dump(data, sort_keys=False))
        load_cell_config(cfg_path)
        self.config_path = cfg_path
        only = ["ur", "drill", "mandrel"] + (["davis"] if with_camera else [])
        self._log = open(tmp / "fakes.log", "wb")
        self.cmd = [sys.executable, "-m", "fakes", "--world", str(self.world_path), "--only", *only]
        # its own session: a Ctrl-C on the terminal reaches this process, which stops the fakes in order
        self.proc = subprocess.Popen(self.cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=self._log,
                                     start_new_session=True)
        self.daemon: DaemonProcess | None = None

    def wait_ready(self, timeout: float = 60.0) -> str:
        import select

        assert self.proc.stdout is not None
        ready, _, _ = select.select([self.proc.stdout], [], [], timeout)
        line = self.proc.stdout.readline() if ready else b""
        if not line.startswith(b"{"):
            raise RuntimeError(f"the fake cell did not start: {(self.tmp / 'fakes.log').read_text(errors='replace')[-2000:]}")
        return line.decode(errors="replace").strip()

    def start_daemon(self, timeout: float = 60.0, resets: int = 3, out: Any = None) -> dict[str, Any]:
        """Start the daemon and wait for idle; a device that failed to connect gets up to ``resets``
        operator resets (what an operator would do), each said on ``out``."""
        self.daemon = DaemonProcess(self.config_path, self.tmp / "daemon.log")
        deadline = time.monotonic() + timeout
        for attempt in range(resets + 1):
            st = self.daemon.wait_state_in(("idle", "fault"), max(1.0, deadline - time.monotonic()))
            if st["state"] == "idle" or attempt == resets:
                break
            if out is not None:
                print(f"  fault at start-up ({st['reason']}): reset", file=out, flush=True)
            from cellctl.operator.client import RpcError

            try:
                with self.daemon.client() as c:
                    c.call("reset")
            except RpcError:  # refused: the cause is not gone yet (a link still faulted); look again shortly
                time.sleep(1.0)
        if st["state"] != "idle":
            raise RuntimeError(f"the daemon did not reach idle (state {st['state']}, reason {st.get('reason')})")
        return st

    def ground_truth(self) -> list[dict[str, Any]]:
        import json

        if not self.ground_truth_path.exists():
            return []
        return [json.loads(line) for line in self.ground_truth_path.read_text().splitlines() if line.strip()]

    def stop(self) -> int | None:
        rc = None
        if self.daemon is not None:
            rc = self.daemon.stop()
        _terminate(self.proc, group=True)  # its own session (start_new_session): the group is the fake cell
        self._log.close()
        return rc


def table3(records: list[dict[str, Any]]) -> dict[str, Any]:
    """The paper's Table 3 from the drill fake's ground truth: per nutplate hole the true position error,
    and its mean / max / σ (mm)."""
    import statistics

    errs = [r["error_m"] * 1e3 for r in records if r.get("error_m") is not None]
    summary = {"n": len(errs)}
    if errs:
        summary.update(mean_mm=statistics.fmean(errs), max_mm=max(errs),
                       std_mm=statistics.pstdev(errs) if len(errs) > 1 else 0.0)
    return summary


def hole_cycle_times(rec: dict[str, Any]) -> dict[int, float]:
    """Per reference hole: from its APPROACH's start to its RETRACT's end (s), from the job's steps."""
    out: dict[int, list[float]] = {}
    for s in rec["steps"]:
        h = s["params"].get("hole")
        if h is None or s.get("finished") is None:
            continue
        span = out.setdefault(h, [s["started"], s["finished"]])
        span[0], span[1] = min(span[0], s["started"]), max(span[1], s["finished"])
    return {h: round(b - a, 2) for h, (a, b) in out.items()}


def watch_job(d: DaemonProcess, job_path: Path, out: Any = sys.stdout, timeout_s: float = 600.0) -> dict[str, Any]:
    """Start a job, print its live progress (hole, step, holes done of total), return its journal record."""
    from cellctl.fsm.job import load_job

    job = load_job(job_path)
    watch = d.client(timeout=timeout_s)
    watch.call("watch")
    with d.client() as c:
        job_id = c.call("start", {"job": job.model_dump(mode="json"), "source": str(job_path)})["job_id"]
    print(f"job #{job_id} {job.name!r} ({job.kind})", file=out, flush=True)
    ended = None
    last = None
    t0 = time.monotonic()
    try:
        while True:
            msg = watch.read_message()
            if msg.get("method") != "notify":
                continue
            n = msg["params"]
            if n["kind"] == "progress" and n.get("id") == job_id:
                step = n.get("step") or {}
                done, total = n.get("holes_done"), n.get("holes_total")
                holes = f"holes {done}/{total}" if total is not None else ""
                where = f"hole {step['hole']}" if step.get("hole") is not None else ""
                side = f" nutplate {step['side']:+d}" if step.get("side") is not None and step.get("kind") == "drill" else ""
                line = (f"  {time.monotonic() - t0:6.1f} s  {_bar(n['fraction'], 20)}  {holes:<10} "
                        f"{where:<7}{side:<12} {step.get('kind', 'done')}")
                if line != last:
                    print(line, file=out, flush=True)
                    last = line
            elif n["kind"] == "state" and n["state"] in ("paused", "fault", "stopping"):
                print(f"  state {n['state']}" + (f" ({n['reason']})" if n.get("reason") else ""), file=out, flush=True)
            elif n["kind"] == "job" and n.get("job_id") == job_id and n.get("status") in (
                    "completed", "stopped", "aborted", "failed"):
                ended = n["status"]
            if ended and n["kind"] == "state" and n["state"] in ("idle", "fault"):
                break
    finally:
        watch.close()
    with d.client() as c:
        return c.call("job", {"id": job_id})


def print_drill_report(rec: dict[str, Any], holes: list[dict[str, Any]], truth: list[dict[str, Any]],
                       out: Any = sys.stdout) -> None:
    print(f"\njob #{rec['id']} {rec['name']!r}: {rec['status']}" + (f" ({rec['reason']})" if rec.get("reason") else ""),
          file=out)
    plan = next((s for s in rec["steps"] if s["kind"] == "plan"), None)
    if plan and plan.get("measured"):
        print(f"  plan from: {plan['measured'].get('source')}; order {plan['measured'].get('order')}; "
              f"skipped {plan['measured'].get('skipped') or 'none'}", file=out)
    align = [s for s in rec["steps"] if s["kind"] == "align" and s.get("measured")]
    if align and not align[0]["measured"].get("aligned", True):
        print(f"  ALIGN: not aligned by IBVS ({align[0]['measured'].get('reason')})", file=out)
    print("\n  journal: holes of the workpiece", file=out)
    print(f"  {'id':>3} {'ref':>3} {'side':>4}  {'state':<17} {'foot N':>7} {'clamp N':>8} {'thrust N':>8} "
          f"{'current A':>9}  reason", file=out)
    for h in holes:
        m = h.get("measured") or {}
        f = lambda k, fmt: "" if m.get(k) is None else format(m[k], fmt)  # noqa: E731
        print(f"  {h['id']:>3} {h['ref']:>3} {h['side']:>+4}  {h['state']:<17} {f('pressure_foot_force_n', '.1f'):>7} "
              f"{f('clamp_force_n', '.0f'):>8} {f('peak_thrust_n', '.1f'):>8} {f('peak_current_a', '.2f'):>9}  "
              f"{h.get('reason') or ''}", file=out)
    cycle = hole_cycle_times(rec)
    if cycle:
        print("\n  cycle time per reference hole (APPROACH start to RETRACT end): " +
              ", ".join(f"hole {h}: {t:.1f} s" for h, t in sorted(cycle.items())), file=out)
    print("\n  drilled nutplate holes — true position error from the drill fake's ground truth (Table 3 style)",
          file=out)
    print(f"  {'ref':>3} {'hole':>4}  {'error mm':>8} {'ex mm':>7} {'ey mm':>7}", file=out)
    for r in truth:
        print(f"  {r.get('ref_hole'):>3} {r.get('nutplate', '?'):>4}  {r['error_m'] * 1e3:8.3f} "
              f"{r['error_x_m'] * 1e3:7.3f} {r['error_y_m'] * 1e3:7.3f}", file=out)
    t = table3(truth)
    if t["n"]:
        print(f"  n = {t['n']}: mean {t['mean_mm']:.3f} mm, max {t['max_mm']:.3f} mm, σ {t['std_mm']:.3f} mm", file=out)
    else:
        print("  no nutplate hole was drilled", file=out)


def show_job_report(tmp: Path, job_id: int, truth: Path, keep: bool, timeout_s: float = 90.0) -> None:
    """The report the daemon wrote at the job's end (docs/report.md), and the same rebuilt with the drill
    fake's ground truth (read here, after the job: the daemon never sees it)."""
    from cellctl.report.writer import ReportError, default_dir, write_report

    journal = tmp / "journal.sqlite"
    written = default_dir(journal, job_id) / "report.json"
    deadline = time.monotonic() + timeout_s
    while not written.exists() and time.monotonic() < deadline:
        time.sleep(0.2)
    kept = "" if keep else " (removed at exit; --keep keeps it)"
    print(f"\n  job report (written by the daemon): {written.with_name('report.html') if written.exists() else 'NOT written in time'}{kept}")
    try:
        files = write_report(journal, job_id, tmp / "reports" / f"job-{job_id}-truth", truth if truth.exists() else None)
        print(f"  job report scored with the ground truth: {files.html}")
    except ReportError as exc:
        print(f"  job report with the ground truth: {exc}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m harness.demo", description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", default=str(REPO / "config" / "cell.yaml"))
    ap.add_argument("--job", default=str(REPO / "config" / "jobs" / "drill-plate-vision.yaml"))
    ap.add_argument("--keep", action="store_true", help="keep the temp directory (journal, logs, ground truth)")
    args = ap.parse_args(argv)

    def on_term(*_: Any) -> None:
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, on_term)
    tmp = Path(tempfile.mkdtemp(prefix="cellctl-demo-"))
    cell: DrillCell | None = None
    code = 1
    t0 = time.monotonic()
    try:
        from cellctl.fsm.job import load_job

        job = load_job(Path(args.job))
        # the camera fake runs when the job uses the event camera (a vision scan or IBVS)
        vision = getattr(job, "scan", None) is not None and (job.scan.method == "vision" or job.align.method == "ibvs")
        overrides = host_overrides(vision)
        cell = DrillCell(tmp, config=Path(args.config), overrides=overrides, with_camera=vision)
        print("watchdogs loosened for a loaded shared host: " + "; ".join(
            f"{sec}.{k} = {v}" for sec, vals in LOADED_HOST.items() for k, v in vals.items()), flush=True)
        if vision:
            print("the simulated camera lags the wall clock here: stream settings loosened: " + "; ".join(
                f"{sec}.{k} = {v}" for sec, vals in LAGGING_CAMERA.items() for k, v in vals.items()), flush=True)
        print(f"fake cell: {' '.join(cell.cmd[2:])}", flush=True)
        cell.wait_ready()
        st = cell.start_daemon(out=sys.stdout)
        devices = ", ".join(f"{n} {'connected' if d.get('connected') else 'NOT connected'}"
                            for n, d in st["devices"].items() if "connected" in d)
        print(f"daemon pid {st['daemon']['pid']}: {st['state']}; {devices}", flush=True)
        assert cell.daemon is not None
        rec = watch_job(cell.daemon, Path(args.job))
        with cell.daemon.client() as c:
            workpiece = rec["spec"].get("workpiece")
            holes = c.call("holes", {"workpiece": workpiece})["holes"] if workpiece else []
        print_drill_report(rec, holes, cell.ground_truth())
        show_job_report(tmp, rec["id"], cell.ground_truth_path, args.keep)
        print(f"\njournal: {tmp / 'journal.sqlite'}" + ("" if args.keep else " (removed at exit; --keep keeps it)"))
        print(f"demo took {time.monotonic() - t0:.0f} s", flush=True)
        code = 0 if rec["status"] == "completed" else 1
    except StaleFakes as exc:
        print(f"demo: {exc}", file=sys.stderr)
        code = 2
    except KeyboardInterrupt:
        print("\ndemo: interrupted; stopping the daemon and the fake cell", file=sys.stderr)
        code = 130
    except BrokenPipeError:
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # nobody reads us any more
        code = 141
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # the clean-up is not interrupted a second time
        if cell is not None:
            rc = cell.stop()
            _say(f"daemon stopped (exit {rc}); fake cell stopped")
        if args.keep:
            _say(f"kept {tmp}")
        else:
            import shutil

            shutil.rmtree(tmp, ignore_errors=True)
    return code


def _say(text: str) -> None:
    try:
        print(text, flush=True)
    except BrokenPipeError:
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())


if __name__ == "__main__":
    sys.exit(main())
