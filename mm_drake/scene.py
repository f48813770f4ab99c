"""A self-contained MeshCat HTML of the robot standing over a work piece (``mm-drake show``).

The macro starts at HOME_Q (flange straight down over the work piece, pad 5 cm above it) and is
held there by constant gravity-compensation torques u = -tau_g(HOME_Q) on its five joints
(joint-side torques, see ``mm_drake.plant``); the micro's arms are unactuated, so its tip sags
under gravity onto its flex-bearing springs and rings lightly; the spindle spins at the tool's
working speed. One second is recorded and written as one HTML file that plays offline.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat, MeshcatVisualizer, MeshcatVisualizerParams, Role
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from mm_drake.params import RobotParams, WorkpieceParams
from mm_drake.plant import HOME_Q, add_robot

DURATION = 1.0
"""Recorded time, s."""


def write_scene_html(
    out_dir: Path, workpiece: str = "flat_plate", params: RobotParams | None = None
) -> Path:
    """Simulates DURATION s of the robot holding HOME_Q over ``workpiece`` and writes
    ``out_dir/robot.html``; returns its path.

    Raises:
      ValueError: for an unknown work piece or bad parameters.
    """
    if workpiece not in WorkpieceParams.KINDS:
        raise ValueError(f"workpiece = {workpiece!r}: must be one of {WorkpieceParams.KINDS}")
    params = RobotParams() if params is None else params
    builder = DiagramBuilder()
    handles = add_robot(builder, params, workpiece=workpiece)
    plant = handles.plant
    meshcat = Meshcat()
    visualizer = MeshcatVisualizer.AddToBuilder(
        builder,
        handles.scene_graph,
        meshcat,
        MeshcatVisualizerParams(role=Role.kIllustration, prefix="robot"),
    )
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    handles.set_macro_positions(plant_context, HOME_Q)
    handles.spindle_joint.set_angular_rate(plant_context, params.tool.speed)
    tau_g = plant.CalcGravityGeneralizedForces(plant_context)
    u = np.zeros(plant.num_actuators())
    u[:5] = -tau_g[[joint.velocity_start() for joint in handles.macro_joints]]
    plant.get_actuation_input_port().FixValue(plant_context, u)

    visualizer.StartRecording()
    Simulator(diagram, context).AdvanceTo(DURATION)
    visualizer.StopRecording()
    visualizer.PublishRecording()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "robot.html"
    path.write_text(meshcat.StaticHtml())
    return path
