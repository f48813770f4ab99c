# Free-space transfer: X_0 moves 0.3 m at 0.2 m/s, 5 cm above the plate; the macro trajectory
# generator must keep the micro centred (the centring check).
description: "Free space: X_0 moves 0.3 m at 0.2 m/s; the macro keeps the micro centred"
duration_s: 3.5
robot:
  workpiece: {kind: flat_plate}
task:
  kind: transfer
  start_height_m: 0.05
  path_uv: [[-0.15, 0.0], [0.15, 0.0]]
  speed_m_s: 0.2
  ramp_s: 0.3
