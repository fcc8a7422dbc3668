"""Validated configuration of the cell: YAML in, typed objects out (see :mod:`.loader` for the errors)."""

from .base import Transform
from .camera import CameraConfig, FileLink, NetworkLink, UsbLink
from .cell import CellConfig, HandEye, load_cell_config, load_robot_profile, profile_path
from .drill import DrillConfig, DrillRegisters
from .loader import ConfigError, ConfigIssue
from .mandrel import MandrelConfig
from .process import ApiConfig, JournalConfig, LoggingConfig, ProcessConfig
from .robot import DHParameters, JointLimits, RobotConfig, RobotProfile

__all__ = [
    "ApiConfig", "CameraConfig", "CellConfig", "ConfigError", "ConfigIssue", "DHParameters", "DrillConfig",
    "DrillRegisters", "FileLink", "HandEye", "JointLimits", "JournalConfig", "LoggingConfig", "MandrelConfig",
    "NetworkLink", "ProcessConfig", "RobotConfig", "RobotProfile", "Transform", "UsbLink", "load_cell_config",
    "load_robot_profile", "profile_path",
]
