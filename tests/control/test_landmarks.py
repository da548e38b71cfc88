"""Odometry and landmarks: cues remembered on the ground, confirmed over frames."""

from __future__ import annotations

import math

import numpy as np
import pytest

from selfdrive.control import landmarks as lm
from selfdrive.control.landmarks import Odom
from selfdrive.types import Twist


def test_odometry_straight_arc_and_strafe():
    o = Odom().advance(Twist(0.2, 0.0, 0.0), 1.0)
    assert (o.x_m, o.y_m, o.yaw_rad) == pytest.approx((0.2, 0.0, 0.0))
    # a quarter circle of radius 0.5 to the right
    v = 0.15
    w = -v / 0.5
    o = Odom()
    for _ in range(100):
        o = o.advance(Twist(v, 0.0, w), (math.pi / 2) / abs(w) / 100)
    assert (o.x_m, o.y_m, o.yaw_rad) == pytest.approx((0.5, -0.5, -math.pi / 2), abs=1e-9)
    # sideways from a robot facing +y: moves to -x
    o = Odom(0.0, 0.0, math.pi / 2).advance(Twist(0.0, -0.1, 0.0), 2.0)
    assert (o.x_m, o.y_m) == pytest.approx((0.2, 0.0), abs=1e-12)


def test_robot_and_odometry_frames_are_inverse():
    o = Odom(1.2, -0.4, 0.7)
    p = o.to_odom(0.5, -0.3)
    assert o.to_robot(*p) == pytest.approx((0.5, -0.3))


def _feed(points, t0=0.0, dt=1 / 30, gate=0.25):
    marks = ()
    for i, p in enumerate(points):
        if p is not None:
            marks = lm.observe(marks, "right", [(p[0], p[1], math.nan)], t0 + i * dt, gate)
    return marks


def test_one_sighting_never_confirms():
    marks = _feed([(1.0, -0.3)])
    assert len(marks) == 1
    assert lm.best(marks, "right", 4, 0.2, 0.05) is None


def test_confirmation_needs_hits_time_and_agreement():
    steady = _feed([(1.0, -0.3)] * 10)
    assert lm.best(steady, "right", 4, 0.2, 0.05) is not None
    assert lm.best(steady, "right", 11, 0.2, 0.05) is None  # too few
    assert lm.best(steady, "right", 4, 0.5, 0.05) is None  # not long enough (10 frames = 0.3 s)
    # sightings that scatter by 12 cm around one place do not agree
    rng = np.random.default_rng(1)
    scattered = _feed([(1.0 + rng.normal(0, 0.12), -0.3 + rng.normal(0, 0.12)) for _ in range(20)], gate=1.0)
    assert lm.best(scattered, "right", 4, 0.2, 0.05) is None


def test_jitter_and_dropouts_move_the_median_little():
    rng = np.random.default_rng(7)
    pts = [None if rng.random() < 0.3 else (2.0 + rng.normal(0, 0.02), 0.5 + rng.normal(0, 0.02))
           for _ in range(60)]
    marks = _feed(pts)
    m = lm.best(marks, "right", 4, 0.2, 0.05)
    assert m is not None
    assert math.dist(m.position, (2.0, 0.5)) < 0.01


def test_a_far_sighting_starts_its_own_landmark_and_a_used_one_stays_used():
    marks = _feed([(1.0, 0.0)] * 5)
    marks = lm.observe(marks, "right", [(3.0, 0.0, math.nan)], 1.0, 0.25)
    assert len(marks) == 2
    first = lm.best(marks, "right", 4, 0.0, 0.05)
    marks = lm.mark_used(marks, first)
    marks = lm.observe(marks, "right", [(1.01, 0.0, math.nan)], 1.1, 0.25)
    assert len(marks) == 2 and marks[0].used and len(marks[0].points) == 6
    assert lm.best(marks, "right", 4, 0.0, 0.05) is None  # the used one does not count again


def test_a_sign_read_as_two_classes_counts_as_the_class_read_most():
    """A go sign cut by the image's side read as park in 4 of 14 frames: the park landmark is
    confirmed on its own, but outvoted where the same place was read as go more often."""
    park = ()
    for i in range(4):
        park = lm.observe(park, "park", [(2.0, -0.3, math.nan)], i / 30, 0.25)
    assert lm.best(park, "park", 4, 0.05, 0.05, rivals=("right", "go"), rival_gate_m=0.25) is not None
    both = park
    for i in range(10):
        both = lm.observe(both, "go", [(2.0 + 0.003 * i, -0.3, math.nan)], 0.5 + i / 30, 0.25)
    assert lm.best(both, "park", 4, 0.05, 0.05) is not None  # no rivals given: as before
    assert lm.best(both, "park", 4, 0.05, 0.05, rivals=("right", "go"), rival_gate_m=0.25) is None
    # the go readings elsewhere (beyond the gate) do not outvote it
    apart = park
    for i in range(10):
        apart = lm.observe(apart, "go", [(3.0, -0.3, math.nan)], 0.5 + i / 30, 0.25)
    assert lm.best(apart, "park", 4, 0.05, 0.05, rivals=("right", "go"), rival_gate_m=0.25) is not None
    # and the class read most wins: more park than go readings confirm the park
    more = both
    for i in range(12):
        more = lm.observe(more, "park", [(2.0, -0.3, math.nan)], 1.0 + i / 30, 0.25)
    assert lm.best(more, "park", 4, 0.05, 0.05, rivals=("right", "go"), rival_gate_m=0.25) is not None


def test_a_landmarks_position_and_spread_are_worked_out_once_and_never_change_what_it_equals():
    pts = ((1.0, 2.0, math.nan, 0.0), (1.2, 2.1, math.nan, 0.1), (0.9, 1.8, math.nan, 0.2))
    a, b = lm.Landmark("park", pts), lm.Landmark("park", pts)
    assert a.position == (1.0, 2.0) and a.position is a.position  # the median, kept
    assert a.spread_m == pytest.approx(math.hypot(0.2, 0.1)) and a.spread_m is a.spread_m
    assert a == b and hash(a.points) == hash(b.points) and "_position" not in repr(a)
    grown = lm.observe((a,), "park", [(1.1, 2.2, math.nan)], 0.3, 0.5)[0]
    assert grown.position == (1.05, 2.05)  # a new landmark: its own median
