"""The fault inputs added for the fault table: each one off by default, validated with the field
named, and doing to its hardware (or the diagram) what its docstring says, on known inputs."""

import math

import numpy as np
import pytest
from pydrake.geometry import SceneGraph
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import PassThrough, TrajectorySource, ZeroOrderHold
from pydrake.trajectories import PiecewisePolynomial

from mm_drake import URDF_DIR
from mm_drake.compute.overrun import MessageFreeze, freeze_input, freeze_message, stalled_tasks
from mm_drake.hardware.dac_amplifier import DacAmplifier
from mm_drake.hardware.position_velocity_unit import PositionVelocityUnit
from mm_drake.hardware.strain_gauge_adc import StrainGaugeADC
from mm_drake.hardware.velocity_estimator import VelocityEstimator
from mm_drake.models import model_files, workpiece_urdf
from mm_drake.params import DacParams, RobotParams, StrainGaugeParams, VelocityParams, validate
from mm_drake.params.compute import ComputeConfig, UnitOverrun
from mm_drake.params.hardware import AmplifierOff, GaugeDrift, VelocityDropout
from mm_drake.params.robot import WorkpieceHole, WorkpieceStep
from mm_drake.scenario import QUICK_TASK_OVERRIDES, Scenario, load_scenario

T = 5.0e-4  # every hardware sample period, s


def test_every_new_fault_is_off_by_default():
    scenario = Scenario()
    hardware = scenario.hardware
    assert hardware.velocity.dropouts == []
    assert hardware.gauges.drifts == []
    assert hardware.dac.amplifier_off == []
    assert scenario.compute.overruns == []
    piece = scenario.robot.workpiece
    assert piece.hole.half_width == 0.0 and piece.step.height == 0.0
    # The default plate is the one box it always was, and the committed files are the default's.
    assert workpiece_urdf(piece, "flat_plate").count("<collision") == 1
    committed = (URDF_DIR / "workpieces" / "flat_plate.urdf").read_text()
    assert model_files(RobotParams())["workpieces/flat_plate.urdf"] == committed


@pytest.mark.parametrize(
    "override, field",
    [
        ("hardware.velocity.dropouts=[{channel: 8}]", "hardware.velocity.dropouts[0].channel"),
        (
            "hardware.velocity.dropouts=[{channel: 1, start: 2.0, end: 1.0}]",
            "hardware.velocity.dropouts[0].end",
        ),
        ("hardware.gauges.drifts=[{channel: 5}]", "hardware.gauges.drifts[0].channel"),
        ("hardware.gauges.drifts=[{rate: .nan}]", "hardware.gauges.drifts[0].rate"),
        ("hardware.gauges.drifts=[{start: -1.0}]", "hardware.gauges.drifts[0].start"),
        ("hardware.dac.amplifier_off=[{channel: 9}]", "hardware.dac.amplifier_off[0].channel"),
        (
            "hardware.dac.amplifier_off=[{start: 1.0, end: 1.0}]",
            "hardware.dac.amplifier_off[0].end",
        ),
        ("compute.overruns=[{unit: unit9}]", "compute.overruns[0].unit"),
        ("compute.overruns=[{start: 2.0, end: 1.0}]", "compute.overruns[0].end"),
        ("robot.workpiece.hole={half_width: 0.3}", "robot.workpiece.hole"),
        ("robot.workpiece.hole={half_width: -0.01}", "robot.workpiece.hole.half_width"),
        ("robot.workpiece.step={height: 0.02}", "robot.workpiece.step.height"),
        ("robot.workpiece.step={u: 0.5, height: 0.01}", "robot.workpiece.step.u"),
    ],
)
def test_bad_fault_fields_are_refused_naming_the_field(override, field):
    with pytest.raises(ValueError) as error:
        load_scenario("approach_slide_leave", [override])
    assert field in str(error.value)


def test_a_hole_or_step_needs_the_flat_plate():
    with pytest.raises(ValueError, match=r"robot\.workpiece\.hole: only on a flat_plate"):
        load_scenario("polish_incline", ["robot.workpiece.hole={half_width: 0.01, depth: 0.012}"])


def _unit_on_a_ramp(unit, speeds, until):
    builder = DiagramBuilder()
    theta0 = np.linspace(-0.2, 0.2, 8)
    trajectory = PiecewisePolynomial.FirstOrderHold(
        [0.0, 1.0], np.stack([theta0, theta0 + speeds], axis=1)
    )
    source = builder.AddSystem(TrajectorySource(trajectory))
    dut = builder.AddSystem(unit)
    builder.Connect(source.get_output_port(), dut.get_input_port())
    simulator = Simulator(builder.Build())
    context = dut.GetMyContextFromRoot(simulator.get_mutable_context())
    readings = {}
    for t in until:
        simulator.AdvanceTo(t)
        readings[t] = {
            name: dut.GetOutputPort(name).Eval(context).copy()
            for name in ("theta_dot", "velocity_valid", "encoder_valid", "theta_measured")
            if dut.HasOutputPort(name)
        } | {"true": theta0 + speeds * math.floor(t / T) * T}  # at the last read
    return readings


def test_velocity_dropout_holds_the_velocity_and_flags_only_it():
    # Channel 5 (micro arm 1) at 0.5 rad/s: 40000 / (2 pi) counts per rad, so 3.2 counts per
    # 1 ms read: count-difference mode, quantisation 1 / (kappa T) = 0.31 rad/s. The dropout
    # on [5 ms, 10 ms) holds its theta_dot and clears velocity_valid; its encoder still counts.
    speeds = np.full(8, 0.5)
    dropout = VelocityDropout(channel=5, start=10 * T, end=20 * T)
    unit = PositionVelocityUnit(velocity=VelocityParams(dropouts=[dropout]))
    times = [9.2 * T, 12.2 * T, 18.2 * T, 23.2 * T]
    r = _unit_on_a_ramp(unit, speeds, times)
    kappa = unit.kappa
    before, inside, late, after = (r[t] for t in times)
    for reading in (inside, late):
        assert reading["velocity_valid"][5] == 0.0
        assert reading["theta_dot"][5] == before["theta_dot"][5]  # held
        assert reading["encoder_valid"][5] == 1.0  # the position register still counts
        assert abs(reading["theta_measured"][5] - reading["true"][5]) <= 0.5 / kappa[5] + 1e-12
        others = np.arange(8) != 5
        assert np.all(reading["velocity_valid"][others] == 1.0)
    assert after["velocity_valid"][5] == 1.0
    assert abs(after["theta_dot"][5] - 0.5) <= 1.0 / (kappa[5] * T)


def test_velocity_estimator_takes_the_same_dropouts():
    speeds = np.full(8, 0.5)
    dropout = VelocityDropout(channel=2, start=4 * T)
    unit = VelocityEstimator(params=VelocityParams(dropouts=[dropout]))
    builder = DiagramBuilder()
    trajectory = PiecewisePolynomial.FirstOrderHold(
        [0.0, 1.0], np.stack([np.zeros(8), speeds], axis=1)
    )
    source = builder.AddSystem(TrajectorySource(trajectory))
    dut = builder.AddSystem(unit)
    builder.Connect(source.get_output_port(), dut.get_input_port())
    simulator = Simulator(builder.Build())
    context = dut.GetMyContextFromRoot(simulator.get_mutable_context())
    simulator.AdvanceTo(6.2 * T)
    valid = dut.GetOutputPort("valid").Eval(context)
    assert valid[2] == 0.0 and np.all(valid[[0, 1, 3, 4, 5, 6, 7]] == 1.0)


def _gauges(params, wrench, times):
    dut = StrainGaugeADC(params)
    context = dut.CreateDefaultContext()
    dut.get_input_port().FixValue(context, np.asarray(wrench, float))
    simulator = Simulator(dut, context)
    simulator.Initialize()
    out = []
    for t in times:
        simulator.AdvanceTo(t)
        out.append(
            (dut.GetOutputPort("f").Eval(context).copy(), dut.GetOutputPort("valid").Eval(context))
        )
    return out


@pytest.mark.parametrize("channel, rate", [(2, 4.0), (0, -3.0), (3, 0.5)])
def test_gauge_drift_moves_the_reading_by_rate_times_time_and_stays_valid(channel, rate):
    # A constant wrench [m; f]: the reading of the drifting axis leaves the fault-free one by
    # rate (t - start), to the converter's resolution (the calibrated LSB, at most
    # sum_i |C_ji| q ~ 0.03 N or 3 mN*m), and every channel stays valid.
    wrench = [0.1, -0.2, 0.0, 1.0, 2.0, -10.0]
    start = 2.0e-3
    times = [20 * T + 1e-6, 60 * T + 1e-6]
    quiet = dict(noise_std=0.0)
    clean = _gauges(StrainGaugeParams(**quiet), wrench, times)
    drift = GaugeDrift(channel=channel, rate=rate, start=start)
    drifted = _gauges(StrainGaugeParams(drifts=[drift], **quiet), wrench, times)
    resolution = 0.03 if channel < 3 else 0.003
    for t, (f0, _), (f, valid) in zip(times, clean, drifted, strict=True):
        read_at = math.floor(t / T) * T
        expected = np.zeros(5)
        expected[channel] = rate * (read_at - start)
        assert np.all(np.abs(f - f0 - expected) <= resolution)
        assert np.all(valid == 1.0)


def test_amplifier_off_applies_no_torque_and_flags_nothing():
    params = DacParams(amplifier_off=[AmplifierOff(channel=6, start=2.5 * T, end=5.5 * T)])
    dut = DacAmplifier(params)
    context = dut.CreateDefaultContext()
    command = np.full(9, 0.7)
    dut.GetInputPort("tau_command").FixValue(context, command)
    simulator = Simulator(dut, context)
    lsb = dut.lsb
    expected = lsb * np.clip(np.floor(command / lsb + 0.5), -2048, 2047)  # 12 bits
    for t, off in ((1.2 * T, False), (3.2 * T, True), (5.2 * T, True), (6.2 * T, False)):
        simulator.AdvanceTo(t)
        tau = dut.GetOutputPort("tau").Eval(context)
        valid = dut.GetOutputPort("valid").Eval(context)
        assert tau[6] == (0.0 if off else expected[6])
        np.testing.assert_array_equal(np.delete(tau, 6), np.delete(expected, 6))
        assert np.all(valid == 1.0)


FREEZE_PERIOD = 1.0e-3
FREEZE_WINDOW = UnitOverrun(unit="unit2", start=4.3e-3, end=9.0e-3)


def _ramp_sender(builder: DiagramBuilder) -> ZeroOrderHold:
    """A sender posting u_k = k T_s at t_k = k T_s: a ZeroOrderHold of the ramp t."""
    ramp = builder.AddSystem(
        TrajectorySource(PiecewisePolynomial.FirstOrderHold([0.0, 1.0], [[0.0, 1.0]]))
    )
    sender = builder.AddSystem(ZeroOrderHold(FREEZE_PERIOD, 1))
    builder.Connect(ramp.get_output_port(), sender.get_input_port())
    return sender


def _assert_reads_frozen(diagram, sender, reader) -> None:
    """Over FREEZE_WINDOW (start between ticks) the first missed job is t_f = ceil(start/T_s)
    T_s, and ``reader`` reads u(t_f - T_s) = t_f - T_s until end; elsewhere what ``sender``
    posts."""
    simulator = Simulator(diagram)
    root = simulator.get_mutable_context()
    first = 5.0e-3
    for t in np.arange(0.5e-3, 12.0e-3, 0.25e-3):
        simulator.AdvanceTo(t)
        read = reader.get_output_port().Eval(reader.GetMyContextFromRoot(root))[0]
        sent = sender.get_output_port().Eval(sender.GetMyContextFromRoot(root))[0]
        if first <= t < FREEZE_WINDOW.end:
            assert read == pytest.approx(first - FREEZE_PERIOD, abs=1e-12)
        else:
            assert read == sent


def test_message_freeze_holds_the_last_posted_value():
    builder = DiagramBuilder()
    sender = _ramp_sender(builder)
    freeze = builder.AddSystem(MessageFreeze(1, FREEZE_PERIOD, [FREEZE_WINDOW]))
    builder.Connect(sender.get_output_port(), freeze.get_input_port())
    _assert_reads_frozen(builder.Build(), sender, freeze)


@pytest.mark.parametrize("side", ["sender", "receiver"])
def test_a_freeze_put_on_either_end_of_a_wire_holds_what_the_receiver_reads(side):
    # freeze_message wraps the sender's output port, freeze_input the receiver's input port:
    # either way the receiver reads the sender's value frozen over the window, as the
    # MessageFreeze alone does (the previous test).
    builder = DiagramBuilder()
    sender = _ramp_sender(builder)
    receiver = builder.AddSystem(PassThrough(1))
    windows = [FREEZE_WINDOW]
    if side == "sender":
        output = freeze_message(builder, "freeze", sender.get_output_port(), FREEZE_PERIOD, windows)
        builder.Connect(output, receiver.get_input_port())
    else:
        input_ = freeze_input(builder, "freeze", receiver.get_input_port(), FREEZE_PERIOD, windows)
        builder.Connect(sender.get_output_port(), input_)
    diagram = builder.Build()
    assert isinstance(diagram.GetSubsystemByName("freeze"), MessageFreeze)
    _assert_reads_frozen(diagram, sender, receiver)


def test_stalled_tasks_are_the_units_tasks():
    config = ComputeConfig(overruns=[UnitOverrun(unit="unit3", start=1.0, end=1.1)])
    validate(config)
    tasks = set(stalled_tasks(config))
    expected = {a.task for a in config.assignment if a.unit == "unit3"}
    assert tasks == expected and "joint_servos" in tasks and "impedance_force" not in tasks


def test_force_unit_overrun_freezes_the_micro_commands_in_the_diagram():
    # unit2 runs the force loop and writes the micro's D/A channels: stalled on [0.30, 0.35)
    # the D/A keeps converting the same command, so the applied micro torques are constant
    # there (after the first write of the frozen value) and change before and after.
    from mm_drake.diagram import build_diagram
    from mm_drake.run import collect_log

    overrun = "compute.overruns=[{unit: unit2, start: 0.30, end: 0.35}]"
    scenario = load_scenario("approach_slide_leave", [*QUICK_TASK_OVERRIDES, "duration_s=0.4"])
    faulty = load_scenario(
        "approach_slide_leave", [*QUICK_TASK_OVERRIDES, "duration_s=0.4", overrun]
    )
    robot = build_diagram(faulty)
    names = {s.get_name() for s in robot.diagram.GetSystems()}
    frozen = sorted(n for n in names if n.startswith("overrun_"))
    unit2 = {a.task for a in faulty.compute.assignment if a.unit == "unit2"}
    assert frozen and all(any(n.startswith(f"overrun_{t}_") for t in unit2) for n in frozen)
    assert "overrun_safety_monitor_micro_dac_write_u1" in frozen  # the D/A write itself
    assert not any(
        n.startswith("overrun_")
        for n in (s.get_name() for s in build_diagram(scenario).diagram.GetSystems())
    )
    simulator = Simulator(robot.diagram)
    context = simulator.get_mutable_context()
    robot.initialize(context)
    simulator.AdvanceTo(0.4)
    log = collect_log(robot, context)
    t, tau = log["t"], log["tau_micro"]
    inside = (t >= 0.302) & (t < 0.35)
    assert np.ptp(tau[inside], axis=0).max() == 0.0
    before = (t >= 0.25) & (t < 0.30)
    assert np.ptp(tau[before], axis=0).max() > 0.0


def _distance(urdf: str, point) -> float:
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    Parser(plant).AddModelsFromString(urdf, "urdf")
    plant.Finalize()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    query = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(context))
    assert isinstance(scene_graph, SceneGraph)
    return min(d.distance for d in query.ComputeSignedDistanceToPoint(np.asarray(point)))


def test_hole_and_step_leave_the_surface_out_where_they_are():
    # Points 2 mm below the top surface (W: the plate's top is at position z): inside the
    # solid plate (distance < 0) except in the pocket or past the step (distance > 0),
    # by Drake's own signed distance to the collision boxes.
    piece = RobotParams().workpiece
    x0, y0, z0 = piece.position
    piece.hole = WorkpieceHole(u=0.03, v=-0.02, half_width=0.01, depth=0.012)
    validate(piece)
    holed = workpiece_urdf(piece)
    assert _distance(holed, [x0 + 0.03, y0 - 0.02, z0 - 0.002]) > 0.0  # in the pocket
    assert _distance(holed, [x0 + 0.03, y0 - 0.02, z0 - 0.011]) > 0.0  # above its floor
    assert _distance(holed, [x0 + 0.03, y0 - 0.02, z0 - 0.013]) < 0.0  # its floor
    assert _distance(holed, [x0 + 0.045, y0 - 0.02, z0 - 0.002]) < 0.0  # beside it
    assert _distance(holed, [x0 - 0.05, y0, z0 - 0.002]) < 0.0
    piece.hole = WorkpieceHole()
    piece.step = WorkpieceStep(u=0.02, height=0.015)
    validate(piece)
    stepped = workpiece_urdf(piece)
    assert _distance(stepped, [x0 + 0.019, y0, z0 - 0.002]) < 0.0
    assert _distance(stepped, [x0 + 0.021, y0, z0 - 0.002]) > 0.0
    assert _distance(stepped, [x0 + 0.021, y0, z0 - 0.016]) < 0.0
