"""The shipped Foxglove layout: every panel it places is configured, and every topic it shows is recorded."""

from __future__ import annotations

import json
import re
from pathlib import Path

from rebar_planner.nodes.recorder import PROJECT_TOPICS

LAYOUT = Path(__file__).resolve().parents[1] / "config" / "foxglove" / "rebar_planner.json"


def _panels(tree) -> list[str]:
    if isinstance(tree, str):
        return [tree]
    return _panels(tree["first"]) + _panels(tree["second"])


def test_the_layout_places_exactly_its_configured_panels():
    layout = json.loads(LAYOUT.read_text())
    assert sorted(_panels(layout["layout"])) == sorted(layout["configById"])


def test_every_topic_the_layout_shows_is_one_the_recorder_records():
    text = LAYOUT.read_text()
    shown = set(re.findall(r'"(/[a-z_/]+?)(?:[.\[][^"]*)?"', text)) - {"/move_base_simple/goal", "/clicked_point"}
    assert shown, "no topic found in the layout"
    recorded = {topic if topic.startswith("/") else f"/{topic}" for topic in PROJECT_TOPICS}  # a root recorder's
    assert shown <= recorded, sorted(shown - recorded)
    assert {"/robot_description", "/rebar_grid/markers", "/diagnostics"} <= shown
