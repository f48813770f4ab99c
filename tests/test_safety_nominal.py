"""The safety monitor raises no event on the bundled nominal tasks (the momentum residual
observer's threshold is above their noise floor, docs/safety.md): each run for 2 s, through its
touch and into its slide or pass (deburr_edge's velocity-unit glitch on arm 2 at 1.31 s
included)."""

import dataclasses

import pytest

from mm_drake.run import safety_summary, simulate
from mm_drake.scenario import load_scenario


@pytest.mark.parametrize(
    "name", ["approach_slide_leave", "polish_plate", "polish_incline", "deburr_edge"]
)
def test_no_safety_event_on_a_nominal_task(name):
    scenario = dataclasses.replace(load_scenario(name), duration_s=2.0)
    log, _ = simulate(scenario, progress=False)
    safety = safety_summary(log)
    assert safety["events"] == [] and safety["final_mode"] == "run", safety
