"""One fake cell and its daemon, kept up across many fault cells (``python -m fakes`` and ``cellctl
daemon`` as subprocesses, :class:`harness.demo.DrillCell`): the hook channels of every fake, a watcher of
the daemon's state notifications (with this host's monotonic time of each), the ground-truth recorder,
and the operator's and the pendant's actions that bring the cell back to idle after a fault."""

from __future__ import annotations

import json
import os
import signal
import threading
import time
from pathlib import Path
from typing import Any

import yaml

from harness.demo import DaemonProcess, DrillCell, _merge, free_port, host_overrides
from harness.faults.truth import TruthRecorder

__all__ = ["FaultRig", "StateWatch", "RigBroken"]

REPO = Path(__file__).resolve().parents[2]


class RigBroken(RuntimeError):
    """The cell could not be brought back to idle: the rig must be rebuilt (said in the cell's result)."""


class StateWatch:
    """The daemon's ``watch`` stream in a thread: every state notification with its arrival time."""

    def __init__(self, daemon: DaemonProcess):
        self.events: list[tuple[float, str, str | None]] = []
        self._lock = threading.Lock()
        self._client = daemon.client(timeout=3600.0)
        self._client.call("watch", {"max_queue": 10000})
        self._thread = threading.Thread(target=self._read, daemon=True, name="state-watch")
        self._thread.start()

    def _read(self) -> None:
        try:
            while True:
                msg = self._client.read_message()
                if msg.get("method") != "notify":
                    continue
                n = msg["params"]
                if n.get("kind") == "state":
                    with self._lock:
                        self.events.append((time.monotonic(), n["state"], n.get("reason")))
        except Exception:  # noqa: BLE001 — the daemon went away (a host fault): the watch ends
            return

    @property
    def leaf(self) -> str | None:
        with self._lock:
            return self.events[-1][1] if self.events else None

    def first_after(self, t: float, states: tuple[str, ...]) -> tuple[float, str, str | None] | None:
        with self._lock:
            for e in self.events:
                if e[0] >= t and any(e[1] == s or e[1].endswith("." + s) for s in states):
                    return e
        return None

    def close(self) -> None:
        try:
            self._client.close()
        except Exception:  # noqa: BLE001
            pass


class FaultRig:
    """The fake cell (with the camera when ``with_camera``) and the daemon over it, on ``tmp``."""

    def __init__(self, tmp: Path, *, with_camera: bool = False, overrides: dict[str, Any] | None = None):
        from fakes.ur.addresses import free_loopback_host

        self.tmp = tmp
        tmp.mkdir(parents=True, exist_ok=True)
        self.with_camera = with_camera
        ov = host_overrides(with_camera)
        # the watchdogs loosened as far as a loaded shared host needs (harness.demo.LOADED_HOST), except the
        # drill unit's own comm watchdog — what stops the spindle when the daemon dies: 3 s here (8 s in
        # LOADED_HOST, 0.5 s in config/cell.yaml), above the 500 ms host stall the matrix injects
        _merge(ov, {"drill": {"comm_timeout_ms": 3000}})  # its link watchdog stays LOADED_HOST's 5 s (1 s faulted spuriously at load 9)
        _merge(ov, overrides or {})
        self.cell = DrillCell(tmp, host=free_loopback_host(), can_port=free_port(), overrides=ov,
                              with_camera=with_camera)
        self.ready = json.loads(self.cell.wait_ready())
        self.drill_ready = json.loads(self.ready["fakes"]["drill"])
        self.mandrel_ready = json.loads(self.ready["fakes"]["mandrel"])
        davis = self.ready["fakes"].get("davis")
        self.davis_ready = json.loads(davis) if davis and davis.startswith("{") else None
        self.cell.start_daemon(timeout=120.0)
        self.watch = StateWatch(self.daemon)
        self.truth = self._recorder()
        self.restarts = 0

    # -- the parts ------------------------------------------------------------------------------------
    @property
    def daemon(self) -> DaemonProcess:
        assert self.cell.daemon is not None
        return self.cell.daemon

    @property
    def host(self) -> str:
        return self.cell.host

    def ur(self, op: str, **kw: Any) -> dict[str, Any]:
        from fakes.ur.hooks import HookClient

        with HookClient(self.host) as h:
            return h.call(op, **kw)

    def drill(self, cmd: str, **kw: Any) -> Any:
        return self._tool_hook(self.drill_ready["hooks"], cmd, kw)

    def mandrel(self, cmd: str, **kw: Any) -> Any:
        return self._tool_hook(self.mandrel_ready["hooks"], cmd, kw)

    def davis(self, cmd: str, **kw: Any) -> Any:
        if self.davis_ready is None or "hooks" not in self.davis_ready:
            raise RuntimeError("this fake cell's camera has no hook channel")
        return self._tool_hook(self.davis_ready["hooks"], cmd, kw)

    @staticmethod
    def _tool_hook(path: str, cmd: str, kw: dict[str, Any]) -> Any:
        from fakes.drill.hooks import HookClient

        h = HookClient(path)
        try:
            return h(cmd, **kw)
        finally:
            h.close()

    def _recorder(self) -> TruthRecorder:
        from fakes.drill.hooks import HookClient
        from fakes.ur.hooks import flange_stream

        dh, mh = HookClient(self.drill_ready["hooks"]), HookClient(self.mandrel_ready["hooks"])
        return TruthRecorder(lambda: flange_stream(self.host, 100.0), lambda: dh("status"), lambda: mh("status"))

    def call(self, method: str, params: dict[str, Any] | None = None, timeout: float = 30.0) -> Any:
        with self.daemon.client(timeout) as c:
            return c.call(method, params or {})

    def status(self) -> dict[str, Any]:
        return self.call("status")

    # -- the daemon's life ----------------------------------------------------------------------------
    def signal_daemon(self, sig: int) -> None:
        os.kill(self.daemon.proc.pid, sig)

    def restart_daemon(self, kill: bool) -> dict[str, Any]:
        """SIGKILL (``kill``) or SIGTERM, wait for the exit, start it again; its status once it settles."""
        self.watch.close()
        p = self.daemon.proc
        if p.poll() is None:
            p.send_signal(signal.SIGKILL if kill else signal.SIGTERM)
        p.wait(30)
        self.restarts += 1
        self.cell.daemon = DaemonProcess(self.cell.config_path, self.tmp / f"daemon-{self.restarts}.log")
        st = self.daemon.wait_state_in(("idle", "fault"), 120.0)
        self.watch = StateWatch(self.daemon)
        return st

    def ensure_daemon(self) -> None:
        """After a SIGTERM the daemon is gone: the service manager would start it again."""
        if self.daemon.proc.poll() is not None:
            self.restart_daemon(kill=False)

    # -- the way back ---------------------------------------------------------------------------------
    def clear_all_hooks(self) -> None:
        """Every fault hook of every fake off (what fixing the cause at the cell means here)."""
        for fn in (lambda: self.ur("freeze", on=False), lambda: self.ur("latency", seconds=0.0),
                   lambda: self.drill("stall", on=False), lambda: self.drill("freeze", on=False),
                   lambda: self.drill("kill_link", on=False), lambda: self.drill("blunt", factor=1.0),
                   lambda: self.drill("no_breakthrough", on=False),
                   lambda: self.mandrel("jam", on=False), lambda: self.mandrel("lose_clamp", on=False),
                   lambda: self.mandrel("freeze", on=False),
                   lambda: self.davis("reset") if self.davis_ready else None):
            try:
                fn()
            except Exception:  # noqa: BLE001 — a hook the fake does not have is not on either
                pass

    def clear_robot_stops(self, timeout: float = 20.0) -> list[str]:
        """What an operator does at the pendant: release an emergency stop, power on, brake release, unlock
        a protective stop (the controller refuses the unlock for 5 s after the stop)."""
        import dashboard_client

        done: list[str] = []
        st = self.ur("state")
        if st.get("emergency_stop") or st.get("safety_mode") in (6, 7):
            self.ur("release_emergency_stop")
            done.append("emergency stop released")
        deadline = time.monotonic() + timeout
        d = dashboard_client.DashboardClient(self.host)
        while True:
            try:
                d.connect()
                break
            except Exception:  # noqa: BLE001 — a rebooting controller: its dashboard comes back
                if time.monotonic() > deadline:
                    raise RigBroken("the robot's dashboard did not answer") from None
                time.sleep(0.3)
        try:
            while True:
                mode = d.safetymode().lower()
                robot = d.robotmode().lower()
                if "protective" in mode:
                    try:
                        d.unlockProtectiveStop()
                    except RuntimeError:
                        pass  # "Cannot unlock protective stop until 5s after occurrence"
                elif "normal" in mode and "running" in robot:
                    return done
                elif "power_off" in robot or "idle" in robot:
                    d.powerOn() if "power_off" in robot else None
                    d.brakeRelease()
                    if "powered on" not in done:
                        done.append("powered on")
                if time.monotonic() > deadline:
                    raise RigBroken(f"the robot did not come back to normal/running: {mode} / {robot}")
                time.sleep(0.25)
        finally:
            try:
                d.disconnect()
            except Exception:  # noqa: BLE001
                pass

    def back_to_idle(self, timeout: float = 120.0) -> list[str]:
        """The operator's way back from whatever state the cell is in: resume a paused job or stop it, reset
        a fault once the cause is gone, unwind a tool left in the hole, and home.  Returns what was done;
        raises :class:`RigBroken` if the cell is not idle with the tool free by ``timeout``."""
        from cellctl.operator.client import RpcError

        done: list[str] = []
        deadline = time.monotonic() + timeout
        settled_since: float | None = None
        self.ensure_daemon()
        while time.monotonic() < deadline:
            st = self.status()
            leaf = st["state"]
            tool = (st.get("interlock") or {}).get("tool")
            if leaf == "idle" and tool in (None, "free"):
                # settled: still idle and free half a second later (a unit that latches its own fault just
                # after the cause was cleared — the drill's comm watchdog — faults the cell again first)
                if settled_since is None:
                    settled_since = time.monotonic()
                elif time.monotonic() - settled_since >= 0.5:
                    return done
                time.sleep(0.1)
                continue
            settled_since = None
            try:
                if leaf == "paused":
                    self.call("abort", {"reason": "fault matrix: back to idle"})
                    done.append("abort")
                elif leaf == "fault":
                    self.call("reset")
                    done.append("reset")
                elif leaf == "idle":
                    # the tool left in the hole: nothing may move the arm before the operator unwinds it
                    try:
                        self.call("home")
                        done.append("FAILED: home was accepted with the tool in the hole")
                    except RpcError as exc:
                        if "cellctl unwind" not in str(exc):
                            done.append(f"FAILED: home refused without pointing at `cellctl unwind`: {exc}")
                    self.call("unwind")
                    done.append("unwind")
                    try:  # once out, there is nothing left to unwind: refused, saying so
                        self.call("unwind")
                        done.append("FAILED: a second unwind was accepted")
                    except RpcError as exc:
                        if "nothing to unwind" not in str(exc):
                            done.append(f"FAILED: a second unwind refused for another reason: {exc}")
                elif leaf.startswith("job") or leaf == "homing":
                    time.sleep(0.1)  # still running (a stop after the step, or settling): wait
                    continue
            except RpcError as exc:
                if not done or done[-1] != f"refused: {exc}":
                    done.append(f"refused: {exc}")
            time.sleep(0.2)
        raise RigBroken(f"not idle with the tool free after {timeout:g} s: {self.status()['state']}; tried {done}")

    def close(self) -> None:
        try:
            self.truth.close()
        finally:
            self.watch.close()
            self.cell.stop()
