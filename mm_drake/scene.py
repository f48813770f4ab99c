"""A self-contained MeshCat HTML of the robot standing over a work piece (``mm-drake show``).

The macro starts at HOME_Q (flange straight down over the work piece, pad 5 cm above it) and is
held there by constant gravity-compensation torques u = -tau_g(HOME_Q) on its five joints
(joint-side torques, see ``mm_drake.plant``); the micro's arms are unactuated, so its tip sags
under gravity onto its flex-bearing springs and rings lightly; the spindle spins at the tool's
working speed. One second is simulated, its positions logged and drawn by the same recorder as
a run's animation (``mm_drake.animation``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import VectorLogSink

from mm_drake.animation import FRAMES_PER_SECOND, animation_html
from mm_drake.layouts import ACTUATION
from mm_drake.params import RobotParams, WorkpieceParams
from mm_drake.plant import HOME_Q, add_robot
from mm_drake.scenario import Scenario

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
    scenario = Scenario(
        name=f"robot over the {workpiece}",
        duration_s=DURATION,
        robot=RobotParams() if params is None else params,
    )
    scenario.robot.workpiece.kind = workpiece
    builder = DiagramBuilder()
    handles = add_robot(builder, scenario.robot, time_step=scenario.time_step)
    plant = handles.plant
    log = builder.AddSystem(VectorLogSink(plant.num_multibody_states(), 1.0 / FRAMES_PER_SECOND))
    builder.Connect(plant.get_state_output_port(), log.get_input_port())
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    handles.set_macro_positions(plant_context, HOME_Q)
    handles.spindle_joint.set_angular_rate(plant_context, scenario.robot.tool.speed)
    tau_g = plant.CalcGravityGeneralizedForces(plant_context)
    u = np.zeros(plant.num_actuators())
    u[ACTUATION.slice("macro")] = -tau_g[[joint.velocity_start() for joint in handles.macro_joints]]
    plant.get_actuation_input_port().FixValue(plant_context, u)
    Simulator(diagram, context).AdvanceTo(DURATION)
    samples = log.FindLog(context)
    t = samples.sample_times()
    positions = samples.data().T[:, : plant.num_positions()]
    still = np.zeros((len(t), 3))
    html = animation_html(scenario, t, positions, still, still)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "robot.html"
    path.write_text(html)
    return path
