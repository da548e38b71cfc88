import math

import cv2
import numpy as np
import pytest

from selfdrive.sim.camera import DEFAULT_PITCH_DEG, CameraSpec, solve_pitch_for_line_px
from selfdrive.sim.render import Renderer
from selfdrive.sim.world import YELLOW_BGR, Pose2D, World

CAM = CameraSpec()
HIWONDER_YELLOW_MIN = (135, 129, 132)
HIWONDER_YELLOW_MAX = (255, 255, 255)


def _pinhole(cam: CameraSpec, forward_m: float, right_m: float, height_m: float) -> tuple:
    """Pixel of a point given relative to the camera: ahead, to the right, above the ground."""
    p = math.radians(cam.pitch_deg)
    dz = cam.height_m - height_m  # how far below the camera
    z = forward_m * math.cos(p) + dz * math.sin(p)
    y = dz * math.cos(p) - forward_m * math.sin(p)
    return (cam.width_px / 2 + cam.fx_px * right_m / z, cam.height_px / 2 + cam.fx_px * y / z)


def test_focal_length_follows_from_the_field_of_view():
    assert CAM.fx_px == pytest.approx(320.0 / math.tan(math.radians(29.0)))
    assert CAM.K[0, 2] == 320.0 and CAM.K[1, 2] == 240.0


@pytest.mark.parametrize("pose", [Pose2D(0.0, 0.0, 0.0), Pose2D(1.5, -0.7, math.radians(90)),
                                  Pose2D(-2.0, 3.0, math.radians(-135))])
@pytest.mark.parametrize("ahead_m, right_m", [(0.5, 0.0), (0.6, 0.1), (0.9, -0.25)])
def test_a_ground_point_lands_on_the_pinhole_pixel(pose, ahead_m, right_m):
    c, s = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
    fwd = CAM.forward_m + ahead_m
    gx = pose.x_m + fwd * c + right_m * s
    gy = pose.y_m + fwd * s - right_m * c
    uv, depth = CAM.ground_to_pixel(pose, np.array([[gx, gy]]))
    assert uv[0] == pytest.approx(_pinhole(CAM, ahead_m, right_m, 0.0), abs=1e-6)
    assert depth[0] > 0


@pytest.mark.parametrize("uv", [(80.0, 465.0), (320.0, 479.0), (600.0, 300.0), (10.0, 200.0)])
def test_pixel_to_ground_inverts_ground_to_pixel(uv):
    pose = Pose2D(0.3, -1.2, 0.7)
    ground = CAM.pixel_to_ground(pose, np.array([uv]))
    back, _ = CAM.ground_to_pixel(pose, ground)
    assert back[0] == pytest.approx(uv, abs=1e-6)


def test_pixels_above_the_horizon_have_no_ground_point():
    g = CAM.pixel_to_ground(Pose2D(0, 0, 0), np.array([[320.0, CAM.horizon_row_px - 5]]))
    assert np.all(np.isnan(g))


def test_default_pitch_is_the_solved_calibration():
    assert solve_pitch_for_line_px() == pytest.approx(DEFAULT_PITCH_DEG, abs=0.01)


def test_all_roi_strips_see_the_ground_and_signs_are_in_view():
    assert CAM.horizon_row_px < 300  # strips start at row 330
    uv, _ = CAM.project_points(Pose2D(0, 0, 0), np.array([
        [CAM.forward_m + d, -0.3, z] for d in (0.6, 1.0, 1.5) for z in (0.15, 0.27)]))
    assert np.all((uv[:, 0] > 0) & (uv[:, 0] < 640) & (uv[:, 1] > 0) & (uv[:, 1] < 480))


def _lab_in_range(bgr: np.ndarray) -> np.ndarray:
    lab = cv2.cvtColor(bgr, cv2.COLOR_BGR2LAB)
    return cv2.inRange(lab, HIWONDER_YELLOW_MIN, HIWONDER_YELLOW_MAX)


def test_yellow_line_sits_at_the_controller_setpoint_in_the_bottom_strip():
    world = World.from_spec({"route": [{"straight": 3.0}]})
    image = Renderer(world, CAM).render(Pose2D(0.3, 0.0, 0.0), 0.0)
    strip = cv2.GaussianBlur(image[450:480, 0:320], (3, 3), 3)
    mask = _lab_in_range(strip)
    ys, xs = np.nonzero(mask)
    assert len(xs) > 300
    assert xs.mean() == pytest.approx(80.0, abs=8.0)
    for y0 in (390, 330):  # the upper strips still see the line
        assert np.count_nonzero(_lab_in_range(image[y0:y0 + 30, 0:320])) > 100


def test_paint_colours_fall_on_the_right_side_of_the_hiwonder_yellow_range():
    from selfdrive.sim.world import MAT_BGR, WHITE_BGR

    swatch = np.array([[YELLOW_BGR, WHITE_BGR, MAT_BGR]], np.uint8)
    assert _lab_in_range(swatch)[0].tolist() == [255, 0, 0]
