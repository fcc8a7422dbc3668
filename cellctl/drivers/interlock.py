"""The tool interlock: what the end-effector's state forbids the other devices to do, enforced in the
drivers themselves (below the statechart, whatever calls them).

- The arm never moves while the mandrel is in a hole or the clamp holds: a motion command is refused
  while the mandrel reports itself extended, expanded or under clamp force.  One motion is allowed with
  the mandrel extended but not clamped: the pressure foot's push along the mandrel axis into the
  workpiece (``move_until_contact`` with a twist along the tool z axis), which is how the cell clamps.
- The spindle never runs unless the cell is clamped (expander open, clamp force at least the configured
  fraction of the clamp target).

The interlock reads the mandrel driver's own status (its TPDOs); when that status is unknown (no link,
no TPDO yet) it refuses, naming why.  ``stop()`` is never refused.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .base import CommandRefused

__all__ = ["ToolInterlock", "InterlockRefused", "ARM_MOTIONS"]

#: the arm driver's requests that move the arm (``stop`` is not one)
ARM_MOTIONS = frozenset({"move_joints", "move_linear", "servo_to", "servo_velocity", "speed_linear",
                         "move_until_contact"})


class InterlockRefused(CommandRefused):
    """A command the tool's state forbids (the arm while the mandrel is in a hole, the spindle unclamped)."""


@dataclass
class ToolInterlock:
    """Consulted by the arm driver before every motion and by the drill driver before the spindle runs."""

    mandrel: Any  # anything with ``status()`` → MandrelStatus | None (cellctl.drivers.mandrel)
    extended_m: float = 0.0003  # the mandrel tip beyond this is out of its housing (may be in a hole)
    clamp_force_free_n: float = 5.0  # a load-cell reading above this is clamp force
    spindle_min_clamp_n: float = 50.0  # the spindle needs at least this clamp force
    axis_tolerance_rad: float = 0.035  # 2°: the pressure-foot push must be along the tool z axis
    refusals: int = 0

    def tool_state(self) -> tuple[str, str]:
        """``(state, why)``: state is ``free``, ``extended``, ``clamped`` or ``unknown``."""
        st = self.mandrel.status() if self.mandrel is not None else None
        if st is None:
            return "unknown", "the mandrel unit's state is unknown (no link or no status yet)"
        if not st.collapsed or st.clamp_force_n > self.clamp_force_free_n:
            return "clamped", (f"the mandrel is clamped (expander {_expander(st)}, "
                               f"clamp force {st.clamp_force_n:.0f} N)")
        if st.position_m > self.extended_m:
            return "extended", f"the mandrel is extended {st.position_m * 1e3:.2f} mm (it may be in a hole)"
        return "free", "the mandrel is retracted"

    def engaged(self) -> bool:
        """The tool holds the arm (in a hole, clamped, or unknown)."""
        return self.tool_state()[0] != "free"

    def arm_motion_refusal(self, request: str, kwargs: dict[str, Any], B_T_E: np.ndarray | None) -> str | None:
        """Why the arm must not make this motion now, or None when it may."""
        if request not in ARM_MOTIONS:
            return None
        state, why = self.tool_state()
        if state == "free":
            return None
        if state == "extended" and request == "move_until_contact" and B_T_E is not None:
            v = np.asarray(kwargs.get("twist", [0.0] * 6), float)
            speed = float(np.linalg.norm(v[:3]))
            z = np.asarray(B_T_E, float)[:3, 2]
            if speed > 0 and float(np.linalg.norm(v[3:])) == 0.0:
                angle = float(np.arccos(np.clip(v[:3] @ z / speed, -1.0, 1.0)))
                if angle <= self.axis_tolerance_rad:
                    return None  # the pressure foot's push along the mandrel axis
        self.refusals += 1
        return f"tool interlock: arm motion {request!r} refused: {why}"

    def spindle_refusal(self) -> str | None:
        """Why the spindle must not run now, or None when the cell is clamped."""
        st = self.mandrel.status() if self.mandrel is not None else None
        if st is None:
            why = "the mandrel unit's state is unknown"
        elif not st.expanded or st.clamp_force_n < self.spindle_min_clamp_n:
            why = (f"the cell is not clamped (expander {_expander(st)}, clamp force "
                   f"{st.clamp_force_n:.0f} N < {self.spindle_min_clamp_n:.0f} N)")
        else:
            return None
        self.refusals += 1
        return f"tool interlock: spindle refused: {why}"

    def check_arm(self, request: str, kwargs: dict[str, Any], B_T_E: np.ndarray | None) -> None:
        why = self.arm_motion_refusal(request, kwargs, B_T_E)
        if why is not None:
            raise InterlockRefused(why)

    def check_spindle(self) -> None:
        why = self.spindle_refusal()
        if why is not None:
            raise InterlockRefused(why)


def _expander(st: Any) -> str:
    return "open" if st.expanded else "closed" if st.collapsed else "half open"
