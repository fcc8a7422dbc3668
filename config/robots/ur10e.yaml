# UR10e (e-Series). DH parameters as published by Universal Robots (standard DH, SI units).
name: ur10e
model: UR10e
series: e-series
controller_version: 5.15.0
control_frequency_hz: 500
reach_m: 1.3
payload_kg: 12.5
dh:
  d:     [0.1807, 0.0, 0.0, 0.17415, 0.11985, 0.11655]
  a:     [0.0, -0.6127, -0.57155, 0.0, 0.0, 0.0]
  alpha: [1.570796326794897, 0.0, 0.0, 1.570796326794897, -1.570796326794897, 0.0]
limits:
  position_min: [-6.283185307, -6.283185307, -6.283185307, -6.283185307, -6.283185307, -6.283185307]
  position_max: [6.283185307, 6.283185307, 6.283185307, 6.283185307, 6.283185307, 6.283185307]
  velocity:     [2.0944, 2.0944, 3.1416, 3.1416, 3.1416, 3.1416]
  acceleration: [4.0, 4.0, 6.0, 8.0, 8.0, 8.0]
  jerk:         [40.0, 40.0, 60.0, 80.0, 80.0, 80.0]
