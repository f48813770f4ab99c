"""DacAmplifier: ports, quantisation (<= half an LSB), saturation, zero-order hold, faults."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydrake.systems.analysis import Simulator

from mm_drake.hardware.dac_amplifier import DacAmplifier
from mm_drake.layouts import MACRO_GATE, MICRO_GATE
from mm_drake.params import DacFault, DacParams, MacroParams, MicroParams, ToolParams

N = 9
T = DacParams().sample_period  # write period, s


def run(command, until=0.5 * T, params=None):
    dut = DacAmplifier(params)
    context = dut.CreateDefaultContext()
    dut.GetInputPort("tau_command").FixValue(context, np.asarray(command, float))
    simulator = Simulator(dut, context)
    simulator.AdvanceTo(until)
    return dut, context, simulator


def out(dut, context, name):
    return dut.GetOutputPort(name).Eval(context).copy()


def test_ports():
    dut = DacAmplifier()
    inputs = {dut.get_input_port(i).get_name(): dut.get_input_port(i).size()
              for i in range(dut.num_input_ports())}  # fmt: skip
    assert inputs == dict(tau_command=N, macro_gate=MACRO_GATE.size, micro_gate=MICRO_GATE.size)
    names = [dut.get_output_port(i).get_name() for i in range(dut.num_output_ports())]
    assert names == ["tau", "command_register", "valid", "saturated"]
    assert all(dut.get_output_port(i).size() == N for i in range(4))
    assert not dut.HasAnyDirectFeedthrough()


def test_full_scale_is_the_effort_limit():
    # 10 V x K_a x K_t x N = the joint's torque limit (derivation of DacParams.amplifier_gain).
    dut = DacAmplifier()
    limits = MacroParams().effort_limit + MicroParams().torque_limit + [ToolParams().torque_limit]
    np.testing.assert_allclose(dut.torque_per_volt * 10.0, limits, rtol=1e-12)


def test_known_answer_and_hold():
    # Joint 1: N K_a K_t = 250 * 1.2 * 0.1 = 30 N*m/V, LSB = 30 * 10 / 2048 = 0.146484375 N*m.
    command = np.zeros(N)
    command[0] = 100.0  # 682.67 LSB -> 683 -> 100.048828125 N*m
    dut, context, simulator = run(command)
    assert out(dut, context, "tau")[0] == pytest.approx(683 * 0.146484375, rel=1e-15)
    dut.GetInputPort("tau_command").FixValue(context, np.full(N, 0.0))
    simulator.AdvanceTo(0.9 * T)  # held until the next write at T
    assert out(dut, context, "tau")[0] == pytest.approx(683 * 0.146484375, rel=1e-15)
    simulator.AdvanceTo(1.1 * T)
    assert out(dut, context, "tau")[0] == 0.0


def test_saturation():
    dut = DacAmplifier()
    command = 10.0 * np.asarray(dut.torque_per_volt)  # twice full scale, both signs
    low, high = dut.torque_limits()
    dut, context, _ = run(2.0 * command * np.array([1, -1] * 4 + [1]))
    tau = out(dut, context, "tau")
    np.testing.assert_allclose(tau[::2], high[::2])
    np.testing.assert_allclose(tau[1::2], low[1::2])
    np.testing.assert_allclose(high, dut.lsb * 2047)
    np.testing.assert_allclose(low, -dut.lsb * 2048)
    np.testing.assert_array_equal(out(dut, context, "saturated"), np.ones(N))


@settings(max_examples=100, deadline=None)
@given(st.lists(st.floats(min_value=-0.999, max_value=0.999), min_size=N, max_size=N))
def test_quantisation_within_half_lsb(fractions):
    dut = DacAmplifier()
    command = np.asarray(fractions) * 10.0 * dut.torque_per_volt
    dut, context, _ = run(command)
    assert np.all(np.abs(out(dut, context, "tau") - command) <= dut.lsb / 2 * (1 + 1e-12))
    assert np.all(out(dut, context, "saturated") == 0.0)


def test_stuck_channel_and_nan_are_flagged():
    params = DacParams(faults=[DacFault(channel=5, start=1.5 * T)])
    command = np.full(N, 1.0)
    dut, context, simulator = run(command, until=1.2 * T, params=params)
    before = out(dut, context, "tau")
    command[[3, 5]] = [np.nan, 4.0]
    dut.GetInputPort("tau_command").FixValue(context, command)
    simulator.AdvanceTo(2.2 * T)
    tau, valid = out(dut, context, "tau"), out(dut, context, "valid")
    assert tau[5] == before[5] and valid[5] == 0.0  # stuck
    assert tau[3] == before[3] and valid[3] == 0.0  # NaN command: held, never output
    assert np.all(np.isfinite(tau))
    assert np.all(valid[[0, 1, 2, 4, 6, 7, 8]] == 1.0)
    # The input latch holds the command of the last write, whether or not the channel
    # followed it: where tau leaves what a healthy channel makes of it, the channel failed.
    register = out(dut, context, "command_register")
    np.testing.assert_array_equal(
        register[[0, 1, 2, 4, 5, 6, 7, 8]], command[[0, 1, 2, 4, 5, 6, 7, 8]]
    )
    assert np.isnan(register[3])
    dut.GetInputPort("tau_command").FixValue(context, np.zeros(N))
    simulator.AdvanceTo(2.9 * T)  # no write since 2 T: the latch holds
    np.testing.assert_array_equal(out(dut, context, "command_register")[5], 4.0)


def test_the_safety_gate_writes_its_value_on_closed_channels_and_passes_the_others():
    # Channels 1 (macro) and 6 (micro arm 2) closed: their values are written, to the LSB, and
    # latched as the command; every other channel, the spindle's included, writes its command.
    dut = DacAmplifier()
    context = dut.CreateDefaultContext()
    command = np.linspace(-0.5, 0.5, N)
    dut.GetInputPort("tau_command").FixValue(context, command)
    macro = MACRO_GATE.pack(closed=[0, 1, 0, 0, 0], value=[9.0, 2.0, 9.0, 9.0, 9.0])
    micro = MICRO_GATE.pack(closed=[0, 1, 0], value=[9.0, -0.25, 9.0])
    dut.GetInputPort("macro_gate").FixValue(context, macro)
    dut.GetInputPort("micro_gate").FixValue(context, micro)
    Simulator(dut, context).AdvanceTo(0.5 * T)
    written = command.copy()
    written[[1, 6]] = [2.0, -0.25]
    np.testing.assert_array_equal(out(dut, context, "command_register"), written)
    lsb = dut.lsb
    expected = lsb * np.clip(np.floor(written / lsb + 0.5), -2048, 2047)
    np.testing.assert_allclose(out(dut, context, "tau"), expected, rtol=0, atol=1e-15)


def test_an_open_gate_is_no_gate():
    # All channels open: bitwise the D/A without a gate (the gate inputs left unconnected).
    command = np.array([0.3, -1.7, np.nan, 2.2, -0.0, 0.01, -0.02, 0.4, 1.1])
    taus = []
    for gated in (False, True):
        dut = DacAmplifier()
        context = dut.CreateDefaultContext()
        dut.GetInputPort("tau_command").FixValue(context, command)
        if gated:
            dut.GetInputPort("macro_gate").FixValue(context, MACRO_GATE.pack(value=np.ones(5)))
            dut.GetInputPort("micro_gate").FixValue(context, MICRO_GATE.pack(value=np.ones(3)))
        Simulator(dut, context).AdvanceTo(0.5 * T)
        taus.append((out(dut, context, "tau"), out(dut, context, "command_register")))
    for ungated, gated in zip(*taus, strict=True):
        np.testing.assert_array_equal(ungated.view(np.int64), gated.view(np.int64))


@pytest.mark.parametrize(
    "field, value",
    [("bits", 0), ("bits", 33), ("full_scale", 0.0), ("sample_period", -1e-3)],
)
def test_bad_parameters(field, value):
    with pytest.raises(ValueError, match=field):
        DacAmplifier(DacParams(**{field: value}))


def test_bad_gear_ratio():
    with pytest.raises(ValueError, match="gear_ratio"):
        DacAmplifier(gear_ratio=[1.0] * 5)
