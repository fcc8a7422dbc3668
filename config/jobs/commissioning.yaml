# A commissioning motion job: the arm visits each waypoint through the servo stream and dwells there.
# Joint waypoints in rad; Cartesian waypoints are flange poses B_T_E (translation m, rotation vector rad),
# solved by IK from the previous waypoint.  Run:  cellctl start config/jobs/commissioning.yaml --wait
name: commissioning sweep
velocity_scale: 0.5
dwell_s: 0.3
waypoints:
  - joints: [0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]      # home
  - joints: [0.25, -1.45, 1.40, -1.52, -1.5708, 0.0]
    dwell_s: 0.5
  - joints: [-0.25, -1.45, 1.40, -1.52, -1.5708, 0.2]
  - joints: [0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]      # back home
