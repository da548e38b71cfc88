"""Finding a lost line again: the search's state machine on stubbed frame sequences, the
geometric law's and the driver's use of it, and its configuration."""

from __future__ import annotations

import math

import pytest

from selfdrive.config import Config, SearchConfig, config_from_dict
from selfdrive.control import search
from selfdrive.control.driver import Driver
from selfdrive.control.signs import Mode
from selfdrive.errors import ConfigError
from selfdrive.types import LaneObservation, LinesSeen, PathFit, RoadObservation

CFG = SearchConfig()
DT = 1 / 30


def road_obs(centre: PathFit | None, seen: LinesSeen = LinesSeen.BOTH) -> LaneObservation:
    """What road perception reports for a lane centred on the robot (or none)."""
    road = RoadObservation(seen, None, None, centre, 0.40, True, 1.0, range_m=(0.31, 1.0), near_centre=centre,
                           near_at_m=0.41)
    return LaneObservation(centre is not None, -1.0, -1.0, 0.0, (), 640, 480, road)


def run(frames: list[bool], can_turn: bool = True, side: float = 1.0, cfg: SearchConfig = CFG):
    """Steps of a search started at t = 0 on a sequence of frames (True: a lane in view),
    the turn rate of each command fed back as the robot's turn."""
    state, wz, out = search.start(0.0, side), 0.0, []
    for i, seen in enumerate(frames):
        t = (i + 1) * DT
        step = search.seen(state, cfg, t, wz) if seen else search.lost(state, cfg, t, wz, can_turn)
        out.append(step)
        state = step.state
        wz = step.cmd.wz_radps if step.cmd is not None else 0.0
        if step.cmd is None:
            break
    return out


def test_the_robot_waits_stopped_then_turns_towards_where_it_last_saw_the_lane():
    for side, sign in ((1.0, 1.0), (-1.0, -1.0)):
        steps = run([False] * 60, side=side)
        waiting = [s for s in steps if s.state.phase is search.Phase.WAIT]
        assert len(waiting) == pytest.approx(CFG.wait_s / DT, abs=1)
        assert all(s.cmd.is_zero() for s in waiting)
        turning = [s for s in steps if s.state.phase is search.Phase.TURN]
        assert turning and all(s.cmd.wz_radps == sign * CFG.wz_radps and s.cmd.vx_mps == 0.0 for s in turning)


def test_the_sweep_turns_to_the_angle_then_back_to_the_angle_on_the_other_side():
    n = int((CFG.total_s - 0.5) / DT)
    steps = run([False] * n)
    turned = [s.state.turned_rad for s in steps]
    limit = math.radians(CFG.angle_deg)
    assert max(turned) == pytest.approx(limit, abs=CFG.wz_radps * DT * 1.5)
    assert min(turned) == pytest.approx(-limit, abs=CFG.wz_radps * DT * 1.5)
    # left first (the lane's side), then right
    assert turned.index(max(turned)) < turned.index(min(turned))


def test_a_lane_seen_for_the_confirmation_time_ends_the_search():
    steps = run([False] * 50 + [True] * 10)
    confirming = [s for s in steps if s.state.phase is search.Phase.CONFIRM]
    assert all(s.cmd.is_zero() for s in confirming)  # it stands still while it confirms
    assert steps[-1].cmd is None and steps[-1].reason.startswith("line found again")
    assert len(confirming) == pytest.approx(CFG.confirm_s / DT, abs=1)


def test_a_lane_seen_for_one_frame_does_not_end_the_search():
    steps = run([False] * 50 + [True] + [False] * 20)
    assert all(s.cmd is not None for s in steps)
    assert steps[-1].state.phase is search.Phase.TURN


def test_the_search_gives_up_with_a_hold_after_its_total_time():
    cfg = SearchConfig(total_s=3.0)
    steps = run([False] * int(4.0 / DT), cfg=cfg)
    held = [i for i, s in enumerate(steps) if s.hold]
    assert held and (held[0] + 1) * DT == pytest.approx(3.0, abs=DT)
    assert "no line found in 3 s" in steps[held[0]].reason
    # once given up, a line in view does not move the robot
    step = search.seen(steps[-1].state, cfg, 5.0, 0.0)
    assert step.hold and step.cmd.is_zero()


def test_a_chassis_that_cannot_turn_on_the_spot_waits_stopped():
    steps = run([False] * 200, can_turn=False)
    assert all(s.cmd.is_zero() for s in steps)
    assert "cannot turn on the spot" in steps[-1].reason


def _driver(**cfg) -> Driver:
    return Driver(config_from_dict(cfg))


def _lost_then_found(driver: Driver, lost_s: float, found_frames: int):
    """A lane for 10 frames, none for ``lost_s``, then a straight lane again."""
    state = driver.initial_state(0.0)
    seen = road_obs(PathFit(0.0, 0.0, 0.0))
    none = road_obs(None, seen=LinesSeen.NONE)
    t, log = 0.0, []
    for i in range(10 + int(lost_s / DT) + found_frames):
        lane = seen if i < 10 or i >= 10 + int(lost_s / DT) else none
        state, cmd, dbg = driver.step(state, lane, None, t)
        log.append((t, cmd, dbg))
        t += DT
    return state, log


def test_the_geometric_law_searches_and_resumes_lane_keeping_when_the_line_is_back():
    state, log = _lost_then_found(_driver(), 7.0, 10)
    reasons = [d.reason for _, _, d in log]
    assert any(r.startswith("line lost: searching") for r in reasons)
    assert any(c.wz_radps != 0.0 and c.vx_mps == 0.0 for _, c, _ in log)  # on the spot
    assert reasons[-1].startswith("lane keeping") and log[-1][1].vx_mps > 0.0
    assert state.mode is Mode.LANE


def test_the_driver_holds_the_robot_when_the_search_gives_up():
    state, log = _lost_then_found(_driver(search={"total_s": 2.0}), 8.0, 10)
    assert state.mode is Mode.HELD
    held = [d for _, _, d in log if d.transitions]
    assert held[-1].transitions[-1].reason.startswith("line lost: no line found in 2 s")
    assert all(c.is_zero() for _, c, _ in log[-10:])  # the line back does not release it


@pytest.mark.parametrize(("cfg", "searches"), [
    ({}, True), ({"steering": {"law": "original"}}, False), ({"search": {"enabled": False}}, False),
])
def test_the_search_is_on_by_default_for_the_geometric_law_only(cfg, searches):
    _, log = _lost_then_found(_driver(**cfg), 7.0, 0)
    assert any(d.reason.startswith("line lost: searching") for _, _, d in log) is searches


@pytest.mark.parametrize(("key", "value"), [
    ("wait_s", -1.0), ("wz_radps", 0.0), ("wz_radps", 5.0), ("angle_deg", 0.0), ("angle_deg", 200.0),
    ("confirm_s", -0.1), ("total_s", 0.0), ("enabled", "yes"),
])
def test_out_of_range_search_keys_are_refused_naming_the_key(key, value):
    with pytest.raises(ConfigError, match=f"search.{key}"):
        config_from_dict({"search": {key: value}})


def strips_obs(x_frac: float | None) -> LaneObservation:
    """What the original's strip chain reports: the yellow line at ``x_frac`` of the width (or none)."""
    if x_frac is None:
        return LaneObservation(False, -1.0, -1.0, 0.0, (), 640, 480)
    return LaneObservation(True, 640 * x_frac, 640 * x_frac, 0.0, (), 640, 480)


@pytest.mark.parametrize(("x_frac", "way"), [(0.05, 1.0), (0.25, -1.0)])
def test_the_original_law_searches_when_told_to_first_towards_where_the_line_was(x_frac, way):
    driver = _driver(steering={"law": "original"}, search={"enabled": True})
    state, t, log = driver.initial_state(0.0), 0.0, []
    frames = [x_frac] * 10 + [None] * int(4.0 / DT) + [x_frac] * 10
    for x in frames:
        state, cmd, dbg = driver.step(state, strips_obs(x), None, t)
        log.append((cmd, dbg.reason))
        t += DT
    turning = [c for c, r in log if r.startswith("line lost: searching")]
    # the set-point is 0.125 of the width: a line left of it was last seen on the left
    assert turning and all(c.vx_mps == 0.0 and c.wz_radps == way * CFG.wz_radps for c in turning)
    assert any(r == "line lost: a line in view, confirming" for _, r in log)
    assert log[-1][1] == "lane keeping" and log[-1][0].vx_mps > 0.0 and state.mode is Mode.LANE


def test_the_original_law_stops_for_good_by_default():
    driver = _driver(steering={"law": "original"})
    state, t = driver.initial_state(0.0), 0.0
    reasons = []
    for x in [0.2] * 10 + [None] * int(4.0 / DT):
        state, cmd, dbg = driver.step(state, strips_obs(x), None, t)
        reasons.append(dbg.reason)
        t += DT
    assert reasons[-1] == "line lost: stopped" and cmd.is_zero()


def test_the_default_config_searches():
    assert Config().search.enabled is None and Driver().law.searches  # type: ignore[attr-defined]


def _turning(turned_deg: float) -> search.SearchState:
    return search.SearchState(search.Phase.TURN, 0.0, 2.0, math.radians(turned_deg), 1.0)


def test_a_found_lane_at_an_angle_is_turned_to_before_the_robot_drives():
    step = search.seen(_turning(20.0), CFG, 2.2, 0.0, math.radians(-30.0))
    assert step.cmd.vx_mps == 0.0 and step.cmd.wz_radps == -CFG.wz_radps
    assert step.reason.startswith("line found: turning to the lane")
    aligned = search.seen(step.state, CFG, 2.5, 0.0, math.radians(3.0))
    assert aligned.cmd is None  # seen for 0.3 s and within 10 deg of the heading


def test_a_line_that_would_take_the_robot_past_its_sweep_is_not_the_lane():
    # 80 deg turned and the line a further 40 deg on: the lane seen back to front, or another road
    step = search.seen(_turning(80.0), CFG, 2.2, 0.0, math.radians(40.0))
    assert step.state.phase is search.Phase.TURN and step.cmd.wz_radps != 0.0


def test_a_lane_that_flickers_while_the_robot_turns_to_it_is_still_turned_to():
    step = search.seen(_turning(20.0), CFG, 2.2, 0.0, math.radians(30.0))
    flicker = search.lost(step.state, CFG, 2.2 + DT, step.cmd.wz_radps, True)
    assert flicker.cmd.wz_radps == step.cmd.wz_radps and flicker.state.phase is search.Phase.CONFIRM
    gone = search.lost(flicker.state, CFG, 2.2 + search.GRACE_S + 2 * DT, step.cmd.wz_radps, True)
    assert gone.state.phase is search.Phase.TURN


def test_turning_to_the_lane_ends_when_it_seems_to_lie_the_other_way():
    # in a tight curve the lane's heading jumps with the lines in view: no turning back and forth
    step = search.seen(_turning(-20.0), CFG, 2.2, 0.0, math.radians(-35.0))
    assert step.cmd.wz_radps < 0.0
    step = search.seen(step.state, CFG, 2.2 + DT, step.cmd.wz_radps, math.radians(45.0))
    assert step.cmd is not None and step.cmd.is_zero()  # standing, confirming
    done = search.seen(step.state, CFG, 2.4, 0.0, math.radians(45.0))
    assert done.cmd is None
