# A commissioning motion job: the arm visits each waypoint through the servo stream and dwells there.
# Joint waypoints in rad; Cartesian waypoints are flange poses B_T_E (translation m, rotation vector rad),
# solved by IK from the previous waypoint when the job starts (unreachable → the start is refused).
# Run:  cellctl start config/jobs/commissioning.yaml --wait      (or: make demo)
name: commissioning sweep
velocity_scale: 0.5
dwell_s: 0.3
waypoints:
  - joints: [0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]      # home
  - joints: [0.25, -1.45, 1.40, -1.52, -1.5708, 0.0]
    dwell_s: 0.5
  - pose: {translation: [-0.77091, -0.24211, 0.6095], rotation: [2.22109, 2.22109, 0.00097]}   # a Cartesian waypoint
  - joints: [-0.25, -1.45, 1.40, -1.52, -1.5708, 0.2]
  - joints: [0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]      # back home
