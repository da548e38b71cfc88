"""Lane perception on synthetic frames: strip centres, centroid, angle, scaling, speed-up equivalence."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from selfdrive.config import Config, LaneConfig, SteeringConfig, StripSpec
from selfdrive.control.driver import Driver
from selfdrive.perception.lane import (
    largest_blob_center,
    observe_from_strips,
    observe_lane,
    observe_lane_full_frame,
    threshold_lab,
)
from selfdrive.types import StripResult

YELLOW_BGR = (0, 180, 255)
BACKGROUND_BGR = (30, 30, 30)
CFG = LaneConfig()


def blank(width_px: int = 640, height_px: int = 480) -> np.ndarray:
    return np.full((height_px, width_px, 3), BACKGROUND_BGR, np.uint8)


def vertical_line(x0_px: int, thickness_px: int = 10, width_px: int = 640, height_px: int = 480) -> np.ndarray:
    """A frame with a vertical yellow band over columns x0 .. x0+thickness-1 (centre x0+(t-1)/2)."""
    img = blank(width_px, height_px)
    img[:, x0_px : x0_px + thickness_px] = YELLOW_BGR
    return img


def slanted_line(width_px: int, height_px: int, bottom_frac: float, top_frac: float) -> np.ndarray:
    """A yellow band from (bottom_frac*W, H) to (top_frac*W, 0.6*H), its thickness 2.5% of W."""
    img = blank(width_px, height_px)
    half = 0.0125 * width_px
    y_top = 0.6 * height_px
    pts = np.array(
        [
            [bottom_frac * width_px - half, height_px],
            [bottom_frac * width_px + half, height_px],
            [top_frac * width_px + half, y_top],
            [top_frac * width_px - half, y_top],
        ]
    )
    # fixed-point vertices (4 fractional bits) so the geometry is the same at every size
    cv2.fillPoly(img, [np.round(pts * 16).astype(np.int32)], YELLOW_BGR, lineType=cv2.LINE_8, shift=4)
    return img


def strip(x_px: float | None, weight: float, y0: int = 450) -> StripResult:
    if x_px is None:
        return StripResult(y0, y0 + 30, 0, 320, weight, False)
    return StripResult(y0, y0 + 30, 0, 320, weight, True, x_px, y0 + 15.0, 200.0)


# --- the colour ------------------------------------------------------------------------


def test_drawing_yellow_is_inside_the_default_lab_range_and_the_background_is_not():
    lab_yellow, lab_bg = cv2.cvtColor(np.uint8([[YELLOW_BGR, BACKGROUND_BGR]]), cv2.COLOR_BGR2LAB)[0]
    assert all(lo <= v <= hi for v, lo, hi in zip(lab_yellow, CFG.lab_min, CFG.lab_max))
    assert not all(lo <= v <= hi for v, lo, hi in zip(lab_bg, CFG.lab_min, CFG.lab_max))


def test_threshold_marks_the_line_and_nothing_else():
    mask = threshold_lab(vertical_line(100, 10), CFG)
    assert mask.shape == (480, 640) and mask.dtype == np.uint8
    assert set(np.unique(mask)) == {0, 255}
    assert (mask[:, 102:108] == 255).all()
    assert (mask[:, :95] == 0).all() and (mask[:, 115:] == 0).all()


# --- strips, centroid, max x -------------------------------------------------------------


@pytest.mark.parametrize("x0_px", [20, 75, 150, 250, 300])
def test_vertical_line_is_found_at_its_x_in_every_strip(x0_px):
    obs = observe_lane(vertical_line(x0_px, 10), CFG)
    centre = x0_px + 4.5
    assert obs.found
    assert [s.found for s in obs.strips] == [True, True, True]
    assert [s.center_x_px for s in obs.strips] == pytest.approx([centre] * 3, abs=0.5)
    assert obs.x_px == pytest.approx(centre, abs=0.5)
    assert obs.max_x_px == pytest.approx(centre, abs=0.5)
    assert (obs.width_px, obs.height_px) == (640, 480)


def test_strip_centres_lie_inside_their_strips():
    obs = observe_lane(vertical_line(100), CFG)
    for s in obs.strips:
        assert s.y0_px <= s.center_y_px <= s.y1_px
        assert s.area_px2 > 30


def test_slanted_line_centroid_is_the_weighted_mean_and_max_x_the_far_strip():
    obs = observe_lane(slanted_line(640, 480, 0.10, 0.30), CFG)
    xs = [s.center_x_px for s in obs.strips]
    assert xs[0] < xs[1] < xs[2]  # the line leans right as it goes up the image
    expected = (0.7 * xs[0] + 0.2 * xs[1] + 0.1 * xs[2]) / 1.0
    assert obs.x_px == pytest.approx(expected)
    assert obs.max_x_px == pytest.approx(xs[2])


def test_line_outside_the_searched_left_half_is_not_found():
    obs = observe_lane(vertical_line(400), CFG)
    assert not obs.found
    assert (obs.x_px, obs.max_x_px, obs.angle_deg) == (-1.0, -1.0, 0.0)
    assert [s.center_x_px for s in obs.strips] == [-1.0, -1.0, -1.0]


def test_centroid_is_renormalised_over_the_strips_that_found_the_line():
    img = blank()
    img[380:480, 100:110] = YELLOW_BGR  # reaches the two near strips, not the far one (330..360)
    obs = observe_lane(img, CFG)
    assert [s.found for s in obs.strips] == [True, True, False]
    # the original divides by all the weights and would report 0.9 * 104.5 = 94.05 px
    assert obs.x_px == pytest.approx(104.5, abs=0.5)


@pytest.mark.parametrize(
    ("strips", "x_px", "max_x_px"),
    [
        ([strip(100, 0.7), strip(200, 0.2, 390), strip(None, 0.1, 330)], (70 + 40) / 0.9, 200.0),
        ([strip(None, 0.7), strip(None, 0.2, 390), strip(50, 0.1, 330)], 50.0, 50.0),
        ([strip(100, 0.7), strip(100, 0.2, 390), strip(160, 0.1, 330)], 106.0, 160.0),
    ],
    ids=["far strip missing", "only the far strip", "all strips"],
)
def test_observation_from_strips_combines_the_found_strips(strips, x_px, max_x_px):
    obs = observe_from_strips(strips, 640, 480)
    assert obs.found
    assert obs.x_px == pytest.approx(x_px)
    assert obs.max_x_px == pytest.approx(max_x_px)
    assert obs.strips == tuple(strips)


@pytest.mark.parametrize(
    ("x_px", "angle_deg"),
    [
        (80.0, 45.0),  # atan(240 / 240): the line far left points up-left
        (320.0, 0.0),
        (560.0, -45.0),
        (200.0, math.degrees(math.atan(120 / 240))),
    ],
)
def test_angle_is_positive_for_a_line_left_of_the_image_centre(x_px, angle_deg):
    obs = observe_from_strips([strip(x_px, 1.0)], 640, 480)
    assert obs.angle_deg == pytest.approx(angle_deg)


# --- the steering sign on real pixels (the synthetic-frame test) -----------------


@pytest.mark.parametrize(
    ("x0_px", "expect"),
    [
        (145, "right"),  # centre 149.5 px: right of the 80 px set-point, left of the 200 px curve
        (20, "left"),  # centre 24.5 px: left of the set-point
        (75, "straight"),  # centre 79.5 px: on the set-point
        (240, "curve"),  # beyond the curve threshold: the fixed right turn
    ],
)
def test_yellow_line_right_of_the_setpoint_steers_right_and_left_of_it_steers_left(x0_px, expect):
    driver = Driver(Config(steering=SteeringConfig(law="original")))
    lane = observe_lane(vertical_line(x0_px, 10), CFG)
    _, cmd, _ = driver.step(driver.initial_state(0.0), lane, (), 0.0)
    assert cmd.vx_mps == pytest.approx(0.15)
    if expect == "right":
        assert cmd.wz_radps < -0.1
    elif expect == "left":
        assert cmd.wz_radps > 0.1
    elif expect == "straight":
        assert abs(cmd.wz_radps) < 0.01
    else:
        assert cmd.wz_radps == pytest.approx(-0.45)


# --- scaling ---------------------------------------------------------------------------


@pytest.mark.parametrize(("bottom_frac", "top_frac"), [(0.125, 0.125), (0.08, 0.3), (0.3, 0.15)])
@pytest.mark.parametrize("size_px", [(320, 240), (1280, 720)])
def test_same_scene_at_another_resolution_gives_the_same_x_as_a_fraction_of_width(
    size_px, bottom_frac, top_frac
):
    ref = observe_lane(slanted_line(640, 480, bottom_frac, top_frac), CFG)
    obs = observe_lane(slanted_line(*size_px, bottom_frac, top_frac), CFG)
    width = size_px[0]
    assert obs.found and ref.found
    assert [s.found for s in obs.strips] == [s.found for s in ref.strips]
    # one pixel of the coarsest frame (320 px) is 0.3% of the width
    assert obs.x_px / width == pytest.approx(ref.x_px / 640, abs=0.004)
    assert obs.max_x_px / width == pytest.approx(ref.max_x_px / 640, abs=0.004)
    for s, r in zip(obs.strips, ref.strips):
        assert s.center_x_px / width == pytest.approx(r.center_x_px / 640, abs=0.004)


# --- strips only == full frame -----------------------------------------------------------


def noisy_frame(seed: int, width_px: int = 640, height_px: int = 480) -> np.ndarray:
    """Dark noise with yellow disks (some straddling strip borders) and yellow salt."""
    rng = np.random.default_rng(seed)
    img = rng.integers(0, 70, (height_px, width_px, 3), dtype=np.uint8)
    for _ in range(int(rng.integers(1, 10))):
        centre = (int(rng.integers(0, width_px)), int(rng.integers(height_px // 2, height_px)))
        cv2.circle(img, centre, int(rng.integers(1, width_px // 25)), YELLOW_BGR, -1)
    img[rng.random((height_px, width_px)) < 0.04] = YELLOW_BGR
    return img


MIDDLE_STRIPS = LaneConfig(
    strips=(StripSpec(0.5, 0.6, 0.25, 0.75, 0.5), StripSpec(0.0, 0.05, 0.9, 1.0, 0.5))
)


@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize(
    ("size_px", "cfg"),
    [((640, 480), CFG), ((320, 240), CFG), ((1280, 720), CFG), ((640, 480), MIDDLE_STRIPS)],
    ids=["640x480", "320x240", "1280x720", "strips away from the left edge"],
)
def test_strip_only_chain_equals_the_full_frame_chain(seed, size_px, cfg):
    img = noisy_frame(seed, *size_px)
    assert observe_lane(img, cfg) == observe_lane_full_frame(img, cfg)


# --- blobs -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("side_px", "found"),
    [(1, False), (3, False), (6, False), (7, True), (10, True), (16, True)],
)
def test_min_area_rejects_specks_and_keeps_blobs(side_px, found):
    # a square of side n px has a contour area of about (n - 1)^2: 6 px gives 25 px2 < 30
    img = blank()
    img[455 : 455 + side_px, 100 : 100 + side_px] = YELLOW_BGR
    assert observe_lane(img, CFG).strips[0].found is found


def test_min_area_scales_with_the_frame_area():
    # a 12 px square (about 120 px2 of contour) passes the 30 px2 minimum at 640x480 but not
    # the 270 px2 minimum at 1920x1440 (9 times the area)
    small = blank(640, 480)
    small[455:467, 100:112] = YELLOW_BGR
    big = blank(1920, 1440)
    big[1360:1372, 300:312] = YELLOW_BGR
    assert observe_lane(small, CFG).strips[0].found
    assert not observe_lane(big, CFG).strips[0].found


def test_largest_blob_in_a_strip_gives_the_centre():
    img = blank()
    img[455:475, 40:50] = YELLOW_BGR  # 20 x 10
    img[452:478, 200:230] = YELLOW_BGR  # 26 x 30: larger
    s = observe_lane(img, CFG).strips[0]
    assert s.center_x_px == pytest.approx(214.5, abs=0.5)


def test_empty_mask_has_no_blob():
    assert largest_blob_center(np.zeros((30, 320), np.uint8), 30.0) is None


@pytest.mark.parametrize(
    "image",
    [
        np.zeros((480, 640), np.uint8),
        np.zeros((480, 640, 4), np.uint8),
        np.zeros((480, 640, 3), np.float32),
        np.zeros((480, 640, 1), np.uint8),
    ],
    ids=["grey", "BGRA", "float", "one channel"],
)
def test_non_bgr_input_raises_value_error(image):
    with pytest.raises(ValueError, match="expected a BGR uint8 image"):
        observe_lane(image, CFG)
