"""MeshCat animations of a run, recorded from its log (so ``run`` and ``replay`` draw alike).

The plant is rebuilt from the scenario, its logged positions are published frame by frame into
a MeshcatVisualizer recording, and the contact force is drawn as an arrow at the pad (length
``ARROW_M_PER_N`` per newton). ``Meshcat.StaticHtml()`` then gives one self-contained file that
plays offline in a browser; its camera starts near the tool, looking at the pad where it works,
and the page carries the run's name as its title.

``add_live_visualization`` draws a running simulation live instead (``mm-drake run --meshcat``).
"""

from __future__ import annotations

import html

import numpy as np
from pydrake.geometry import (
    Cylinder,
    Meshcat,
    MeshcatVisualizer,
    MeshcatVisualizerParams,
    Rgba,
    Role,
    SceneGraph,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.meshcat import ContactVisualizer, ContactVisualizerParams
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.visualization import VisualizationConfig

from mm_drake.plant import add_robot
from mm_drake.scenario import Scenario

FRAMES_PER_SECOND = 50.0
"""Animation frame rate, 1/s."""
ARROW_M_PER_N = 0.005
"""Drawn length of the contact-force arrow per newton, m/N (10 N -> 5 cm)."""
CAMERA_OFFSET_W = np.array([0.45, -0.40, 0.22])
"""Where the animation's camera starts, from the point it looks at (the pad at work), m: close
enough that the micro, the tool and the contact-force arrow fill the view."""
LIVE_CONFIG = VisualizationConfig(publish_contacts=True, publish_proximity=False)
"""What the live view draws: the illustration geometry and the contact forces."""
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


def _check_frames(t, positions, contact_force_W, p_WTool, nq: int) -> None:
    """Refuses arrays the plant cannot draw, before it sees them.

    Raises:
      ValueError: naming the array, its shape or its first non-finite row.
    """
    shapes = dict(t=(None,), positions=(None, nq), contact_force_W=(None, 3), p_WTool=(None, 3))
    arrays = dict(t=t, positions=positions, contact_force_W=contact_force_W, p_WTool=p_WTool)
    rows = len(t) if np.ndim(t) == 1 else None
    for name, array in arrays.items():
        array = np.asarray(array)
        shape = shapes[name]
        if array.ndim != len(shape) or (len(shape) == 2 and array.shape[1] != shape[1]):
            width = "" if len(shape) == 1 else f", {shape[1]}"
            raise ValueError(f"{name}: must have shape (N{width}), got {array.shape}")
        if array.shape[0] != rows or rows == 0:
            raise ValueError(f"{name}: {array.shape[0]} rows, must match t's {rows} (>= 1)")
        if array.dtype.kind not in "fiu":
            raise ValueError(f"{name}: must be numbers, got dtype {array.dtype}")
        bad = np.flatnonzero(~np.isfinite(array.reshape(rows, -1)).all(axis=1))
        if bad.size:
            raise ValueError(f"{name}: row {bad[0]} is not finite (NaN or infinity)")
    if np.any(np.diff(t) < 0.0):
        raise ValueError("t: must not decrease")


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
    _check_frames(t, positions, contact_force_W, p_WTool, robot.plant.num_positions())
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
    target = camera_target(scenario, contact_force_W, p_WTool)
    meshcat.SetCameraPose(target + CAMERA_OFFSET_W, target)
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
    title = f"mm_drake: {scenario.name} ({scenario.duration_s:g} s)"
    return meshcat.StaticHtml().replace(
        "<title>Drake MeshCat</title>", f"<title>{html.escape(title)}</title>", 1
    )


def camera_target(
    scenario: Scenario, contact_force_W: np.ndarray, p_WTool: np.ndarray
) -> np.ndarray:
    """The point the animation's camera looks at: the pad's mean position while it touches
    (contact force above 0.1 N), else its first position, else the work piece's centre."""
    touching = np.linalg.norm(contact_force_W, axis=1) > 0.1 if len(p_WTool) else []
    if np.any(touching):
        return p_WTool[touching].mean(axis=0)
    if len(p_WTool) and np.any(p_WTool[0]):
        return np.asarray(p_WTool[0], dtype=float)
    return np.asarray(scenario.robot.workpiece.position, dtype=float)


def add_live_visualization(
    builder: DiagramBuilder,
    station: Diagram | tuple[MultibodyPlant, SceneGraph],
    meshcat: Meshcat,
) -> None:
    """Draws the simulation live in ``meshcat`` as it runs: the illustration geometry and the
    contact forces (what ``ApplyVisualizationConfig`` draws with LIVE_CONFIG, connected to
    ports, so it also serves a station whose plant sits inside a sub-diagram, and without LCM
    publishers).

    Args:
      builder: the builder holding ``station``.
      station: either the station Diagram (its ``query_object`` and ``contact_results`` output
        ports are used) or the (plant, scene_graph) pair added to ``builder`` directly.
      meshcat: the Meshcat to draw into.
    """
    if isinstance(station, tuple):
        plant, scene_graph = station
        query_object = scene_graph.get_query_output_port()
        contact_results = plant.get_contact_results_output_port()
    else:
        query_object = station.GetOutputPort("query_object")
        contact_results = station.GetOutputPort("contact_results")
    MeshcatVisualizer.AddToBuilder(
        builder,
        query_object,
        meshcat,
        MeshcatVisualizerParams(
            role=Role.kIllustration,
            publish_period=LIVE_CONFIG.publish_period,
            prefix="illustration",
            default_color=LIVE_CONFIG.default_illustration_color,
        ),
    )
    if LIVE_CONFIG.publish_contacts:
        ContactVisualizer.AddToBuilder(
            builder,
            contact_results,
            query_object,
            meshcat,
            ContactVisualizerParams(publish_period=LIVE_CONFIG.publish_period),
        )
