# Follow the raised edge of the burr plate, pressing 6 N down and 5 N into the edge.
description: "Deburring: follow the raised edge, 6 N down on the plate and 5 N into the edge"
duration_s: 6.0
robot:
  # The raised edge's face is at u = plate_size/2 - burr_width = 0.196 m; the pad (r = 10 mm)
  # runs along it with its centre at u = 0.186 m, 15 mm high so the pad's equator meets it.
  workpiece: {kind: burr_plate, burr_height: 0.015}
impedance:
  # Small target mass and damping for force precision (§3.0); 10 N needs 1 cm of X_0 offset.
  mass: [0.2, 0.2, 0.2]
  damping: [12.0, 12.0, 12.0]
  stiffness: [1000.0, 1000.0, 1000.0]
task:
  kind: deburr
  desired_force_N: 6.0
  edge_force_N: 5.0
  path_uv: [[0.186, -0.06], [0.186, 0.06]]
  speed_m_s: 0.04
