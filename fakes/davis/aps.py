"""The DAVIS's APS frames (the paper's conventional baseline): exposure, motion blur, shot and read noise.

A frame integrates the scene's irradiance over its exposure window (sampled so the image moves less
than half a pixel between samples: motion blur), then converts it to photo-electrons (Poisson shot
noise), adds read noise and a fixed-pattern gain mismatch, and quantises to 8 bits.  Auto exposure
(``exposure_s=None``) picks ``AUTO_EXPOSURE_LUX_S / lux`` seconds, capped by the frame interval: in dim
light (< 10 lx) the frames become long (blurred) and still dark and noisy, as the paper reports.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .render import DARK_CURRENT, Renderer

__all__ = ["ApsFrame", "ApsParams", "auto_exposure", "render_aps_frame"]

AUTO_EXPOSURE_LUX_S = 2.0  # lux·s that bring an albedo-0.5 surface to mid grey


@dataclass(frozen=True)
class ApsFrame:
    timestamp_us: int  # start of exposure, camera clock
    exposure_us: int
    image: NDArray[np.uint8]  # (H, W)


@dataclass(frozen=True)
class ApsParams:
    full_well_e: float = 20_000.0  # electrons at DN 255
    saturation_lux_s: float = 4.0  # albedo-1 exposure (lux·s) reaching DN 255
    read_noise_e: float = 60.0
    fixed_pattern_sigma: float = 0.01  # per-pixel gain mismatch


def auto_exposure(lux: float, rate_hz: float) -> float:
    """Exposure time (s) for ``lux``: mid grey when possible, at most 90 % of the frame interval."""
    return float(np.clip(AUTO_EXPOSURE_LUX_S / lux, 20e-6, 0.9 / rate_hz))


def render_aps_frame(renderer: Renderer, trajectory, t_start: float, exposure: float, rng: np.random.Generator,
                     gain_map: NDArray[np.float64], params: ApsParams = ApsParams(),
                     max_blur_step_px: float = 0.5) -> NDArray[np.uint8]:
    """One APS image exposed over [t_start, t_start + exposure] (simulated seconds)."""
    P0, P1 = trajectory(np.array([t_start, t_start + exposure]))
    idx = renderer.all_idx[:: max(1, renderer.n_pixels // 64)]
    pts = renderer.scene_points(P0, idx)
    motion = float(np.max(np.hypot(*(renderer.project_W(P1, pts) - renderer.project_W(P0, pts)).T)))
    n = int(np.clip(np.ceil(motion / max_blur_step_px) + 1, 2, 64))
    times = t_start + exposure * (np.arange(n) + 0.5) / n
    poses = trajectory(times)
    acc = np.zeros(renderer.n_pixels)
    buf = np.empty(renderer.n_pixels)
    for T in poses:
        renderer.render(T, out=buf)
        acc += np.exp(buf) - DARK_CURRENT  # lux x albedo
    irradiance = acc / n
    lux_s = irradiance * exposure
    electrons = lux_s / params.saturation_lux_s * params.full_well_e * gain_map
    electrons = rng.poisson(np.maximum(electrons, 0.0)).astype(float)
    electrons += rng.normal(0.0, params.read_noise_e, electrons.shape)
    dn = np.clip(np.rint(electrons / params.full_well_e * 255.0), 0, 255).astype(np.uint8)
    return dn.reshape(renderer.height, renderer.width)
