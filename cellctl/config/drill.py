"""The drill unit section: Modbus RTU link and register map (docs/end-effector-protocols.md)."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, model_validator

from .base import PositiveFloat, Strict

__all__ = ["DrillRegisters", "DrillConfig"]

Register = Annotated[int, Field(ge=0, le=65535)]


class HoldingRegisters(Strict):
    control: Register = 0
    spindle_speed_sp: Register = 1
    feed_rate_sp: Register = 2
    depth_sp: Register = 3
    current_limit: Register = 4
    comm_timeout: Register = 5


class InputRegisters(Strict):
    status: Register = 0
    spindle_speed: Register = 1
    feed_position: Register = 2
    spindle_current: Register = 3
    thrust: Register = 4
    fault_code: Register = 5
    heartbeat: Register = 6


class DrillRegisters(Strict):
    holding: HoldingRegisters = Field(default_factory=HoldingRegisters)
    input: InputRegisters = Field(default_factory=InputRegisters)

    @model_validator(mode="after")
    def _distinct(self) -> "DrillRegisters":
        for table in ("holding", "input"):
            regs = getattr(self, table).model_dump()
            seen: dict[int, str] = {}
            for name, addr in regs.items():
                if addr in seen:
                    raise ValueError(f"{table} registers {seen[addr]} and {name} share address {addr}")
                seen[addr] = name
        return self


class DrillConfig(Strict):
    port: str  # a tty path (/dev/ttyUSB0, a pty) or a pyserial URL
    baudrate: Literal[9600, 19200, 38400, 57600, 115200] = 115200
    parity: Literal["N", "E", "O"] = "N"
    stopbits: Literal[1, 2] = 1
    slave_id: Annotated[int, Field(ge=1, le=247)] = 1
    request_timeout_s: PositiveFloat = 0.1
    comm_timeout_ms: Annotated[int, Field(ge=0, le=65535)] = 500  # the unit's own watchdog
    poll_period_s: Annotated[float, Field(gt=0, le=0.05)] = 0.01  # a stall must be seen within 50 ms
    current_limit_a: PositiveFloat = 12.0
    registers: DrillRegisters = Field(default_factory=DrillRegisters)
