# A polishing raster on the flat plate at a constant 8 N, spindle spinning.
description: "Polishing raster on the flat plate at 8 N, spindle at 50 rad/s"
duration_s: 11.0
robot:
  workpiece: {kind: flat_plate}
  tool: {speed: 50.0}
impedance:
  # Small target mass and damping for force precision (§3.0); 10 N needs 1 cm of X_0 offset.
  mass: [0.2, 0.2, 0.2]
  damping: [12.0, 12.0, 12.0]
  stiffness: [1000.0, 1000.0, 1000.0]
task:
  kind: polish
  desired_force_N: 8.0
  path_uv: [[-0.06, -0.03], [0.06, -0.03], [0.06, 0.0], [-0.06, 0.0], [-0.06, 0.03], [0.06, 0.03]]
  speed_m_s: 0.06
