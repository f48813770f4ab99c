"""The micro's impedance control law (paper §3.0 with the §1.2 dynamics), as the kernels of
Figure 11's two rate groups.

Target behaviour of the tool tip X_R = x_a + R x_i in the world W (R = R_WM, x_a the origin of
the micro frame M, x_i the micro tip in M):

    F_ext = M_s (X_R'' - X_0'') + C_s (X_R' - X_0') + K_s (X_R - X_0)              [N]

with per-axis (diagonal) M_s [kg], C_s [N*s/m], K_s [N/m]. The law solves for the desired tool
acceleration and maps it into the micro's joints:

    X_R'  = x_a' + w x (R x_i) + R J theta'                              (w = omega_WM in W)
    X_R''* = X_0'' + M_s^-1 (F_ext - C_s (X_R' - X_0') - K_s (X_R - X_0)),   F_ext = R F_tip
    x_i''* = R^T (X_R''* - x_a'') - omega' x x_i - omega x (omega x x_i) - 2 omega x x_i'
    theta''* = J^-1 (x_i''* - J' theta')                     (omega = R^T w, x_i' = J theta')
    tau = M(theta) theta''* + J^T (M_T J' theta' - F_tip) + D_F theta'
          + K_F theta - J^T M_T R^T g + tau_base                                    [N*m]

(``mm_drake.dynamics.micro_dynamics``: M(theta) = J^T M_T J + I, the base-motion torque
tau_base of §1.2; F_tip = f[0:3] of the strain gauges, the force ON the tip in M).

* ``position_group`` (the slower rate): theta, J, J^-1 (cofactors, refused when
  |det J| < SINGULAR_DETERMINANT), M(theta) and the static torque K_F theta - J^T M_T R^T g,
  written as a POSITION_GROUP vector.
* ``force_group`` (the fastest rate): the gain filter, the validity checks, x_i and J' theta'
  from the kinematics, the law above with the held position group, tau and the estimates; under
  a sensor or model fault tau is the safe torque K_F theta - J^T M_T R^T g of the held position
  group (gravity and flex-spring compensation only). An invalid force channel degrades its
  axis only: F_tip takes zero there (that axis follows the target impedance without force
  feedback) and the force fault is raised.

Gains: g <- g + alpha (g_in - g), alpha = 1 - exp(-h / T), so a gain step changes tau
gradually; gains that are not all finite and > 0 are ignored (the filter heads for the last
valid gains) and raise the "gains" fault.
"""

from __future__ import annotations

import numpy as np

from mm_drake.dynamics.linalg3 import cross3, inverse3, mat_t_vec3, mat_vec3
from mm_drake.dynamics.micro_dynamics import (
    base_motion_torque,
    joint_torque,
    mass_matrix,
    static_torque,
)
from mm_drake.dynamics.rotation import ROTATION_TOLERANCE, rotation_check
from mm_drake.jit import kernel
from mm_drake.kinematics.micro_kinds import jacobian, tip_rates
from mm_drake.layouts import (
    FORCE_READING_F,
    FORCE_READING_F_VALID,
    IMPEDANCE_CONFIG_ALPHA,
    IMPEDANCE_CONFIG_BASE_MOTION_TERMS,
    IMPEDANCE_CONFIG_GEOMETRY,
    IMPEDANCE_CONFIG_KIND,
    IMPEDANCE_CONFIG_MODEL,
    IMPEDANCE_CONFIG_PASSES,
    IMPEDANCE_FAULT_FORCE,
    IMPEDANCE_FAULT_GAINS,
    IMPEDANCE_FAULT_MODEL,
    IMPEDANCE_FAULT_SENSOR,
    IMPEDANCE_FAULT_SIZE,
    MACRO_STATE_OMEGA_WM,
    MACRO_STATE_OMEGADOT_WM,
    MACRO_STATE_R_WM,
    MACRO_STATE_SIZE,
    MACRO_STATE_X_A,
    MACRO_STATE_XD_A,
    MACRO_STATE_XDD_A,
    MICRO_GEOMETRY_SIZE,
    MICRO_MODEL_SIZE,
    MICRO_SENSORS_THETA,
    MICRO_SENSORS_THETA_DOT,
    PLANNER_TARGETS_MS,
    PLANNER_TARGETS_X_EQ,
    PLANNER_TARGETS_XD_EQ,
    PLANNER_TARGETS_XDD_EQ,
    POSITION_GROUP_FAULT,
    POSITION_GROUP_J,
    POSITION_GROUP_J_INV,
    POSITION_GROUP_MASS_MATRIX,
    POSITION_GROUP_TAU_STATIC,
    POSITION_GROUP_THETA,
)

SINGULAR_DETERMINANT = 1e-12
"""|det J| [m^3/rad^3] below which the position group refuses J (the workspace's smallest is
about 1e-6 at the default geometry)."""


@kernel
def position_terms(model, theta, J, R, out) -> bool:
    """Writes theta, J, J^-1, M(theta) and K_F theta - J^T M_T R^T g into the POSITION_GROUP
    vector ``out`` (fault 0) and returns True; False (``out`` untouched) if J is singular."""
    J_inv = np.empty_like(J)
    if not inverse3(J, SINGULAR_DETERMINANT, J_inv):
        return False
    for k in range(3):
        out[POSITION_GROUP_THETA + k] = theta[k]
    for k in range(9):
        out[POSITION_GROUP_J + k] = J[k]
        out[POSITION_GROUP_J_INV + k] = J_inv[k]
    mass_matrix(model, J, out[POSITION_GROUP_MASS_MATRIX : POSITION_GROUP_MASS_MATRIX + 9])
    static_torque(
        model, theta, J, R, out[POSITION_GROUP_TAU_STATIC : POSITION_GROUP_TAU_STATIC + 3]
    )
    out[POSITION_GROUP_FAULT] = 0.0
    return True


@kernel
def position_group(config, sensors, macro_state, out) -> bool:
    """One update of the position group from the micro_sensors and macro_state vectors into the
    POSITION_GROUP vector ``out`` (which holds the last update), with the kinematics kind and
    passes, the geometry and the model of the IMPEDANCE_CONFIG vector ``config``. A non-finite
    theta, an R_WM that is not a rotation, an unsolvable or singular J leave ``out`` held with
    its fault entry 1.0 and return False."""
    kind = int(config[IMPEDANCE_CONFIG_KIND])
    passes = int(config[IMPEDANCE_CONFIG_PASSES])
    geometry = config[IMPEDANCE_CONFIG_GEOMETRY : IMPEDANCE_CONFIG_GEOMETRY + MICRO_GEOMETRY_SIZE]
    model = config[IMPEDANCE_CONFIG_MODEL : IMPEDANCE_CONFIG_MODEL + MICRO_MODEL_SIZE]
    theta = sensors[MICRO_SENSORS_THETA : MICRO_SENSORS_THETA + 3]
    R = np.empty_like(macro_state[0:9])
    J = np.empty_like(R)
    tip = np.empty_like(theta)
    ok = np.isfinite(theta[0]) and np.isfinite(theta[1]) and np.isfinite(theta[2])
    ok = ok and rotation_check(
        macro_state[MACRO_STATE_R_WM : MACRO_STATE_R_WM + 9], ROTATION_TOLERANCE, R
    )
    ok = ok and jacobian(kind, geometry, theta, passes, tip, J)
    ok = ok and position_terms(model, theta, J, R, out)
    if not ok:
        out[POSITION_GROUP_FAULT] = 1.0
    return ok


@kernel
def gain_alpha(force_period, gain_time_constant):
    """alpha = 1 - exp(-h / T) of the gain filter."""
    return 1.0 - np.exp(-force_period / gain_time_constant)


@kernel
def requested_gains(targets, out) -> bool:
    """Copies M_s, C_s, K_s of the PLANNER_TARGETS vector to ``out`` (9) if every one is finite
    and > 0, and returns whether it did."""
    for k in range(9):
        value = targets[PLANNER_TARGETS_MS + k]
        if not (value > 0.0 and value < np.inf):
            return False
    for k in range(9):
        out[k] = targets[PLANNER_TARGETS_MS + k]
    return True


@kernel
def impedance_law(
    model,
    base_motion_terms,
    targets,
    gains,
    macro_state,
    R,
    f_tip,
    x_i,
    jdot_theta_dot,
    theta_dot,
    position,
    tau,
    X_R,
) -> None:
    """The law of the module docstring: tau [N*m] and the tool tip X_R [m, W] from the
    targets (X_0, X_0', X_0'' of PLANNER_TARGETS), the filtered ``gains`` (M_s, C_s, K_s), the
    macro_state vector with its checked rotation ``R`` (9), F_tip (3, M), the tip x_i and
    J' theta' from the kinematics, theta' and the held POSITION_GROUP vector."""
    J = position[POSITION_GROUP_J : POSITION_GROUP_J + 9]
    J_inv = position[POSITION_GROUP_J_INV : POSITION_GROUP_J_INV + 9]
    xd_a = macro_state[MACRO_STATE_XD_A : MACRO_STATE_XD_A + 3]
    xdd_a = macro_state[MACRO_STATE_XDD_A : MACRO_STATE_XDD_A + 3]
    w = macro_state[MACRO_STATE_OMEGA_WM : MACRO_STATE_OMEGA_WM + 3]
    alpha = macro_state[MACRO_STATE_OMEGADOT_WM : MACRO_STATE_OMEGADOT_WM + 3]
    xd_i = np.empty_like(tau)
    mat_vec3(J, theta_dot, xd_i)
    p_WR = np.empty_like(tau)
    mat_vec3(R, x_i, p_WR)
    w_x_p = np.empty_like(tau)
    cross3(w, p_WR, w_x_p)
    R_xd_i = np.empty_like(tau)
    mat_vec3(R, xd_i, R_xd_i)
    F_ext = np.empty_like(tau)
    mat_vec3(R, f_tip, F_ext)
    relative_ddot = np.empty_like(tau)  # X_R''* - x_a''
    for k in range(3):
        X_R[k] = macro_state[MACRO_STATE_X_A + k] + p_WR[k]
        X_R_dot = xd_a[k] + w_x_p[k] + R_xd_i[k]
        relative_ddot[k] = (
            targets[PLANNER_TARGETS_XDD_EQ + k]
            + (
                F_ext[k]
                - gains[3 + k] * (X_R_dot - targets[PLANNER_TARGETS_XD_EQ + k])
                - gains[6 + k] * (X_R[k] - targets[PLANNER_TARGETS_X_EQ + k])
            )
            / gains[k]
            - xdd_a[k]
        )
    omega = np.empty_like(tau)
    mat_t_vec3(R, w, omega)
    omega_dot = np.empty_like(tau)
    mat_t_vec3(R, alpha, omega_dot)
    a_rel = np.empty_like(tau)
    mat_t_vec3(R, relative_ddot, a_rel)
    a_rot = np.empty_like(tau)
    cross3(omega_dot, x_i, a_rot)
    whirl = np.empty_like(tau)
    cross3(omega, x_i, whirl)
    a_cen = np.empty_like(tau)
    cross3(omega, whirl, a_cen)
    a_cor = np.empty_like(tau)
    cross3(omega, xd_i, a_cor)
    xdd_i = np.empty_like(tau)
    for k in range(3):
        xdd_i[k] = a_rel[k] - a_rot[k] - a_cen[k] - 2.0 * a_cor[k] - jdot_theta_dot[k]
    theta_ddot = np.empty_like(tau)
    mat_vec3(J_inv, xdd_i, theta_ddot)
    joint_torque(
        model,
        position[POSITION_GROUP_MASS_MATRIX : POSITION_GROUP_MASS_MATRIX + 9],
        J,
        theta_dot,
        theta_ddot,
        jdot_theta_dot,
        position[POSITION_GROUP_TAU_STATIC : POSITION_GROUP_TAU_STATIC + 3],
        f_tip,
        tau,
    )
    if base_motion_terms:
        moving = False
        for k in range(3):
            moving = moving or xdd_a[k] != 0.0 or w[k] != 0.0 or alpha[k] != 0.0
        if moving:
            base = np.empty_like(tau)
            base_motion_torque(model, x_i, xd_i, J, R, w, alpha, xdd_a, base)
            for k in range(3):
                tau[k] = tau[k] + base[k]


@kernel
def force_group(
    config,
    targets,
    sensors,
    reading,
    macro_state,
    position,
    tau,
    x_i,
    X_R,
    gains,
    gains_target,
    fault,
) -> bool:
    """One update of the force group. Constants: the IMPEDANCE_CONFIG vector ``config`` (the
    kinematics, the base-motion switch, ``alpha`` of the gain filter, geometry and model).
    Inputs: the PLANNER_TARGETS, MICRO_SENSORS, FORCE_READING, MACRO_STATE and POSITION_GROUP
    vectors. State, updated in place (each holds its last value on entry): tau (3, N*m), the
    estimates x_i (3, m, M) and X_R (3, m, W), the filtered gains (9) and their target (9),
    fault (4, IMPEDANCE_FAULT). Returns True when no fault but the gains or force fault is
    raised (else tau is the safe torque and the estimates are held); under the force fault the
    invalid force channels are taken as zero."""
    kind = int(config[IMPEDANCE_CONFIG_KIND])
    passes = int(config[IMPEDANCE_CONFIG_PASSES])
    base_motion_terms = config[IMPEDANCE_CONFIG_BASE_MOTION_TERMS] != 0.0
    alpha = float(config[IMPEDANCE_CONFIG_ALPHA])
    geometry = config[IMPEDANCE_CONFIG_GEOMETRY : IMPEDANCE_CONFIG_GEOMETRY + MICRO_GEOMETRY_SIZE]
    model = config[IMPEDANCE_CONFIG_MODEL : IMPEDANCE_CONFIG_MODEL + MICRO_MODEL_SIZE]
    for k in range(IMPEDANCE_FAULT_SIZE):
        fault[k] = 0.0
    if not requested_gains(targets, gains_target):
        fault[IMPEDANCE_FAULT_GAINS] = 1.0
    for k in range(9):
        gains[k] = gains[k] + alpha * (gains_target[k] - gains[k])

    R = np.empty_like(macro_state[0:9])
    finite = rotation_check(
        macro_state[MACRO_STATE_R_WM : MACRO_STATE_R_WM + 9], ROTATION_TOLERANCE, R
    )
    for k in range(MACRO_STATE_SIZE):
        finite = finite and np.isfinite(macro_state[k])
    for k in range(9):
        finite = finite and np.isfinite(targets[PLANNER_TARGETS_X_EQ + k])
    for k in range(6):
        finite = finite and np.isfinite(sensors[MICRO_SENSORS_THETA + k])
    if not finite:
        fault[IMPEDANCE_FAULT_SENSOR] = 1.0
    # A force channel that is invalid (or not finite) degrades its axis only: its force is
    # taken as zero, so that axis of the tip follows the target impedance without force
    # feedback, and the force fault is raised; the other axes keep their readings.
    f_tip = np.empty_like(tau)
    for k in range(3):
        force = reading[FORCE_READING_F + k]
        if np.isfinite(force) and reading[FORCE_READING_F_VALID + k] > 0.5:
            f_tip[k] = force
        else:
            f_tip[k] = 0.0
            fault[IMPEDANCE_FAULT_FORCE] = 1.0
    if position[POSITION_GROUP_FAULT] > 0.0:
        fault[IMPEDANCE_FAULT_MODEL] = 1.0

    ok = fault[IMPEDANCE_FAULT_SENSOR] == 0.0 and fault[IMPEDANCE_FAULT_MODEL] == 0.0
    if ok:
        theta = sensors[MICRO_SENSORS_THETA : MICRO_SENSORS_THETA + 3]
        theta_dot = sensors[MICRO_SENSORS_THETA_DOT : MICRO_SENSORS_THETA_DOT + 3]
        tip = np.empty_like(tau)
        tip_dot = np.empty_like(tau)
        jdot_theta_dot = np.empty_like(tau)
        ok = tip_rates(kind, geometry, theta, theta_dot, passes, tip, tip_dot, jdot_theta_dot)
        if ok:
            tau_law = np.empty_like(tau)
            X_R_law = np.empty_like(tau)
            impedance_law(
                model,
                base_motion_terms,
                targets,
                gains,
                macro_state,
                R,
                f_tip,
                tip,
                jdot_theta_dot,
                theta_dot,
                position,
                tau_law,
                X_R_law,
            )
            for k in range(3):
                ok = ok and np.isfinite(tau_law[k])
            if ok:
                for k in range(3):
                    tau[k] = tau_law[k]
                    x_i[k] = tip[k]
                    X_R[k] = X_R_law[k]
                return True
        fault[IMPEDANCE_FAULT_MODEL] = 1.0
    for k in range(3):
        tau[k] = position[POSITION_GROUP_TAU_STATIC + k]
    return False
