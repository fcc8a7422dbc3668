"""Shared building blocks of the config models: strict models, paths, transforms."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import numpy as np
from pydantic import AfterValidator, BaseModel, ConfigDict, Field, ValidationInfo

from cellctl.geometry import pose_to_matrix

__all__ = ["Strict", "ConfigPath", "Transform", "Vec3", "PositiveFloat", "NonNegativeFloat"]


class Strict(BaseModel):
    """Unknown keys are errors (a typo must never be silently ignored); values are immutable."""

    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True)


def _resolve(value: Path, info: ValidationInfo) -> Path:
    base = (info.context or {}).get("base_dir")
    if base is not None and not value.is_absolute():
        return (Path(base) / value).resolve()
    return value


ConfigPath = Annotated[Path, AfterValidator(_resolve)]
"""A path; relative paths are taken relative to the directory of the YAML file that names them."""

Vec3 = Annotated[list[float], Field(min_length=3, max_length=3)]
PositiveFloat = Annotated[float, Field(gt=0)]
NonNegativeFloat = Annotated[float, Field(ge=0)]


class Transform(Strict):
    """A rigid transform ``X_T_Y``: translation in metres and rotation as a rotation vector (radians).

    The convention of :mod:`cellctl.geometry` (UR's pose vector), used for every transform in config.
    """

    translation: Vec3
    rotation: Vec3 = Field(default_factory=lambda: [0.0, 0.0, 0.0])

    @property
    def matrix(self) -> np.ndarray:
        return pose_to_matrix(np.array(self.translation + self.rotation))
