"""Parameter validation: every bad value raises ValueError naming the dotted field, before any
value reaches Drake (some Drake errors abort the process instead of raising)."""

from __future__ import annotations

import dataclasses
import math

import pytest
from pydrake.systems.framework import DiagramBuilder

from mm_drake.params import RobotParams, provenance, validate
from mm_drake.plant import add_robot

# (dotted field, bad value, text the error must contain)
BAD_CASES = [
    ("micro.stage_mass", [0.02, -0.02, 0.09], "micro.stage_mass"),
    ("micro.arm_length", [0.1, 0.1], "micro.arm_length"),
    ("micro.arm_length", [0.1, 0.2, 0.1], "micro.arm_length[1]"),
    ("micro.arm_inertia", [9e-4, math.nan, 9e-4], "micro.arm_inertia"),
    ("micro.flex_bearing_stiffness", [2.0, 0.0, 2.0], "micro.flex_bearing_stiffness"),
    ("micro.workspace_half_width", 0.05, "micro.workspace_half_width"),
    ("micro.total_mass", 1.0, "micro.total_mass"),
    ("micro.arm_angle_limit_deg", 60.0, "micro.arm_angle_limit_deg"),
    ("tool.pad_radius", 0.0, "tool.pad_radius"),
    ("tool.pad_friction", 3.0, "tool.pad_friction"),
    ("tool.spindle_mass", "heavy", "tool.spindle_mass"),
    ("macro.gear_ratio", [250.0, 250.0, math.inf, 100.0, 100.0], "macro.gear_ratio"),
    ("macro.lower_limit", [-2.79, 2.5, -1.4, -2.97, -1.92], "macro.lower_limit[1]"),
    ("macro.link_radius", [0.1, 0.07, -0.05, 0.04, 0.04], "macro.link_radius"),
    ("macro.effort_limit", [300.0, 450.0, 210.0, 65.0], "macro.effort_limit"),
    ("macro.joint_damping", [8.0, 8.0, 5.0, 0.5, -0.5], "macro.joint_damping"),
    ("workpiece.kind", "sphere", "workpiece.kind"),
    ("workpiece.incline_deg", 60.0, "workpiece.incline_deg"),
    ("workpiece.plate_size", [0.4], "workpiece.plate_size"),
    ("workpiece.position", [0.75, math.nan, 0.3], "workpiece.position"),
    ("workpiece.contact_stiffness", -1.0, "workpiece.contact_stiffness"),
]


def _with(path: str, value) -> RobotParams:
    params = RobotParams()
    *parents, name = path.split(".")
    owner = params
    for parent in parents:
        owner = getattr(owner, parent)
    setattr(owner, name, value)
    return params


def test_defaults_are_valid():
    validate(RobotParams())


@pytest.mark.parametrize(("path", "value", "named"), BAD_CASES, ids=[c[0] for c in BAD_CASES])
def test_bad_parameter_raises_value_error_naming_the_field(path, value, named):
    with pytest.raises(ValueError) as error:
        validate(_with(path, value))
    assert named in str(error.value)


@pytest.mark.parametrize(("path", "value", "named"), BAD_CASES[:4] + BAD_CASES[12:14])
def test_add_robot_validates_before_touching_drake(path, value, named):
    builder = DiagramBuilder()
    with pytest.raises(ValueError, match=named.replace("[", r"\[").replace("]", r"\]")):
        add_robot(builder, _with(path, value))
    assert builder.GetSystems() == []


def test_every_parameter_has_a_unit_and_a_provenance():
    rows = provenance(RobotParams())
    assert len(rows) > 50
    for name, _, unit, source in rows:
        assert unit, name
        assert source.startswith(("paper", "assumption", "derived")), (name, source)


def test_params_are_dataclasses_with_independent_lists():
    first, second = RobotParams(), RobotParams()
    first.micro.stage_mass[0] = 1.0
    assert second.micro.stage_mass[0] != 1.0
    assert dataclasses.is_dataclass(first.macro)
