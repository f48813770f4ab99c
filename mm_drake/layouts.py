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

# --- Run log (mm_drake.run): the logged hardware vectors it splits into log keys.

ACTUATION = Layout("actuation", macro=5, micro=3, spindle=1)
"""The nine D/A channels (the station's ``tau_command`` and ``tau``), joint-side N*m: macro
joints 1-5, micro arms 1-3, spindle."""
GAUGE_READING = Layout("gauge_reading", force=3, moment=2)
"""The strain-gauge readings ``f`` (5): f_x, f_y, f_z [N] and m_x, m_y [N*m], frame M."""
