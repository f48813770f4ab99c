# Polishing strokes on the 15 degree inclined plate, tool axis normal to the surface.
description: "Polishing strokes on the 15 deg inclined plate at 8 N, tool normal to the surface"
duration_s: 9.0
robot:
  workpiece: {kind: inclined_plate, incline_deg: 15.0}
task:
  kind: polish
  desired_force_N: 8.0
  path_uv: [[-0.06, 0.0], [0.06, 0.0], [0.06, 0.03], [-0.06, 0.03]]
  speed_m_s: 0.05
