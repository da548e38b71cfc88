"""The sign and light state machine: which mode the robot is in, debounced in seconds.

The modes, the :class:`Cause` of every change (a :class:`Transition`) and the JetAuto
program's cues on pixels (``signs.reactions: original``), described below. The reactions on
the ground (``seen``, the default with the geometric law) move between the same modes on
landmarks instead: see control/seen.py.

Modes and what moves between them in the original reactions:

- ``LANE``: follow the line at cruise speed.
- ``SLOW``: a crosswalk came close (its box centre in the near band for
  ``crosswalk_confirm_s``): drive slowly for ``crosswalk_distance_m``, obeying the light.
- ``RED_STOP``: red seen while slowing: hold still until green, or until red has been
  unseen for ``red_lost_s``; then back to ``SLOW``.
- ``TURN_RIGHT``: a right sign bigger than ``right_area_frac``: turn right at the fixed
  rate until at least ``right_min_turn_deg`` is turned and the line is back left of the curve
  threshold for ``right_end_s`` (or ``right_timeout_s`` passed).
- ``PARKING``: the park sign is passing the right edge: run the park plan.
- ``PARKED``: the plan is over: hold still for good.
- ``HELD``: an operator or a fault asked for a stop: hold still until resumed.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from selfdrive.config import SignsConfig
from selfdrive.types import Detection


class Mode(enum.Enum):
    LANE = "lane"
    SLOW = "slow"
    RED_STOP = "red_stop"
    TURN_RIGHT = "turn_right"
    PARKING = "parking"
    PARKED = "parked"
    HELD = "held"


class Cause(enum.Enum):
    """Why a mode changed (or a cue event happened), for scoring and telemetry: the reason
    text is for people, the cause for programs."""

    CROSSWALK_AHEAD = "crosswalk_ahead"
    CROSSWALK_PASSED = "crosswalk_passed"
    RED_LIGHT = "red_light"
    GREEN_LIGHT = "green_light"
    RED_TIMEOUT = "red_timeout"
    #: a red seen once the robot was past the stop line: not obeyed, the robot clears the crossing
    RED_IGNORED = "red_ignored"
    #: a confirmed right sign armed the turn (an event: the mode stays)
    RIGHT_ARMED = "right_armed"
    #: the armed turn found no opening within ``right_arm_timeout_m`` (an event)
    RIGHT_ARM_TIMEOUT = "right_arm_timeout"
    RIGHT_TURN = "right_turn"
    RIGHT_TURN_DONE = "right_turn_done"
    RIGHT_TURN_TIMEOUT = "right_turn_timeout"
    PARK_SIGN = "park_sign"
    PARKED = "parked"
    #: the lane law gave up finding a lost line (a held stop)
    LINE_LOST = "line_lost"
    OPERATOR = "operator"
    CAMERA_GAP = "camera_gap"
    FAULT = "fault"


@dataclass(frozen=True, slots=True)
class Transition:
    """A change of mode at ``t_s``: its cause and, for people, why in words."""

    t_s: float
    from_mode: Mode
    to_mode: Mode
    reason: str
    cause: Cause

    def as_dict(self) -> dict[str, object]:
        return {
            "t_s": round(self.t_s, 4),
            "from": self.from_mode.value,
            "to": self.to_mode.value,
            "cause": self.cause.value,
            "reason": self.reason,
        }


@dataclass(frozen=True, slots=True)
class CueEvent:
    """Something the sign logic decided that does not change the mode (a turn armed, an armed
    turn given up, a red not obeyed), for telemetry."""

    t_s: float
    cause: Cause
    reason: str

    def as_dict(self) -> dict[str, object]:
        return {"t_s": round(self.t_s, 4), "cause": self.cause.value, "reason": self.reason}


@dataclass(frozen=True, slots=True)
class Debounce:
    """A condition that must hold for ``confirm_s`` to count and is dropped after ``clear_s`` without it.

    ``since_s`` is when the current streak began, ``last_s`` when the condition was last true.
    """

    since_s: float | None = None
    last_s: float | None = None

    def update(self, present: bool, t_s: float, clear_s: float) -> Debounce:
        if present:
            if self.since_s is None or self.last_s is None or t_s - self.last_s > clear_s:
                return Debounce(t_s, t_s)
            return Debounce(self.since_s, t_s)
        if self.since_s is not None and self.last_s is not None and t_s - self.last_s > clear_s:
            # the streak is over, but when it was last seen is still known (for "unseen for")
            return Debounce(None, self.last_s)
        return self

    def active(self, t_s: float, confirm_s: float, clear_s: float) -> bool:
        if self.since_s is None or self.last_s is None:
            return False
        return self.last_s - self.since_s >= confirm_s and t_s - self.last_s <= clear_s

    def unseen_for_s(self, t_s: float) -> float:
        return float("inf") if self.last_s is None else t_s - self.last_s


@dataclass(frozen=True, slots=True)
class SignCues:
    """What this message of detections says, reduced to the conditions the modes care about."""

    red: bool = False
    green: bool = False
    crosswalk_near: bool = False
    right_big: bool = False
    park_passing: bool = False
    go: bool = False


def confident(dets: tuple[Detection, ...], cfg: SignsConfig) -> tuple[Detection, ...]:
    """Keep the detections whose score reaches their class's threshold."""
    return tuple(d for d in dets if d.score >= cfg.confidence.of(d.class_name))


def cues_from_detections(
    dets: tuple[Detection, ...], cfg: SignsConfig, width_px: int, height_px: int
) -> SignCues:
    """Reduce one message of detections to the mode-relevant cues (sizes scale with the frame)."""
    dets = confident(dets, cfg)
    frame_px2 = float(width_px * height_px)
    red = any(
        d.class_name == "red"
        and cfg.red_min_area_frac * frame_px2 <= d.area_px2 <= cfg.red_max_area_frac * frame_px2
        for d in dets
    )
    green = any(d.class_name == "green" for d in dets)
    crosswalks = [d for d in dets if d.class_name == "crosswalk"]
    crosswalk_near = False
    if crosswalks:
        # the nearest crosswalk is the lowest one in the image
        nearest_y = max(d.center_px[1] for d in crosswalks)
        lo, hi = cfg.crosswalk_band
        crosswalk_near = lo * height_px < nearest_y < hi * height_px
    right_big = any(
        d.class_name == "right" and d.area_px2 > cfg.right_area_frac * frame_px2 for d in dets
    )
    park_passing = any(
        d.class_name == "park"
        and d.center_px[0] > cfg.park_x_frac * width_px
        and d.center_px[1] > cfg.park_y_frac * height_px
        for d in dets
    )
    go = any(d.class_name == "go" for d in dets)
    return SignCues(red, green, crosswalk_near, right_big, park_passing, go)
