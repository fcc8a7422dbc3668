"""The mandrel/clamp unit section: CANopen link over python-can (docs/end-effector-protocols.md)."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, field_validator

from pathlib import Path

from .base import ConfigPath, PositiveFloat, Strict

__all__ = ["MandrelConfig"]


class MandrelConfig(Strict):
    interface: Literal["socketcan", "socketcand", "virtual"] = "socketcan"
    channel: str = "can0"
    host: str | None = None  # socketcand only
    port: Annotated[int, Field(ge=1, le=65535)] | None = None  # socketcand only
    bitrate: Literal[125000, 250000, 500000, 1000000] = 500000
    node_id: Annotated[int, Field(ge=1, le=127)] = 0x21
    eds: ConfigPath
    heartbeat_period_s: PositiveFloat = 0.1
    heartbeat_misses: Annotated[int, Field(ge=1, le=10)] = 3
    sdo_timeout_s: PositiveFloat = 0.3
    connect_timeout_s: PositiveFloat = 3.0

    @field_validator("eds")
    @classmethod
    def _eds_exists(cls, path: Path) -> Path:
        if not path.is_file():
            raise ValueError(f"an EDS file; {path} does not exist")
        return path
