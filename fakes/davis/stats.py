"""Sensor statistics computed the same way on real and simulated events (the realism check).

* Background activity: events/s per pixel over the quiet 16×16-pixel blocks (block rate below
  ``quiet_block_hz``), so that moving objects in a real recording do not count.
* Refractory statistics: intervals between consecutive events of one pixel, split by same and opposite
  polarity; their minimum and low percentiles show the effective refractory period.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["NoiseStats", "noise_stats"]


@dataclass(frozen=True)
class NoiseStats:
    background_hz_per_px: float
    background_on_fraction: float
    quiet_pixel_fraction: float
    same_polarity_min_us: float
    same_polarity_p1_us: float
    opposite_polarity_min_us: float
    opposite_polarity_p1_us: float
    n_events: int


def noise_stats(events: NDArray, resolution: tuple[int, int] = (346, 260), block: int = 16,
                quiet_block_hz: float = 0.05) -> NoiseStats:
    w, h = resolution
    t = events["timestamp"].astype(np.int64)
    duration = max((t[-1] - t[0]) / 1e6, 1e-6) if len(t) else 1e-6
    nbx, nby = w // block, h // block
    x = events["x"].astype(np.int64)
    y = events["y"].astype(np.int64)
    inside = (x < nbx * block) & (y < nby * block)
    bc = np.zeros((nby, nbx))
    np.add.at(bc, (y[inside] // block, x[inside] // block), 1)
    rate = bc / (block * block * duration)
    quiet = rate < quiet_block_hz
    q_ev = inside.copy()
    q_ev[inside] = quiet[y[inside] // block, x[inside] // block]
    n_quiet_px = quiet.sum() * block * block
    bg = q_ev.sum() / max(n_quiet_px * duration, 1e-9)
    on = float(np.mean(events["polarity"][q_ev] == 1)) if q_ev.any() else float("nan")
    pix = y * w + x
    o = np.lexsort((t, pix))
    ps, ts, pol = pix[o], t[o], events["polarity"][o]
    same_px = ps[1:] == ps[:-1]
    dt = np.diff(ts)[same_px]
    same_pol = (pol[1:] == pol[:-1])[same_px]

    def pct(a: NDArray, q: float) -> float:
        return float(np.percentile(a, q)) if a.size else float("inf")

    return NoiseStats(float(bg), on, float(quiet.mean()), pct(dt[same_pol], 0), pct(dt[same_pol], 1),
                      pct(dt[~same_pol], 0), pct(dt[~same_pol], 1), int(len(events)))
