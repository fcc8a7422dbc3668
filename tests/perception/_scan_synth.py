"""Small synthetic scans for the EMVS tests: known 3D rim points projected through known poses.

This is NOT the event simulator (``fakes/davis``): it has no photometry.  Edges emit events in
proportion to how far their image moves across their normal (the event model's first-order behaviour),
at integer pixels (sensor quantisation), with optional background noise, plate outline and texture
speckles as distractors.  Good enough to pin geometry; the benchmark uses the real simulator when it
exists.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

K_DAVIS = np.array([[320.0, 0.0, 173.0], [0.0, 320.0, 130.0], [0.0, 0.0, 1.0]])
RES_DAVIS = (346, 260)


def look_at(C: Array, target: Array, up: Array = np.array([0.0, -1.0, 0.0])) -> Array:
    """``B_T_C`` of a camera at C looking at target (z forward, x right, y down)."""
    z = np.asarray(target, float) - np.asarray(C, float)
    z /= np.linalg.norm(z)
    x = np.cross(-np.asarray(up, float), z)
    if np.linalg.norm(x) < 1e-9:
        x = np.cross(np.array([1.0, 0.0, 0.0]), z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, C
    return T


def plate_pose(centre=(0.0, 0.0, 0.0), tilt_deg: float = 0.0, yaw_deg: float = 0.0) -> Array:
    """``B_T_W`` of a plate whose z (into the plate) points along −Z_B, tilted about x then yawed."""
    from scipy.spatial.transform import Rotation
    R = Rotation.from_euler("zx", [yaw_deg, 180.0 + tilt_deg], degrees=True).as_matrix()
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = centre
    return T


@dataclass
class CircleScan:
    """Camera centre on a circle of ``radius`` at ``standoff`` in front of the plate, looking along the
    plate's z (or at ``target`` when ``look_at``).

    Speed ramps smoothly (half-cosine over ``ramp`` s) up to ``v_max`` and down again; ``turns`` loops.
    Times are in µs from 0.
    """

    B_T_W: Array
    standoff: float = 0.5
    radius: float = 0.08
    v_max: float = 0.3
    ramp: float = 0.1
    turns: float = 1.0
    target_W: Array = field(default_factory=lambda: np.zeros(3))
    look_at: bool = False  # False: fixed orientation (optical axis along W's z), pure translation

    @property
    def length(self) -> float:
        return 2 * np.pi * self.radius * self.turns

    @property
    def duration_s(self) -> float:
        return self.length / self.v_max + self.ramp

    def arc(self, t_s: Array) -> Array:
        """Arc length at times t (s): speed ramps up over ramp, cruises, ramps down over ramp."""
        T, a, v = self.duration_s, self.ramp, self.v_max
        t = np.clip(np.asarray(t_s, float), 0.0, T)
        up = v * (t - a / np.pi * np.sin(np.pi * t / a)) / 2  # ∫ v (1 − cos(π t/a))/2
        s_ramp = v * a / 2
        mid = s_ramp + v * (t - a)
        td = T - t
        down = self.length - v * (td - a / np.pi * np.sin(np.pi * td / a)) / 2
        return np.where(t < a, up, np.where(t > T - a, down, mid))

    def __call__(self, t_us) -> Array:
        t = np.atleast_1d(np.asarray(t_us, dtype=float)) * 1e-6
        phi = self.arc(t) / self.radius
        W = self.B_T_W
        target = W[:3, :3] @ self.target_W + W[:3, 3]
        out = np.empty((t.size, 4, 4))
        ex, ey, ez = W[:3, 0], W[:3, 1], W[:3, 2]
        for i, p in enumerate(phi):
            C = target - self.standoff * ez + self.radius * (np.cos(p) * ex + np.sin(p) * ey)
            out[i] = look_at(C, target if self.look_at else C + ez, up=-ey)
        return out


@dataclass
class SynthScene:
    """Plate with holes (centres in W, metres), its outline and texture speckles, in front of nothing."""

    B_T_W: Array
    holes_W: Array  # (n, 2)
    diameter: float = 0.0048
    size: tuple[float, float] = (0.3, 0.2)
    n_speckles: int = 0
    speckle_diameter: float = 0.002
    speckle_gain: float = 0.3

    def holes_B(self) -> Array:
        P = np.concatenate([self.holes_W, np.zeros((len(self.holes_W), 1))], axis=1)
        return P @ self.B_T_W[:3, :3].T + self.B_T_W[:3, 3]


def _edge_points(scene: SynthScene, rng) -> tuple[Array, Array, Array]:
    """Edge samples in W: positions (M, 2), unit normals (M, 2), gains (M,)."""
    pts, nrm, gain = [], [], []
    ang = np.linspace(0, 2 * np.pi, 48, endpoint=False)
    circ = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    for h in scene.holes_W:
        pts.append(h + 0.5 * scene.diameter * circ)
        nrm.append(circ)
        gain.append(np.ones(len(ang)))
    w, hgt = scene.size
    step = 0.002
    for (x0, y0, x1, y1, nx, ny) in [(-w / 2, -hgt / 2, w / 2, -hgt / 2, 0, -1), (w / 2, -hgt / 2, w / 2, hgt / 2, 1, 0),
                                     (w / 2, hgt / 2, -w / 2, hgt / 2, 0, 1), (-w / 2, hgt / 2, -w / 2, -hgt / 2, -1, 0)]:
        m = int(np.hypot(x1 - x0, y1 - y0) / step)
        s = np.linspace(0, 1, m, endpoint=False)
        pts.append(np.stack([x0 + s * (x1 - x0), y0 + s * (y1 - y0)], axis=1))
        nrm.append(np.tile([nx, ny], (m, 1)).astype(float))
        gain.append(np.full(m, step / (np.pi * scene.diameter / 48)))
    if scene.n_speckles:
        c = rng.uniform([-w / 2 + 0.01, -hgt / 2 + 0.01], [w / 2 - 0.01, hgt / 2 - 0.01], (scene.n_speckles, 2))
        a16 = np.linspace(0, 2 * np.pi, 16, endpoint=False)
        c16 = np.stack([np.cos(a16), np.sin(a16)], axis=1)
        for cc in c:
            pts.append(cc + 0.5 * scene.speckle_diameter * c16)
            nrm.append(c16)
            gain.append(np.full(16, scene.speckle_gain))
    return np.concatenate(pts), np.concatenate(nrm), np.concatenate(gain)


def synth_events(scene: SynthScene, traj, K: Array = K_DAVIS, res=RES_DAVIS, duration_us: float | None = None,
                 dt_us: float = 200.0, events_per_px: float = 1.0, noise_rate_hz: float = 0.0,
                 seed: int = 0, quantise: bool = True, jitter_px: float = 0.3) -> dict:
    """Events (t_us int64 sorted, u, v float) of the scene's edges seen along ``traj``."""
    rng = np.random.default_rng(seed)
    if duration_us is None:
        duration_us = traj.duration_s * 1e6
    P2, N2, G = _edge_points(scene, rng)
    W = scene.B_T_W
    P = np.concatenate([P2, np.zeros((len(P2), 1))], axis=1) @ W[:3, :3].T + W[:3, 3]
    Nv = N2 @ W[:3, :2].T
    ts = np.arange(0.0, duration_us, dt_us)
    poses = traj(np.append(ts, duration_us))
    out_t, out_u, out_v = [], [], []

    def project(T, X):
        Rc, Cc = T[:3, :3], T[:3, 3]
        Xc = (X - Cc) @ Rc
        z = Xc[:, 2]
        uv = Xc[:, :2] / z[:, None] * [K[0, 0], K[1, 1]] + [K[0, 2], K[1, 2]]
        return uv, z

    eps = 1e-4
    for k in range(len(ts)):
        uv0, z0 = project(poses[k], P)
        uv1, _ = project(poses[k + 1], P)
        uvn, _ = project(poses[k], P + eps * Nv)
        nimg = uvn - uv0
        nimg /= np.maximum(np.linalg.norm(nimg, axis=1, keepdims=True), 1e-12)
        disp = np.abs(((uv1 - uv0) * nimg).sum(axis=1))
        # events per edge sample: displacement across the normal × the sample's length in px
        lam = events_per_px * G * disp
        cnt = rng.poisson(lam)
        idx = np.repeat(np.arange(len(P)), cnt)
        if idx.size == 0:
            continue
        a = rng.uniform(0, 1, idx.size)
        uv = uv0[idx] + a[:, None] * (uv1[idx] - uv0[idx]) + rng.normal(0, jitter_px, (idx.size, 2))
        tt = ts[k] + a * dt_us
        ok = (z0[idx] > 0) & (uv[:, 0] >= 0) & (uv[:, 0] < res[0] - 0.5) & (uv[:, 1] >= 0) & (uv[:, 1] < res[1] - 0.5)
        out_t.append(tt[ok])
        out_u.append(uv[ok, 0])
        out_v.append(uv[ok, 1])
    if noise_rate_hz > 0:
        n = rng.poisson(noise_rate_hz * duration_us * 1e-6)
        out_t.append(rng.uniform(0, duration_us, n))
        out_u.append(rng.uniform(0, res[0] - 1, n))
        out_v.append(rng.uniform(0, res[1] - 1, n))
    t = np.concatenate(out_t)
    u = np.concatenate(out_u)
    v = np.concatenate(out_v)
    if quantise:
        u, v = np.round(u), np.round(v)
    order = np.argsort(t, kind="stable")
    return {"t": np.round(t[order]).astype(np.int64), "u": u[order], "v": v[order],
            "holes_B": scene.holes_B(), "duration_us": duration_us}
