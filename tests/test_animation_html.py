"""The animation HTML is self-contained and shows the robot: rendered in headless Chromium
(Debian's chromium package), it differs from an empty MeshCat scene."""

import re
import shutil
import subprocess

import matplotlib.image
import numpy as np
import pytest
from pydrake.geometry import Meshcat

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
