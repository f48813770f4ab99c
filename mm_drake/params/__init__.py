"""All parameters of the model, typed, with units and provenance (see ``base.param``)."""

from mm_drake.params.base import provenance, validate
from mm_drake.params.hardware import (
    BrakeParams,
    DacFault,
    DacParams,
    EncoderDropout,
    EncoderGlitch,
    EncoderParams,
    GaugeFault,
    HardwareParams,
    StrainGaugeParams,
    VelocityParams,
)
from mm_drake.params.impedance import ImpedanceParams
from mm_drake.params.macro_control import (
    JointServoParams,
    MacroControlParams,
    MacroIkParams,
    MacroTrajectoryParams,
)
from mm_drake.params.robot import (
    MacroParams,
    MicroParams,
    RobotParams,
    ToolParams,
    WorkpieceParams,
)

__all__ = [
    "BrakeParams",
    "DacFault",
    "DacParams",
    "EncoderDropout",
    "EncoderGlitch",
    "EncoderParams",
    "GaugeFault",
    "HardwareParams",
    "StrainGaugeParams",
    "VelocityParams",
    "ImpedanceParams",
    "JointServoParams",
    "MacroControlParams",
    "MacroIkParams",
    "MacroParams",
    "MacroTrajectoryParams",
    "MicroParams",
    "RobotParams",
    "ToolParams",
    "WorkpieceParams",
    "provenance",
    "validate",
]
