# Polishing strokes around the curved (cylindrical) surface, tool axis normal to the surface.
description: "Polishing around the curved surface (R = 0.4 m) at 8 N, tool normal to it"
duration_s: 6.5
robot:
  workpiece: {kind: curved_surface, curvature_radius: 0.4}
impedance:
  # Small target mass and damping for force precision (§3.0); 10 N needs 1 cm of X_0 offset.
  mass: [0.2, 0.2, 0.2]
  damping: [12.0, 12.0, 12.0]
  stiffness: [1000.0, 1000.0, 1000.0]
task:
  kind: polish
  desired_force_N: 8.0
  path_uv: [[-0.08, 0.0], [0.08, 0.0]]
  speed_m_s: 0.05
