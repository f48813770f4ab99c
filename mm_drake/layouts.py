"""The layouts of every state and message vector, named once.

A :class:`Layout` is an ordered list of named fields with sizes. The systems slice their ports
and state with it (``MACRO_STATE.slice("R_WM")``), the partition counts a message's words with
it (``MACRO_STATE.size``), and the kernels, which numba compiles and which cannot read a Python
object, use the integer offsets exported below as module constants (numba freezes module-level
integers into the compiled code): ``MACRO_STATE_R_WM`` is ``MACRO_STATE.offset("R_WM")``.
"""

from __future__ import annotations

import numpy as np


class Layout:
    """Named, contiguous fields of a flat float64 vector."""

    def __init__(self, name: str, **sizes: int) -> None:
        self.name = name
        self._offsets: dict[str, int] = {}
        self._sizes: dict[str, int] = {}
        offset = 0
        for field, size in sizes.items():
            if not isinstance(size, int) or size < 1:
                raise ValueError(f"{name}.{field}: size {size!r} must be a positive integer")
            self._offsets[field] = offset
            self._sizes[field] = size
            offset += size
        self.size = offset

    @property
    def names(self) -> tuple[str, ...]:
        """The fields, in order."""
        return tuple(self._offsets)

    def offset(self, field: str) -> int:
        """First index of ``field``."""
        return self._offsets[self._known(field)]

    def field_size(self, field: str) -> int:
        """Number of entries of ``field``."""
        return self._sizes[self._known(field)]

    def slice(self, field: str) -> slice:
        """The slice of ``field`` in a vector of this layout."""
        start = self.offset(field)
        return slice(start, start + self._sizes[field])

    def pack(self, **values) -> np.ndarray:
        """A vector of this layout from ``field=value`` (missing fields are zero)."""
        vector = np.zeros(self.size)
        for field, value in values.items():
            vector[self.slice(field)] = np.asarray(value, dtype=float).reshape(-1)
        return vector

    def unpack(self, vector: np.ndarray) -> dict[str, np.ndarray]:
        """``{field: view}`` of a vector of this layout."""
        vector = np.asarray(vector)
        if vector.shape != (self.size,):
            raise ValueError(
                f"{self.name}: a vector of {self.size} entries expected, got shape {vector.shape}"
            )
        return {field: vector[self.slice(field)] for field in self._offsets}

    def _known(self, field: str) -> str:
        if field not in self._offsets:
            raise KeyError(f"{self.name} has no field {field!r}: one of {self.names}")
        return field

    def __repr__(self) -> str:
        fields = ", ".join(f"{k}={v}" for k, v in self._sizes.items())
        return f"Layout({self.name!r}, {fields})"


MACRO_STATE = Layout("macro_state", x_a=3, xd_a=3, xdd_a=3, R_WM=9, omega_WM=3, omegadot_WM=3)
"""The macro motion estimate (macro_state -> impedance groups, macro trajectory generator):
p_WM, v_WM, a_WM of the micro frame M's origin in W [m, m/s, m/s^2], R_WM row-major, and M's
angular velocity and acceleration in W, expressed in W [rad/s, rad/s^2]."""
MACRO_STATE_X_A = MACRO_STATE.offset("x_a")
MACRO_STATE_XD_A = MACRO_STATE.offset("xd_a")
MACRO_STATE_XDD_A = MACRO_STATE.offset("xdd_a")
MACRO_STATE_R_WM = MACRO_STATE.offset("R_WM")
MACRO_STATE_OMEGA_WM = MACRO_STATE.offset("omega_WM")
MACRO_STATE_OMEGADOT_WM = MACRO_STATE.offset("omegadot_WM")
MACRO_STATE_SIZE = MACRO_STATE.size

POSITION_GROUP = Layout(
    "position_group", theta=3, J=9, J_inv=9, mass_matrix=9, tau_static=3, fault=1
)
"""The impedance position group's message to the force group (Figure 11): the sampled theta
[rad], J and J^-1 row-major [m/rad, rad/m], the joint-space mass matrix M(theta) [kg*m^2], the
static torque K_F theta - J^T M_T R^T g [N*m], and 1.0 when the last position update was
refused."""
POSITION_GROUP_THETA = POSITION_GROUP.offset("theta")
POSITION_GROUP_J = POSITION_GROUP.offset("J")
POSITION_GROUP_J_INV = POSITION_GROUP.offset("J_inv")
POSITION_GROUP_MASS_MATRIX = POSITION_GROUP.offset("mass_matrix")
POSITION_GROUP_TAU_STATIC = POSITION_GROUP.offset("tau_static")
POSITION_GROUP_FAULT = POSITION_GROUP.offset("fault")
POSITION_GROUP_SIZE = POSITION_GROUP.size

PLANNER_TARGETS = Layout("planner_targets", x_eq=3, xd_eq=3, xdd_eq=3, Ms=3, Cs=3, Ks=3)
"""The planner's message to the impedance force group: X_0, X_0', X_0'' in W [m, m/s, m/s^2]
and the impedance M_s [kg], C_s [N*s/m], K_s [N/m] per axis."""
PLANNER_TARGETS_X_EQ = PLANNER_TARGETS.offset("x_eq")
PLANNER_TARGETS_XD_EQ = PLANNER_TARGETS.offset("xd_eq")
PLANNER_TARGETS_XDD_EQ = PLANNER_TARGETS.offset("xdd_eq")
PLANNER_TARGETS_MS = PLANNER_TARGETS.offset("Ms")
PLANNER_TARGETS_CS = PLANNER_TARGETS.offset("Cs")
PLANNER_TARGETS_KS = PLANNER_TARGETS.offset("Ks")
PLANNER_TARGETS_SIZE = PLANNER_TARGETS.size

MICRO_SENSORS = Layout("micro_sensors", theta=3, theta_dot=3)
"""The micro's encoder and velocity readings [rad, rad/s] (micro_sensor_read)."""
MICRO_SENSORS_THETA = MICRO_SENSORS.offset("theta")
MICRO_SENSORS_THETA_DOT = MICRO_SENSORS.offset("theta_dot")
MICRO_SENSORS_SIZE = MICRO_SENSORS.size

FORCE_READING = Layout("force_reading", f=5, f_valid=5)
"""The strain-gauge readings f_x, f_y, f_z [N], m_x, m_y [N*m] in M and their valid flags
(1.0 = valid) (adc_read)."""
FORCE_READING_F = FORCE_READING.offset("f")
FORCE_READING_F_VALID = FORCE_READING.offset("f_valid")
FORCE_READING_SIZE = FORCE_READING.size

MACRO_SENSORS = Layout("macro_sensors", q=5, q_dot=5)
"""The macro's encoder and velocity readings [rad, rad/s] (macro_sensor_read)."""
MACRO_SENSORS_Q = MACRO_SENSORS.offset("q")
MACRO_SENSORS_Q_DOT = MACRO_SENSORS.offset("q_dot")
MACRO_SENSORS_SIZE = MACRO_SENSORS.size

MACRO_TARGET = Layout("macro_target", x_ad=3, xd_ad=3)
"""The macro trajectory generator's message to the macro IK: x_ad [m], x_ad' [m/s] in W."""
MACRO_TARGET_X_AD = MACRO_TARGET.offset("x_ad")
MACRO_TARGET_XD_AD = MACRO_TARGET.offset("xd_ad")
MACRO_TARGET_SIZE = MACRO_TARGET.size

JOINT_TARGET = Layout("joint_target", q_d=5, qd_d=5)
"""The macro IK's message to the joint servos: q_d [rad], q_d' [rad/s]."""
JOINT_TARGET_Q_D = JOINT_TARGET.offset("q_d")
JOINT_TARGET_QD_D = JOINT_TARGET.offset("qd_d")
JOINT_TARGET_SIZE = JOINT_TARGET.size

MICRO_GEOMETRY = Layout("micro_geometry", A=3, L=3, e=9, r=9, axis=9, pivot=9)
"""The micro's branch geometry (``mm_drake.kinematics.micro_geometry``) as the kernels take it:
arm lengths A_k and link lengths L_k [m], then e_k, r_k, a_k, C_k as rows of 3x3 row-major
blocks [-, -, -, m]."""
MICRO_GEOMETRY_A = MICRO_GEOMETRY.offset("A")
MICRO_GEOMETRY_L = MICRO_GEOMETRY.offset("L")
MICRO_GEOMETRY_E = MICRO_GEOMETRY.offset("e")
MICRO_GEOMETRY_R = MICRO_GEOMETRY.offset("r")
MICRO_GEOMETRY_AXIS = MICRO_GEOMETRY.offset("axis")
MICRO_GEOMETRY_PIVOT = MICRO_GEOMETRY.offset("pivot")
MICRO_GEOMETRY_SIZE = MICRO_GEOMETRY.size

# --- the task graph's single-signal messages (mm_drake.compute.task_graph) ---------------------

MICRO_OFFSET = Layout("x_i", x_i=3)
"""The impedance force group's message to the macro trajectory generator: the micro's tool
offset x_i from its workspace centre, in the micro's base frame M [m] (the trajectory generator
turns it into W with R_WM)."""
MACRO_FEEDFORWARD = Layout("xdd_ad", xdd_ad=3)
"""The macro trajectory generator's message to the macro state estimator: x_ad'' [m/s^2]."""
TOOL_AXIS = Layout("o_d", o_d=3)
"""The planner's message to the macro IK: the desired tool axis o_d, a unit vector in W [-]."""
MICRO_TORQUE = Layout("micro_tau", tau=3)
"""The impedance force group's torque command to the micro's D/A channels [N*m]."""
MACRO_TORQUE = Layout("macro_tau", tau=5)
"""The joint servos' torque command to the macro's D/A channels [N*m]."""

# --- macro side: the joint servos' memory --------------------------------------------------------

SERVO_MEMORY = Layout(
    "servo_memory", integral=5, velocity=5, velocity_ready=1, setpoint=5, setpoint_time=1
)
"""The joint servos' state between ticks: the error integral z [rad*s], the low-passed
velocity v [rad/s], 1.0 once v holds a first estimate, the q_d last received [rad] and the
time it was received [s] (NaN before the first tick)."""
SERVO_MEMORY_INTEGRAL = SERVO_MEMORY.offset("integral")
SERVO_MEMORY_VELOCITY = SERVO_MEMORY.offset("velocity")
SERVO_MEMORY_VELOCITY_READY = SERVO_MEMORY.offset("velocity_ready")
SERVO_MEMORY_SETPOINT = SERVO_MEMORY.offset("setpoint")
SERVO_MEMORY_SETPOINT_TIME = SERVO_MEMORY.offset("setpoint_time")
SERVO_MEMORY_SIZE = SERVO_MEMORY.size
# --- the impedance control law -----------------------------------------------------------------

MICRO_MODEL = Layout(
    "micro_model",
    tip_mass=3,
    stage_masses=4,
    arm_inertia=3,
    arm_axes=9,
    stiffness=3,
    damping=3,
    gravity_W=3,
)
"""The controller's model of the micro (``mm_drake.dynamics.micro_dynamics``) as its kernels
take it: the diagonal of M_T [kg], the x stage, y stage, tip carriage and spindle masses [kg],
the arm inertias I_k [kg*m^2], the arm axes a_k as rows of a 3x3 row-major block [-], the flex
bearings' K_F [N*m/rad] and D_F [N*m*s/rad], and gravity in W [m/s^2]."""
MICRO_MODEL_TIP_MASS = MICRO_MODEL.offset("tip_mass")
MICRO_MODEL_STAGE_MASSES = MICRO_MODEL.offset("stage_masses")
MICRO_MODEL_ARM_INERTIA = MICRO_MODEL.offset("arm_inertia")
MICRO_MODEL_ARM_AXES = MICRO_MODEL.offset("arm_axes")
MICRO_MODEL_STIFFNESS = MICRO_MODEL.offset("stiffness")
MICRO_MODEL_DAMPING = MICRO_MODEL.offset("damping")
MICRO_MODEL_GRAVITY_W = MICRO_MODEL.offset("gravity_W")
MICRO_MODEL_SIZE = MICRO_MODEL.size

IMPEDANCE_FAULT = Layout("impedance_fault", gains=1, force=1, sensor=1, model=1)
"""The impedance force group's fault flags (1.0 = active): gains (invalid M_s, C_s or K_s on
the input; the last valid gains held), force (one of f_x, f_y, f_z not finite or flagged
invalid: that axis degraded, its force taken as zero), sensor (theta, theta_dot, macro_state or
X_0, X_0', X_0'' not finite, or R_WM not a rotation), model (the Jacobian singular, the
kinematics unsolvable, the position group refused, or the law not finite). Under the sensor or
model fault the torque is the safe torque."""
IMPEDANCE_FAULT_GAINS = IMPEDANCE_FAULT.offset("gains")
IMPEDANCE_FAULT_FORCE = IMPEDANCE_FAULT.offset("force")
IMPEDANCE_FAULT_SENSOR = IMPEDANCE_FAULT.offset("sensor")
IMPEDANCE_FAULT_MODEL = IMPEDANCE_FAULT.offset("model")
IMPEDANCE_FAULT_SIZE = IMPEDANCE_FAULT.size
# --- hardware (mm_drake.hardware): the internal state of the sensor and actuator units --------

ENCODER_INTERNAL = Layout(
    "encoder_internal", offset=8, error_counts=8, theta_prev=8, seen_prev=8, error=8
)
"""The quadrature encoders' internal state, per channel (8 each): the homing offset [count],
the counts lost or added by faults [count], the last sampled angle [rad] (NaN before the first
valid sample), 1.0 if the channel's signal was seen at the last sample, 1.0 while an error is
latched."""
ENCODER_INTERNAL_OFFSET = ENCODER_INTERNAL.offset("offset")
ENCODER_INTERNAL_ERROR_COUNTS = ENCODER_INTERNAL.offset("error_counts")
ENCODER_INTERNAL_THETA_PREV = ENCODER_INTERNAL.offset("theta_prev")
ENCODER_INTERNAL_SEEN_PREV = ENCODER_INTERNAL.offset("seen_prev")
ENCODER_INTERNAL_ERROR = ENCODER_INTERNAL.offset("error")
ENCODER_INTERNAL_SIZE = ENCODER_INTERNAL.size

VELOCITY_INTERNAL = Layout(
    "velocity_internal",
    theta_prev=8,
    seen_prev=8,
    last_edge_tick=8,
    period=8,
    direction=8,
    have_edge=8,
)
"""The dual-mode velocity unit's internal state, per channel (8 each): the last sampled angle
[rad], 1.0 if it was seen, the timer tick of the last count edge [tick], the latched period
register [tick], the direction of the last edge (+1/-1), 1.0 once an edge has been timed."""
VELOCITY_INTERNAL_THETA_PREV = VELOCITY_INTERNAL.offset("theta_prev")
VELOCITY_INTERNAL_SEEN_PREV = VELOCITY_INTERNAL.offset("seen_prev")
VELOCITY_INTERNAL_LAST_EDGE_TICK = VELOCITY_INTERNAL.offset("last_edge_tick")
VELOCITY_INTERNAL_PERIOD = VELOCITY_INTERNAL.offset("period")
VELOCITY_INTERNAL_DIRECTION = VELOCITY_INTERNAL.offset("direction")
VELOCITY_INTERNAL_HAVE_EDGE = VELOCITY_INTERNAL.offset("have_edge")
VELOCITY_INTERNAL_SIZE = VELOCITY_INTERNAL.size

GAUGE_CODES = Layout("gauge_codes", counts=5, held=5, channel_valid=5, volts=5)
"""The A/D converter's codes per gauge channel: the last conversion [count], the last valid one
(used by the calibration) [count], 1.0 when the last conversion is valid, and the bridge
voltages sampled for the next conversion [V]."""
GAUGE_CODES_COUNTS = GAUGE_CODES.offset("counts")
GAUGE_CODES_HELD = GAUGE_CODES.offset("held")
GAUGE_CODES_CHANNEL_VALID = GAUGE_CODES.offset("channel_valid")
GAUGE_CODES_VOLTS = GAUGE_CODES.offset("volts")
GAUGE_CODES_SIZE = GAUGE_CODES.size
# --- Run log (mm_drake.run): the logged hardware vectors it splits into log keys.

ACTUATION = Layout("actuation", macro=5, micro=3, spindle=1)
"""The nine D/A channels (the station's ``tau_command`` and ``tau``), joint-side N*m: macro
joints 1-5, micro arms 1-3, spindle."""
GAUGE_READING = Layout("gauge_reading", force=3, moment=2)
"""The strain-gauge readings ``f`` (5): f_x, f_y, f_z [N] and m_x, m_y [N*m], frame M."""

# --- Position/velocity unit (mm_drake.hardware.position_velocity_unit): its registers in one
# state vector, its constants and its fault inputs in one array each (one kernel call a read).

UNIT_REGISTERS = Layout(
    "unit_registers",
    counts=8,
    theta_measured=8,
    homed=8,
    encoder_valid=8,
    encoder_internal=ENCODER_INTERNAL.size,
    theta_dot=8,
    mode=8,
    velocity_valid=8,
    velocity_internal=VELOCITY_INTERNAL.size,
)
"""The unit's registers over its 8 channels: the encoders' counts [count], theta_measured
[rad], homed and valid flags and internal state (ENCODER_INTERNAL), then the velocity unit's
theta_dot [rad/s], mode, valid flags and internal state (VELOCITY_INTERNAL)."""
UNIT_REGISTERS_COUNTS = UNIT_REGISTERS.offset("counts")
UNIT_REGISTERS_THETA_MEASURED = UNIT_REGISTERS.offset("theta_measured")
UNIT_REGISTERS_HOMED = UNIT_REGISTERS.offset("homed")
UNIT_REGISTERS_ENCODER_VALID = UNIT_REGISTERS.offset("encoder_valid")
UNIT_REGISTERS_ENCODER_INTERNAL = UNIT_REGISTERS.offset("encoder_internal")
UNIT_REGISTERS_THETA_DOT = UNIT_REGISTERS.offset("theta_dot")
UNIT_REGISTERS_MODE = UNIT_REGISTERS.offset("mode")
UNIT_REGISTERS_VELOCITY_VALID = UNIT_REGISTERS.offset("velocity_valid")
UNIT_REGISTERS_VELOCITY_INTERNAL = UNIT_REGISTERS.offset("velocity_internal")
UNIT_REGISTERS_SIZE = UNIT_REGISTERS.size

UNIT_CONSTANTS = Layout(
    "unit_constants",
    kappa=8,
    index_angle=8,
    count_scale=8,
    half=1,
    sample_period=1,
    clock=1,
    threshold=1,
    period_max=1,
)
"""The unit's constants: counts per joint radian kappa [count/rad], the index angles [rad],
kappa T [count s/rad], half the register range [count], the sample period T [s], the timer
clock [Hz], the mode threshold and the saturated period register P_max [tick]."""
UNIT_CONSTANTS_KAPPA = UNIT_CONSTANTS.offset("kappa")
UNIT_CONSTANTS_INDEX_ANGLE = UNIT_CONSTANTS.offset("index_angle")
UNIT_CONSTANTS_COUNT_SCALE = UNIT_CONSTANTS.offset("count_scale")
UNIT_CONSTANTS_HALF = UNIT_CONSTANTS.offset("half")
UNIT_CONSTANTS_SAMPLE_PERIOD = UNIT_CONSTANTS.offset("sample_period")
UNIT_CONSTANTS_CLOCK = UNIT_CONSTANTS.offset("clock")
UNIT_CONSTANTS_THRESHOLD = UNIT_CONSTANTS.offset("threshold")
UNIT_CONSTANTS_PERIOD_MAX = UNIT_CONSTANTS.offset("period_max")

UNIT_FAULTS = Layout("unit_faults", dropped=8, glitch_counts=8, glitched=8, velocity_lost=8)
"""The unit's fault inputs at a read, per channel: 1.0 when the signal is lost, the glitch
counts since the last read [count], 1.0 when a glitch fell since the last read, 1.0 when the
velocity reading is lost (the signal, or a dropout of the velocity unit itself)."""
UNIT_FAULTS_DROPPED = UNIT_FAULTS.offset("dropped")
UNIT_FAULTS_GLITCH_COUNTS = UNIT_FAULTS.offset("glitch_counts")
UNIT_FAULTS_GLITCHED = UNIT_FAULTS.offset("glitched")
UNIT_FAULTS_VELOCITY_LOST = UNIT_FAULTS.offset("velocity_lost")

# --- Strain-gauge A/D (mm_drake.hardware.strain_gauge_adc): its constants in one array.

GAUGE_CONSTANTS = Layout(
    "gauge_constants",
    noise_std=1,
    full_scale=1,
    lsb=1,
    code_min=1,
    code_max=1,
    gauge=30,
    calibration=25,
)
"""The converter's constants: the noise sigma [V], the full scale V_fs [V], q [V/code], the
lowest and highest code, the gauge matrix G (5 x 6, row-major) [V per N or N*m] and the
calibration C (5 x 5, row-major)."""
GAUGE_CONSTANTS_NOISE_STD = GAUGE_CONSTANTS.offset("noise_std")
GAUGE_CONSTANTS_FULL_SCALE = GAUGE_CONSTANTS.offset("full_scale")
GAUGE_CONSTANTS_LSB = GAUGE_CONSTANTS.offset("lsb")
GAUGE_CONSTANTS_CODE_MIN = GAUGE_CONSTANTS.offset("code_min")
GAUGE_CONSTANTS_CODE_MAX = GAUGE_CONSTANTS.offset("code_max")
GAUGE_CONSTANTS_GAUGE = GAUGE_CONSTANTS.offset("gauge")
GAUGE_CONSTANTS_CALIBRATION = GAUGE_CONSTANTS.offset("calibration")

# --- D/A unit (mm_drake.hardware.dac_amplifier): its flags in one state vector, its constants
# in one array.

DAC_FLAGS = Layout("dac_flags", valid=9, saturated=9)
"""The D/A channels' flags: 1.0 when tau follows the command, 1.0 when the code was clipped."""
DAC_FLAGS_VALID = DAC_FLAGS.offset("valid")
DAC_FLAGS_SATURATED = DAC_FLAGS.offset("saturated")

DAC_CONSTANTS = Layout("dac_constants", lsb=9, code_min=1, code_max=1)
"""The D/A's constants: joint-side torque per code g q per channel [N*m/code], the lowest and
highest code."""
DAC_CONSTANTS_LSB = DAC_CONSTANTS.offset("lsb")
DAC_CONSTANTS_CODE_MIN = DAC_CONSTANTS.offset("code_min")
DAC_CONSTANTS_CODE_MAX = DAC_CONSTANTS.offset("code_max")
# --- the impedance groups (mm_drake.systems.impedance_position, impedance_force): the constant
# arguments of their kernels, packed once at construction.

IMPEDANCE_CONFIG = Layout(
    "impedance_config",
    kind=1,
    passes=1,
    base_motion_terms=1,
    alpha=1,
    geometry=MICRO_GEOMETRY.size,
    model=MICRO_MODEL.size,
)
"""The leading argument of ``impedance_law.position_group`` and ``force_group``: the kinematics
kind (``mm_drake.kinematics.micro_kinds``) and the passes of the approximate kinematics (integers
as floats), 1.0 to include the base-motion torque, the gain filter's alpha = 1 - exp(-h/T) [-],
the MICRO_GEOMETRY vector and the MICRO_MODEL vector. The position group reads kind, passes,
geometry and model only."""
IMPEDANCE_CONFIG_KIND = IMPEDANCE_CONFIG.offset("kind")
IMPEDANCE_CONFIG_PASSES = IMPEDANCE_CONFIG.offset("passes")
IMPEDANCE_CONFIG_BASE_MOTION_TERMS = IMPEDANCE_CONFIG.offset("base_motion_terms")
IMPEDANCE_CONFIG_ALPHA = IMPEDANCE_CONFIG.offset("alpha")
IMPEDANCE_CONFIG_GEOMETRY = IMPEDANCE_CONFIG.offset("geometry")
IMPEDANCE_CONFIG_MODEL = IMPEDANCE_CONFIG.offset("model")
IMPEDANCE_CONFIG_SIZE = IMPEDANCE_CONFIG.size
# --- safety (mm_drake.systems.safety_monitor, mm_drake.dynamics.safety_law): the monitor's
# messages, its constants and its memory.

VALID_FLAGS = Layout("valid_flags", valid=8)
"""The position/velocity unit's flags of its 8 channels (``encoder_valid``, ``velocity_valid``:
macro joints 1-5, micro arms 1-3; 1.0 = valid), read by the safety monitor."""
FORCE_DESIRED = Layout("f_desired", f_desired=3)
"""The planner's nominal force of the surface on the tool, in W [N], to the safety monitor."""
SAFETY_MODE = Layout("safety_mode", mode=1)
"""The safety monitor's mode (``mm_drake.dynamics.safety_law`` MODE_*) to the planner."""
SAFETY_CONFIG = Layout(
    "safety_config",
    period=1,
    force_limit=1,
    force_relative=1,
    force_nominal=1,
    clear_time=1,
    contact_lost_fraction=1,
    contact_lost_time=1,
    needed=3,
    stuck_torque=1,
    stuck_time=1,
    observer_gain=1,
    model=MICRO_MODEL.size,
)
"""The constants of ``safety_law.safety_update``: the monitor's period [s], the payload limit
[N], the relative limit force_ratio |F_des| (inf when the task asks for no force) [N], |F_des|
the task's nominal force [N], the clear time [s], the contact-lost fraction [-] and time [s],
1.0 for each force channel the task's normal force needs, the stuck torque (the momentum
observer's threshold on a micro arm's unexplained torque) [N*m] and time [s], the observer's
gain K_o [1/s] and the controller's MICRO_MODEL of the micro (the observer's static and
base-motion torques, ``micro_dynamics``; its flex bearings' damping D_F)."""
SAFETY_CONFIG_PERIOD = SAFETY_CONFIG.offset("period")
SAFETY_CONFIG_FORCE_LIMIT = SAFETY_CONFIG.offset("force_limit")
SAFETY_CONFIG_FORCE_RELATIVE = SAFETY_CONFIG.offset("force_relative")
SAFETY_CONFIG_FORCE_NOMINAL = SAFETY_CONFIG.offset("force_nominal")
SAFETY_CONFIG_CLEAR_TIME = SAFETY_CONFIG.offset("clear_time")
SAFETY_CONFIG_LOST_FRACTION = SAFETY_CONFIG.offset("contact_lost_fraction")
SAFETY_CONFIG_LOST_TIME = SAFETY_CONFIG.offset("contact_lost_time")
SAFETY_CONFIG_NEEDED = SAFETY_CONFIG.offset("needed")
SAFETY_CONFIG_STUCK_TORQUE = SAFETY_CONFIG.offset("stuck_torque")
SAFETY_CONFIG_STUCK_TIME = SAFETY_CONFIG.offset("stuck_time")
SAFETY_CONFIG_OBSERVER_GAIN = SAFETY_CONFIG.offset("observer_gain")
SAFETY_CONFIG_MODEL = SAFETY_CONFIG.offset("model")
SAFETY_CONFIG_SIZE = SAFETY_CONFIG.size
SAFETY_MEMORY = Layout(
    "safety_memory",
    mode=1,
    reason=1,
    source=1,
    limp=1,
    clear_timer=1,
    contact_made=1,
    lost_timer=1,
    stuck_timer=3,
    macro_tau=5,
    macro_blind=5,
    q_d=5,
    micro_safe_tau=3,
    brake=5,
    observer_time=1,
    momentum_integral=3,
    residual=3,
    observer_tau=3,
    position_momentum=3,
    damping_filter=3,
    damping_last=3,
    torque_filter=3,
    torque_last=3,
    base_torque=3,
)
"""The safety monitor's state: the mode and reason codes (``safety_law`` MODE_*, REASON_*),
the channel the reason concerns (-1: none), 1.0 while this tick's force is above the limit
(the micro's command is then its safe torque), the time every fault has been absent [s], 1.0
once the task's force was reached in run mode, the time the force has been lost [s], the time
each micro arm's torque has been unanswered [s], the last macro D/A command of run or retreat
[N*m], 1.0 for each macro channel whose encoder or velocity was invalid in this hold or stop,
the last macro joint target q_d of run or retreat [rad], the micro's safe torque
K_F theta - J^T M_T R^T g [N*m], the brake command to the macro's holding brakes (1.0 =
brake, BRAKE_COMMAND), and the micro's momentum observer
(``safety_law.momentum_observer``): the time since it (re)started [s], the integral
int (u_f + r) dt [N*m*s], the residual r (each arm's unexplained torque) [N*m], the torque
sent to the micro's D/A on the last tick [N*m], the integral of the momentum estimate
from the positions [kg*m^2*rad], the low-passed D_F theta [N*m*s] and the last D_F theta,
u_f the low-passed model torque tau + J^T F - tau_static - tau_base [N*m] and its last input,
and the base-motion torque tau_base of this tick [N*m] (a diagnostic)."""
SAFETY_MEMORY_MODE = SAFETY_MEMORY.offset("mode")
SAFETY_MEMORY_REASON = SAFETY_MEMORY.offset("reason")
SAFETY_MEMORY_SOURCE = SAFETY_MEMORY.offset("source")
SAFETY_MEMORY_LIMP = SAFETY_MEMORY.offset("limp")
SAFETY_MEMORY_CLEAR_TIMER = SAFETY_MEMORY.offset("clear_timer")
SAFETY_MEMORY_CONTACT_MADE = SAFETY_MEMORY.offset("contact_made")
SAFETY_MEMORY_LOST_TIMER = SAFETY_MEMORY.offset("lost_timer")
SAFETY_MEMORY_STUCK_TIMER = SAFETY_MEMORY.offset("stuck_timer")
SAFETY_MEMORY_MACRO_TAU = SAFETY_MEMORY.offset("macro_tau")
SAFETY_MEMORY_MACRO_BLIND = SAFETY_MEMORY.offset("macro_blind")
SAFETY_MEMORY_Q_D = SAFETY_MEMORY.offset("q_d")
SAFETY_MEMORY_MICRO_SAFE_TAU = SAFETY_MEMORY.offset("micro_safe_tau")
SAFETY_MEMORY_BRAKE = SAFETY_MEMORY.offset("brake")
SAFETY_MEMORY_OBSERVER_TIME = SAFETY_MEMORY.offset("observer_time")
SAFETY_MEMORY_MOMENTUM_INTEGRAL = SAFETY_MEMORY.offset("momentum_integral")
SAFETY_MEMORY_RESIDUAL = SAFETY_MEMORY.offset("residual")
SAFETY_MEMORY_OBSERVER_TAU = SAFETY_MEMORY.offset("observer_tau")
SAFETY_MEMORY_POSITION_MOMENTUM = SAFETY_MEMORY.offset("position_momentum")
SAFETY_MEMORY_DAMPING_FILTER = SAFETY_MEMORY.offset("damping_filter")
SAFETY_MEMORY_DAMPING_LAST = SAFETY_MEMORY.offset("damping_last")
SAFETY_MEMORY_TORQUE_FILTER = SAFETY_MEMORY.offset("torque_filter")
SAFETY_MEMORY_TORQUE_LAST = SAFETY_MEMORY.offset("torque_last")
SAFETY_MEMORY_BASE_TORQUE = SAFETY_MEMORY.offset("base_torque")
SAFETY_MEMORY_SIZE = SAFETY_MEMORY.size
RETREAT_STATE = Layout("retreat_state", offset=1, rate=1)
"""The planner's retreat of X_0 along the surface normal: the distance [m] and its rate [m/s]."""
RETREAT_STATE_OFFSET = RETREAT_STATE.offset("offset")
RETREAT_STATE_RATE = RETREAT_STATE.offset("rate")

# --- studyb: a commercial robot as the macro (mm_drake.systems.commercial_macro) ----------------

COMMERCIAL_RING_SLOTS = 128
"""Servo periods of command history the interface keeps: the largest latency it can model is
COMMERCIAL_RING_SLOTS - 1 servo periods (63.5 ms at 0.5 ms)."""
COMMERCIAL_MEMORY = Layout(
    "commercial_memory",
    joint_target=JOINT_TARGET.size,
    target_time=1,
    reference=5,
    tick=1,
    ring=5 * COMMERCIAL_RING_SLOTS,
)
"""The commercial macro interface's state between servo ticks: the client's last IK solution
(JOINT_TARGET: q_d rad, qd_d rad/s) and the time q_d last changed [s], the lagged reference r
[rad], the servo tick count k, and the ring of the commands c sent at the last
COMMERCIAL_RING_SLOTS ticks [rad] (slot k mod COMMERCIAL_RING_SLOTS)."""
COMMERCIAL_MEMORY_JOINT_TARGET = COMMERCIAL_MEMORY.offset("joint_target")
COMMERCIAL_MEMORY_TARGET_TIME = COMMERCIAL_MEMORY.offset("target_time")
COMMERCIAL_MEMORY_REFERENCE = COMMERCIAL_MEMORY.offset("reference")
COMMERCIAL_MEMORY_TICK = COMMERCIAL_MEMORY.offset("tick")
COMMERCIAL_MEMORY_RING = COMMERCIAL_MEMORY.offset("ring")
COMMERCIAL_CONSTANTS = Layout(
    "commercial_constants", command_ticks=1, delay_ticks=1, lag_gain=1, lag_rate=1
)
"""The interface's constants: servo ticks per command n_c and of latency n_L (integers as
floats), the lag's per-tick gain a = 1 - exp(-w_b h) [-] and w_b = 2 pi f_b [1/s]."""
COMMERCIAL_CONSTANTS_COMMAND_TICKS = COMMERCIAL_CONSTANTS.offset("command_ticks")
COMMERCIAL_CONSTANTS_DELAY_TICKS = COMMERCIAL_CONSTANTS.offset("delay_ticks")
COMMERCIAL_CONSTANTS_LAG_GAIN = COMMERCIAL_CONSTANTS.offset("lag_gain")
COMMERCIAL_CONSTANTS_LAG_RATE = COMMERCIAL_CONSTANTS.offset("lag_rate")
MACRO_FORCE_CONSTANTS = Layout("macro_force_constants", x_a0=3, x_eq0=3, gain=1, period=1, z_max=1)
"""The macro-only force controller's constants: the macro tip and the equilibrium point at
t = 0 [m], the integral force gain k_f [m/(N*s)], the period T [s] and the bound on the
correction z [m]."""
MACRO_FORCE_CONSTANTS_X_A0 = MACRO_FORCE_CONSTANTS.offset("x_a0")
MACRO_FORCE_CONSTANTS_X_EQ0 = MACRO_FORCE_CONSTANTS.offset("x_eq0")
MACRO_FORCE_CONSTANTS_GAIN = MACRO_FORCE_CONSTANTS.offset("gain")
MACRO_FORCE_CONSTANTS_PERIOD = MACRO_FORCE_CONSTANTS.offset("period")
MACRO_FORCE_CONSTANTS_Z_MAX = MACRO_FORCE_CONSTANTS.offset("z_max")

# --- brake (the macro's holding brakes: mm_drake.hardware.dac_amplifier.brake_update, the
# safety monitor's brake command).
MICRO_GATE = Layout("micro_gate", closed=3, value=3)
"""The safety monitor's gate on the micro's three D/A channels, written at its tick for the
writes until the next: per channel 1.0 when closed (the value is written instead of the
command) and the value [N*m] (``safety_law.gate_settings``, ``safety_law.apply_gate``)."""
MICRO_GATE_CLOSED = MICRO_GATE.offset("closed")
MICRO_GATE_VALUE = MICRO_GATE.offset("value")
MACRO_GATE = Layout("macro_gate", closed=5, value=5)
"""The safety monitor's gate on the macro's five D/A channels (as MICRO_GATE) [-, N*m]."""
MACRO_GATE_CLOSED = MACRO_GATE.offset("closed")
MACRO_GATE_VALUE = MACRO_GATE.offset("value")
SERVO_GATE = Layout("servo_gate", closed=10, value=10)
"""The safety monitor's gate on the joint servos' target, per element of JOINT_TARGET (as
MICRO_GATE) [-, rad and rad/s]."""
SERVO_GATE_CLOSED = SERVO_GATE.offset("closed")
SERVO_GATE_VALUE = SERVO_GATE.offset("value")
BRAKE_COMMAND = Layout("brake_command", brake=5)
"""The safety monitor's brake command to the macro's holding brakes, one flag per macro joint
(1.0 = brake: the coil is switched off and the springs apply the brake)."""
SHAFT_STATE = Layout("shaft_state", q=5, v=5)
"""The macro's true joint angles [rad] and rates [rad/s], the shafts the brakes act on (the
plant's state: the brakes are physics, not a controller)."""
SHAFT_STATE_Q = SHAFT_STATE.offset("q")
SHAFT_STATE_V = SHAFT_STATE.offset("v")
BRAKE_CONFIG = Layout(
    "brake_config",
    holding_torque=5,
    stiffness=5,
    damping=5,
    engage_time=1,
    release_time=1,
    period=1,
)
"""The constants of ``brake_update``: per joint the holding torque [N*m], the stiffness
[N*m/rad] and damping [N*m*s/rad] of an engaged brake (joint side), the engage and release
times [s] and the update period [s]."""
BRAKE_CONFIG_HOLDING_TORQUE = BRAKE_CONFIG.offset("holding_torque")
BRAKE_CONFIG_STIFFNESS = BRAKE_CONFIG.offset("stiffness")
BRAKE_CONFIG_DAMPING = BRAKE_CONFIG.offset("damping")
BRAKE_CONFIG_ENGAGE_TIME = BRAKE_CONFIG.offset("engage_time")
BRAKE_CONFIG_RELEASE_TIME = BRAKE_CONFIG.offset("release_time")
BRAKE_CONFIG_PERIOD = BRAKE_CONFIG.offset("period")
BRAKE_STATE = Layout("brake_state", engaged=5, timer=5, q_lock=5, torque=5)
"""The holding brakes' state, per macro joint: 1.0 while engaged, the time the command has
differed from the engaged state [s], the anchor angle q_lock of the engaged brake [rad] and the
brake torque applied to the joint [N*m]."""
BRAKE_STATE_ENGAGED = BRAKE_STATE.offset("engaged")
BRAKE_STATE_TIMER = BRAKE_STATE.offset("timer")
BRAKE_STATE_Q_LOCK = BRAKE_STATE.offset("q_lock")
BRAKE_STATE_TORQUE = BRAKE_STATE.offset("torque")

# --- per-tick cost: messages computed once and split by C++ Demultiplexers -----------------------

TOOL_WRENCH = Layout("tool_wrench", wrench=6, contact_force_W=3)
"""ToolWrench's one output: the wrench on the tool about the tip in M, [m_M; f_M] (N*m, N;
Drake's SpatialForce order, the strain gauges' input), and the contact force of the work piece
on the tool in W (N, logged). One evaluation a plant step sums the contacts for both."""
TOOL_WRENCH_WRENCH = TOOL_WRENCH.offset("wrench")
TOOL_WRENCH_CONTACT_FORCE_W = TOOL_WRENCH.offset("contact_force_W")
