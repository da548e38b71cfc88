"""The pinhole ground model and the line pose fitted from strip points."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from selfdrive.config import CameraConfig
from selfdrive.perception.ground import LinePose, ground_to_pixel, line_pose, pixel_to_ground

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


def _circle_points(kappa_line: float, line_lat_m: float, xs=(0.4, 0.5, 0.6)):
    """Points of a line circle tangent to the robot's heading, passing ``line_lat_m`` to its left."""
    r = 1.0 / kappa_line
    cy = line_lat_m + r  # centre straight to the side of the line point beside the robot
    pts = []
    for x in xs:
        y = cy - math.copysign(math.sqrt(r * r - x * x), r)
        pts.append((x, y))
    return pts


@pytest.mark.parametrize(
    "points, offset, lateral, heading",
    [
        ([(0.4, 0.2), (0.5, 0.2), (0.6, 0.2)], 0.2, 0.0, 0.0),  # centred on a straight
        ([(0.4, 0.25), (0.6, 0.25)], 0.2, -0.05, 0.0),  # 5 cm right of the path
        ([(0.5, 0.15)], 0.2, 0.05, 0.0),  # 5 cm left of the path
    ],
)
def test_straight_lines_give_the_lateral_error_directly(points, offset, lateral, heading):
    pose = line_pose(points, offset)
    assert pose.lateral_error_m == pytest.approx(lateral, abs=1e-9)
    assert pose.heading_error_rad == pytest.approx(heading, abs=1e-9)
    assert pose.path_curvature_1pm == 0.0


def test_a_line_angled_left_means_the_robot_points_right_of_the_path():
    th = math.radians(10)
    pts = [(x, 0.2 + x * math.tan(th)) for x in (0.4, 0.5, 0.6)]
    pose = line_pose(pts, 0.2)
    assert pose.heading_error_rad == pytest.approx(-th, abs=1e-9)


@pytest.mark.parametrize("radius_m", [0.7, 1.0, -0.7, -1.2])  # + = left bend of the line
def test_a_robot_centred_on_an_arc_has_no_error_and_the_path_curvature(radius_m):
    pts = _circle_points(1.0 / radius_m, 0.2)
    pose = line_pose(pts, 0.2)
    assert pose.lateral_error_m == pytest.approx(0.0, abs=1e-9)
    assert pose.heading_error_rad == pytest.approx(0.0, abs=1e-9)
    # the path runs 0.2 m right of the line: outside a left bend, inside a right one
    assert pose.path_curvature_1pm == pytest.approx(1.0 / (radius_m + 0.2), rel=1e-9)


def test_no_points_means_no_pose():
    assert line_pose([], 0.2) is None


def test_line_pose_is_a_frozen_value():
    pose = line_pose([(0.5, 0.2)], 0.2)
    assert isinstance(pose, LinePose)
    with pytest.raises(AttributeError):
        pose.points = 3  # type: ignore[misc]
