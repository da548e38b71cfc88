"""The pinhole ground model and the line pose fitted from strip points."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from selfdrive.config import CameraConfig
from selfdrive.perception.ground import ground_to_pixel, pixel_to_ground, pursuit_curvature

CAM = CameraConfig()


@given(u=st.floats(0, 639), v=st.floats(300, 479))
def test_pixel_to_ground_and_back_is_the_identity_below_the_horizon(u, v):
    g = pixel_to_ground(u, v, CAM, 640, 480)
    assert g is not None
    back = ground_to_pixel(g[0], g[1], CAM, 640, 480)
    assert back == pytest.approx((u, v), abs=1e-6)


def test_the_image_centre_column_looks_straight_ahead_and_left_pixels_look_left():
    x, y = pixel_to_ground(320, 479, CAM, 640, 480)
    assert y == pytest.approx(0.0, abs=1e-12)
    assert x > CAM.forward_m
    _, y_left = pixel_to_ground(100, 479, CAM, 640, 480)
    assert y_left > 0


def test_a_row_above_the_horizon_sees_no_ground():
    assert pixel_to_ground(320, 0, CameraConfig(pitch_deg=5.0), 640, 480) is None


def test_the_bottom_row_distance_matches_the_pinhole_formula():
    cam = CameraConfig(hfov_deg=60.0, height_m=0.3, pitch_deg=30.0, forward_m=0.0)
    f = 320 / math.tan(math.radians(30))
    below_axis = math.atan((480 - 240) / f)
    expect = 0.3 / math.tan(math.radians(30) + below_axis)
    x, _ = pixel_to_ground(320, 480, cam, 640, 480)
    assert x == pytest.approx(expect, rel=1e-9)


def _circle_points(kappa_line: float, line_lat_m: float, xs=(0.32, 0.37, 0.44)):
    """Points of a line circle tangent to the robot's heading, passing ``line_lat_m`` to its left."""
    r = 1.0 / kappa_line
    cy = line_lat_m + r  # centre straight to the side of the line point beside the robot
    return [(x, cy - math.copysign(math.sqrt(r * r - x * x), r)) for x in xs]


W3 = (0.7, 0.2, 0.1)


@pytest.mark.parametrize("radius_m", [0.7, 1.0, -0.7, -1.2, -0.55])  # + = left bend of the line
def test_a_robot_centred_on_an_arc_is_commanded_the_arc_of_its_path(radius_m):
    kappa, _ = pursuit_curvature(_circle_points(1.0 / radius_m, 0.2), W3, 0.2)
    # the path runs 0.2 m right of the line: outside a left bend, inside a right one
    assert kappa == pytest.approx(1.0 / (radius_m + 0.2), rel=0.02)


def test_a_robot_centred_on_a_straight_goes_straight():
    kappa, lateral = pursuit_curvature([(0.37, 0.2), (0.44, 0.2)], (0.2, 0.1), 0.2)
    assert kappa == pytest.approx(0.0, abs=1e-12)
    assert lateral == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize(
    "line_y_m, sign",
    [
        (0.25, +1),  # the line is farther left than it should be: the robot is right of the path
        (0.15, -1),  # the line is too close: the robot is left of the path, turn right
    ],
)
def test_an_offset_robot_steers_back_to_the_path(line_y_m, sign):
    kappa, _ = pursuit_curvature([(0.37, line_y_m), (0.44, line_y_m)], (0.2, 0.1), 0.2)
    assert math.copysign(1.0, kappa) == sign


def test_a_robot_pointing_right_of_the_line_turns_left():
    th = math.radians(10)
    pts = [(x, 0.2 + x * math.tan(th)) for x in (0.32, 0.37, 0.44)]
    kappa, _ = pursuit_curvature(pts, W3, 0.2)
    assert kappa > 0


def test_no_points_means_no_command():
    assert pursuit_curvature([], [], 0.2) is None
