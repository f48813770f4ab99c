# Polishing strokes on the 15 degree inclined plate, tool axis normal to the surface.
description: "Polishing strokes on the 15 deg inclined plate at 8 N, tool normal to the surface"
duration_s: 9.0
robot:
  workpiece: {kind: inclined_plate, incline_deg: 15.0}
impedance:
  # Small target mass and damping for force precision (§3.0); 10 N needs 1 cm of X_0 offset.
  mass: [0.2, 0.2, 0.2]
  damping: [12.0, 12.0, 12.0]
  stiffness: [1000.0, 1000.0, 1000.0]
task:
  kind: polish
  desired_force_N: 8.0
  path_uv: [[-0.06, 0.0], [0.06, 0.0], [0.06, 0.03], [-0.06, 0.03]]
  speed_m_s: 0.05
