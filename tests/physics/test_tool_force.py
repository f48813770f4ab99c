"""ToolForce: a force vector becomes the plant's applied spatial force at the pad centre."""

import numpy as np
from pydrake.multibody.tree import MultibodyForces
from pydrake.systems.framework import DiagramBuilder

from mm_drake.params import RobotParams
from mm_drake.physics.tool_force import ToolForce
from mm_drake.plant import HOME_Q, add_robot


def test_ports_and_the_applied_force():
    params = RobotParams()
    builder = DiagramBuilder()
    robot = add_robot(builder, params, workpiece="none")
    spindle = robot.micro_handles.spindle
    p_pad = np.array([0.0, 0.0, params.tool.tool_length])
    dut = builder.AddSystem(ToolForce(spindle, p_pad))
    assert dut.get_input_port().get_name() == "f_disturbance_W"
    assert dut.get_input_port().size() == 3
    assert dut.get_output_port().get_name() == "applied_force"
    builder.Connect(dut.get_output_port(), robot.plant.get_applied_spatial_force_input_port())
    builder.ExportInput(dut.get_input_port(), "f")
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    f_W = np.array([2.0, -1.0, 0.5])
    diagram.get_input_port().FixValue(context, f_W)
    (force,) = dut.get_output_port().Eval(dut.GetMyContextFromRoot(context))
    assert force.body_index == spindle.index()
    np.testing.assert_array_equal(force.p_BoBq_B, p_pad)
    np.testing.assert_array_equal(force.F_Bq_W.translational(), f_W)
    np.testing.assert_array_equal(force.F_Bq_W.rotational(), np.zeros(3))
    # Independent check through the plant: the generalized force on the micro's stage
    # coordinates (translations along the axes of M) is R_WM^T f.
    plant = robot.plant
    plant_context = plant.GetMyMutableContextFromRoot(context)
    robot.set_macro_positions(plant_context, HOME_Q)
    forces = plant.get_applied_spatial_force_input_port().Eval(plant_context)
    generalized = MultibodyForces(plant)
    for applied in forces:
        body = plant.get_body(applied.body_index)
        p_W = body.EvalPoseInWorld(plant_context).multiply(applied.p_BoBq_B)
        X_WB = body.EvalPoseInWorld(plant_context)
        F_Bo_W = applied.F_Bq_W.Shift(X_WB.translation() - p_W)
        body.AddInForce(
            plant_context,
            p_BP_E=np.zeros(3),
            F_Bp_E=F_Bo_W,
            frame_E=plant.world_frame(),
            forces=generalized,
        )
    tau = plant.CalcGeneralizedForces(plant_context, generalized)
    R_WM = robot.micro_handles.housing.EvalPoseInWorld(plant_context).rotation().matrix()
    np.testing.assert_allclose(tau[robot.stage_q], R_WM.T @ f_W, atol=1e-12)
