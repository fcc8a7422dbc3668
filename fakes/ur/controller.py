"""The controller's logic without sockets: registers, the control script's semantics, robot and safety state.

The server (``fakes.ur.server``) calls :meth:`Controller.step` once per control cycle under its lock and
packs :meth:`Controller.snapshot` for every streaming RTDE client.  The control script ``ur_rtde`` uploads
is not interpreted as URScript: its behaviour — the register handshake and every command's semantics — is
emulated here, cycle by cycle, as the script's main loop runs it.
"""

from __future__ import annotations

import logging
import re
import time
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from cellctl.config.robot import RobotProfile
from cellctl.foundation.geometry import matrix_to_pose, pose_to_matrix
from cellctl.foundation.kinematics import KinematicsError, UrKinematics

from .dynamics import GRAVITY, JointSensors
from .urscript import Registers, ScriptError, ScriptRun, UrScriptProgram, compile_program
from .arm_sim import (PROTECTIVE_DECELERATION, ArmNoise, ContactPlane, ForceMode, LinearMove, MotionError, Servo,
                      SimulatedArm, SpeedJ, SpeedL, Stop, UntilContact, JointMove)

log = logging.getLogger("fakes.ur")

__all__ = ["Controller", "RobotMode", "SafetyMode", "RuntimeState", "COMMAND_NAMES"]


class RobotMode:
    POWER_OFF, POWER_ON, IDLE, RUNNING = 3, 4, 5, 7
    NAMES = {-1: "NO_CONTROLLER", 0: "DISCONNECTED", 1: "CONFIRM_SAFETY", 2: "BOOTING", 3: "POWER_OFF",
             4: "POWER_ON", 5: "IDLE", 6: "BACKDRIVE", 7: "RUNNING", 8: "UPDATING_FIRMWARE"}


class SafetyMode:
    NORMAL, PROTECTIVE_STOP, ROBOT_EMERGENCY_STOP = 1, 3, 7
    NAMES = {1: "NORMAL", 2: "REDUCED", 3: "PROTECTIVE_STOP", 4: "RECOVERY", 5: "SAFEGUARD_STOP",
             6: "SYSTEM_EMERGENCY_STOP", 7: "ROBOT_EMERGENCY_STOP", 8: "VIOLATION", 9: "FAULT"}


class RuntimeState:
    STOPPING, STOPPED, PLAYING, PAUSING, PAUSED, RESUMING = 0, 1, 2, 3, 4, 5
    NAMES = {0: "STOPPING", 1: "STOPPED", 2: "PLAYING", 3: "PAUSING", 4: "PAUSED", 5: "RESUMING"}


COMMAND_NAMES = {
    1: "MOVEJ", 2: "MOVEJ_IK", 3: "MOVEL", 4: "MOVEL_FK", 6: "FORCE_MODE", 7: "FORCE_MODE_STOP",
    8: "ZERO_FT_SENSOR", 9: "SPEEDJ", 10: "SPEEDL", 11: "SERVOJ", 12: "SERVOC", 15: "SPEED_STOP",
    16: "SERVO_STOP", 17: "SET_PAYLOAD", 18: "TEACH_MODE", 19: "END_TEACH_MODE", 20: "FORCE_MODE_SET_DAMPING",
    21: "FORCE_MODE_SET_GAIN_SCALING", 24: "SERVOL", 25: "TOOL_CONTACT", 26: "GET_STEPTIME",
    27: "GET_ACTUAL_JOINT_POSITIONS_HISTORY", 28: "GET_TARGET_WAYPOINT", 29: "SET_TCP",
    30: "GET_INVERSE_KINEMATICS_ARGS", 31: "PROTECTIVE_STOP", 33: "STOPL", 34: "STOPJ", 35: "SET_WATCHDOG",
    36: "IS_POSE_WITHIN_SAFETY_LIMITS", 37: "IS_JOINTS_WITHIN_SAFETY_LIMITS", 38: "GET_JOINT_TORQUES",
    39: "POSE_TRANS", 40: "GET_TCP_OFFSET", 41: "JOG_START", 42: "JOG_STOP", 43: "GET_FORWARD_KINEMATICS_DEFAULT",
    44: "GET_FORWARD_KINEMATICS_ARGS", 45: "MOVE_PATH", 46: "GET_INVERSE_KINEMATICS_DEFAULT", 47: "IS_STEADY",
    51: "MOVE_UNTIL_CONTACT", 52: "FREEDRIVE_MODE", 53: "END_FREEDRIVE_MODE", 54: "GET_FREEDRIVE_STATUS",
    56: "SET_EXTERNAL_FORCE_TORQUE", 57: "FT_RTDE_INPUT_ENABLE", 58: "GET_ACTUAL_TOOL_FLANGE_POSE",
    59: "SET_GRAVITY", 99: "WATCHDOG", 255: "STOP_SCRIPT",
}
JOINT_DEVIATION_LIMIT_RAD = 0.05  # assumed: |target − actual| that makes joint_position_deviation_ratio 1
COLLISION_TORQUE_LIMIT = np.array([150.0, 150.0, 100.0, 30.0, 30.0, 30.0])  # assumed, N·m of external torque
_DYNAMICS_FIELDS = frozenset({
    "target_current", "target_moment", "actual_current", "actual_current_window", "joint_control_output",
    "actual_current_as_torque", "actual_tool_accelerometer", "elbow_position", "elbow_velocity",
    "actual_robot_current", "collision_detection_ratio", "ft_raw_wrench", "actual_TCP_acceleration",
    "target_TCP_acceleration"})
_GRAVITY_T = tuple(GRAVITY.tolist())


def _cross(a, b) -> np.ndarray:
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _t(a) -> tuple:
    """An array as a tuple of Python floats (packs faster than numpy scalars)."""
    return tuple(np.asarray(a, dtype=float).tolist())


_ZERO = {"BOOL": False, "UINT8": 0, "UINT32": 0, "UINT64": 0, "INT32": 0, "DOUBLE": 0.0, "VECTOR3D": (0.0,) * 3,
         "VECTOR6D": (0.0,) * 6, "VECTOR6INT32": (0,) * 6, "VECTOR6UINT32": (0,) * 6}
_DIGITAL_OUTPUTS = {"standard_digital_output": (0, "standard_digital_output_mask"),
                    "configurable_digital_output": (8, "configurable_digital_output_mask"),
                    "tool_digital_output": (16, "tool_digital_output_mask")}  # bit offset in the output bits
REALTIME = {6, 9, 10, 11, 24, 25, 26, 27, 38, 58, 66, 67, 68, 69, 70, 71}
READY, DONE = 1, 2
UNLOCK_DELAY_S = 5.0


@dataclass
class _Busy:
    """A blocking command the script is executing: DONE is written when ``motion`` has finished."""

    cmd: int
    motion: object


class Controller:
    """One simulated UR controller: the arm, the registers, the control script, the safety system."""

    def __init__(self, profile: RobotProfile, q0: np.ndarray | None = None, seed: int = 0,
                 noise: ArmNoise | None = None, clock_epoch: float | None = None, force_limit: float = 150.0):
        self.profile = profile
        self.kin = UrKinematics(profile)
        self.version = tuple(int(x) for x in (profile.controller_version.split(".") + ["0"])[:4])
        self.dt = 1.0 / profile.control_frequency_hz
        self.rng = np.random.default_rng(seed)
        q_init = np.array([0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]) if q0 is None else np.asarray(q0, float)
        self.arm = SimulatedArm(self.kin, q_init, self.rng, noise or ArmNoise(), force_limit)
        self.time = float(self.rng.uniform(1000.0, 5000.0)) if clock_epoch is None else float(clock_epoch)
        self.in_int = [0] * 48
        self.in_dbl = [0.0] * 48
        self.out_int = [0] * 48
        self.out_dbl = [0.0] * 48
        self.in_bits = 0  # bit registers 0..127 (input), read back as outputs too
        self.out_bits = 0
        self.analog_out = [0.0, 0.0]
        self.sensors = JointSensors(profile, np.random.default_rng(seed + 7919))
        self._tcp_cache: tuple = (None, (0.0,) * 6)
        self.robot_mode = RobotMode.RUNNING
        self.safety_mode = SafetyMode.NORMAL
        self.runtime_state = RuntimeState.STOPPED
        self.protective_since: float | None = None  # host monotonic time of the protective stop
        self.program_name = "<unnamed>"
        self.loaded_program: str | None = None  # path of the program the dashboard loaded
        self.loaded_script: UrScriptProgram | None = None
        self.script_run: ScriptRun | None = None  # a loaded URScript program being played
        self.int_offset = 0
        self.float_offset = 0
        self.executing = False
        self.busy: _Busy | None = None
        self.async_motion: object | None = None
        self.async_wr_count = 0
        self.async_op_id = 0
        self.watchdog_hz = 0.0
        self.last_kick = time.monotonic()
        self.speed_fraction = 1.0
        self.digital_out = 0
        self.messages: list[str] = []
        self.counters: dict[str, int] = {"cycles": 0, "commands": 0, "unimplemented": 0, "protective_stops": 0}
        self.last_cmd = 0
        self.servo_lags: list[float] = []  # servoJ tracking: lag behind the previous setpoint (rad)
        self.servo_late = 0  # setpoints later than 1.5 servo times
        self.servo_acc_max = np.zeros(6)  # largest acceleration of the setpoint stream per joint
        self.servo_acc_ratios: list[float] = []  # per setpoint: max over joints of |acceleration| / limit

    # -- log ----------------------------------------------------------------------------------------------
    def note(self, message: str, level: int = logging.INFO) -> None:
        log.log(level, message)
        self.messages.append(message)
        if len(self.messages) > 200:
            del self.messages[:100]

    def at_least(self, major: int, minor: int) -> bool:
        """Whether the controller runs at least version major.minor of its own series (``$5.4`` lines)."""
        if self.version[0] != major:
            return self.version[0] > major and major == 3  # CB3 lines ($3.x) also run on e-Series
        return self.version[1] >= minor

    # -- the program (port 30003) ----------------------------------------------------------------------------
    def load_script(self, text: str) -> None:
        """A program arrives on the script port: replace the running program and play it."""
        first = text.strip().splitlines()[0] if text.strip() else ""
        m = re.match(r"def\s+(\w+)\s*\(", first)
        name = m.group(1) if m else "<no def>"
        program = None
        if name != "rtde_control":
            try:
                program = compile_program(text)
            except ScriptError as exc:
                self.counters["unimplemented"] += 1
                self.note(f"script port: program {name!r} ({len(text)} bytes) is neither the ur_rtde control script "
                          f"nor in this fake's URScript subset ({exc}): this fake cannot run it — ignored",
                          logging.WARNING)
                return
        if self.robot_mode != RobotMode.RUNNING or self.safety_mode != SafetyMode.NORMAL:
            self.note(f"script port: cannot start {name}: robot mode {RobotMode.NAMES.get(self.robot_mode)}, "
                      f"safety mode {SafetyMode.NAMES.get(self.safety_mode)}", logging.WARNING)
            return
        if program is not None:  # a script in the interpreter's subset runs as sent (no program is loaded)
            self.stop_program(f"replaced by script {name}")
            self.loaded_program, self.loaded_script = None, program
            self.play()
            self.loaded_script = None
            return
        self.int_offset = _register_offset(text, "int")
        self.float_offset = _register_offset(text, "float")
        self.program_name = name
        self.script_run = None
        self.executing = False
        self.busy = None
        self.async_motion = None
        self.watchdog_hz = 0.0
        self.arm.force_mode = None
        self.runtime_state = RuntimeState.PLAYING
        self._async_finished()
        self.out_int[self.int_offset] = READY
        self.note(f"program {name} started (register offsets int {self.int_offset}, float {self.float_offset})")

    def load_program(self, path: str, program: UrScriptProgram) -> None:
        """Dashboard ``load``: the program is loaded (not started); ``programState`` names it."""
        self.loaded_program = path
        self.loaded_script = program
        self.note(f"program {path} loaded ({program.name}, {len(program.text)} bytes)")

    def program_label(self) -> str:
        """The program name the dashboard reports: the loaded .urp, else ``<unnamed>``."""
        return self.loaded_program.rsplit("/", 1)[-1] if self.loaded_program else "<unnamed>"

    def play(self) -> bool:
        """Dashboard ``play``: resume a paused program, or start the loaded one; False if neither can run."""
        if self.safety_mode != SafetyMode.NORMAL or self.robot_mode != RobotMode.RUNNING:
            return False
        if self.runtime_state == RuntimeState.PAUSED:
            self.runtime_state = RuntimeState.PLAYING
            self.busy, self.executing = None, False
            if self.script_run is None:
                self.out_int[self.int_offset] = READY
            self.note("program resumed (dashboard play)")
            return True
        if self.runtime_state == RuntimeState.PLAYING:
            return True
        if self.loaded_script is None:
            return False
        regs = Registers(self.in_int, self.in_dbl, self.out_int, self.out_dbl,
                         lambda k: bool(self.in_bits >> k & 1), lambda k: bool(self.out_bits >> k & 1),
                         self._set_out_bit, self.note)
        self.script_run = self.loaded_script.start(regs, self.dt)
        self.program_name = self.loaded_script.name
        self.runtime_state = RuntimeState.PLAYING
        self.note(f"program {self.loaded_program} started (dashboard play)")
        return True

    def _set_out_bit(self, k: int, v: bool) -> None:
        self.out_bits = (self.out_bits | (1 << k)) if v else (self.out_bits & ~(1 << k))

    def stop_program(self, why: str) -> None:
        if self.runtime_state != RuntimeState.STOPPED:
            self.note(f"program {self.program_name} stopped: {why}")
        self.runtime_state = RuntimeState.STOPPED
        self.busy = None
        self.executing = False
        self.script_run = None
        self.arm.force_mode = None
        if not isinstance(self.arm.motion, Stop) and not self.arm.motion.finished:
            self.arm.stop(4.0)

    # -- safety ----------------------------------------------------------------------------------------------
    def protective_stop(self, reason: str) -> None:
        if self.safety_mode == SafetyMode.PROTECTIVE_STOP:
            return
        self.counters["protective_stops"] += 1
        self.note(f"PROTECTIVE STOP: {reason}", logging.WARNING)
        self.arm.protective_stop(reason)
        self.safety_mode = SafetyMode.PROTECTIVE_STOP
        self.protective_since = time.monotonic()
        self.busy = None
        if self.runtime_state == RuntimeState.PLAYING:
            self.runtime_state = RuntimeState.PAUSED

    def unlock_protective_stop(self) -> tuple[bool, str]:
        if self.safety_mode != SafetyMode.PROTECTIVE_STOP:
            return True, "Protective stop releasing"
        waited = time.monotonic() - (self.protective_since or 0.0)
        if waited < UNLOCK_DELAY_S:
            return False, (f"Cannot unlock protective stop until {UNLOCK_DELAY_S:.0f}s after occurrence. "
                           "Always inspect cause of protective stop before unlocking")
        self.safety_mode = SafetyMode.NORMAL
        self.protective_since = None
        self.arm.fault = None
        self.note("protective stop unlocked")
        return True, "Protective stop releasing"

    def emergency_stop(self) -> None:
        self.note("EMERGENCY STOP", logging.WARNING)
        self.arm.protective_stop("emergency stop")
        self.safety_mode = SafetyMode.ROBOT_EMERGENCY_STOP
        self.robot_mode = RobotMode.POWER_OFF
        self.stop_program("emergency stop")

    def release_emergency_stop(self) -> None:
        if self.safety_mode == SafetyMode.ROBOT_EMERGENCY_STOP:
            self.safety_mode = SafetyMode.NORMAL
            self.note("emergency stop released; power on and release the brakes to continue")

    def reboot(self, power_on: bool) -> None:
        """The controller restarts (a reboot, a power cycle of the control box): what a booted controller is.

        The arm is braked where it is (a category 0 stop: ``Stop`` at the protective deceleration); every
        program is gone (stopped, nothing loaded), the registers, digital/analog outputs and bit registers
        are 0, the speed slider 100 %, the TCP and payload the installation's (identity, 0 kg), the F/T
        zero forgotten, the safety system NORMAL, and the controller clock restarts at 0 (RTDE ``timestamp``
        is the time since the controller started).  ``power_on``: the installation's *auto-initialize*
        start-up (power on, brakes released): robot mode RUNNING, as this fake starts; else POWER_OFF, as a
        real UR boots by default: dashboard ``power on`` then ``brake release`` bring it to RUNNING.
        """
        self.note(f"controller rebooting (boots to {'RUNNING' if power_on else 'POWER_OFF'})", logging.WARNING)
        arm = self.arm
        arm.force_mode = None
        arm.motion = Stop(deceleration=PROTECTIVE_DECELERATION)
        arm.fault = None
        arm.set_tcp(np.zeros(6))
        arm.payload, arm.payload_cog = 0.0, np.zeros(3)
        arm.ft_offset = np.zeros(6)
        self.stop_program("controller reboot")
        self.loaded_program, self.loaded_script, self.program_name = None, None, "<unnamed>"
        self.int_offset = self.float_offset = 0
        self.in_int, self.out_int = [0] * 48, [0] * 48
        self.in_dbl, self.out_dbl = [0.0] * 48, [0.0] * 48
        self.in_bits = self.out_bits = self.digital_out = 0
        self.analog_out = [0.0, 0.0]
        self.speed_fraction = 1.0
        self.async_motion, self.watchdog_hz = None, 0.0
        self.async_wr_count = self.async_op_id = 0
        self.safety_mode = SafetyMode.NORMAL
        self.protective_since = None
        self.robot_mode = RobotMode.RUNNING if power_on else RobotMode.POWER_OFF
        self.time = 0.0
        self.counters["reboots"] = self.counters.get("reboots", 0) + 1

    @property
    def safety_status_bits(self) -> int:
        m = self.safety_mode
        bits = 0
        if m == SafetyMode.NORMAL:
            bits |= 1 << 0
        if m == SafetyMode.PROTECTIVE_STOP:
            bits |= 1 << 2
        if m == SafetyMode.ROBOT_EMERGENCY_STOP:
            bits |= (1 << 6) | (1 << 7)
        return bits

    @property
    def robot_status_bits(self) -> int:
        bits = 0
        if self.robot_mode >= RobotMode.POWER_ON:
            bits |= 1 << 0
        if self.runtime_state == RuntimeState.PLAYING:
            bits |= 1 << 1
        return bits

    # -- inputs ---------------------------------------------------------------------------------------------
    def apply_inputs(self, values: dict[str, object], now: float) -> None:
        """Values of one input data package, applied as the controller does (registers and IO)."""
        for name, v in values.items():
            if name.startswith("input_int_register_"):
                i = int(name[19:])
                self.in_int[i] = int(v)  # type: ignore[arg-type]
                if i == self.int_offset:
                    self.last_kick = now
            elif name.startswith("input_double_register_"):
                self.in_dbl[int(name[22:])] = float(v)  # type: ignore[arg-type]
            elif name == "speed_slider_fraction" and values.get("speed_slider_mask"):
                self.speed_fraction = float(v)  # type: ignore[arg-type]
            elif name in _DIGITAL_OUTPUTS:
                shift, mask_name = _DIGITAL_OUTPUTS[name]
                mask = int(values.get(mask_name, 0)) << shift  # type: ignore[arg-type]
                self.digital_out = (self.digital_out & ~mask) | ((int(v) << shift) & mask)  # type: ignore[arg-type]
            elif name in ("standard_analog_output_0", "standard_analog_output_1"):
                k = int(name[-1])
                if int(values.get("standard_analog_output_mask", 0)) >> k & 1:  # type: ignore[arg-type]
                    self.analog_out[k] = float(v)  # type: ignore[arg-type]
            elif name == "input_bit_registers0_to_31":
                self.in_bits = (self.in_bits & ~0xFFFFFFFF) | (int(v) & 0xFFFFFFFF)  # type: ignore[arg-type]
            elif name == "input_bit_registers32_to_63":
                self.in_bits = (self.in_bits & ~(0xFFFFFFFF << 32)) | ((int(v) & 0xFFFFFFFF) << 32)  # type: ignore
            elif name.startswith("input_bit_register_"):
                k = int(name[19:])
                self.in_bits = (self.in_bits | (1 << k)) if v else (self.in_bits & ~(1 << k))

    # -- the control cycle -----------------------------------------------------------------------------------
    def step(self) -> None:
        self.counters["cycles"] += 1
        self.time += self.dt
        self.sensors.heat(self.dt, self.robot_mode in (RobotMode.POWER_ON, RobotMode.IDLE, RobotMode.RUNNING))
        try:
            self._script_step()
        except MotionError as exc:
            self.stop_program(str(exc))
        try:
            reason = self.arm.step(self.dt)
        except MotionError as exc:
            self.arm.motion = Stop(deceleration=4.0)
            self.stop_program(str(exc))
            reason = None
        if reason and self.safety_mode == SafetyMode.NORMAL:
            self.protective_stop(reason)
        if self.async_motion is not None and getattr(self.async_motion, "finished", True):
            self.async_motion = None
            self._async_finished()
        if self.async_motion is not None and self.arm.motion is not self.async_motion:
            self.async_motion = None
            self._async_finished()

    def _i(self, k: int) -> int:
        return self.in_int[k + self.int_offset]

    def _d(self, k: int, n: int = 1):
        o = k + self.float_offset
        return self.in_dbl[o] if n == 1 else np.array(self.in_dbl[o:o + n])

    def _out_d(self, k: int, values) -> None:
        for j, v in enumerate(values):
            self.out_dbl[k + j + self.float_offset] = float(v)

    def _out_i(self, k: int, v: int) -> None:
        self.out_int[k + self.int_offset] = int(v)

    def _write_async(self, value: int) -> None:
        self.async_wr_count += 1
        if self.async_wr_count > 127:
            self.async_wr_count = 0
        if value == 0:
            self.async_op_id = (self.async_op_id + 1) % 128
        reg = self.async_wr_count * 65536 + self.async_op_id * 16777216
        if value >= 0:
            reg += min(value, 32767) + 32768
        self._out_i(2, reg)

    def _async_finished(self) -> None:
        self._write_async(-1)

    def _script_step(self) -> None:
        if self.runtime_state != RuntimeState.PLAYING:
            return
        if self.script_run is not None:  # a loaded URScript program, not ur_rtde's control script
            try:
                self.script_run.cycle()
            except ScriptError as exc:
                self.note(f"program {self.loaded_program}: runtime error: {exc}", logging.WARNING)
                self.stop_program(f"runtime error: {exc}")
                return
            if self.script_run.finished:
                self.stop_program("program finished")
            return
        now = time.monotonic()
        if self.watchdog_hz > 0 and now - self.last_kick > 1.0 / self.watchdog_hz:
            self.note(f"RTDE watchdog: input_int_register_{self.int_offset} not updated for "
                      f"{now - self.last_kick:.3f} s (min frequency {self.watchdog_hz:g} Hz): stopping the program",
                      logging.WARNING)
            self.arm.stop(4.0)
            self.stop_program("RTDE input watchdog")
            return
        if self.busy is not None:
            m = self.busy.motion
            if getattr(m, "finished", True) or self.arm.motion is not m and self.arm.force_mode is not m:
                self.busy = None
                self._out_i(0, DONE)
            return
        cmd = self._i(0)
        if cmd in REALTIME:
            self._process(cmd)
            self._out_i(0, READY)
        elif cmd == 0:
            self.executing = False
            self._out_i(0, READY)
        elif not self.executing:
            self.executing = True
            if cmd == 255:
                self.stop_program("STOP_SCRIPT received")
                return
            self._process(cmd)
            if self.busy is None:
                self._out_i(0, DONE)

    def _move(self, cmd: int, start) -> None:
        """A move: async ones answer DONE at once and report progress; sync ones block until the end."""
        is_async = self._i(1) == 1
        start()
        if is_async:
            self.async_motion = self.arm.motion
            self._write_async(0)
        else:
            self.busy = _Busy(cmd, self.arm.motion)

    def _process(self, cmd: int) -> None:
        arm = self.arm
        if cmd != self.last_cmd or cmd not in REALTIME:
            self.counters["commands"] += 1
            log.debug("command %d %s", cmd, COMMAND_NAMES.get(cmd, "?"))
        self.last_cmd = cmd
        if cmd in (1, 2, 3, 4):
            v, a = self._d(6), self._d(7)
            target = self._d(0, 6)
            if cmd == 1:
                self._move(cmd, lambda: arm.movej(target, v, a))
            elif cmd == 2:
                q = self._ik(pose_to_matrix(target))
                self._move(cmd, lambda: arm.movej(q, v, a))
            elif cmd == 3:
                self._move(cmd, lambda: arm.movel(target, v, a))
            else:
                pose = matrix_to_pose(self.kin.fk(target) @ arm.tcp)
                self._move(cmd, lambda: arm.movel(pose, v, a))
        elif cmd == 6:
            sel = np.array([self._i(k) for k in range(2, 8)], dtype=float)
            if self._i(1) != 2:
                self.note(f"force_mode type {self._i(1)} is simulated as type 2 (task frame as given)")
            fm = arm.force_mode if isinstance(arm.force_mode, ForceMode) else ForceMode()
            fm.task_frame = pose_to_matrix(self._d(0, 6))
            fm.selection, fm.wrench, fm.limits = sel, self._d(6, 6), self._d(12, 6)
            arm.force_mode = fm
        elif cmd == 7:
            arm.force_mode = None
            arm.stop(10.0, linear=True)
            self.busy = _Busy(cmd, arm.motion)
        elif cmd == 8:
            arm.zero_ft()
        elif cmd == 9:
            if isinstance(arm.motion, SpeedJ):
                arm.motion.target, arm.motion.a = self._d(0, 6), self._d(6)
            else:
                arm.start(SpeedJ(target=self._d(0, 6), a=self._d(6)))
        elif cmd == 10:
            if isinstance(arm.motion, SpeedL):
                arm.motion.target, arm.motion.a = self._d(0, 6), self._d(6)
            else:
                arm.start(SpeedL(target=self._d(0, 6), a=self._d(6), current=arm.tcp_speed.copy()))
        elif cmd in (11, 24):
            q = self._d(0, 6) if cmd == 11 else self._ik(pose_to_matrix(self._d(0, 6)) @ arm.tcp_inv)
            if not isinstance(arm.motion, Servo):
                arm.start(Servo(target=arm.q.copy()))
            m = arm.motion
            if m.streaming and m.since_update + 1e-9 < m.servo_time - 0.5 * self.dt:
                return  # the script's servo thread is still inside servoj(q, t): t spans several cycles
            n = len(m.lags)
            m.retarget(q, self._d(8), self._d(9), self._d(10), arm.q)
            if len(m.lags) > n:
                self.servo_lags.append(m.lags[-1])
                if len(self.servo_lags) > 200000:
                    del self.servo_lags[:100000]
            self.servo_late += m.repeats
            m.repeats = 0
            self.servo_acc_max = np.maximum(self.servo_acc_max, m.acc_max)
            if m.acc_samples:
                amax = np.array(self.profile.limits.acceleration)
                self.servo_acc_ratios.extend(float(np.max(a / amax)) for a in m.acc_samples)
                m.acc_samples.clear()
        elif cmd in (15, 16):
            arm.stop(self._d(0), linear=cmd == 15 and isinstance(arm.motion, SpeedL))
            self.busy = _Busy(cmd, arm.motion)
        elif cmd == 17:
            arm.payload, arm.payload_cog = self._d(0), self._d(1, 3)
        elif cmd == 21:
            if isinstance(arm.force_mode, ForceMode):
                arm.force_mode.gain_scaling = float(self._d(0))
        elif cmd == 20:  # acknowledged only: the admittance model has no damping parameter
            self.counters["unimplemented"] += 1
            self.note(f"command 20 (FORCE_MODE_SET_DAMPING {self._d(0):g}) is not implemented by fakes.ur: the "
                      "admittance model keeps its damping; answered DONE without effect", logging.WARNING)
        elif cmd == 25:
            if self.at_least(5, 4):
                self._out_i(1, 1 if np.linalg.norm(arm.force_true[:3]) >= 10.0 else 0)
        elif cmd == 26:
            if self.at_least(5, 4):
                self._out_d(0, [self.dt])
        elif cmd == 27:
            if self.at_least(5, 4):
                steps = max(0, min(self._i(1), len(arm.q_history) - 1))
                self._out_d(0, arm.q_history[-1 - steps])
        elif cmd == 28:
            if self.at_least(5, 3):
                target = arm.motion.T1 if isinstance(arm.motion, LinearMove) else arm.B_T_tcp
                self._out_d(0, matrix_to_pose(target))
        elif cmd == 29:
            arm.set_tcp(self._d(0, 6))
        elif cmd in (30, 46):
            T = pose_to_matrix(self._d(0, 6)) @ arm.tcp_inv
            seed = self._d(6, 6) if cmd == 30 else arm.q
            self._out_d(0, self._ik(T, seed))
        elif cmd == 31:
            self.protective_stop("PROTECTIVE_STOP command (triggerProtectiveStop)")
        elif cmd in (33, 34):
            is_async = self._i(1) == 1
            arm.stop(self._d(0), linear=cmd == 33)
            if is_async:
                self.async_motion = arm.motion
                self._write_async(0)
            else:
                self.busy = _Busy(cmd, arm.motion)
        elif cmd == 35:
            self.watchdog_hz = float(self._d(0))
            self.last_kick = time.monotonic()
            self.note(f"RTDE watchdog set on input_int_register_{self.int_offset}: {self.watchdog_hz:g} Hz")
        elif cmd == 36:
            try:
                self.kin.ik(pose_to_matrix(self._d(0, 6)) @ arm.tcp_inv, arm.q)
                self._out_i(1, 1)
            except KinematicsError:
                self._out_i(1, 0)
        elif cmd == 37:
            self._out_i(1, 1 if self.kin.within_limits(self._d(0, 6)) else 0)
        elif cmd == 38:
            self._out_d(0, arm.joint_torques())
        elif cmd == 39:
            self._out_d(0, matrix_to_pose(pose_to_matrix(self._d(0, 6)) @ pose_to_matrix(self._d(6, 6))))
        elif cmd == 40:
            self._out_d(0, matrix_to_pose(arm.tcp))
        elif cmd == 43:
            self._out_d(0, arm.tcp_pose)
        elif cmd == 44:
            self._out_d(0, matrix_to_pose(self.kin.fk(self._d(0, 6)) @ pose_to_matrix(self._d(6, 6))))
        elif cmd == 47:
            self._out_i(1, 1 if arm.steady else 0)
        elif cmd == 51:
            if not self.at_least(5, 4):
                self.note("MOVE_UNTIL_CONTACT needs tool_contact (5.4+): the script of this controller version "
                          "has no body for it, so it returns at once", logging.WARNING)
                return
            xd, acc = self._d(0, 6), self._d(12)
            arm.start(UntilContact(speed=SpeedL(target=xd, a=acc, current=arm.tcp_speed.copy())))
            self.busy = _Busy(cmd, arm.motion)
        elif cmd == 58:
            self._out_d(0, matrix_to_pose(arm.B_T_E))
        elif cmd == 99:
            pass  # watchdog kick: the register update itself is the kick
        else:
            self.counters["unimplemented"] += 1
            self.note(f"command {cmd} ({COMMAND_NAMES.get(cmd, 'unknown')}) is not implemented by fakes.ur: "
                      "answered DONE without effect", logging.WARNING)

    def _ik(self, B_T_E: np.ndarray, seed: np.ndarray | None = None) -> np.ndarray:
        try:
            return self.kin.ik(B_T_E, self.arm.q if seed is None else seed)
        except KinematicsError as exc:
            raise MotionError(f"get_inverse_kin() failed: {exc}") from None

    # -- outputs -------------------------------------------------------------------------------------------
    def snapshot(self, wanted: frozenset[str] | set[str] | None = None) -> dict[str, object]:
        """The output fields' values for this cycle (kinematics computed once, in the arm's step).  With
        ``wanted`` (the fields the streaming recipes name), the costlier groups — the dynamics-derived fields
        (``dynamics``), the raw F/T, the momentum — are computed only when one of their fields is wanted."""
        arm = self.arm
        q = arm.measured_q()
        if arm.noise.encoder_sigma > 0:
            T = self.kin.fk(q) @ arm.tcp
            tcp_pose = tuple(T[:3, 3].tolist() + pin.log3(T[:3, :3]).tolist())  # angle in [0, π], as matrix_to_pose
        else:
            tcp_pose = _t(arm.tcp_pose)
        force = arm.measured_force()
        running = 1 if self.robot_mode == RobotMode.RUNNING else 0
        voltage = 48.0 * running
        tcp_speed = _t(arm.tcp_speed)
        s: dict[str, object] = {
            "timestamp": self.time, "target_q": _t(arm.q), "target_qd": _t(arm.qd),
            "target_qdd": _t(arm.qdd), "actual_q": _t(q), "actual_qd": _t(arm.qd),
            "actual_TCP_pose": tcp_pose, "actual_TCP_speed": tcp_speed,
            "actual_TCP_force": _t(force), "target_TCP_pose": _t(arm.tcp_pose),
            "target_TCP_speed": tcp_speed, "tcp_offset": self._tcp_offset(),
            "actual_digital_input_bits": 0, "actual_configurable_digital_input_bits": 0,
            "joint_temperatures": _t(self.sensors.temperatures), "actual_execution_time": 0.3,
            "target_execution_time": self.dt * 1000.0 * 0.15, "robot_mode": self.robot_mode,
            "joint_mode": (253 if running else 229,) * 6, "safety_mode": self.safety_mode,
            "safety_status": self.safety_mode,
            "speed_scaling": 1.0 if running else 0.0, "target_speed_fraction": self.speed_fraction,
            "actual_main_voltage": 48.0, "actual_robot_voltage": voltage,
            "actual_joint_voltage": (47.5 * running,) * 6, "actual_digital_output_bits": self.digital_out,
            "actual_configurable_digital_output_bits": (self.digital_out >> 8) & 0xFF, "runtime_state": self.runtime_state,
            "robot_status_bits": self.robot_status_bits, "safety_status_bits": self.safety_status_bits,
            "analog_io_types": 0, "standard_analog_input0": 0.0, "standard_analog_input1": 0.0,
            "standard_analog_output0": self.analog_out[0], "standard_analog_output1": self.analog_out[1],
            "io_current": 0.0, "tool_mode": 0, "tool_output_voltage": 24 if running else 0, "tool_output_current": 0.0,
            "tool_temperature": self.sensors.tool_temperature, "tool_output_mode": 0, "tool_digital_output0_mode": 1,
            "tool_digital_output1_mode": 1, "tcp_force_scalar": float(np.linalg.norm(force[:3])),
            "output_bit_registers0_to_31": self.out_bits & 0xFFFFFFFF,
            "output_bit_registers32_to_63": (self.out_bits >> 32) & 0xFFFFFFFF,
            "input_bit_registers0_to_31": self.in_bits & 0xFFFFFFFF,
            "input_bit_registers32_to_63": (self.in_bits >> 32) & 0xFFFFFFFF,
            "joint_position_deviation_ratio": float(np.max(np.abs(q - arm.q))) / JOINT_DEVIATION_LIMIT_RAD,
            "wrench_calc_from_currents": _t(force),
            "payload": arm.payload, "payload_cog": _t(arm.payload_cog), "payload_inertia": (0.0,) * 6,
            "script_control_line": 0, "time_scale_source": 0, "target_gravity": _GRAVITY_T,
            "target_base_acceleration": (0.0,) * 6, "control_step": self.counters["cycles"],
            "target_base_wrench": (0.0,) * 6, "actual_robot_energy_consumed": 0.0,
            "actual_robot_braking_energy_dissipated": 0.0, "encoder0_raw": 0, "encoder1_raw": 0,
        }
        if wanted is None or not _DYNAMICS_FIELDS.isdisjoint(wanted):
            powered = self.robot_mode in (RobotMode.POWER_ON, RobotMode.IDLE, RobotMode.RUNNING)
            dyn = self.sensors.sample(arm.q, arm.qd, arm.qdd, arm.J_tcp, arm.force_true, arm.payload,
                                      arm.payload_cog, powered)
            tcp_acc = _t(arm.J_tcp @ arm.qdd)  # the motion's part (J̇q̇ left out)
            s.update({
                "target_current": _t(dyn["target_current"]), "target_moment": _t(dyn["target_moment"]),
                "actual_current": _t(dyn["actual_current"]), "actual_current_window": _t(dyn["actual_current_window"]),
                "joint_control_output": _t(dyn["joint_control_output"]),
                "actual_current_as_torque": _t(dyn["actual_current_as_torque"]),
                "actual_tool_accelerometer": _t(dyn["specific_force"]),
                "elbow_position": _t(dyn["elbow_position"]), "elbow_velocity": _t(dyn["elbow_velocity"]),
                "actual_robot_current": float(0.5 + 0.04 * np.sum(np.abs(dyn["actual_current"]))) * running,
                "collision_detection_ratio": float(np.max(np.abs(dyn["tau_external"]) / COLLISION_TORQUE_LIMIT)),
                "actual_TCP_acceleration": tcp_acc, "target_TCP_acceleration": tcp_acc,
            })
            if wanted is None or "ft_raw_wrench" in wanted:
                # raw F/T in flange axes: external wrench plus the payload's weight, not zeroed, not compensated
                R = dyn["R_flange"]
                f_payload = arm.payload * GRAVITY
                raw_f = R.T @ (arm.force_true[:3] + f_payload)
                raw_t = R.T @ arm.force_true[3:] + _cross(arm.payload_cog, R.T @ f_payload)
                noise = force - arm.force_true - arm.ft_bias + arm.ft_offset
                s["ft_raw_wrench"] = _t(np.concatenate([raw_f, raw_t]) + arm.ft_bias + noise)
        if wanted is None or "actual_momentum" in wanted:
            s["actual_momentum"] = float(np.linalg.norm(self.sensors.dyn.momentum(arm.q, arm.qd))) if running else 0.0
        return s

    def _tcp_offset(self) -> tuple:
        if self._tcp_cache[0] is not self.arm.tcp:  # set_tcp replaces the matrix
            self._tcp_cache = (self.arm.tcp, tuple(matrix_to_pose(self.arm.tcp)))
        return self._tcp_cache[1]

    def value(self, snap: dict[str, object], name: str, typ: str = "DOUBLE") -> object:
        """A field's value: from the snapshot, else a register, else the zero of its type (idle I/O)."""
        v = snap.get(name)
        if v is not None:
            return v
        if name.startswith("output_int_register_"):
            return self.out_int[int(name[20:])]
        if name.startswith("output_double_register_"):
            return self.out_dbl[int(name[23:])]
        if name.startswith("input_int_register_"):
            return self.in_int[int(name[19:])]
        if name.startswith("input_double_register_"):
            return self.in_dbl[int(name[22:])]
        if name.startswith("output_bit_register_"):
            return bool(self.out_bits >> int(name[20:]) & 1)
        if name.startswith("input_bit_register_"):
            return bool(self.in_bits >> int(name[19:]) & 1)
        return _ZERO.get(typ, 0)

    def servo_stats(self) -> dict[str, float]:
        lags = np.array(self.servo_lags) if self.servo_lags else np.zeros(1)
        return {"setpoints": len(self.servo_lags), "missed_cycles": self.servo_late,
                "lag_p50_rad": float(np.percentile(lags, 50)), "lag_p95_rad": float(np.percentile(lags, 95)),
                "lag_max_rad": float(lags.max()), "setpoint_acc_max": self.servo_acc_max.tolist(),
                "setpoint_acc_ratio_p99": float(np.percentile(self.servo_acc_ratios, 99)) if self.servo_acc_ratios else 0.0,
                "setpoint_acc_ratio_max": max(self.servo_acc_ratios, default=0.0)}

    def ground_truth(self) -> dict[str, object]:
        arm = self.arm
        return {
            "controller_time": self.time, "host_time": time.monotonic(), "q": arm.q.tolist(), "qd": arm.qd.tolist(),
            "B_T_E_controller": matrix_to_pose(arm.B_T_E).tolist(), "B_T_E": matrix_to_pose(arm.true_flange()).tolist(),
            "tcp_pose": arm.tcp_pose.tolist(), "force_true": arm.force_true.tolist(), "motion": arm.motion.kind,
            "force_mode": arm.force_mode is not None, "robot_mode": self.robot_mode, "safety_mode": self.safety_mode,
            "runtime_state": self.runtime_state, "program": self.program_name, "watchdog_hz": self.watchdog_hz,
            "fault": arm.fault, "servo": self.servo_stats(), "planes": [p.as_dict() for p in arm.planes], "counters": dict(self.counters),
            "messages": self.messages[-20:],
        }


def _register_offset(text: str, kind: str) -> int:
    """The value the client put after ``# <kind> register offset`` (0 or 24)."""
    m = re.search(rf"reg_offset_{kind}\s*=\s*(\d+)", text)
    if m:
        return int(m.group(1))
    m = re.search(rf"(\d+)\s*#\s*{kind} register offset", text)
    return int(m.group(1)) if m else 0


def plane_from_dict(d: dict) -> ContactPlane:
    """A contact plane from a hook request or world file (keys as :meth:`ContactPlane.as_dict`)."""
    he = d.get("half_extent")
    return ContactPlane(point=np.asarray(d["point"], float), normal=np.asarray(d["normal"], float),
                        stiffness=float(d.get("stiffness", 2.0e4)), damping=float(d.get("damping", 200.0)),
                        half_extent=None if he is None else (float(he[0]), float(he[1])),
                        u_axis=None if d.get("u_axis") is None else np.asarray(d["u_axis"], float),
                        thickness=float(d.get("thickness", 0.05)), name=str(d.get("name", "plane")))
