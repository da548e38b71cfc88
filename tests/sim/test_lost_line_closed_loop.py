"""A lost line found again, closed-loop: a robot that starts looking away from its lane waits,
turns on the spot towards it, confirms it and drives the lane to its end."""

from __future__ import annotations

import pytest

from selfdrive.sim.runner import run_scenario
from selfdrive.sim.scenario import scenario_from_dict

pytestmark = pytest.mark.slow


def scenario(yaw_deg: float, vehicle: str = "mecanum", search: dict | None = None) -> dict:
    return {
        "name": "look-away",
        "description": "A straight lane; the robot starts on it turned away, with no line in view.",
        "world": {"lane_width_m": 0.40, "route": [{"straight": 3.0}]},
        "start": {"s_m": 0.3, "offset_m": 0.0, "yaw_deg": yaw_deg},
        "vehicle": {"model": vehicle},
        "end": {"s_m": 1.6, "parked_hold_s": None},
        "time_limit_s": 40,
        "config": {"search": search} if search else {},
        "expect": {"max_rms_lateral_error_m": 0.03, "max_lateral_error_m": 0.06, "max_lane_departures": 0,
                   "min_distance_m": 1.2},
    }


def run(sc: dict):
    reasons: list[str] = []
    report, _ = run_scenario(scenario_from_dict(sc, sc["name"]), sinks=[lambda rec: reasons.append(rec.debug.reason)])
    return report, reasons


@pytest.mark.parametrize(("yaw_deg", "vehicle"), [(-80.0, "mecanum"), (60.0, "differential")])
def test_a_robot_turned_away_from_its_lane_finds_it_and_drives_it(yaw_deg, vehicle):
    report, reasons = run(scenario(yaw_deg, vehicle))
    assert report.success, report.failures
    assert any(r.startswith("line lost: searching") for r in reasons)
    assert any(r.startswith("line found") for r in reasons)
    assert reasons[-1].startswith("lane keeping")


def test_without_the_search_the_robot_turned_away_stays_where_it_is():
    report, reasons = run(scenario(-80.0, search={"enabled": False}))
    assert not report.success
    assert report.metrics["distance_m"] < 0.05 and set(reasons) == {"line lost: stopped"}


def test_a_robot_turned_away_counts_its_stop_as_out_of_view_and_one_blind_to_its_lines_as_in_view():
    # turned away: stopped for a lost line with no lane line in the camera's view
    report, _ = run(scenario(-80.0, search={"enabled": False}))
    assert report.metrics["line_lost_stopped_s"] > 10.0 and report.metrics["line_lost_in_view_s"] == 0.0
    assert not any("lane line was in the camera's view" in f for f in report.failures)
    # on its lane but with colour limits no pixel meets: stopped with both lines in view
    sc = scenario(0.0, search={"enabled": False})
    sc["config"]["lane"] = {"lab_min": [0, 0, 250], "lab_max": [1, 1, 255], "white_lab_min": [0, 0, 0],
                            "white_lab_max": [1, 1, 1]}
    sc["time_limit_s"] = 5
    report, reasons = run(sc)
    assert report.metrics["line_lost_in_view_s"] == pytest.approx(report.metrics["line_lost_stopped_s"], abs=0.05)
    assert report.metrics["line_lost_in_view_s"] > 3.0
    assert "ended stopped for a lost line while a lane line was in the camera's view" in report.failures
