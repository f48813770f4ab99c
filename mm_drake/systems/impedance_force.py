"""The impedance law's force group (paper §3.0, Figure 11's fastest rate), and
``add_impedance_controller``, which adds both groups of the law to a diagram."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import Context, DiagramBuilder, DiscreteValues, LeafSystem

from mm_drake.dynamics.impedance_law import (
    force_group,
    gain_alpha,
    position_group,
    requested_gains,
)
from mm_drake.dynamics.micro_dynamics import STANDARD_GRAVITY_W
from mm_drake.jit import bind
from mm_drake.layouts import (
    FORCE_READING,
    IMPEDANCE_CONFIG_ALPHA,
    IMPEDANCE_CONFIG_BASE_MOTION_TERMS,
    IMPEDANCE_FAULT,
    MACRO_STATE,
    MICRO_SENSORS,
    PLANNER_TARGETS,
    POSITION_GROUP,
)
from mm_drake.params import ImpedanceParams, RobotParams
from mm_drake.systems.impedance_position import ImpedancePositionGroup

FAULT_NAMES = IMPEDANCE_FAULT.names
"""Entries of the ``fault`` output (1.0 = active), see ``mm_drake.layouts.IMPEDANCE_FAULT``."""


class ImpedanceForceGroup(LeafSystem):
    """Every ``ImpedanceParams.force_period``: the micro's impedance control law (kernel
    ``mm_drake.dynamics.impedance_law.force_group``, whose module docstring gives the law) with
    the position group's held terms (``position_group`` input, from ImpedancePositionGroup).

    Target of the tool tip X_R = x_a + R_WM x_i in W:
    F_ext = M_s (X_R'' - X_0'') + C_s (X_R' - X_0') + K_s (X_R - X_0) [N], per-axis M_s [kg],
    C_s [N*s/m], K_s [N/m]; the law gives

        tau = M(theta) theta''* + J^T (M_T J' theta' - F_tip) + D_F theta'
              + K_F theta - J^T M_T R^T g + tau_base                                   [N*m]

    with theta''* the joint acceleration that makes the tip follow that target. The
    kinematics (x_i, J' theta') are the paper's §1.1 approximation or the exact solution
    (``ImpedanceParams.kinematics``), evaluated at this rate. With ``base_motion_terms=False``
    the base-motion torque tau_base (§1.2) is dropped (the controller's dynamics then treats
    the base as at rest; the kinematic relation between X_R and x_i is kept).

    Gains pass a first-order filter g <- g + (1 - exp(-h/T)) (g_in - g) (T =
    ``gain_time_constant``, h = ``force_period``); invalid input gains (not all finite and > 0)
    are ignored and raise the gains fault. Faults (``fault`` output, FAULT_NAMES): non-finite
    sensor/motion/target inputs, an R_WM that is not a rotation, a refused position group or a
    singular Jacobian never become a torque: tau is then the safe torque
    K_F theta - J^T M_T R^T g of the held position group, and the estimates are held. An
    invalid force channel (f_x, f_y or f_z flagged invalid or not finite) degrades its axis
    only: its force is taken as zero and the force fault raised; the safety monitor decides
    whether the task may go on (``mm_drake.systems.safety_monitor``).

    The initialization event computes the position group from this system's own inputs (the
    position_group input still shows the state before initialization) and starts the gain
    filter at the input gains, so at t = 0 tau is the law's torque.

    Input ports: targets (PLANNER_TARGETS, 18: X_0, X_0', X_0'' in W, M_s, C_s, K_s);
    micro_sensors (MICRO_SENSORS, 6); force_reading (FORCE_READING, 10: f in M, f_valid);
    macro_state (MACRO_STATE, 24); position_group (POSITION_GROUP, 34).
    Output ports (state, no direct feedthrough): tau (3, N*m); x_i (3, the controller's tip
    estimate in M, m); X_R (3, the tool tip estimate in W, m); gains (9, the filtered M_s, C_s,
    K_s); fault (4, IMPEDANCE_FAULT).
    """

    def __init__(
        self,
        robot: RobotParams,
        params: ImpedanceParams | None = None,
        *,
        base_motion_terms: bool = True,
        gravity_W: np.ndarray = STANDARD_GRAVITY_W,
    ) -> None:
        """Args:
          robot: the mechanism (the controller's model of the micro, ``MicroDynamics``).
          params: gains, rates, gain filter and kinematics choice (default ImpedanceParams()).
          base_motion_terms: include the §1.2 base-motion torque (default True).
          gravity_W: gravity in W assumed by the controller, m/s^2.

        Raises:
          ValueError: naming the field and its range for any invalid parameter.
        """
        super().__init__()
        # The kernels this system calls at every tick, bound to their compiled code.
        bind(self, "_force_group", force_group)
        if not isinstance(base_motion_terms, bool):
            raise ValueError(f"base_motion_terms = {base_motion_terms!r}: must be True or False")
        # The position group's own model, parameters and checks (for the initialization).
        self._position = ImpedancePositionGroup(robot, params, gravity_W=gravity_W)
        params = self._position.params
        self._params = params
        self._base_motion_terms = base_motion_terms
        self._alpha = gain_alpha(params.force_period, params.gain_time_constant)
        self._config = self._position.config.copy()
        self._config[IMPEDANCE_CONFIG_BASE_MOTION_TERMS] = float(base_motion_terms)
        self._config[IMPEDANCE_CONFIG_ALPHA] = self._alpha
        self._config.flags.writeable = False
        nominal_gains = np.concatenate([params.mass, params.damping, params.stiffness])

        self._targets = self.DeclareVectorInputPort("targets", PLANNER_TARGETS.size)
        self._micro_sensors = self.DeclareVectorInputPort("micro_sensors", MICRO_SENSORS.size)
        self._force_reading = self.DeclareVectorInputPort("force_reading", FORCE_READING.size)
        self._macro_state = self.DeclareVectorInputPort("macro_state", MACRO_STATE.size)
        self._position_group = self.DeclareVectorInputPort("position_group", POSITION_GROUP.size)

        initial_position = self._position.terms(np.zeros(6), MACRO_STATE.pack(R_WM=np.eye(3)))
        tau_static = initial_position[POSITION_GROUP.slice("tau_static")]
        groups = dict(
            tau=self.DeclareDiscreteState(tau_static),
            x_i=self.DeclareDiscreteState(3),
            X_R=self.DeclareDiscreteState(3),
            gains=self.DeclareDiscreteState(nominal_gains),
            gains_target=self.DeclareDiscreteState(nominal_gains),
            fault=self.DeclareDiscreteState(IMPEDANCE_FAULT.size),
        )
        for name in ("tau", "x_i", "X_R", "gains", "fault"):
            self.DeclareStateOutputPort(name, groups[name])
        # plain ints: DiscreteValues.get_mutable_value takes them faster than the index objects
        self._tau, self._x_i, self._X_R, self._gains, self._gains_target, self._fault = (
            int(index) for index in groups.values()
        )
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=params.force_period, offset_sec=0.0, update=self._on_update
        )
        self.DeclareInitializationDiscreteUpdateEvent(self._on_initialization)

    @property
    def params(self) -> ImpedanceParams:
        """The parameters the group was built with."""
        return self._params

    @property
    def dynamics(self):
        """The controller's closed-form model of the micro (§1.2), ``MicroDynamics``."""
        return self._position.dynamics

    @property
    def kinematics(self) -> str:
        """The kinematics the law uses, "approx" (§1.1) or "exact"."""
        return self._params.kinematics

    @property
    def passes(self) -> int:
        """Passes of the approximate kinematics' link-angle recipe."""
        return self._position.passes

    @property
    def base_motion_terms(self) -> bool:
        """Whether the §1.2 base-motion torque is included."""
        return self._base_motion_terms

    @property
    def gain_alpha(self) -> float:
        """alpha = 1 - exp(-h/T) of the gain filter."""
        return self._alpha

    @property
    def position_group_system(self) -> ImpedancePositionGroup:
        """The position group with this system's model and parameters (for its kernel's
        arguments; not part of any diagram)."""
        return self._position

    @property
    def config(self) -> np.ndarray:
        """The IMPEDANCE_CONFIG vector of the group's kernel (read-only)."""
        return self._config

    def kernel_arguments(self) -> tuple:
        """(config,), the leading arguments of ``force_group``."""
        return (self._config,)

    def _update(self, context: Context, discrete_state: DiscreteValues, position) -> None:
        self._force_group(
            self._config,
            self._targets.Eval(context),
            self._micro_sensors.Eval(context),
            self._force_reading.Eval(context),
            self._macro_state.Eval(context),
            position,
            discrete_state.get_mutable_value(self._tau),
            discrete_state.get_mutable_value(self._x_i),
            discrete_state.get_mutable_value(self._X_R),
            discrete_state.get_mutable_value(self._gains),
            discrete_state.get_mutable_value(self._gains_target),
            discrete_state.get_mutable_value(self._fault),
        )

    def _on_update(self, context: Context, discrete_state: DiscreteValues) -> None:
        self._update(context, discrete_state, self._position_group.Eval(context))

    def _on_initialization(self, context: Context, discrete_state: DiscreteValues) -> None:
        position = np.zeros(POSITION_GROUP.size)
        position_group(
            self._config,
            self._micro_sensors.Eval(context),
            self._macro_state.Eval(context),
            position,
        )
        requested_gains(self._targets.Eval(context), discrete_state.get_mutable_value(self._gains))
        self._update(context, discrete_state, position)


def add_impedance_controller(
    builder: DiagramBuilder,
    robot: RobotParams,
    params: ImpedanceParams | None = None,
    base_motion_terms: bool = True,
) -> tuple[ImpedancePositionGroup, ImpedanceForceGroup]:
    """Adds both groups of the impedance law to ``builder`` and connects position_group ->
    force directly; the caller connects the inputs (micro_sensors and macro_state of both,
    targets and force_reading of the force group) and uses the force group's outputs.

    Returns:
      (position, force): the two systems.
    """
    position = builder.AddSystem(ImpedancePositionGroup(robot, params))
    force = builder.AddSystem(
        ImpedanceForceGroup(robot, params, base_motion_terms=base_motion_terms)
    )
    builder.Connect(position.GetOutputPort("position_group"), force.GetInputPort("position_group"))
    return position, force
