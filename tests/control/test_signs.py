"""Sign cues from one message of detections, the time debounce, and transition records."""

from __future__ import annotations

import pytest

from selfdrive.config import ClassConfidence, SignsConfig
from selfdrive.control.signs import Cause, Debounce, Mode, SignCues, Transition, confident, cues_from_detections
from selfdrive.types import Detection

DEFAULT = SignsConfig()


def box(class_name: str, cx: float, cy: float, w: float, h: float, score: float = 0.9) -> Detection:
    return Detection(class_name, (cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2), score)


def cues(*dets: Detection, cfg: SignsConfig = DEFAULT, size_px: tuple[int, int] = (640, 480)) -> SignCues:
    return cues_from_detections(tuple(dets), cfg, *size_px)


# --- confidence ------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("confidence", "det", "kept"),
    [
        (ClassConfidence(), box("red", 500, 80, 20, 40, score=0.7), False),
        (ClassConfidence(), box("red", 500, 80, 20, 40, score=0.8), True),
        (ClassConfidence(red=0.6), box("red", 500, 80, 20, 40, score=0.7), True),
        (ClassConfidence(red=0.6), box("green", 500, 80, 20, 40, score=0.7), False),
        (ClassConfidence(crosswalk=0.95), box("crosswalk", 320, 450, 400, 40, score=0.9), False),
        (ClassConfidence(), box("stop", 320, 240, 50, 50, score=1.0), False),
    ],
    ids=["red 0.7 below 0.8", "at the threshold", "red lowered", "green not lowered",
         "crosswalk raised", "unknown class"],
)
def test_detection_counts_only_at_or_above_its_class_threshold(confidence, det, kept):
    assert confident((det,), SignsConfig(confidence=confidence)) == ((det,) if kept else ())


# --- cues ------------------------------------------------------------------------------

CUE_TABLE = [
    # (id, detections, config, the cues that must be set)
    ("nothing", (), DEFAULT, set()),
    ("red", (box("red", 500, 80, 20, 40),), DEFAULT, {"red"}),
    ("green", (box("green", 500, 80, 20, 40),), DEFAULT, {"green"}),
    ("go", (box("go", 500, 200, 40, 40),), DEFAULT, {"go"}),
    ("weak red", (box("red", 500, 80, 20, 40, score=0.7),), DEFAULT, set()),
    ("crosswalk in the band", (box("crosswalk", 320, 450, 400, 40),), DEFAULT, {"crosswalk_near"}),
    ("crosswalk at 441", (box("crosswalk", 320, 441, 400, 40),), DEFAULT, {"crosswalk_near"}),
    ("crosswalk at 459", (box("crosswalk", 320, 459, 400, 40),), DEFAULT, {"crosswalk_near"}),
    ("crosswalk at 440 (open band)", (box("crosswalk", 320, 440, 400, 40),), DEFAULT, set()),
    ("crosswalk at 460 (open band)", (box("crosswalk", 320, 460, 400, 40),), DEFAULT, set()),
    ("crosswalk far", (box("crosswalk", 320, 300, 400, 40),), DEFAULT, set()),
    (
        "the nearest crosswalk decides (out of band)",
        (box("crosswalk", 320, 450, 400, 40), box("crosswalk", 320, 470, 400, 20)),
        DEFAULT,
        set(),
    ),
    (
        "the nearest crosswalk decides (in band)",
        (box("crosswalk", 320, 300, 400, 40), box("crosswalk", 320, 450, 400, 20)),
        DEFAULT,
        {"crosswalk_near"},
    ),
    (
        "a weak nearer crosswalk is ignored",
        (box("crosswalk", 320, 450, 400, 40), box("crosswalk", 320, 470, 400, 20, score=0.5)),
        DEFAULT,
        {"crosswalk_near"},
    ),
    ("right sign above 1500 px2", (box("right", 400, 200, 40, 40),), DEFAULT, {"right_big"}),
    ("right sign of 1500 px2", (box("right", 400, 200, 50, 30),), DEFAULT, set()),
    ("small right sign", (box("right", 400, 200, 30, 30),), DEFAULT, set()),
    ("park sign passing", (box("park", 620, 200, 30, 30),), DEFAULT, {"park_passing"}),
    ("park sign not yet at the edge", (box("park", 590, 200, 30, 30),), DEFAULT, set()),
    ("park sign too high", (box("park", 620, 140, 30, 30),), DEFAULT, set()),
    ("red too small for the band", (box("red", 500, 80, 20, 40),),
     SignsConfig(red_min_area_frac=1000 / 307200), set()),
    ("red inside the band", (box("red", 500, 80, 40, 40),),
     SignsConfig(red_min_area_frac=1000 / 307200, red_max_area_frac=2000 / 307200), {"red"}),
    ("red too large for the band", (box("red", 500, 80, 50, 50),),
     SignsConfig(red_max_area_frac=2000 / 307200), set()),
    (
        "everything at once",
        (
            box("red", 500, 80, 20, 40),
            box("green", 520, 80, 20, 40),
            box("crosswalk", 320, 450, 400, 40),
            box("right", 400, 200, 40, 40),
            box("park", 620, 200, 30, 30),
            box("go", 300, 200, 30, 30),
        ),
        DEFAULT,
        {"red", "green", "crosswalk_near", "right_big", "park_passing", "go"},
    ),
]


@pytest.mark.parametrize(("dets", "cfg", "expected"), [r[1:] for r in CUE_TABLE], ids=[r[0] for r in CUE_TABLE])
def test_cues_reduce_a_message_to_what_the_modes_need(dets, cfg, expected):
    got = cues(*dets, cfg=cfg)
    names = {"red", "green", "crosswalk_near", "right_big", "park_passing", "go"}
    assert {n for n in names if getattr(got, n)} == expected


@pytest.mark.parametrize(
    ("det", "cue", "present"),
    [
        (box("crosswalk", 160, 225, 200, 20), "crosswalk_near", True),  # band 220..230 at 240 rows
        (box("crosswalk", 160, 231, 200, 20), "crosswalk_near", False),
        (box("right", 200, 100, 20, 20), "right_big", True),  # 400 px2 > 375 px2 at 320x240
        (box("right", 200, 100, 19, 19), "right_big", False),
        (box("park", 305, 80, 10, 10), "park_passing", True),  # x > 300, y > 75
        (box("park", 295, 80, 10, 10), "park_passing", False),
    ],
)
def test_cue_thresholds_scale_with_a_320x240_frame(det, cue, present):
    assert getattr(cues(det, size_px=(320, 240)), cue) is present


# --- debounce --------------------------------------------------------------------------


def feed(pattern: list[tuple[float, bool]], clear_s: float) -> Debounce:
    d = Debounce()
    for t_s, present in pattern:
        d = d.update(present, t_s, clear_s)
    return d


DEBOUNCE_TABLE = [
    # (id, (t_s, present) rows, now_s, confirm_s, clear_s, active)
    ("never seen", [], 1.0, 0.0, 0.1, False),
    ("seen once, no confirm time", [(1.0, True)], 1.0, 0.0, 0.1, True),
    ("seen once, confirm time needed", [(1.0, True)], 1.0, 0.15, 0.1, False),
    ("seen long enough", [(0.0, True), (0.05, True), (0.1, True), (0.15, True)], 0.15, 0.15, 0.1, True),
    ("seen just too briefly", [(0.0, True), (0.05, True), (0.1, True)], 0.1, 0.15, 0.1, False),
    ("a short miss does not break the streak",
     [(0.0, True), (0.05, False), (0.1, True), (0.15, True)], 0.15, 0.15, 0.1, True),
    ("a long gap restarts the streak",
     [(0.0, True), (0.05, True), (0.2, True), (0.25, True)], 0.25, 0.15, 0.1, False),
    ("confirmed then unseen within clear time", [(0.0, True), (0.2, True)], 0.3, 0.0, 0.1, True),
    ("confirmed then unseen past clear time", [(0.0, True), (0.2, True)], 0.31, 0.0, 0.1, False),
    ("cleared by an absent report", [(0.0, True), (0.2, False)], 0.2, 0.0, 0.1, False),
]


@pytest.mark.parametrize(
    ("rows", "now_s", "confirm_s", "clear_s", "active"),
    [r[1:] for r in DEBOUNCE_TABLE],
    ids=[r[0] for r in DEBOUNCE_TABLE],
)
def test_debounce_confirms_after_confirm_s_and_forgets_after_clear_s(rows, now_s, confirm_s, clear_s, active):
    assert feed(rows, clear_s).active(now_s, confirm_s, clear_s) is active


def test_debounce_reports_how_long_the_condition_has_been_unseen():
    assert Debounce().unseen_for_s(5.0) == float("inf")
    assert feed([(1.0, True), (1.5, False)], 1.0).unseen_for_s(2.25) == pytest.approx(1.25)


# --- transitions -----------------------------------------------------------------------


def test_transition_telemetry_names_the_modes_and_the_reason():
    tr = Transition(1.23456, Mode.LANE, Mode.SLOW, "crosswalk ahead", Cause.CROSSWALK_AHEAD)
    assert tr.as_dict() == {"t_s": 1.2346, "from": "lane", "to": "slow", "cause": "crosswalk_ahead",
                            "reason": "crosswalk ahead"}


def test_every_mode_has_a_distinct_telemetry_name():
    assert len({m.value for m in Mode}) == len(Mode) == 7
