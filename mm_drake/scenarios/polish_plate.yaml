# A polishing raster on the flat plate at a constant 8 N, spindle spinning.
description: "Polishing raster on the flat plate at 8 N, spindle at 50 rad/s"
duration_s: 11.0
robot:
  workpiece: {kind: flat_plate}
  tool: {speed: 50.0}
task:
  kind: polish
  desired_force_N: 8.0
  path_uv: [[-0.06, -0.03], [0.06, -0.03], [0.06, 0.0], [-0.06, 0.0], [-0.06, 0.03], [0.06, 0.03]]
  speed_m_s: 0.06
