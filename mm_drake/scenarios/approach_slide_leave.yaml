# Figure 8 of the paper on the flat plate: approach, touch, slide 0.16 m at 50 mm/s, lift off.
description: "Figure 8: approach the flat plate, press 10 N, slide 0.16 m at 50 mm/s, leave"
duration_s: 6.0
robot:
  workpiece: {kind: flat_plate}
impedance:
  # Small target mass and damping for force precision (§3.0); 10 N needs 1 cm of X_0 offset.
  mass: [0.2, 0.2, 0.2]
  damping: [12.0, 12.0, 12.0]
  stiffness: [1000.0, 1000.0, 1000.0]
task:
  kind: approach_slide_leave
  desired_force_N: 10.0
  path_uv: [[-0.08, 0.0], [0.08, 0.0]]
  speed_m_s: 0.05
