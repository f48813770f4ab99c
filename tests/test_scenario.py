"""Scenarios: bundled files load, unknown keys and bad values are refused with the field named."""

import pytest

from mm_drake.scenario import bundled_scenarios, dump_scenario, load_scenario

REQUIRED = {
    "approach_slide_leave",
    "polish_plate",
    "polish_incline",
    "polish_curved",
    "deburr_edge",
    "disturbance",
}


def test_bundled_scenarios_load_and_validate():
    names = set(bundled_scenarios())
    assert REQUIRED <= names
    for name in names:
        scenario = load_scenario(name)
        assert scenario.name == name
        assert scenario.duration_s > 0


def test_override_sets_nested_field():
    scenario = load_scenario(
        "approach_slide_leave",
        ["impedance.stiffness=[800,800,1500]", "duration_s=1.5", "task.desired_force_N=12"],
    )
    assert scenario.impedance.stiffness == [800.0, 800.0, 1500.0]
    assert scenario.duration_s == 1.5
    assert scenario.task.desired_force_N == 12.0


@pytest.mark.parametrize(
    "override, field",
    [
        ("impedance.stiffness=[800,800]", "impedance.stiffness"),
        ("impedance.mass=[0.1,-0.1,0.1]", "impedance.mass"),
        ("impedance.damping=[1,.nan,1]", "impedance.damping"),
        ("task.desired_force_N=40", "task.desired_force_N"),
        ("task.kind=fly", "task.kind"),
        ("duration_s=-1", "duration_s"),
        ("disturbance.force_W=[1,2]", "disturbance.force_W"),
        ("robot.workpiece.kind=table", "robot.workpiece.kind"),
        ("robot.micro.link_length=[0.15,0,0.15]", "robot.micro.link_length"),
        ("task.path_uv=[[0.0]]", "task.path_uv[0]"),
        ("impedance.stifness=[1,1,1]", "stifness"),
        ("no_such_key=1", "no_such_key"),
    ],
)
def test_bad_override_names_the_field(override, field):
    with pytest.raises(ValueError, match=field.replace("[", r"\[").replace("]", r"\]")):
        load_scenario("approach_slide_leave", [override])


def test_unknown_scenario_lists_the_choices():
    with pytest.raises(ValueError, match="approach_slide_leave"):
        load_scenario("no_such_scenario")


def test_yaml_file_with_unknown_key_is_refused(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("duration_s: 1.0\ntask: {kind: hold, colour: red}\n")
    with pytest.raises(ValueError, match="colour"):
        load_scenario(str(path))


def test_a_dumped_scenario_loads_back_the_same(tmp_path):
    scenario = load_scenario(
        "polish_incline", ["impedance.stiffness=[800,800,1500]", "task.desired_force_N=4"]
    )
    path = tmp_path / "resolved.yaml"
    path.write_text(dump_scenario(scenario))
    again = load_scenario(str(path))
    assert again == scenario
    assert again.name == "polish_incline" and again.impedance.stiffness == [800.0, 800.0, 1500.0]
