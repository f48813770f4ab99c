"""``mm-drake show``: a self-contained MeshCat HTML of the robot over a work piece."""

from __future__ import annotations

import pytest

from mm_drake.scene import write_scene_html


def test_scene_html_is_written_and_self_contained(tmp_path):
    path = write_scene_html(tmp_path / "demo", workpiece="burr_plate")
    assert path == tmp_path / "demo" / "robot.html"
    text = path.read_text()
    assert text.lstrip().lower().startswith("<!doctype html") or "<html" in text[:200].lower()
    assert "http://" not in text.split("<script", 1)[0]  # no external page resources up front
    assert len(text) > 100_000  # the recorded scene and animation are embedded


def test_scene_rejects_unknown_workpiece(tmp_path):
    with pytest.raises(ValueError, match="workpiece"):
        write_scene_html(tmp_path, workpiece="sphere")


def test_the_scene_page_names_the_work_piece(tmp_path):
    html = write_scene_html(tmp_path, workpiece="inclined_plate").read_text()
    assert "<title>mm_drake: robot over the inclined_plate (1 s)</title>" in html
