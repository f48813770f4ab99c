"""The hardware kernels called directly: known answers, closed forms, and the I/O costs the
compute partition counts on them."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix

from mm_drake.compute.costs import adc_read_cost, dac_write_cost, encoder_read_cost
from mm_drake.hardware.dac_amplifier import dac_write
from mm_drake.hardware.quadrature_encoder import count_of_angle, wrap_register
from mm_drake.hardware.velocity_estimator import (
    MODE_COUNT_DIFFERENCE,
    MODE_TIMER,
    dual_mode_velocity,
)
from mm_drake.layouts import TOOL_WRENCH
from mm_drake.physics.tool_wrench import add_contact, tool_wrench_message

IO_WORD = 0.18e-6  # s
finite = st.floats(-10.0, 10.0, allow_nan=False)


def test_count_of_angle_and_register_wrap_known_answers():
    kappa = 4000.0 / (2.0 * np.pi)
    assert count_of_angle(2.0 * np.pi, kappa) == 4000.0
    assert count_of_angle(-0.49 / kappa, kappa) == 0.0
    assert count_of_angle(0.51 / kappa, kappa) == 1.0
    half = 2.0**23
    assert wrap_register(half - 1.0, half) == half - 1.0
    assert wrap_register(half, half) == -half
    assert wrap_register(-half - 1.0, half) == half - 1.0


def test_dual_mode_velocity_known_answers():
    # kappa = 1e4 counts/rad, f = 100 kHz, T = 0.5 ms (kappa T = 5 counts s/rad), threshold 7.5
    args = dict(kappa=1.0e4, clock=1.0e5, count_scale=5.0, threshold=7.5, period_max=1023.0)
    # slow: 20 ticks per count = 1e5 / 20 = 5000 counts/s = 0.5 rad/s, sign of the last edge
    assert dual_mode_velocity(1.0, 20.0, -1.0, **args) == (-0.5, MODE_TIMER)
    # fast: 4 ticks per count, 12 counts in the period: 12 / (1e4 * 0.5e-3) = 2.4 rad/s
    assert dual_mode_velocity(12.0, 4.0, 1.0, **args) == (2.4, MODE_COUNT_DIFFERENCE)
    # the register at P_max: no count for 10.23 ms, read as stopped
    assert dual_mode_velocity(0.0, 1023.0, 1.0, **args) == (0.0, MODE_TIMER)


def test_dac_write_saturates_and_holds():
    lsb = np.full(4, 0.01)  # N*m per code
    tau, valid, saturated = np.full(4, 7.0), np.zeros(4), np.zeros(4)
    command = np.array([0.123, 100.0, -100.0, np.nan])
    dac_write(command, np.zeros(4), lsb, -2048, 2047, tau, valid, saturated)
    np.testing.assert_allclose(tau, [0.12, 20.47, -20.48, 7.0], rtol=1e-12)
    np.testing.assert_array_equal(valid, [1, 1, 1, 0])
    np.testing.assert_array_equal(saturated, [0, 1, 1, 0])
    dac_write(np.zeros(4), np.array([0.0, 1.0, 0.0, 0.0]), lsb, -2048, 2047, tau, valid, saturated)
    np.testing.assert_allclose(tau, [0.0, 20.47, 0.0, 0.0], atol=1e-15)  # channel 1 stuck
    np.testing.assert_array_equal(valid, [1, 0, 1, 1])


@settings(max_examples=50, deadline=None)
@given(
    st.lists(finite, min_size=21, max_size=21),
    st.tuples(finite, finite, finite),
)
def test_wrench_about_tip_matches_the_closed_form(values, rpy):
    force, point, p_WT, p_TP, f_d = (np.array(values[3 * k : 3 * k + 3]) for k in range(5))
    force2, point2 = np.array(values[15:18]), np.array(values[18:21])
    R_WM = RollPitchYaw(*rpy).ToRotationMatrix().matrix()
    X_WT = RigidTransform(RollPitchYaw(rpy[2], rpy[0], rpy[1]), p_WT)
    p_WP = X_WT.multiply(p_TP)
    X_WM = RigidTransform(RotationMatrix(R_WM), np.zeros(3))
    poses = (X_WT.GetAsMatrix34(), X_WM.GetAsMatrix34(), p_TP, f_d)
    # Two contacts on the tool: the first summed by add_contact, the last by the message kernel.
    sums = np.zeros(6)
    add_contact(sums, force, point, 1.0)
    message = np.full(TOOL_WRENCH.size, np.nan)
    tool_wrench_message(sums, force2, point2, -1.0, *poses, message)
    wrench = message[TOOL_WRENCH.slice("wrench")]
    # No contact (sign 0): the disturbance alone, a zero contact force.
    alone = np.full(TOOL_WRENCH.size, np.nan)
    tool_wrench_message(np.zeros(6), force, point, 0.0, *poses, alone)
    np.testing.assert_array_equal(alone[TOOL_WRENCH.slice("contact_force_W")], 0.0)
    np.testing.assert_allclose(alone[3:6], R_WM.T @ f_d, atol=1e-10)
    np.testing.assert_allclose(alone[:3], R_WM.T @ np.cross(p_WP - p_WT, f_d), atol=1e-9)
    # The moment about the tip of every force, from numpy's cross product, then into M.
    total_force = force - force2 + f_d
    moment = (
        np.cross(point - p_WT, force) - np.cross(point2 - p_WT, force2) + np.cross(p_WP - p_WT, f_d)
    )
    np.testing.assert_allclose(
        message[TOOL_WRENCH.slice("contact_force_W")], force - force2, atol=1e-12
    )
    # The scratch is left zero for the next step's contacts.
    np.testing.assert_array_equal(sums, 0.0)
    np.testing.assert_allclose(wrench[3:], R_WM.T @ total_force, atol=1e-10)
    np.testing.assert_allclose(wrench[:3], R_WM.T @ moment, atol=1e-9)


@pytest.mark.parametrize("channels", [3, 5, 8])
def test_encoder_read_cost_counts_the_register_arithmetic(channels):
    # Per channel (by hand from the law): angle = register / kappa (1 div); the timer branch
    # compares P with P_max and the threshold and takes max(P, 1) (3 cmp), then
    # direction f / (kappa P) (2 mul, 1 div); two register reads.
    cost = encoder_read_cost(channels, IO_WORD)
    expected = dict(add=0, mul=2 * channels, div=2 * channels, sqrt=0, trig=0, cmp=3 * channels)
    assert cost.ops.as_dict() == expected
    assert cost.io_time == pytest.approx(2 * channels * IO_WORD)


def test_adc_read_cost_is_register_reads_and_calibration():
    # 5 codes: 2 range compares each; f = q C code: 25 mul + 20 add, then 5 mul by q; one
    # register read per channel and no conversion wait (the A/D converts asynchronously).
    cost = adc_read_cost(5, IO_WORD)
    assert cost.ops.as_dict() == dict(add=20, mul=30, div=0, sqrt=0, trig=0, cmp=10)
    assert cost.io_time == pytest.approx(5 * IO_WORD)


@pytest.mark.parametrize("channels", [3, 6])
def test_dac_write_cost_counts_the_conversion(channels):
    # Per channel: finiteness (1 cmp), tau / lsb (1 div), + 1/2 and the rounding (2 add), the
    # clip (2 cmp), the rail flag (1 cmp), lsb * code (1 mul); one register write.
    cost = dac_write_cost(channels, IO_WORD)
    expected = dict(add=2 * channels, mul=channels, div=channels, sqrt=0, trig=0, cmp=4 * channels)
    assert cost.ops.as_dict() == expected
    assert cost.io_time == pytest.approx(channels * IO_WORD)
