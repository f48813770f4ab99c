"""A macro-only force controller: explicit force control of the contact normal through the
macro's IK, its joint servos and its gears, the micro locked (the bandwidth study's
comparison)."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

from mm_drake.jit import kernel
from mm_drake.layouts import (
    FORCE_READING_F,
    FORCE_READING_SIZE,
    MACRO_FORCE_CONSTANTS,
    MACRO_FORCE_CONSTANTS_GAIN,
    MACRO_FORCE_CONSTANTS_PERIOD,
    MACRO_FORCE_CONSTANTS_X_A0,
    MACRO_FORCE_CONSTANTS_X_EQ0,
    MACRO_FORCE_CONSTANTS_Z_MAX,
    MACRO_STATE_R_WM,
    MACRO_STATE_SIZE,
    MACRO_TARGET,
    MACRO_TARGET_X_AD,
    MACRO_TARGET_XD_AD,
    PLANNER_TARGETS_KS,
    PLANNER_TARGETS_SIZE,
    PLANNER_TARGETS_X_EQ,
    PLANNER_TARGETS_XD_EQ,
)


@kernel
def macro_force_tick(constants, targets, f_desired, force_reading, macro_state, o_d, z, out):
    """One tick of :class:`MacroForceController` (its equations). ``z`` (1) is the integral
    state [m], updated in place; ``out`` (MACRO_TARGET) written. Returns True (z and out
    held) on a non-finite input."""
    for k in range(3):
        if not (np.isfinite(force_reading[FORCE_READING_F + k]) and np.isfinite(o_d[k])):
            return True
    norm = np.sqrt(o_d[0] ** 2 + o_d[1] ** 2 + o_d[2] ** 2)
    if not norm > 0.0:
        return True
    desired = 0.0
    measured = 0.0
    stiffness = 0.0
    for i in range(3):
        n_i = -o_d[i] / norm
        desired += n_i * f_desired[i]
        f_w = 0.0
        for j in range(3):
            f_w += macro_state[MACRO_STATE_R_WM + 3 * i + j] * force_reading[FORCE_READING_F + j]
        measured += n_i * f_w
        stiffness += n_i * n_i * targets[PLANNER_TARGETS_KS + i]
    if desired > 0.0:
        bound = constants[MACRO_FORCE_CONSTANTS_Z_MAX]
        value = z[0] + constants[MACRO_FORCE_CONSTANTS_PERIOD] * constants[
            MACRO_FORCE_CONSTANTS_GAIN
        ] * (desired - measured)
        z[0] = -bound if value < -bound else (bound if value > bound else value)
    spring = desired / stiffness if stiffness > 0.0 else 0.0
    for i in range(3):
        n_i = -o_d[i] / norm
        out[MACRO_TARGET_X_AD + i] = (
            constants[MACRO_FORCE_CONSTANTS_X_A0 + i]
            + targets[PLANNER_TARGETS_X_EQ + i]
            - constants[MACRO_FORCE_CONSTANTS_X_EQ0 + i]
            + n_i * (spring - z[0])
        )
        out[MACRO_TARGET_XD_AD + i] = targets[PLANNER_TARGETS_XD_EQ + i]
    return False


class MacroForceController(LeafSystem):
    """Explicit force control with the macro alone (position-based, the way a position-
    controlled arm does force control): it stands in for the macro trajectory generator, so
    its x_ad goes through the macro IK, the joint servos (8 Hz PID) and the gears.

    Every ``period`` T, with n = -o_d / |o_d| (the surface normal), F_d = n . f_desired,
    F = n . R_WM f (the strain gauges' force turned into W), K_n = n^T diag(K_s) n:
      z_k+1 = clip(z_k + T k_f (F_d - F), -z_max, z_max)     (only while F_d > 0)   [m]
      x_ad = x_a0 + (X_0(t) - X_0(0)) + n (F_d / K_n - z),   xd_ad = X_0'(t)         [m, m/s]
    i.e. the planner's equilibrium path (which already holds the contact model's F_d / k_e of
    penetration) without the impedance spring's F_d / K_s (the micro is locked, there is no
    spring), as a feed-forward, plus an integral force loop along n. The loop's open-loop
    gain is k_f k_e G(s) / s (k_e the contact stiffness, G the servoed macro's tip response),
    so its crossover is w_c = k_f k_e: the study picks w_c for a phase margin on G (see
    ``mm_drake.studies.bandwidth``).

    Input ports: targets (PLANNER_TARGETS), f_desired (3), o_d (3), force_reading
    (FORCE_READING), macro_state (MACRO_STATE). Output ports: macro_target (6, MACRO_TARGET),
    xdd_ad (3, zero: no acceleration feed-forward).
    """

    def __init__(
        self, x_a0: np.ndarray, x_eq0: np.ndarray, gain: float, period: float, z_max: float = 0.02
    ) -> None:
        super().__init__()
        self.gain, self.period = gain, period
        self.constants = MACRO_FORCE_CONSTANTS.pack(
            x_a0=x_a0, x_eq0=x_eq0, gain=gain, period=period, z_max=z_max
        )
        self._inputs = {
            name: self.DeclareVectorInputPort(name, size)
            for name, size in (
                ("targets", PLANNER_TARGETS_SIZE),
                ("f_desired", 3),
                ("force_reading", FORCE_READING_SIZE),
                ("macro_state", MACRO_STATE_SIZE),
                ("o_d", 3),
            )
        }
        self._z = self.DeclareDiscreteState(1)
        self._target = self.DeclareDiscreteState(
            BasicVector(MACRO_TARGET.pack(x_ad=np.asarray(x_a0, dtype=float)))
        )
        self.DeclareStateOutputPort("macro_target", self._target)
        self.DeclareVectorOutputPort(
            "xdd_ad", 3, lambda context, out: out.SetZero(), {self.nothing_ticket()}
        )
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)

    def _update(self, context: Context, state: DiscreteValues) -> None:
        inputs = [port.Eval(context) for port in self._inputs.values()]
        macro_force_tick(
            self.constants,
            *inputs,
            state.get_mutable_value(self._z),
            state.get_mutable_value(self._target),
        )
