# Figure 8 of the paper on the flat plate: approach, touch, slide 0.16 m at 50 mm/s, lift off.
description: "Figure 8: approach the flat plate, press 10 N, slide 0.16 m at 50 mm/s, leave"
duration_s: 6.0
robot:
  workpiece: {kind: flat_plate}
task:
  kind: approach_slide_leave
  desired_force_N: 10.0
  path_uv: [[-0.08, 0.0], [0.08, 0.0]]
  speed_m_s: 0.05
