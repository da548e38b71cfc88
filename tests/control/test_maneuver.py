"""Park plans: segment timing, stepping with any clock, abort, and where the two-arc plan ends."""

from __future__ import annotations

import math

import pytest

from selfdrive.config import ParkConfig
from selfdrive.control.maneuver import (
    Plan,
    PlanState,
    Segment,
    abort,
    advance,
    park_plan,
    start,
    strafe_park_plan,
    two_arc_angle_rad,
    two_arc_park_plan,
)
from selfdrive.types import STOP, Twist

T0 = 100.0  # plans start at an arbitrary clock reading, not at zero
FORWARD_S = 0.25 / 0.15  # 1.667 s
SETTLE_S = 0.3


def test_strafe_plan_is_settle_forward_pause_strafe_right():
    plan = strafe_park_plan(ParkConfig())
    assert plan.name == "strafe"
    assert [s.label for s in plan.segments] == ["settle", "forward", "pause", "strafe"]
    assert [s.twist for s in plan.segments] == [STOP, Twist(0.15, 0.0, 0.0), STOP, Twist(0.0, -0.15, 0.0)]
    assert [s.planned_s for s in plan.segments] == pytest.approx([SETTLE_S, FORWARD_S, SETTLE_S, FORWARD_S])
    assert plan.planned_s == pytest.approx(2 * SETTLE_S + 2 * FORWARD_S)


# offsets from the start: boundaries at 0.3, 1.967, 2.267, 3.933 s
TIMELINE = [
    (0.0, "settle", STOP),
    (0.29, "settle", STOP),
    (0.31, "forward", Twist(0.15, 0.0, 0.0)),
    (1.96, "forward", Twist(0.15, 0.0, 0.0)),
    (1.97, "pause", STOP),
    (2.26, "pause", STOP),
    (2.27, "strafe", Twist(0.0, -0.15, 0.0)),
    (3.93, "strafe", Twist(0.0, -0.15, 0.0)),
    (3.94, None, STOP),
    (1e4, None, STOP),
]


@pytest.mark.parametrize(("offset_s", "label", "twist"), TIMELINE)
def test_strafe_plan_commands_each_segment_for_its_planned_time_then_stops(offset_s, label, twist):
    state, cmd = advance(start(strafe_park_plan(ParkConfig()), T0), T0 + offset_s)
    assert cmd == twist
    assert (state.segment.label if state.segment else None) == label
    assert state.done is (label is None)


@pytest.mark.parametrize("step_s", [0.001, 1 / 30, 0.25, 1.3])
@pytest.mark.parametrize("offset_s", [o for o, _, _ in TIMELINE[:-1]])
def test_coarse_and_fine_steps_reach_the_same_segment_at_the_same_time(step_s, offset_s):
    plan = strafe_park_plan(ParkConfig())
    jumped, jumped_cmd = advance(start(plan, T0), T0 + offset_s)
    state = start(plan, T0)
    n = int(offset_s / step_s)
    for i in range(n + 1):
        state, _ = advance(state, T0 + i * step_s)
    state, cmd = advance(state, T0 + offset_s)
    assert cmd == jumped_cmd
    assert state.index == jumped.index
    assert state.segment_start_s == pytest.approx(jumped.segment_start_s)


def test_segment_start_is_the_planned_end_of_the_previous_one_not_the_step_time():
    state, _ = advance(start(strafe_park_plan(ParkConfig()), T0), T0 + 1.0)
    assert state.segment_start_s == pytest.approx(T0 + SETTLE_S)


def test_plan_without_a_start_time_starts_at_the_first_advance():
    plan = strafe_park_plan(ParkConfig())
    state, cmd = advance(PlanState(plan), 7.0)
    assert (state.segment_start_s, state.index, cmd) == (7.0, 0, STOP)
    state, cmd = advance(state, 7.0 + SETTLE_S + 0.01)
    assert cmd == Twist(0.15, 0.0, 0.0)


@pytest.mark.parametrize("offset_s", [0.0, 1.0, 2.5, 10.0])
def test_abort_commands_a_stop_at_once_and_for_good(offset_s):
    state, _ = advance(start(strafe_park_plan(ParkConfig()), T0), T0 + offset_s)
    stopped = abort(state)
    assert stopped.done and stopped.segment is None
    for later_s in (0.0, 0.5, 100.0):
        stopped, cmd = advance(stopped, T0 + offset_s + later_s)
        assert cmd == STOP


# --- two arcs --------------------------------------------------------------------------


def integrate_unicycle(x: float, y: float, th: float, cmd: Twist, dt: float) -> tuple[float, float, float]:
    """Exact pose after holding a body-frame (vx, wz) command for dt (vy must be 0)."""
    v, w = cmd.vx_mps, cmd.wz_radps
    assert cmd.vy_mps == 0.0
    if abs(w) < 1e-12:
        return x + v * math.cos(th) * dt, y + v * math.sin(th) * dt, th
    th2 = th + w * dt
    return x + v / w * (math.sin(th2) - math.sin(th)), y - v / w * (math.cos(th2) - math.cos(th)), th2


def drive_plan(plan: Plan, step_s: float):
    """Run the plan through advance() and integrate its commands exactly; return poses and commands."""
    bounds, acc = [], 0.0
    for seg in plan.segments:
        acc += seg.planned_s
        bounds.append(acc)
    # every step boundary plus every segment boundary: each command is held over one interval
    ticks = sorted({i * step_s for i in range(int(acc / step_s) + 1)} | set(bounds) | {acc + 1.0})
    state = start(plan, T0)
    pose = (0.0, 0.0, 0.0)
    poses, cmds = [pose], []
    for a, b in zip(ticks, ticks[1:]):
        state, cmd = advance(state, T0 + a)
        pose = integrate_unicycle(*pose, cmd, b - a)
        poses.append(pose)
        cmds.append(cmd)
    return poses, cmds, state


@pytest.mark.parametrize(
    "cfg",
    [
        ParkConfig(),
        ParkConfig(forward_m=0.1, strafe_m=0.3, arc_radius_m=0.2),
        ParkConfig(strafe_m=0.38, arc_radius_m=0.5, reverse_speed_mps=0.2),
        ParkConfig(strafe_m=0.8, arc_radius_m=0.2),  # exactly the largest shift this radius allows
    ],
    ids=["defaults", "tight", "the wider variant", "limit"],
)
def test_two_arc_plan_ends_forward_m_ahead_and_strafe_m_right_with_the_heading_unchanged(cfg):
    poses, cmds, state = drive_plan(two_arc_park_plan(cfg), step_s=1 / 30)
    x, y, th = poses[-1]
    assert state.done and cmds[-1] == STOP
    assert x == pytest.approx(cfg.forward_m, abs=1e-9)
    assert y == pytest.approx(-cfg.strafe_m, abs=1e-9)
    assert th == pytest.approx(0.0, abs=1e-9)


def test_two_arc_plan_reverses_with_the_nose_swinging_left_and_never_strafes():
    cfg = ParkConfig()
    poses, cmds, _ = drive_plan(two_arc_park_plan(cfg), step_s=0.01)
    assert all(c.vy_mps == 0.0 for c in cmds)
    reversing = [c for c in cmds if c.vx_mps < 0]
    assert reversing and all(abs(c.vx_mps) == cfg.reverse_speed_mps for c in reversing)
    peak = max(th for _, _, th in poses)
    assert peak == pytest.approx(two_arc_angle_rad(cfg.strafe_m, cfg.arc_radius_m), abs=1e-9)


@pytest.mark.parametrize(("lateral_m", "radius_m"), [(0.25, 0.35), (0.1, 1.0), (0.0, 0.3), (1.2, 0.3)])
def test_two_arc_angle_gives_the_lateral_shift_in_closed_form(lateral_m, radius_m):
    theta = two_arc_angle_rad(lateral_m, radius_m)
    assert 2 * radius_m * (1 - math.cos(theta)) == pytest.approx(lateral_m, abs=1e-12)


def test_two_arc_angle_rejects_a_shift_beyond_four_radii():
    with pytest.raises(ValueError, match="arc radius of at least 0.25 m"):
        two_arc_angle_rad(1.0, 0.2)


# --- choosing the plan -----------------------------------------------------------------


@pytest.mark.parametrize(
    ("plan", "chassis", "expected"),
    [
        ("auto", "mecanum", "strafe"),
        ("auto", "differential", "two_arc"),
        ("auto", "ackermann", "two_arc"),
        ("two_arc", "mecanum", "two_arc"),
        ("strafe", "mecanum", "strafe"),
        ("two_arc", "ackermann", "two_arc"),
    ],
)
def test_park_plan_strafes_on_mecanum_and_uses_two_arcs_otherwise(plan, chassis, expected):
    assert park_plan(ParkConfig(plan=plan), chassis).name == expected


@pytest.mark.parametrize("chassis", ["differential", "ackermann"])
def test_strafe_plan_on_a_chassis_that_cannot_strafe_raises(chassis):
    with pytest.raises(ValueError, match=f"a {chassis} chassis cannot strafe"):
        park_plan(ParkConfig(plan="strafe"), chassis)


# --- segments --------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({}, "exactly one of duration_s, distance_m"),
        ({"duration_s": 1.0, "distance_m": 1.0}, "exactly one of duration_s, distance_m"),
        ({"twist": STOP, "distance_m": 0.5}, "covers a distance but has no linear speed"),
    ],
)
def test_bad_segment_is_rejected(kwargs, match):
    kwargs.setdefault("twist", Twist(0.1, 0.0, 0.0))
    with pytest.raises(ValueError, match=match):
        Segment("bad", **kwargs)


def test_distance_segment_that_only_turns_is_rejected_at_construction():
    with pytest.raises(ValueError, match="covers a distance but has no linear speed"):
        Segment("spin", Twist(0.0, 0.0, 1.0), distance_m=0.5)


@pytest.mark.parametrize(
    ("segment", "planned_s"),
    [
        (Segment("f", Twist(0.15, 0.0, 0.0), distance_m=0.25), 0.25 / 0.15),
        (Segment("d", Twist(0.3, 0.4, 0.0), distance_m=1.0), 2.0),  # speed is the vector norm
        (Segment("r", Twist(-0.1, 0.0, 0.0), distance_m=0.2), 2.0),
        (Segment("w", STOP, duration_s=0.7), 0.7),
    ],
)
def test_segment_planned_time_is_its_duration_or_distance_over_speed(segment, planned_s):
    assert segment.planned_s == pytest.approx(planned_s)
