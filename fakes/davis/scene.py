"""The cell as the simulated camera sees it: a workpiece plate with through-holes, a table behind, light.

Frames: ``W`` is the plate frame with its origin at the plate centre on the *visible* (near) surface,
x along ``size[0]``, y along ``size[1]`` and z into the plate (the drilling direction, away from the
camera).  Hole centres are given in W (metres, on the near surface).  The table is a textured plane
parallel to the plate at ``z = thickness + background_distance`` (seen through the holes and around
the plate).  ``Plate.B_T_W`` places the plate in the robot base frame B.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

__all__ = ["Hole", "Plate", "Lighting", "Scene"]


@dataclass(frozen=True)
class Hole:
    """A through-hole of the plate: centre (x, y) in W on the near surface, diameter in metres."""

    x: float
    y: float
    diameter: float = 0.0048


@dataclass(frozen=True)
class Plate:
    """A flat workpiece: pose in B, size (m), thickness (m), albedo (0..1), texture contrast (0..1)."""

    B_T_W: NDArray[np.float64] = field(default_factory=lambda: np.eye(4))
    size: tuple[float, float] = (0.6, 0.4)
    thickness: float = 0.004
    albedo: float = 0.6
    texture: float = 0.05
    holes: list[Hole] = field(default_factory=list)
    texture_scale: float = 0.002  # correlation length of the surface texture (m)
    wall_albedo: float = 0.12  # inside of a hole (shadowed bore)

    def __post_init__(self) -> None:
        T = np.asarray(self.B_T_W, dtype=float)
        if T.shape != (4, 4):
            raise ValueError(f"Plate.B_T_W must be a 4x4 transform, got shape {T.shape}")
        object.__setattr__(self, "B_T_W", T)
        if self.size[0] <= 0 or self.size[1] <= 0 or self.thickness <= 0:
            raise ValueError(f"Plate size and thickness must be positive, got {self.size}, {self.thickness}")
        for i, h in enumerate(self.holes):
            if h.diameter <= 0:
                raise ValueError(f"Plate.holes[{i}].diameter must be positive, got {h.diameter}")

    @property
    def hole_array(self) -> NDArray[np.float64]:
        """(n, 3): x, y, radius of every hole (m, in W)."""
        if not self.holes:
            return np.zeros((0, 3))
        return np.array([[h.x, h.y, h.diameter / 2.0] for h in self.holes], dtype=float)


@dataclass(frozen=True)
class Lighting:
    """Illuminance on the scene in lux (office ~400, daylight 10 000, dim < 10)."""

    lux: float = 400.0

    def __post_init__(self) -> None:
        if not self.lux > 0:
            raise ValueError(f"Lighting.lux must be > 0, got {self.lux}")


@dataclass(frozen=True)
class Scene:
    """Plate + background + lighting.  ``background`` is ``"table"`` (textured) or ``"plain"``."""

    plate: Plate = field(default_factory=Plate)
    background: str = "table"
    lighting: Lighting = field(default_factory=Lighting)
    background_distance: float = 0.10  # table plane behind the plate's back surface (m)
    background_albedo: float = 0.35
    background_texture: float = 0.30  # contrast of the table's wood-like texture
    background_texture_scale: float = 0.004  # m
    texture_seed: int = 1

    def __post_init__(self) -> None:
        if self.background not in ("table", "plain"):
            raise ValueError(f"Scene.background must be 'table' or 'plain', got {self.background!r}")
        if self.background_distance <= 0:
            raise ValueError(f"Scene.background_distance must be > 0, got {self.background_distance}")
