"""ToolWrench: the wrench the strain gauges feel, against closed forms and the plant's own
contact results."""

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from mm_drake.layouts import TOOL_WRENCH
from mm_drake.params import RobotParams
from mm_drake.physics.tool_wrench import ToolWrench
from mm_drake.plant import HOME_Q, add_robot


def _setup(raise_plate_by=0.0):
    """The robot at HOME_Q (pad 5 cm above the plate, micro centred) over the flat plate,
    optionally raised so that the pad sinks into it."""
    params = RobotParams()
    params.workpiece.position[2] += raise_plate_by
    builder = DiagramBuilder()
    robot = add_robot(builder, params, workpiece="flat_plate")
    micro = robot.micro_handles
    p_TipPad = np.array([0.0, 0.0, params.tool.tool_length])
    dut = builder.AddSystem(
        ToolWrench(robot.plant, micro.spindle, micro.tip_carriage, micro.housing, p_TipPad)
    )
    builder.Connect(
        robot.plant.get_contact_results_output_port(), dut.GetInputPort("contact_results")
    )
    builder.Connect(robot.plant.get_geometry_pose_output_port(), dut.GetInputPort("geometry_pose"))
    builder.ExportInput(dut.GetInputPort("f_disturbance_W"), "f_disturbance_W")
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    robot.set_macro_positions(robot.plant.GetMyMutableContextFromRoot(context), HOME_Q)
    return params, robot, dut, diagram, context


def test_ports():
    _, _, dut, _, _ = _setup()
    assert [dut.get_input_port(i).get_name() for i in range(dut.num_input_ports())] == [
        "contact_results",
        "geometry_pose",
        "f_disturbance_W",
    ]
    assert [dut.get_output_port(i).get_name() for i in range(dut.num_output_ports())] == [
        "tool_wrench"
    ]
    assert dut.GetOutputPort("tool_wrench").size() == 9


def _fields(dut, context):
    """The wrench (6) and the contact force (3) of the tool_wrench message."""
    message = dut.GetOutputPort("tool_wrench").Eval(context)
    return message[TOOL_WRENCH.slice("wrench")], message[TOOL_WRENCH.slice("contact_force_W")]


def test_disturbance_alone_gives_force_and_moment_about_the_tip():
    """No contact (pad 5 cm above the plate): wrench = [(p_pad - p_tip) x f; f] in M."""
    params, robot, dut, diagram, context = _setup()
    f_W = np.array([1.0, -2.0, 3.0])
    diagram.GetInputPort("f_disturbance_W").FixValue(context, f_W)
    dut_context = dut.GetMyContextFromRoot(context)
    wrench, contact_force = _fields(dut, dut_context)
    plant_context = robot.plant.GetMyContextFromRoot(context)
    R_WM = robot.micro_handles.housing.EvalPoseInWorld(plant_context).rotation().matrix()
    f_M = R_WM.T @ f_W
    lever_M = np.array([0.0, 0.0, params.tool.tool_length])
    np.testing.assert_allclose(wrench[3:], f_M, atol=1e-12)
    np.testing.assert_allclose(wrench[:3], np.cross(lever_M, f_M), atol=1e-12)
    np.testing.assert_array_equal(contact_force, 0.0)


def test_contact_force_matches_the_plant_and_the_pad_stiffness():
    """Pad 0.5 mm into the plate, one plant step (a discrete plant reports the contact of its
    last step): the force on the tool equals the plant's point-pair force taken on the tool,
    points up with at most k_e * depth, and its moment about the tip is that of a force at
    the reported contact point."""
    depth = 0.0005
    params, robot, dut, diagram, context = _setup(RobotParams().workpiece.home_clearance + depth)
    plant = robot.plant
    plant_context = plant.GetMyMutableContextFromRoot(context)
    diagram.GetInputPort("f_disturbance_W").FixValue(context, np.zeros(3))
    plant.get_actuation_input_port().FixValue(plant_context, np.zeros(plant.num_actuators()))
    Simulator(diagram, context).AdvanceTo(plant.time_step())
    dut_context = dut.GetMyContextFromRoot(context)
    wrench, force_W = _fields(dut, dut_context)
    results = plant.get_contact_results_output_port().Eval(plant_context)
    assert results.num_point_pair_contacts() == 1
    info = results.point_pair_contact_info(0)
    spindle = robot.micro_handles.spindle.index()
    on_tool = info.contact_force() if info.bodyB_index() == spindle else -info.contact_force()
    np.testing.assert_allclose(force_W, on_tool, atol=1e-12)
    k_e = 1.0 / (1.0 / params.tool.pad_stiffness + 1.0 / params.workpiece.contact_stiffness)
    assert 0.5 * k_e * depth < force_W[2] <= k_e * depth
    R_WM = robot.micro_handles.housing.EvalPoseInWorld(plant_context).rotation().matrix()
    p_WTip = robot.tip_carriage.EvalPoseInWorld(plant_context).translation()
    lever = R_WM.T @ (info.contact_point() - p_WTip)
    np.testing.assert_allclose(wrench[3:], R_WM.T @ force_W, atol=1e-12)
    np.testing.assert_allclose(wrench[:3], np.cross(lever, R_WM.T @ force_W), atol=1e-12)
