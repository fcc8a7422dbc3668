"""Wall-clock stepping shared by the fakes' physics."""

from __future__ import annotations

import math
from typing import Iterator

__all__ = ["MAX_SPAN_S", "substeps"]

MAX_SPAN_S = 0.2
"""At most this much time is simulated at once (after a freeze); the rest is skipped."""


def substeps(t_last: float, now: float, max_dt: float = 0.002) -> Iterator[float]:
    """Times at which to advance physics from ``t_last`` to ``now`` in steps of at most ``max_dt``,
    so that a starved process keeps wall-clock time."""
    dt = now - t_last
    if dt <= 0:
        return
    n = max(1, math.ceil(dt / max_dt))
    for k in range(1, n + 1):
        yield t_last + dt * k / n
