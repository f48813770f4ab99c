# Tool in free space at a fixed X_0; a 5 N push along x_W for 0.5 s.
description: "Free space at a fixed X_0; a 5 N push on the tool along x_W for 0.5 s"
duration_s: 2.5
robot:
  workpiece: {kind: flat_plate}
task:
  kind: hold
  start_height_m: 0.05
disturbance:
  force_W: [5.0, 0.0, 0.0]
  start_s: 0.5
  duration_s: 0.8
