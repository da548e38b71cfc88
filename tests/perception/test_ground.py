"""The pinhole ground model: pixels to the ground and back, with pitch, roll and offsets."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from selfdrive.config import CameraConfig
from selfdrive.perception.ground import camera_model, ground_to_pixel, pixel_to_ground
from selfdrive.sim.camera import CameraSpec
from selfdrive.sim.world import Pose2D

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


@pytest.mark.parametrize(
    "cam",
    [
        CameraConfig(),
        CameraConfig(hfov_deg=91.0, height_m=0.12, pitch_deg=18.0, forward_m=0.05),
        CameraConfig(pitch_deg=30.0, height_m=0.2, lateral_m=0.03, roll_deg=4.0),
        CameraConfig(pitch_deg=22.0, roll_deg=-6.0),
    ],
)
def test_the_core_camera_model_projects_as_the_simulated_camera_renders(cam):
    """The core may not import the simulator; both models must still agree, roll included."""
    spec = CameraSpec(hfov_deg=cam.hfov_deg, height_m=cam.height_m, pitch_deg=cam.pitch_deg,
                      forward_m=cam.forward_m, lateral_m=cam.lateral_m, roll_deg=cam.roll_deg)
    pts = np.array([[0.4, 0.15], [0.9, -0.25], [0.6, 0.0], [1.5, 0.4]])
    uv, _ = spec.ground_to_pixel(Pose2D(0.0, 0.0, 0.0), pts)
    u, v, ok = camera_model(cam, 640, 480).ground_to_pixels(pts[:, 0], pts[:, 1])
    assert ok.all()
    np.testing.assert_allclose(np.column_stack([u, v]), uv, atol=1e-9)


def test_a_camera_rolled_right_side_down_sees_a_level_line_rise_to_the_right():
    level = camera_model(CameraConfig(), 640, 480)
    rolled = camera_model(CameraConfig(roll_deg=5.0), 640, 480)
    # a transverse line on the ground, seen level, is a horizontal image line
    xs, ys = np.array([0.6, 0.6]), np.array([0.15, -0.15])
    _, v0, _ = level.ground_to_pixels(xs, ys)
    u1, v1, _ = rolled.ground_to_pixels(xs, ys)
    assert v0[0] == pytest.approx(v0[1])
    assert u1[1] > u1[0] and v1[1] < v1[0]  # the right end (y < 0) is higher in the image
    assert math.degrees(math.atan2(v1[0] - v1[1], u1[1] - u1[0])) == pytest.approx(5.0, abs=0.01)


def test_the_camera_model_is_built_once_per_camera_and_frame_size():
    assert camera_model(CameraConfig(), 640, 480) is camera_model(CameraConfig(), 640, 480)
    assert camera_model(CameraConfig(), 320, 240) is not camera_model(CameraConfig(), 640, 480)
