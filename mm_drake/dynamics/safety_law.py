"""The safety monitor's law (``mm_drake.systems.safety_monitor``), its D/A gate and the planner's
retreat, as kernels. See docs/safety.md for the reactions and their reasons.

Modes (the monitor's ``mode`` output), each with what the diagram does:

    MODE_RUN      0  the task runs
    MODE_HOLD     1  the macro holds: its servos hold the last joint target of run (q_d, with
                     q_d' = 0) on the channels they can see, and each macro D/A channel whose
                     encoder or velocity is invalid holds its last command of run; the micro
                     retreats (X_0 out along the surface normal)
    MODE_RETREAT  2  the micro retreats; the macro runs
    MODE_STOP     3  the micro's D/A channels are zero (amplifiers off: the flex bearings hold
                     the arms), the macro holds as in hold; latched to the end

The brake command (memory ``brake``, the monitor's ``brake`` output) to the macro's holding
brakes: in hold, on each macro joint whose channel is blind; in stop, on all five (kept to
the end, as stop is latched); off otherwise, so a hold that clears releases them.

Severity (for combining faults): run < retreat < hold < stop. A mode other than stop returns
to run once every fault has been absent ``clear_time``; the planner then brings X_0 back into
the surface at ``reapproach_speed`` (``retreat_update``), so force control resumes through a
ramp from zero force.

Reasons (the ``reason`` output; ``source`` is the channel it concerns, -1 for none: the
position/velocity or D/A channel 0-7 for encoders, velocity and micro arms, the gauge channel
0-4 for gauges):

    REASON_NONE            0  no fault
    REASON_FORCE_LIMIT     1  |f| above ``force_limit`` (the payload)          -> retreat
    REASON_FORCE_RELATIVE  2  |f| above force_ratio |F_des|                    -> retreat
    REASON_CONTACT_LOST    3  |f| below contact_lost_fraction |F_des| for contact_lost_time
                              after the contact was made, while the plan asks for force -> retreat
    REASON_GAUGE_NEEDED    4  a gauge channel the normal force needs is invalid -> retreat
    REASON_GAUGE_DEGRADED  5  another gauge channel is invalid: its axis is degraded (the force
                              group takes its force as zero), the task runs    -> run
    REASON_MACRO_ENCODER   6  a macro encoder channel is invalid               -> hold
    REASON_MACRO_VELOCITY  7  a macro velocity channel is invalid              -> hold
    REASON_MICRO_ENCODER   8  a micro encoder channel is invalid               -> stop
    REASON_MICRO_VELOCITY  9  a micro velocity channel is invalid              -> stop
    REASON_MICRO_STUCK    10  a micro arm's momentum residual (``momentum_observer``: the torque
                              its motion shows minus the one commanded) is large on that arm
                              alone (its D/A stuck or its amplifier dead)      -> stop
    REASON_FORCE_RESIDUAL 11  that residual, in the pattern J^T e_k of a needed force channel k:
                              the reading of k is wrong (a drift) or the arm it loads does not
                              follow its command; the two look the same       -> stop

While the measured force is above its limit the micro's command is its safe torque
K_F theta - J^T M_T R^T g (gravity and flex-spring compensation only: the tip pushes on
nothing) from the D/A write after the reading on, until the retreated X_0 takes the force away.
"""

from __future__ import annotations

import numpy as np

from mm_drake.dynamics.linalg3 import mat_t_vec3, mat_vec3
from mm_drake.dynamics.micro_dynamics import base_motion_torque, static_torque
from mm_drake.dynamics.rotation import ROTATION_TOLERANCE, rotation_check
from mm_drake.jit import kernel
from mm_drake.layouts import (
    FORCE_READING_F,
    FORCE_READING_F_VALID,
    JOINT_TARGET_Q_D,
    JOINT_TARGET_QD_D,
    MACRO_GATE_CLOSED,
    MACRO_GATE_VALUE,
    MACRO_STATE_OMEGA_WM,
    MACRO_STATE_OMEGADOT_WM,
    MACRO_STATE_R_WM,
    MACRO_STATE_SIZE,
    MACRO_STATE_XDD_A,
    MICRO_GATE_CLOSED,
    MICRO_GATE_VALUE,
    MICRO_MODEL_DAMPING,
    MICRO_MODEL_SIZE,
    MICRO_SENSORS_THETA,
    MICRO_SENSORS_THETA_DOT,
    PLANNER_TARGETS_CS,
    PLANNER_TARGETS_KS,
    PLANNER_TARGETS_MS,
    POSITION_GROUP_FAULT,
    POSITION_GROUP_J,
    POSITION_GROUP_MASS_MATRIX,
    POSITION_GROUP_TAU_STATIC,
    POSITION_GROUP_THETA,
    RETREAT_STATE_OFFSET,
    RETREAT_STATE_RATE,
    SAFETY_CONFIG_CLEAR_TIME,
    SAFETY_CONFIG_FORCE_LIMIT,
    SAFETY_CONFIG_FORCE_NOMINAL,
    SAFETY_CONFIG_FORCE_RELATIVE,
    SAFETY_CONFIG_LOST_FRACTION,
    SAFETY_CONFIG_LOST_TIME,
    SAFETY_CONFIG_MODEL,
    SAFETY_CONFIG_NEEDED,
    SAFETY_CONFIG_OBSERVER_GAIN,
    SAFETY_CONFIG_PERIOD,
    SAFETY_CONFIG_STUCK_TIME,
    SAFETY_CONFIG_STUCK_TORQUE,
    SAFETY_MEMORY_BASE_TORQUE,
    SAFETY_MEMORY_BRAKE,
    SAFETY_MEMORY_CLEAR_TIMER,
    SAFETY_MEMORY_CONTACT_MADE,
    SAFETY_MEMORY_DAMPING_FILTER,
    SAFETY_MEMORY_DAMPING_LAST,
    SAFETY_MEMORY_LIMP,
    SAFETY_MEMORY_LOST_TIMER,
    SAFETY_MEMORY_MACRO_BLIND,
    SAFETY_MEMORY_MACRO_TAU,
    SAFETY_MEMORY_MICRO_SAFE_TAU,
    SAFETY_MEMORY_MODE,
    SAFETY_MEMORY_MOMENTUM_INTEGRAL,
    SAFETY_MEMORY_OBSERVER_TAU,
    SAFETY_MEMORY_OBSERVER_TIME,
    SAFETY_MEMORY_POSITION_MOMENTUM,
    SAFETY_MEMORY_Q_D,
    SAFETY_MEMORY_REASON,
    SAFETY_MEMORY_RESIDUAL,
    SAFETY_MEMORY_SOURCE,
    SAFETY_MEMORY_STUCK_TIMER,
    SAFETY_MEMORY_TORQUE_FILTER,
    SAFETY_MEMORY_TORQUE_LAST,
    SERVO_GATE_CLOSED,
    SERVO_GATE_VALUE,
)

MODE_RUN, MODE_HOLD, MODE_RETREAT, MODE_STOP = 0, 1, 2, 3
MODE_NAMES = ("run", "hold", "retreat", "stop")
"""The modes by code (summary.json ``safety.final_mode`` and event reactions use these names)."""
(
    REASON_NONE,
    REASON_FORCE_LIMIT,
    REASON_FORCE_RELATIVE,
    REASON_CONTACT_LOST,
    REASON_GAUGE_NEEDED,
    REASON_GAUGE_DEGRADED,
    REASON_MACRO_ENCODER,
    REASON_MACRO_VELOCITY,
    REASON_MICRO_ENCODER,
    REASON_MICRO_VELOCITY,
    REASON_MICRO_STUCK,
    REASON_FORCE_RESIDUAL,
) = range(12)
REASON_NAMES = (
    "none",
    "force_limit",
    "force_relative",
    "contact_lost",
    "gauge_needed",
    "gauge_degraded",
    "macro_encoder",
    "macro_velocity",
    "micro_encoder",
    "micro_velocity",
    "micro_stuck",
    "force_residual",
)
"""The reasons by code (summary.json event kinds)."""
FORCE_PATTERN_COSINE = 0.9
"""|cos| between a micro residual and a needed force channel's column J^T e_k above which the
residual is named a force residual (a wrong reading of k looks like it) instead of a stuck arm:
assumption, an actuator fault on another arm is orthogonal to J^T e_k up to the micro's
coupling (|cos| ~ 0.01 at the centre)."""
OBSERVER_SETTLE_TIME = 0.15
"""Time after the momentum observer's (re)start before its residual is judged, s: assumption,
at the start of a run the arms settle under gravity and the flex springs from rest (the
observer starts as if they were at rest under the torque sent): a residual of 0.033-0.040 N*m
in the first 25 ms, 0.014-0.019 N*m at 0.10-0.125 s, below 0.009 N*m from 0.15 s on the
nominal runs (docs/safety.md)."""
POSITION_AGE_ANGLE = 0.01
"""Largest |theta - theta_pg| [rad] of any arm (theta this tick's encoder reading, theta_pg the
one the position group's message was computed at) at which the momentum observer judges: its
M, J and the base motion are the position group's and the macro state's, and a stale J turns
the gauge force and gravity (~10 N each) into a torque error of about |dJ/dtheta| |F| per rad.
Measured: a unit stall of 0.1 s that leaves the message 0.045 rad behind (arm 1 at 0.45 rad/s)
gave a residual of 0.024 N*m, ~0.5 N*m/rad, so at 0.01 rad about 0.005 N*m, a quarter of
``stuck_torque``; nominal runs stay below 0.003 rad (docs/faults.md). Beyond it the observer
restarts (the model, not the arm, is in doubt) and judges again OBSERVER_SETTLE_TIME after the
message has caught up."""
MACRO_CHANNELS = 5
"""Channels 0-4 of the position/velocity unit and the D/A are the macro's, 5-7 the micro's."""


@kernel
def severity(mode) -> int:
    """Rank of a mode for combining faults: run 0, retreat 1, hold 2, stop 3."""
    if mode == MODE_RETREAT:
        return 1
    if mode == MODE_HOLD:
        return 2
    if mode == MODE_STOP:
        return 3
    return 0


@kernel
def momentum_observer(
    config, micro_sensors, position, macro_state, x_i, f_tip, valid, sent, memory
):
    """One tick of the micro's generalized-momentum residual observer (De Luca & Mattone), in
    a second-order form that reads the arms' motion from the encoders' positions; returns
    (arm, channel): the arm (0-2) whose residual is large alone, else -1, and the needed force
    channel (0-2) whose J^T pattern that residual matches, else -1.

    The micro's dynamics (``micro_dynamics``) in its momentum p = M(theta) theta':

        p' = tau + J^T F_tip - D_F theta' - tau_static(theta) - tau_base + J'^T M_T J theta' + d

    with tau_static = K_F theta - J^T M_T R^T g (``micro_dynamics.static_torque``, from this
    tick's theta, the position group's J and the macro state's R_WM), tau_base the torque of
    the base's motion (``micro_dynamics.base_motion_torque``: J^T M_T R^T a_o, the arms'
    coupling I A omega' and the rotation terms, from the macro state estimate, the force
    group's tip estimate x_i and J theta') and d the torque the model does not explain: zero
    for an arm that follows its command, tau_applied - tau_sent for a stuck D/A or a dead
    amplifier. J'^T M_T J theta' (second order in theta', below 1e-4 N*m on the tasks) is
    left out. With u = tau + J^T F - tau_static - tau_base and p = M theta' = (M theta)'
    (M' theta, with theta a few mrad from the centre, is below 1e-6 N*m*s), the residual

        r = K_o^2 / (s + K_o)^2 [ (M theta)'' + D_F theta' - u ]  =  K_o^2 / (s + K_o)^2 d

    is a second-order low-pass estimate of d (bandwidth K_o [1/s], 63 % of a step at
    2.15 / K_o) that needs neither an acceleration nor the velocity unit's theta': it is built
    from the encoders' theta (exact to one count), as a cascade of two first-order stages,

        p~ = K_o / (s + K_o) [ (M theta)' + D_F theta ]      (momentum from the positions)
        r  = K_o (p~ - int (u_f + r) dt),  u_f = K_o / (s + K_o) u,

    so r' = K_o (K_o / (s + K_o) d - r). The velocity unit's timer mode at an arm nearly at
    rest reads theta' in steps of up to 2 rad/s for a ms (one count after a long period);
    through p = M theta' that was a residual of up to 0.45 N*m; through the positions one count
    (2 pi / 40000 rad) is at most K_o^2 M_ii 2 pi / 40000 (3.6e-3 N*m at K_o = 100).
    Discrete form at the monitor's period h (the torque sent on the last tick held over the
    interval), each low-pass x += K_o h (input - x).

    An arm is reported when |r_i| stays above ``stuck_torque`` for ``stuck_time`` while the
    other two arms' residuals stay below half of it. A wrong force reading F_meas = F + e
    shows as r = -J^T e (the pattern of J^T), an actuator fault as r = d e_i on its own arm.
    Where a needed channel k's column J^T e_k points along one arm (|cos(r, J^T e_k)| >
    FORCE_PATTERN_COSINE; near the micro's centre J^T e_z loads arm 3 alone) the two cannot be
    told apart, and the channel is returned with the arm. The observer restarts (its filters
    set to the present values, r = 0) while a force channel is invalid, the position group's
    message is not there (its fault flag, or M = 0 before its first message) or left behind
    the motion (an arm more than POSITION_AGE_ANGLE from the theta it was computed at), or the
    macro state or x_i is not finite or R_WM not a rotation (``safety_update`` also passes
    ``valid`` False while a macro encoder or velocity channel is invalid: the macro state
    estimate is then wrong), and judges only OBSERVER_SETTLE_TIME after.

    Args: config SAFETY_CONFIG (its MICRO_MODEL); micro_sensors MICRO_SENSORS; position
    POSITION_GROUP (M, J); macro_state MACRO_STATE (R_WM, the base's motion); x_i (3) the
    force group's tip estimate in M [m]; f_tip (3) the force reading in M [N]; valid whether
    every force channel (and every macro channel) is valid; sent (3) the torque going to the
    micro's D/A this tick [N*m]; memory SAFETY_MEMORY (its observer fields and stuck timers
    updated in place).
    """
    h = config[SAFETY_CONFIG_PERIOD]
    gain = config[SAFETY_CONFIG_OBSERVER_GAIN]
    threshold = config[SAFETY_CONFIG_STUCK_TORQUE]
    model = config[SAFETY_CONFIG_MODEL : SAFETY_CONFIG_MODEL + MICRO_MODEL_SIZE]
    theta = micro_sensors[MICRO_SENSORS_THETA : MICRO_SENSORS_THETA + 3]
    theta_dot = micro_sensors[MICRO_SENSORS_THETA_DOT : MICRO_SENSORS_THETA_DOT + 3]
    J = position[POSITION_GROUP_J : POSITION_GROUP_J + 9]
    # The position group's first message (M, J) arrives after its latency; a message left
    # behind the arms' motion (its unit stalled) is not judged on.
    valid = valid and position[POSITION_GROUP_FAULT] == 0.0
    valid = valid and position[POSITION_GROUP_MASS_MATRIX] > 0.0
    for k in range(3):
        age = abs(theta[k] - position[POSITION_GROUP_THETA + k])
        valid = valid and age <= POSITION_AGE_ANGLE
    for k in range(MACRO_STATE_SIZE):
        valid = valid and np.isfinite(macro_state[k])
    for k in range(3):
        valid = valid and np.isfinite(theta[k]) and np.isfinite(theta_dot[k])
        valid = valid and np.isfinite(x_i[k])
    R = np.empty_like(J)
    valid = valid and rotation_check(
        macro_state[MACRO_STATE_R_WM : MACRO_STATE_R_WM + 9], ROTATION_TOLERANCE, R
    )
    z = np.empty_like(f_tip)  # M theta
    u = np.empty_like(f_tip)  # J^T F - tau_static - tau_base (u without the torque sent)
    base = np.empty_like(f_tip)
    for i in range(3):
        base[i] = 0.0
    if valid:
        static_torque(model, theta, J, R, u)
        tip_dot = np.empty_like(f_tip)
        mat_vec3(J, theta_dot, tip_dot)
        base_motion_torque(
            model,
            x_i,
            tip_dot,
            J,
            R,
            macro_state[MACRO_STATE_OMEGA_WM : MACRO_STATE_OMEGA_WM + 3],
            macro_state[MACRO_STATE_OMEGADOT_WM : MACRO_STATE_OMEGADOT_WM + 3],
            macro_state[MACRO_STATE_XDD_A : MACRO_STATE_XDD_A + 3],
            base,
        )
        mat_vec3(position[POSITION_GROUP_MASS_MATRIX : POSITION_GROUP_MASS_MATRIX + 9], theta, z)
        lever = np.empty_like(f_tip)  # J^T F
        mat_t_vec3(J, f_tip, lever)
        for i in range(3):
            u[i] = lever[i] - u[i] - base[i]
    started = memory[SAFETY_MEMORY_OBSERVER_TIME] > 0.0
    step = gain * h
    for i in range(3):
        integral = SAFETY_MEMORY_MOMENTUM_INTEGRAL + i
        residual = SAFETY_MEMORY_RESIDUAL + i
        tracked = SAFETY_MEMORY_POSITION_MOMENTUM + i
        damped = SAFETY_MEMORY_DAMPING_FILTER + i
        damped_last = SAFETY_MEMORY_DAMPING_LAST + i
        torque = SAFETY_MEMORY_TORQUE_FILTER + i
        torque_last = SAFETY_MEMORY_TORQUE_LAST + i
        damping = model[MICRO_MODEL_DAMPING + i] * theta[i] if valid else 0.0
        if valid and started:
            momentum = gain * (z[i] - memory[tracked])
            memory[tracked] += h * momentum
            memory[damped] += step * (0.5 * (damping + memory[damped_last]) - memory[damped])
            memory[damped_last] = damping
            applied = memory[SAFETY_MEMORY_OBSERVER_TAU + i] + u[i]
            memory[torque] += step * (0.5 * (applied + memory[torque_last]) - memory[torque])
            memory[torque_last] = applied
            memory[integral] += h * (memory[torque] + memory[residual])
            memory[residual] = gain * (momentum + memory[damped] - memory[integral])
        elif valid:
            # (Re)start as if at rest under this tick's torque, held over the next interval.
            memory[tracked] = z[i]
            memory[damped] = damping
            memory[damped_last] = damping
            memory[torque] = sent[i] + u[i]
            memory[torque_last] = sent[i] + u[i]
            memory[integral] = damping
            memory[residual] = 0.0
        else:
            memory[residual] = 0.0
        memory[SAFETY_MEMORY_OBSERVER_TAU + i] = sent[i]
        memory[SAFETY_MEMORY_BASE_TORQUE + i] = base[i]
    memory[SAFETY_MEMORY_OBSERVER_TIME] = memory[SAFETY_MEMORY_OBSERVER_TIME] + h if valid else 0.0
    settled = memory[SAFETY_MEMORY_OBSERVER_TIME] >= OBSERVER_SETTLE_TIME
    arm = -1
    for i in range(3):
        timer = SAFETY_MEMORY_STUCK_TIMER + i
        alone = True
        for k in range(3):
            if k != i and abs(memory[SAFETY_MEMORY_RESIDUAL + k]) >= 0.5 * threshold:
                alone = False
        if settled and alone and abs(memory[SAFETY_MEMORY_RESIDUAL + i]) > threshold:
            memory[timer] += h
        else:
            memory[timer] = 0.0
        if memory[timer] >= config[SAFETY_CONFIG_STUCK_TIME] * (1.0 - 1e-9):
            arm = i
    channel = -1
    if arm >= 0:
        r_norm = 0.0
        for i in range(3):
            r_norm += memory[SAFETY_MEMORY_RESIDUAL + i] ** 2
        for k in range(3):
            if config[SAFETY_CONFIG_NEEDED + k] > 0.5:
                dot = 0.0
                c_norm = 0.0
                for i in range(3):
                    c = position[POSITION_GROUP_J + 3 * k + i]
                    dot += c * memory[SAFETY_MEMORY_RESIDUAL + i]
                    c_norm += c * c
                if dot * dot > FORCE_PATTERN_COSINE**2 * r_norm * c_norm:
                    channel = k
    return arm, channel


@kernel
def safety_update(
    config,
    encoder_valid,
    velocity_valid,
    reading,
    micro_sensors,
    f_desired,
    position,
    macro_state,
    x_i,
    micro_command,
    macro_command,
    joint_target,
    memory,
) -> int:
    """One tick of the monitor; returns the new mode.

    Args (flat float64 arrays):
      config: SAFETY_CONFIG;  encoder_valid, velocity_valid: VALID_FLAGS (8 each);
      reading: FORCE_READING (f in M [N, N*m], f_valid);  micro_sensors: MICRO_SENSORS;
      f_desired (3): the plan's force [N];  position: POSITION_GROUP (M, J, the static torque);
      macro_state: MACRO_STATE, the macro state estimate;  x_i (3): the force group's tip
      estimate in M [m] (the momentum observer's base-motion torque);
      micro_command (3), macro_command (5): the commands arriving at the D/A gate [N*m];
      joint_target: JOINT_TARGET, the macro IK's target arriving at the servos' gate;
      memory: SAFETY_MEMORY, read and updated in place.
    """
    h = config[SAFETY_CONFIG_PERIOD]
    mode = int(memory[SAFETY_MEMORY_MODE])
    for k in range(3):
        memory[SAFETY_MEMORY_MICRO_SAFE_TAU + k] = position[POSITION_GROUP_TAU_STATIC + k]
    if mode == MODE_STOP:
        memory[SAFETY_MEMORY_LIMP] = 0.0
        return mode

    new_mode = MODE_RUN
    reason = REASON_NONE
    source = -1
    # Conditions in increasing severity; a later one of the same or higher rank wins.
    all_valid = True
    f_squared = 0.0
    f_tip = np.empty_like(f_desired)
    for k in range(3):
        f_tip[k] = 0.0
        value = reading[FORCE_READING_F + k]
        valid = reading[FORCE_READING_F_VALID + k] > 0.5 and np.isfinite(value)
        if valid:
            f_tip[k] = value
            f_squared += value * value
        else:
            all_valid = False
            if config[SAFETY_CONFIG_NEEDED + k] > 0.5:
                if severity(new_mode) <= severity(MODE_RETREAT):
                    new_mode, reason, source = MODE_RETREAT, REASON_GAUGE_NEEDED, k
            elif new_mode == MODE_RUN and reason == REASON_NONE:
                reason, source = REASON_GAUGE_DEGRADED, k
    for k in range(3, 5):
        value = reading[FORCE_READING_F + k]
        if not (reading[FORCE_READING_F_VALID + k] > 0.5 and np.isfinite(value)):
            if new_mode == MODE_RUN and reason == REASON_NONE:
                reason, source = REASON_GAUGE_DEGRADED, k
    force = np.sqrt(f_squared)
    nominal = config[SAFETY_CONFIG_FORCE_NOMINAL]
    limp = 0.0
    if force > config[SAFETY_CONFIG_FORCE_RELATIVE]:
        limp = 1.0
        if severity(new_mode) <= severity(MODE_RETREAT):
            new_mode, reason, source = MODE_RETREAT, REASON_FORCE_RELATIVE, -1
    if force > config[SAFETY_CONFIG_FORCE_LIMIT]:
        limp = 1.0
        if severity(new_mode) <= severity(MODE_RETREAT):
            new_mode, reason, source = MODE_RETREAT, REASON_FORCE_LIMIT, -1
    # Contact lost: only in run, once the task's force was reached.
    wanted = np.sqrt(f_desired[0] ** 2 + f_desired[1] ** 2 + f_desired[2] ** 2)
    asks = nominal > 0.0 and wanted >= 0.5 * nominal
    if mode == MODE_RUN and asks and all_valid:
        if force >= 0.5 * nominal:
            memory[SAFETY_MEMORY_CONTACT_MADE] = 1.0
        if memory[SAFETY_MEMORY_CONTACT_MADE] > 0.5 and (
            force < config[SAFETY_CONFIG_LOST_FRACTION] * nominal
        ):
            memory[SAFETY_MEMORY_LOST_TIMER] += h
        else:
            memory[SAFETY_MEMORY_LOST_TIMER] = 0.0
        if memory[SAFETY_MEMORY_LOST_TIMER] >= config[SAFETY_CONFIG_LOST_TIME] * (1.0 - 1e-9):
            if severity(new_mode) <= severity(MODE_RETREAT):
                new_mode, reason, source = MODE_RETREAT, REASON_CONTACT_LOST, -1
    else:
        memory[SAFETY_MEMORY_LOST_TIMER] = 0.0
        if mode != MODE_RUN:
            memory[SAFETY_MEMORY_CONTACT_MADE] = 0.0
    # The macro's sensors.
    for k in range(MACRO_CHANNELS):
        if velocity_valid[k] < 0.5 and severity(new_mode) <= severity(MODE_HOLD):
            new_mode, reason, source = MODE_HOLD, REASON_MACRO_VELOCITY, k
    for k in range(MACRO_CHANNELS):
        if encoder_valid[k] < 0.5 and severity(new_mode) <= severity(MODE_HOLD):
            new_mode, reason, source = MODE_HOLD, REASON_MACRO_ENCODER, k
    # A micro arm that does not follow its command: its momentum residual (the torque its
    # motion shows that the command, the flex bearings, gravity and J^T F do not explain).
    limp_before = memory[SAFETY_MEMORY_LIMP] > 0.5
    sent = np.empty_like(f_tip)
    for i in range(3):
        sent[i] = memory[SAFETY_MEMORY_MICRO_SAFE_TAU + i] if limp_before else micro_command[i]
    # Its model needs the macro state estimate (R_WM, the base's motion): not while a macro
    # channel is blind (its estimate is wrong, and the hold brakes the base).
    seen = all_valid
    for k in range(MACRO_CHANNELS):
        seen = seen and encoder_valid[k] > 0.5 and velocity_valid[k] > 0.5
    arm, channel = momentum_observer(
        config, micro_sensors, position, macro_state, x_i, f_tip, seen, sent, memory
    )
    if channel >= 0:
        new_mode, reason, source = MODE_STOP, REASON_FORCE_RESIDUAL, channel
    elif arm >= 0:
        new_mode, reason, source = MODE_STOP, REASON_MICRO_STUCK, MACRO_CHANNELS + arm
    for k in range(MACRO_CHANNELS, MACRO_CHANNELS + 3):
        if velocity_valid[k] < 0.5:
            new_mode, reason, source = MODE_STOP, REASON_MICRO_VELOCITY, k
    for k in range(MACRO_CHANNELS, MACRO_CHANNELS + 3):
        if encoder_valid[k] < 0.5:
            new_mode, reason, source = MODE_STOP, REASON_MICRO_ENCODER, k

    if new_mode != MODE_RUN:
        memory[SAFETY_MEMORY_CLEAR_TIMER] = 0.0
        if severity(new_mode) >= severity(mode):
            mode = new_mode
            memory[SAFETY_MEMORY_REASON] = reason
            memory[SAFETY_MEMORY_SOURCE] = source
    elif mode != MODE_RUN:
        memory[SAFETY_MEMORY_CLEAR_TIMER] += h
        if memory[SAFETY_MEMORY_CLEAR_TIMER] >= config[SAFETY_CONFIG_CLEAR_TIME] * (1.0 - 1e-9):
            mode = MODE_RUN
            memory[SAFETY_MEMORY_CLEAR_TIMER] = 0.0
    if mode == MODE_RUN:
        memory[SAFETY_MEMORY_REASON] = reason
        memory[SAFETY_MEMORY_SOURCE] = source
    if mode == MODE_RUN or mode == MODE_RETREAT:
        for k in range(MACRO_CHANNELS):
            memory[SAFETY_MEMORY_MACRO_TAU + k] = macro_command[k]
            memory[SAFETY_MEMORY_Q_D + k] = joint_target[JOINT_TARGET_Q_D + k]
            memory[SAFETY_MEMORY_MACRO_BLIND + k] = 0.0
    else:
        for k in range(MACRO_CHANNELS):
            if encoder_valid[k] < 0.5 or velocity_valid[k] < 0.5:
                memory[SAFETY_MEMORY_MACRO_BLIND + k] = 1.0
    for k in range(MACRO_CHANNELS):
        blind = mode == MODE_HOLD and memory[SAFETY_MEMORY_MACRO_BLIND + k] > 0.5
        memory[SAFETY_MEMORY_BRAKE + k] = 1.0 if blind or mode == MODE_STOP else 0.0
    memory[SAFETY_MEMORY_MODE] = mode
    memory[SAFETY_MEMORY_LIMP] = limp if mode != MODE_STOP else 0.0
    return mode


@kernel
def gate_settings(memory, micro, macro, servo) -> None:
    """The gate's settings from the monitor's ``memory`` (SAFETY_MEMORY, after its tick), in
    place: per element 1.0 when closed and the value that then replaces the command
    (``apply_gate``), held until the next tick:

    * ``micro`` (MICRO_GATE, the micro's D/A channels): closed with 0 in stop, with the safe
      torque while the force is above its limit [N*m];
    * ``macro`` (MACRO_GATE): in hold and stop, closed on a channel whose encoder or velocity
      went invalid (its servo is blind), with its last command of run or retreat [N*m];
    * ``servo`` (SERVO_GATE, the joint servos' target): in hold and stop closed with the last
      q_d of run or retreat and q_d' = 0 (the servos hold the macro where it was)."""
    mode = int(memory[SAFETY_MEMORY_MODE])
    hold = mode == MODE_HOLD or mode == MODE_STOP
    limp = memory[SAFETY_MEMORY_LIMP] > 0.5
    for k in range(3):
        closed, value = 0.0, 0.0
        if mode == MODE_STOP:
            closed = 1.0
        elif limp:
            closed, value = 1.0, memory[SAFETY_MEMORY_MICRO_SAFE_TAU + k]
        micro[MICRO_GATE_CLOSED + k] = closed
        micro[MICRO_GATE_VALUE + k] = value
    for k in range(MACRO_CHANNELS):
        closed, value = 0.0, 0.0
        if hold and memory[SAFETY_MEMORY_MACRO_BLIND + k] > 0.5:
            closed, value = 1.0, memory[SAFETY_MEMORY_MACRO_TAU + k]
        macro[MACRO_GATE_CLOSED + k] = closed
        macro[MACRO_GATE_VALUE + k] = value
    for k in range(MACRO_CHANNELS):
        closed = 1.0 if hold else 0.0
        servo[SERVO_GATE_CLOSED + JOINT_TARGET_Q_D + k] = closed
        servo[SERVO_GATE_CLOSED + JOINT_TARGET_QD_D + k] = closed
        servo[SERVO_GATE_VALUE + JOINT_TARGET_Q_D + k] = (
            memory[SAFETY_MEMORY_Q_D + k] if hold else 0.0
        )
        servo[SERVO_GATE_VALUE + JOINT_TARGET_QD_D + k] = 0.0


@kernel
def apply_gate(gate, command, start, out) -> None:
    """A command through the gate, in place: for the n elements of ``gate`` (n closed flags,
    then n values: MICRO_GATE, MACRO_GATE, SERVO_GATE), out[start + k] = the value where
    closed, else command[start + k]; the other elements of ``out`` are left as they are."""
    n = gate.shape[0] // 2
    for k in range(n):
        out[start + k] = gate[n + k] if gate[k] > 0.5 else command[start + k]


@kernel
def retreat_update(mode, period, retreat_distance, speed, state) -> None:
    """One planner tick of the retreat of X_0 along the surface normal (RETREAT_STATE ``state``,
    updated in place): outside run the offset steps to ``retreat_distance`` [m]; in run it
    returns to zero at ``speed`` [m/s] (the rate entry is its derivative, m/s)."""
    if mode != MODE_RUN:
        state[RETREAT_STATE_OFFSET] = retreat_distance
        state[RETREAT_STATE_RATE] = 0.0
        return
    offset = state[RETREAT_STATE_OFFSET]
    if offset > 0.0:
        offset = offset - speed * period
        if offset > 0.0:
            state[RETREAT_STATE_OFFSET] = offset
            state[RETREAT_STATE_RATE] = -speed
            return
    state[RETREAT_STATE_OFFSET] = 0.0
    state[RETREAT_STATE_RATE] = 0.0


@kernel
def retreat_distance(f_desired, o_d, stiffness, clearance) -> float:
    """How far X_0 retreats along the surface normal -o_d [m]: |F_des| / k_n + clearance, with
    k_n = sum K_s,i o_d,i^2 the target stiffness along the normal, so the impedance spring is
    slack with the pad ``clearance`` above the surface."""
    k_n = 0.0
    force = 0.0
    for k in range(3):
        k_n += stiffness[k] * o_d[k] * o_d[k]
        force += f_desired[k] * f_desired[k]
    if k_n > 0.0:
        return np.sqrt(force) / k_n + clearance
    return clearance


@kernel
def retreat_damping(targets) -> None:
    """Raises C_s of a PLANNER_TARGETS vector (in place) to at least the critical damping
    2 sqrt(K_s M_s) per axis [N*s/m]: outside run the tip returns to the retreated X_0 without
    overshoot (at the default 0.2 kg, 12 N*s/m, 1000 N/m, zeta = 0.42 would overshoot 23 %)."""
    for k in range(3):
        critical = 2.0 * np.sqrt(targets[PLANNER_TARGETS_KS + k] * targets[PLANNER_TARGETS_MS + k])
        if targets[PLANNER_TARGETS_CS + k] < critical:
            targets[PLANNER_TARGETS_CS + k] = critical
