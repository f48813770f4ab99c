"""The impedance law's position group (paper Figure 11, the slower of its two rates)."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem

from mm_drake.dynamics.impedance_law import position_group
from mm_drake.dynamics.micro_dynamics import STANDARD_GRAVITY_W, MicroDynamics
from mm_drake.jit import bind
from mm_drake.kinematics.micro_approx import APPROXIMATION_PASSES
from mm_drake.kinematics.micro_geometry import MicroGeometry
from mm_drake.kinematics.micro_kinds import kind_of
from mm_drake.layouts import IMPEDANCE_CONFIG, MACRO_STATE, MICRO_SENSORS, POSITION_GROUP
from mm_drake.params import ImpedanceParams, RobotParams, validate


class ImpedancePositionGroup(LeafSystem):
    """Every ``ImpedanceParams.position_period``: from the sampled theta and R_WM, the terms of
    the impedance law that depend on the configuration only (kernel
    ``mm_drake.dynamics.impedance_law.position_group``):

        J(theta), J^-1 (cofactors), M(theta) = J^T M_T J + I            [m/rad, rad/m, kg*m^2]
        tau_static = K_F theta - J^T M_T R^T g                                          [N*m]

    A non-finite theta, an R_WM that is not a rotation (``mm_drake.dynamics.rotation``) or a
    singular J hold the last terms and set the group's fault entry. An initialization event
    computes the group from the inputs at the start.

    Input ports: micro_sensors (MICRO_SENSORS, 6: theta [rad], theta_dot [rad/s]);
    macro_state (MACRO_STATE, 24).
    Output port: position_group (POSITION_GROUP, 34), the state (no direct feedthrough).
    """

    def __init__(
        self,
        robot: RobotParams,
        params: ImpedanceParams | None = None,
        *,
        gravity_W: np.ndarray = STANDARD_GRAVITY_W,
    ) -> None:
        """Args:
          robot: the mechanism (the controller's model of the micro, ``MicroDynamics``).
          params: the rates and the kinematics choice (default ImpedanceParams()).
          gravity_W: gravity in W assumed by the controller, m/s^2.

        Raises:
          ValueError: naming the field and its range for any invalid parameter.
        """
        super().__init__()
        # The kernel this system calls at every tick, bound to its compiled code.
        bind(self, "_position_group", position_group)
        params = ImpedanceParams() if params is None else params
        validate(params, prefix="impedance.")
        validate(robot, prefix="robot.")
        self._params = params
        self._dynamics = MicroDynamics.from_params(robot, gravity_W=gravity_W)
        self._passes = APPROXIMATION_PASSES
        self._config = IMPEDANCE_CONFIG.pack(
            kind=kind_of(params.kinematics),
            passes=self._passes,
            geometry=MicroGeometry.from_params(robot.micro).vector,
            model=self._dynamics.vector,
        )
        self._config.flags.writeable = False
        self._micro_sensors = self.DeclareVectorInputPort("micro_sensors", MICRO_SENSORS.size)
        self._macro_state = self.DeclareVectorInputPort("macro_state", MACRO_STATE.size)
        group = self.DeclareDiscreteState(self.terms(np.zeros(6), _MACRO_AT_REST))
        self.DeclareStateOutputPort("position_group", group)
        self._group = int(group)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=params.position_period, offset_sec=0.0, update=self._on_update
        )
        self.DeclareInitializationDiscreteUpdateEvent(self._on_update)

    @property
    def params(self) -> ImpedanceParams:
        """The parameters the group was built with."""
        return self._params

    @property
    def dynamics(self) -> MicroDynamics:
        """The controller's closed-form model of the micro (§1.2)."""
        return self._dynamics

    @property
    def kinematics(self) -> str:
        """The kinematics the law uses, "approx" (§1.1) or "exact"."""
        return self._params.kinematics

    @property
    def passes(self) -> int:
        """Passes of the approximate kinematics' link-angle recipe."""
        return self._passes

    @property
    def config(self) -> np.ndarray:
        """The IMPEDANCE_CONFIG vector of the group's kernel (read-only; base_motion_terms and
        alpha zero)."""
        return self._config

    def kernel_arguments(self) -> tuple:
        """(config,), the leading arguments of ``position_group``."""
        return (self._config,)

    def terms(
        self, micro_sensors: np.ndarray, macro_state: np.ndarray, held: np.ndarray | None = None
    ) -> np.ndarray:
        """The group's update from the two input vectors, starting from ``held`` (default: a
        group of zeros, fault 1.0 if refused)."""
        out = np.zeros(POSITION_GROUP.size) if held is None else np.array(held, dtype=float)
        position_group(
            self._config,
            np.asarray(micro_sensors, dtype=float),
            np.asarray(macro_state, dtype=float),
            out,
        )
        return out

    def _on_update(self, context: Context, discrete_state: DiscreteValues) -> None:
        self._position_group(
            self._config,
            self._micro_sensors.Eval(context),
            self._macro_state.Eval(context),
            discrete_state.get_mutable_value(self._group),
        )


_MACRO_AT_REST = MACRO_STATE.pack(R_WM=np.eye(3))
