"""The position, velocity and digital I/O unit (paper §2.0): encoders and velocity together."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem

from mm_drake.hardware.quadrature_encoder import EncoderChannels
from mm_drake.hardware.velocity_estimator import VelocityChannels
from mm_drake.jit import kernel
from mm_drake.layouts import (
    ENCODER_INTERNAL,
    MACRO_SENSORS,
    MACRO_SENSORS_Q,
    MACRO_SENSORS_Q_DOT,
    MICRO_SENSORS,
    MICRO_SENSORS_THETA,
    MICRO_SENSORS_THETA_DOT,
    VELOCITY_INTERNAL,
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


class PositionVelocityUnit(LeafSystem):
    """The 8 joint channels read as the controllers receive them: each sample runs the
    encoder law (``QuadratureEncoder``'s ``encoder_update``) and the dual-mode velocity law
    (``VelocityEstimator``'s ``velocity_update``) on the same angles, in one event, and packs
    the readings into the two messages the controllers read, each one state output port.

    The encoders and the velocity unit are sampled together, so their sample periods must be
    equal (at the plant's step, every discrete update there sees the plant's post-step state).

    Input port:  theta (8) true joint angles, rad (channels as ``mm_drake.params.hardware``).
    Output ports (state output ports, no direct feedthrough):
      macro_sensors (10) MACRO_SENSORS [q; q_dot];  micro_sensors (6) MICRO_SENSORS
      [theta; theta_dot];  theta_measured, counts, homed, encoder_valid (8) as
      QuadratureEncoder's theta_measured, counts, homed, valid;  theta_dot, mode,
      velocity_valid (8) as VelocityEstimator's theta_dot, mode, valid.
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
        self._encoder = EncoderChannels(encoder, gear_ratio)
        self._velocity = VelocityChannels(velocity, encoder, gear_ratio)
        if self._encoder.period != self._velocity.period:
            raise ValueError(
                f"velocity.sample_period = {self._velocity.period} s must equal "
                f"encoder.sample_period = {self._encoder.period} s (read together)"
            )
        self.period = self._encoder.period
        self.kappa = self._encoder.kappa
        n = ENCODER_CHANNELS
        self._theta = self.DeclareVectorInputPort("theta", n)
        self._macro_sensors = self.DeclareDiscreteState(MACRO_SENSORS.size)
        self._micro_sensors = self.DeclareDiscreteState(MICRO_SENSORS.size)
        self._encoder_groups = tuple(
            self.DeclareDiscreteState(size) for size in (n, n, n, n, ENCODER_INTERNAL.size)
        )
        self._velocity_groups = tuple(
            self.DeclareDiscreteState(size) for size in (n, n, n, VELOCITY_INTERNAL.size)
        )
        self.DeclareStateOutputPort("macro_sensors", self._macro_sensors)
        self.DeclareStateOutputPort("micro_sensors", self._micro_sensors)
        for name, group in zip(
            ("counts", "theta_measured", "homed", "encoder_valid"),
            self._encoder_groups[:4],
            strict=True,
        ):
            self.DeclareStateOutputPort(name, group)
        for name, group in zip(
            ("theta_dot", "mode", "velocity_valid"), self._velocity_groups[:3], strict=True
        ):
            self.DeclareStateOutputPort(name, group)
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)

    def _sample(self, context: Context, state: DiscreteValues, first: bool) -> None:
        t = context.get_time()
        theta = self._theta.Eval(context)
        encoder = [state.get_mutable_value(group) for group in self._encoder_groups]
        velocity = [state.get_mutable_value(group) for group in self._velocity_groups]
        self._encoder.sample(t, theta, first, *encoder)
        if first:
            self._velocity.initialize(t, theta, *velocity)
        else:
            self._velocity.read(t, theta, *velocity)
        sensor_messages(
            encoder[1],
            velocity[0],
            state.get_mutable_value(self._macro_sensors),
            state.get_mutable_value(self._micro_sensors),
        )

    def _initialize(self, context: Context, state: DiscreteValues) -> None:
        self._sample(context, state, first=True)

    def _update(self, context: Context, state: DiscreteValues) -> None:
        self._sample(context, state, first=False)
