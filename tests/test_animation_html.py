"""The animation HTML is self-contained and shows the robot: rendered in headless Chromium
(Debian's chromium package), it differs from an empty MeshCat scene."""

import re
import shutil
import subprocess

import matplotlib.image
import numpy as np
import pytest
from pydrake.geometry import Meshcat
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from mm_drake.animation import (
    CAMERA_OFFSET_W,
    add_live_visualization,
    animation_html,
    camera_target,
)
from mm_drake.diagram import MakeMacroMicroStation
from mm_drake.plant import add_robot
from mm_drake.run import simulate, write_animation
from mm_drake.scenario import load_scenario

CHROMIUM = shutil.which("chromium")


def _screenshot(html_path, png_path, profile):
    subprocess.run(
        [
            CHROMIUM,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--use-gl=swiftshader",
            "--enable-unsafe-swiftshader",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--no-first-run",
            "--disable-quic",
            f"--user-data-dir={profile}",
            f"--screenshot={png_path}",
            "--window-size=640,480",
            "--virtual-time-budget=8000",
            f"file://{html_path}",
        ],
        check=True,
        capture_output=True,
        timeout=180,
    )
    return matplotlib.image.imread(str(png_path))[..., :3]


def test_animation_is_self_contained(tmp_path):
    scenario = load_scenario("approach_slide_leave", ["duration_s=0.1"])
    log, _ = simulate(scenario, progress=False)
    path = tmp_path / "animation.html"
    write_animation(scenario, log, path)
    html = path.read_text()
    # Nothing is fetched: no script, style or image is loaded from elsewhere.
    external = r"""<(script|link|img)\b[^>]*\b(src|href)\s*=\s*["']?(https?:)?//"""
    assert re.search(external, html) is None
    assert "embedded-json" in html and len(html) > 100_000


@pytest.mark.skipif(CHROMIUM is None, reason="Debian's chromium is not installed here")
def test_robot_is_drawn_in_headless_chromium(tmp_path):
    scenario = load_scenario("approach_slide_leave", ["duration_s=0.1"])
    log, _ = simulate(scenario, progress=False)
    robot_html = tmp_path / "animation.html"
    write_animation(scenario, log, robot_html)
    empty_html = tmp_path / "empty.html"
    empty_html.write_text(Meshcat().StaticHtml())
    robot = _screenshot(robot_html, tmp_path / "robot.png", tmp_path / "profile_a")
    empty = _screenshot(empty_html, tmp_path / "empty.png", tmp_path / "profile_b")
    assert robot.shape == empty.shape
    changed = np.any(np.abs(robot - empty) > 0.1, axis=-1).mean()
    assert changed > 0.01, f"only {changed:.2%} of the pixels differ from an empty scene"


def test_the_page_has_its_own_title_and_the_camera_is_on_the_pad():
    scenario = load_scenario("approach_slide_leave", ["duration_s=0.05"])
    log, _ = simulate(scenario, progress=False)
    html = animation_html(
        scenario, log["t"], log["positions"], log["contact_force_W"], log["p_WTool"]
    )
    assert "<title>mm_drake: approach_slide_leave (0.05 s)</title>" in html
    assert "Drake MeshCat" not in html
    # No contact yet: the camera looks at the pad where it starts, from CAMERA_OFFSET_W.
    target = camera_target(scenario, log["contact_force_W"], log["p_WTool"])
    np.testing.assert_array_equal(target, log["p_WTool"][0])
    assert np.linalg.norm(CAMERA_OFFSET_W) < 0.8


def test_camera_target_is_the_pad_while_it_touches():
    scenario = load_scenario("approach_slide_leave")
    p = np.array([[0.0, 0.0, 1.0], [0.1, 0.0, 0.2], [0.3, 0.0, 0.2], [0.0, 0.0, 1.0]])
    f = np.array([[0, 0, 0], [0, 0, 5.0], [0, 0, 5.0], [0, 0, 0]])
    np.testing.assert_allclose(camera_target(scenario, f, p), [0.2, 0.0, 0.2])
    still = np.zeros((2, 3))
    np.testing.assert_array_equal(
        camera_target(scenario, still, still), scenario.robot.workpiece.position
    )


def test_live_visualization_draws_the_station_and_its_contacts():
    scenario = load_scenario("approach_slide_leave")
    builder = DiagramBuilder()
    station = MakeMacroMicroStation(scenario)
    builder.AddSystem(station.diagram)
    meshcat = Meshcat()
    add_live_visualization(builder, station.diagram, meshcat)
    diagram = builder.Build()
    kinds = {type(system).__name__ for system in diagram.GetSystems()}
    assert {"MeshcatVisualizer", "ContactVisualizer"} <= kinds


def test_live_visualization_of_a_plant_and_scene_graph():
    scenario = load_scenario("approach_slide_leave")
    builder = DiagramBuilder()
    robot = add_robot(builder, scenario.robot, time_step=scenario.time_step)
    meshcat = Meshcat()
    add_live_visualization(builder, (robot.plant, robot.scene_graph), meshcat)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = robot.plant.GetMyContextFromRoot(context)
    robot.plant.get_actuation_input_port().FixValue(
        plant_context, np.zeros(robot.plant.num_actuators())
    )
    Simulator(diagram, context).AdvanceTo(0.01)
    assert meshcat.HasPath("/drake/illustration")
