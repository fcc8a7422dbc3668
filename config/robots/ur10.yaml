# UR10 (CB3), the paper's arm. DH parameters as published by Universal Robots (standard DH, SI units).
name: ur10
model: UR10
series: cb3
controller_version: 3.15.7
control_frequency_hz: 125
reach_m: 1.3
payload_kg: 10.0
dh:
  d:     [0.1273, 0.0, 0.0, 0.163941, 0.1157, 0.0922]
  a:     [0.0, -0.612, -0.5723, 0.0, 0.0, 0.0]
  alpha: [1.570796326794897, 0.0, 0.0, 1.570796326794897, -1.570796326794897, 0.0]
limits:
  # ±360° on every joint (UR's software limits); speeds: 120°/s base and shoulder, 180°/s others.
  position_min: [-6.283185307, -6.283185307, -6.283185307, -6.283185307, -6.283185307, -6.283185307]
  position_max: [6.283185307, 6.283185307, 6.283185307, 6.283185307, 6.283185307, 6.283185307]
  velocity:     [2.0944, 2.0944, 3.1416, 3.1416, 3.1416, 3.1416]
  acceleration: [4.0, 4.0, 6.0, 8.0, 8.0, 8.0]
  jerk:         [40.0, 40.0, 60.0, 80.0, 80.0, 80.0]
