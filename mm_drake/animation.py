"""MeshCat animations of a run, recorded from its log (so ``run`` and ``replay`` draw alike).

The plant is rebuilt from the scenario, its logged positions are published frame by frame into
a MeshcatVisualizer recording, and the contact force is drawn as an arrow at the pad (length
``ARROW_M_PER_N`` per newton). ``Meshcat.StaticHtml()`` then gives one self-contained file that
plays offline in a browser.
"""

from __future__ import annotations

import numpy as np
from pydrake.geometry import (
    Cylinder,
    Meshcat,
    MeshcatVisualizer,
    MeshcatVisualizerParams,
    Rgba,
    Role,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import DiagramBuilder

from mm_drake.plant import add_robot
from mm_drake.scenario import Scenario

FRAMES_PER_SECOND = 50.0
"""Animation frame rate, 1/s."""
ARROW_M_PER_N = 0.005
"""Drawn length of the contact-force arrow per newton, m/N (10 N -> 5 cm)."""
CAMERA_POSITION_W = np.array([1.5, -1.1, 0.9])
"""Where the animation's camera starts (it looks at the work piece), m."""
_ARROW = "contact_force"


def _arrow_pose(p_W: np.ndarray, f_W: np.ndarray) -> tuple[RigidTransform, float]:
    """Pose of a z-aligned unit cylinder along f_W with its base at p_W, and its length."""
    magnitude = float(np.linalg.norm(f_W))
    if magnitude < 1e-6:
        return RigidTransform(p_W), 0.0
    direction = f_W / magnitude
    R = RotationMatrix.MakeFromOneVector(direction, 2)
    length = magnitude * ARROW_M_PER_N
    return RigidTransform(R, p_W + 0.5 * length * direction), length


def animation_html(
    scenario: Scenario,
    t: np.ndarray,
    positions: np.ndarray,
    contact_force_W: np.ndarray,
    p_WTool: np.ndarray,
) -> str:
    """Self-contained HTML of the robot moving through ``positions`` (N, nq) at times ``t``
    (N,), with the contact force (N, 3) drawn at the tool tip (N, 3)."""
    builder = DiagramBuilder()
    robot = add_robot(builder, scenario.robot, time_step=scenario.time_step)
    meshcat = Meshcat()
    visualizer = MeshcatVisualizer.AddToBuilder(
        builder,
        robot.scene_graph,
        meshcat,
        MeshcatVisualizerParams(role=Role.kIllustration, prefix="robot"),
    )
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = robot.plant.GetMyMutableContextFromRoot(context)
    meshcat.SetCameraPose(CAMERA_POSITION_W, np.asarray(scenario.robot.workpiece.position))
    meshcat.SetObject(_ARROW, Cylinder(0.003, 1.0), Rgba(0.1, 0.8, 0.2, 1.0))
    recording = visualizer.StartRecording(set_transforms_while_recording=False)
    frames = np.arange(0.0, t[-1] + 1e-9, 1.0 / FRAMES_PER_SECOND)
    rows = np.minimum(np.searchsorted(t, frames), len(t) - 1)
    for time, row in zip(frames, rows, strict=True):
        context.SetTime(time)
        robot.plant.SetPositions(plant_context, positions[row])
        visualizer.ForcedPublish(visualizer.GetMyContextFromRoot(context))
        frame = recording.frame(time)
        X, length = _arrow_pose(p_WTool[row], contact_force_W[row])
        recording.SetTransform(frame, f"/meshcat/{_ARROW}", X)
        recording.SetProperty(frame, f"/meshcat/{_ARROW}", "scale", [1.0, 1.0, length])
        recording.SetProperty(frame, f"/meshcat/{_ARROW}", "visible", length > 0.0)
    visualizer.StopRecording()
    visualizer.PublishRecording()
    return meshcat.StaticHtml()
