"""A small, clearly synthetic generator of events on circles, for the Hough tracker's unit tests.

This is NOT the event simulator (``fakes/davis``): it draws event positions directly on (or near) circle
rims, with optional pixel rounding, Gaussian jitter, uniform background noise and hot pixels, and
timestamps spread uniformly over the given duration.  The circle may move at a constant image velocity.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SyntheticCircle:
    a: float
    b: float
    r: float
    vel: tuple[float, float] = (0.0, 0.0)   # px/s
    arc: tuple[float, float] = (0.0, 2 * np.pi)  # visible part of the rim (radians)


def circle_events(circles: list[SyntheticCircle], n: int, duration_us: int, seed: int = 0, t0_us: int = 0,
                  jitter_px: float = 0.0, round_to_pixel: bool = False, noise_fraction: float = 0.0,
                  noise_box: tuple[float, float, float, float] | None = None,
                  hot_pixels: list[tuple[int, int, float]] = ()) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """n rim events per circle (+ noise + hot pixels), sorted by time.  Returns x, y (float px), t (µs).

    noise_fraction: fraction of the *total* stream that is uniform noise inside noise_box (x0, y0, x1, y1).
    hot_pixels: (x, y, rate_hz) pixels that fire at a fixed rate.
    """
    rng = np.random.default_rng(seed)
    xs, ys, ts = [], [], []
    for c in circles:
        t = rng.integers(t0_us, t0_us + duration_us, n)
        th = rng.uniform(c.arc[0], c.arc[1], n)
        dt = (t - t0_us) * 1e-6
        xs.append(c.a + c.vel[0] * dt + c.r * np.cos(th) + rng.normal(0, jitter_px, n) * (jitter_px > 0))
        ys.append(c.b + c.vel[1] * dt + c.r * np.sin(th) + rng.normal(0, jitter_px, n) * (jitter_px > 0))
        ts.append(t)
    n_sig = sum(len(t) for t in ts)
    if noise_fraction > 0:
        if noise_box is None:
            raise ValueError("noise_box is required with noise_fraction > 0")
        n_noise = int(round(n_sig * noise_fraction / (1 - noise_fraction)))
        x0, y0, x1, y1 = noise_box
        xs.append(rng.uniform(x0, x1, n_noise))
        ys.append(rng.uniform(y0, y1, n_noise))
        ts.append(rng.integers(t0_us, t0_us + duration_us, n_noise))
    for hx, hy, rate in hot_pixels:
        m = int(rate * duration_us * 1e-6)
        xs.append(np.full(m, float(hx)))
        ys.append(np.full(m, float(hy)))
        ts.append(np.linspace(t0_us, t0_us + duration_us - 1, m).astype(np.int64))
    x = np.concatenate(xs)
    y = np.concatenate(ys)
    t = np.concatenate(ts).astype(np.int64)
    if round_to_pixel:
        x, y = np.round(x), np.round(y)
    order = np.argsort(t, kind="stable")
    return x[order], y[order], t[order]
