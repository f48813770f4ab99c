"""The position, velocity and digital I/O unit (paper §2.0): encoders and velocity together."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

from mm_drake.hardware.quadrature_encoder import EncoderChannels, encoder_faults, encoder_update
from mm_drake.hardware.velocity_estimator import (
    VelocityChannels,
    velocity_faults,
    velocity_initialize,
    velocity_update,
)
from mm_drake.jit import bind, kernel
from mm_drake.layouts import (
    MACRO_SENSORS,
    MACRO_SENSORS_Q,
    MACRO_SENSORS_Q_DOT,
    MICRO_SENSORS,
    MICRO_SENSORS_THETA,
    MICRO_SENSORS_THETA_DOT,
    UNIT_CONSTANTS,
    UNIT_CONSTANTS_CLOCK,
    UNIT_CONSTANTS_COUNT_SCALE,
    UNIT_CONSTANTS_HALF,
    UNIT_CONSTANTS_INDEX_ANGLE,
    UNIT_CONSTANTS_KAPPA,
    UNIT_CONSTANTS_PERIOD_MAX,
    UNIT_CONSTANTS_SAMPLE_PERIOD,
    UNIT_CONSTANTS_THRESHOLD,
    UNIT_FAULTS,
    UNIT_FAULTS_DROPPED,
    UNIT_FAULTS_GLITCH_COUNTS,
    UNIT_FAULTS_GLITCHED,
    UNIT_FAULTS_VELOCITY_LOST,
    UNIT_REGISTERS,
    UNIT_REGISTERS_COUNTS,
    UNIT_REGISTERS_ENCODER_INTERNAL,
    UNIT_REGISTERS_ENCODER_VALID,
    UNIT_REGISTERS_HOMED,
    UNIT_REGISTERS_MODE,
    UNIT_REGISTERS_THETA_DOT,
    UNIT_REGISTERS_THETA_MEASURED,
    UNIT_REGISTERS_VELOCITY_INTERNAL,
    UNIT_REGISTERS_VELOCITY_VALID,
)
from mm_drake.params.hardware import ENCODER_CHANNELS, EncoderParams, VelocityParams

MACRO_CHANNELS = MACRO_SENSORS.field_size("q")
"""Encoder channels 0 .. MACRO_CHANNELS - 1 are the macro's joints, the rest the micro's arms."""


@kernel
def sensor_messages(
    theta_measured: np.ndarray,
    theta_dot: np.ndarray,
    macro_sensors: np.ndarray,
    micro_sensors: np.ndarray,
) -> None:
    """Packs the unit's readings into the two messages: macro_sensors = [q; q_dot] of channels
    0..4 (MACRO_SENSORS), micro_sensors = [theta; theta_dot] of channels 5..7
    (MICRO_SENSORS), rad and rad/s."""
    for i in range(MACRO_CHANNELS):
        macro_sensors[MACRO_SENSORS_Q + i] = theta_measured[i]
        macro_sensors[MACRO_SENSORS_Q_DOT + i] = theta_dot[i]
    for i in range(theta_measured.shape[0] - MACRO_CHANNELS):
        micro_sensors[MICRO_SENSORS_THETA + i] = theta_measured[MACRO_CHANNELS + i]
        micro_sensors[MICRO_SENSORS_THETA_DOT + i] = theta_dot[MACRO_CHANNELS + i]


@kernel
def unit_sample(
    t: float,
    first: bool,
    theta: np.ndarray,
    constants: np.ndarray,
    faults: np.ndarray,
    registers: np.ndarray,
    macro_sensors: np.ndarray,
    micro_sensors: np.ndarray,
) -> None:
    """One read of the unit at t [s], in place: ``encoder_update`` and then
    ``velocity_initialize`` (the ``first`` read) or ``velocity_update`` on the angles
    ``theta`` [rad], with the ``constants`` (UNIT_CONSTANTS) and the ``faults`` (UNIT_FAULTS:
    the encoders see ``dropped``, the velocity law ``velocity_lost``),
    on the ``registers`` (UNIT_REGISTERS); then ``sensor_messages``."""
    n = theta.shape[0]
    kappa = constants[UNIT_CONSTANTS_KAPPA : UNIT_CONSTANTS_KAPPA + n]
    dropped = faults[UNIT_FAULTS_DROPPED : UNIT_FAULTS_DROPPED + n]
    velocity_lost = faults[UNIT_FAULTS_VELOCITY_LOST : UNIT_FAULTS_VELOCITY_LOST + n]
    theta_measured = registers[UNIT_REGISTERS_THETA_MEASURED : UNIT_REGISTERS_THETA_MEASURED + n]
    theta_dot = registers[UNIT_REGISTERS_THETA_DOT : UNIT_REGISTERS_THETA_DOT + n]
    mode = registers[UNIT_REGISTERS_MODE : UNIT_REGISTERS_MODE + n]
    velocity_valid = registers[UNIT_REGISTERS_VELOCITY_VALID : UNIT_REGISTERS_VELOCITY_VALID + n]
    velocity_internal = registers[UNIT_REGISTERS_VELOCITY_INTERNAL:]
    encoder_update(
        theta,
        dropped,
        faults[UNIT_FAULTS_GLITCH_COUNTS : UNIT_FAULTS_GLITCH_COUNTS + n],
        kappa,
        constants[UNIT_CONSTANTS_INDEX_ANGLE : UNIT_CONSTANTS_INDEX_ANGLE + n],
        constants[UNIT_CONSTANTS_HALF],
        first,
        registers[UNIT_REGISTERS_COUNTS : UNIT_REGISTERS_COUNTS + n],
        theta_measured,
        registers[UNIT_REGISTERS_HOMED : UNIT_REGISTERS_HOMED + n],
        registers[UNIT_REGISTERS_ENCODER_VALID : UNIT_REGISTERS_ENCODER_VALID + n],
        registers[UNIT_REGISTERS_ENCODER_INTERNAL:UNIT_REGISTERS_THETA_DOT],
    )
    period_max = constants[UNIT_CONSTANTS_PERIOD_MAX]
    if first:
        velocity_initialize(
            theta, velocity_lost, period_max, theta_dot, mode, velocity_valid, velocity_internal
        )
    else:
        velocity_update(
            t,
            theta,
            velocity_lost,
            faults[UNIT_FAULTS_GLITCHED : UNIT_FAULTS_GLITCHED + n],
            kappa,
            constants[UNIT_CONSTANTS_COUNT_SCALE : UNIT_CONSTANTS_COUNT_SCALE + n],
            constants[UNIT_CONSTANTS_SAMPLE_PERIOD],
            constants[UNIT_CONSTANTS_CLOCK],
            constants[UNIT_CONSTANTS_THRESHOLD],
            period_max,
            theta_dot,
            mode,
            velocity_valid,
            velocity_internal,
        )
    sensor_messages(theta_measured, theta_dot, macro_sensors, micro_sensors)


class PositionVelocityUnit(LeafSystem):
    """The 8 joint channels read as the controllers receive them: each sample runs the
    encoder law (``QuadratureEncoder``'s ``encoder_update``) and the dual-mode velocity law
    (``VelocityEstimator``'s ``velocity_update``) on the same angles, in one event, and packs
    the readings into the two messages the controllers read, each one state output port.

    The encoders and the velocity unit are sampled together, so their sample periods must be
    equal (at the plant's step, every discrete update there sees the plant's post-step state).

    One read is one call of the kernel ``unit_sample`` on the unit's registers, one state
    vector (``mm_drake.layouts.UNIT_REGISTERS``), and its two messages.

    Input port:  theta (8) true joint angles, rad (channels as ``mm_drake.params.hardware``).
    Output ports (from discrete state, no direct feedthrough):
      macro_sensors (10) MACRO_SENSORS [q; q_dot];  micro_sensors (6) MICRO_SENSORS
      [theta; theta_dot] (state output ports);  registers (UNIT_REGISTERS, a state output
      port: a diagram splits the fields it reads at every tick out of it in C++);  macro_q,
      macro_q_dot (5), micro_theta, micro_theta_dot (3) their fields (slices, computed only
      when read);  theta_measured, counts, homed, encoder_valid (8) as QuadratureEncoder's
      theta_measured, counts, homed, valid;  theta_dot, mode, velocity_valid (8) as
      VelocityEstimator's theta_dot, mode, valid (slices of the registers).
    """

    def __init__(
        self,
        encoder: EncoderParams | None = None,
        velocity: VelocityParams | None = None,
        gear_ratio: Sequence[float] | None = None,
    ) -> None:
        """Args:
        encoder: encoder parameters (default ``EncoderParams()``).
        velocity: velocity-unit parameters (default ``VelocityParams()``).
        gear_ratio: motor-to-joint ratio per channel (8); default: the macro's
          ``MacroParams().gear_ratio`` then 1 for the micro arms.

        Raises:
          ValueError: for bad parameters, or unequal sample periods (naming both fields).
        """
        super().__init__()
        # The kernels this system calls at every tick, bound to their compiled code.
        bind(self, "_unit_sample", unit_sample)
        self._encoder = EncoderChannels(encoder, gear_ratio)
        self._velocity = VelocityChannels(velocity, encoder, gear_ratio)
        if self._encoder.period != self._velocity.period:
            raise ValueError(
                f"velocity.sample_period = {self._velocity.period} s must equal "
                f"encoder.sample_period = {self._encoder.period} s (read together)"
            )
        self.period = self._encoder.period
        self.kappa = self._encoder.kappa
        encoder_params = self._encoder.params
        self._faulty = self._encoder.faulty or self._velocity.faulty
        self._velocity_params = self._velocity.params
        self._constants = UNIT_CONSTANTS.pack(
            kappa=self.kappa,
            index_angle=self._encoder.index_angle,
            count_scale=self._velocity.count_scale,
            half=2.0 ** (encoder_params.position_bits - 1),
            sample_period=self._velocity.period,
            clock=self._velocity.clock,
            threshold=self._velocity.threshold,
            period_max=self._velocity.period_max,
        )
        self._already_homed = 1.0 if encoder_params.already_homed else 0.0
        # Kernel input rewritten before every faulty read (no state).
        self._faults = np.zeros(UNIT_FAULTS.size)
        self._theta = self.DeclareVectorInputPort("theta", ENCODER_CHANNELS)
        macro_sensors = self.DeclareDiscreteState(MACRO_SENSORS.size)
        micro_sensors = self.DeclareDiscreteState(MICRO_SENSORS.size)
        registers = self.DeclareDiscreteState(UNIT_REGISTERS.size)
        self.DeclareStateOutputPort("macro_sensors", macro_sensors)
        self.DeclareStateOutputPort("micro_sensors", micro_sensors)
        self.DeclareStateOutputPort("registers", registers)
        # plain ints: DiscreteValues.get_mutable_value takes them faster than the index objects
        self._macro_sensors, self._micro_sensors, self._registers = (
            int(macro_sensors),
            int(micro_sensors),
            int(registers),
        )
        for name, group, layout, field in (
            ("macro_q", macro_sensors, MACRO_SENSORS, "q"),
            ("macro_q_dot", macro_sensors, MACRO_SENSORS, "q_dot"),
            ("micro_theta", micro_sensors, MICRO_SENSORS, "theta"),
            ("micro_theta_dot", micro_sensors, MICRO_SENSORS, "theta_dot"),
        ):
            self.DeclareVectorOutputPort(
                name,
                layout.field_size(field),
                self._slice_of(group, layout.slice(field)),
                prerequisites_of_calc={self.discrete_state_ticket(group)},
            )
        for name in (
            "counts",
            "theta_measured",
            "homed",
            "encoder_valid",
            "theta_dot",
            "mode",
            "velocity_valid",
        ):
            self.DeclareVectorOutputPort(
                name,
                ENCODER_CHANNELS,
                self._slice_of(registers, UNIT_REGISTERS.slice(name)),
                prerequisites_of_calc={self.discrete_state_ticket(registers)},
            )
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)

    def _slice_of(self, group: int, rows: slice):
        def calc(context: Context, output: BasicVector) -> None:
            output.SetFromVector(context.get_discrete_state(group).value()[rows])

        return calc

    def _sample(self, context: Context, state: DiscreteValues, first: bool) -> None:
        t = context.get_time()
        registers = state.get_mutable_value(self._registers)
        if self._faulty:
            faults = UNIT_FAULTS.unpack(self._faults)
            encoder_faults(
                self._encoder.params, t, self.period, faults["dropped"], faults["glitch_counts"]
            )
            faults["glitched"][:] = faults["glitch_counts"] != 0.0
            faults["velocity_lost"][:] = faults["dropped"]
            velocity_faults(self._velocity_params, t, faults["velocity_lost"])
        if first:
            registers[UNIT_REGISTERS.slice("homed")] = self._already_homed
        self._unit_sample(
            t,
            first,
            self._theta.Eval(context),
            self._constants,
            self._faults,
            registers,
            state.get_mutable_value(self._macro_sensors),
            state.get_mutable_value(self._micro_sensors),
        )

    def _initialize(self, context: Context, state: DiscreteValues) -> None:
        self._sample(context, state, True)

    def _update(self, context: Context, state: DiscreteValues) -> None:
        self._sample(context, state, False)
