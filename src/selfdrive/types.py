"""The values that flow through selfdrive: frames, observations, detections and commands.

All are frozen dataclasses. Units are in the names; pixel coordinates are in the frame
the camera delivered (x to the right, y down, origin top-left).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

#: The six classes of the JetAuto sign model, in the original model's index order.
CLASS_NAMES: tuple[str, ...] = ("go", "right", "park", "red", "green", "crosswalk")


@dataclass(frozen=True, slots=True)
class Twist:
    """A velocity command in the robot's body frame, ROS conventions.

    ``vx_mps`` is forward, ``vy_mps`` is to the left, ``wz_radps`` is counter-clockwise
    (a negative value turns right).
    """

    vx_mps: float = 0.0
    vy_mps: float = 0.0
    wz_radps: float = 0.0

    def is_finite(self) -> bool:
        return all(math.isfinite(v) for v in (self.vx_mps, self.vy_mps, self.wz_radps))

    def is_zero(self) -> bool:
        return self.vx_mps == 0.0 and self.vy_mps == 0.0 and self.wz_radps == 0.0

    def as_dict(self) -> dict[str, float]:
        """Telemetry form: ``{"vx": m/s, "vy": m/s, "wz": rad/s}``."""
        return {"vx": self.vx_mps, "vy": self.vy_mps, "wz": self.wz_radps}


#: The command that stops the robot.
STOP = Twist()


@dataclass(frozen=True, slots=True)
class Detection:
    """One object found by a detector: its class, its box in pixels and its score in [0, 1]."""

    class_name: str
    box_px: tuple[float, float, float, float]  # x1, y1, x2, y2
    score: float

    @property
    def center_px(self) -> tuple[float, float]:
        x1, y1, x2, y2 = self.box_px
        return ((x1 + x2) / 2.0, (y1 + y2) / 2.0)

    @property
    def area_px2(self) -> float:
        x1, y1, x2, y2 = self.box_px
        return max(0.0, x2 - x1) * max(0.0, y2 - y1)

    def as_dict(self) -> dict[str, object]:
        return {
            "class_name": self.class_name,
            "box": [round(float(v), 2) for v in self.box_px],
            "score": round(float(self.score), 4),
        }


@dataclass(frozen=True, slots=True)
class Frame:
    """A camera image (BGR, uint8, HxWx3) with its capture time in seconds and its index."""

    image: np.ndarray = field(repr=False)
    t_s: float
    index: int

    @property
    def size_px(self) -> tuple[int, int]:
        """(width, height) in pixels."""
        return (int(self.image.shape[1]), int(self.image.shape[0]))


@dataclass(frozen=True, slots=True)
class StripResult:
    """What lane perception found in one ROI strip (pixel box y0:y1, x0:x1 of the frame)."""

    y0_px: int
    y1_px: int
    x0_px: int
    x1_px: int
    weight: float
    found: bool
    center_x_px: float = -1.0  # -1 when the line was not found in the strip
    center_y_px: float = -1.0
    area_px2: float = 0.0
    #: The blob touches the strip's left or right edge: part of the line may be cut off, so its
    #: centre is biased towards the inside of the strip.
    clipped: bool = False


@dataclass(frozen=True, slots=True)
class LaneObservation:
    """The line as lane perception saw it in one frame.

    ``x_px`` is the weighted centroid of the strip centres (renormalised over the strips
    that found the line), ``max_x_px`` the largest strip centre x, ``angle_deg`` the heading
    of the centroid relative to the image centre (positive = line left of centre), and
    ``width_px``/``height_px`` the frame size it was computed on.
    """

    found: bool
    x_px: float
    max_x_px: float
    angle_deg: float
    strips: tuple[StripResult, ...]
    width_px: int
    height_px: int

    def as_dict(self) -> dict[str, object]:
        return {
            "found": self.found,
            "x_px": round(self.x_px, 2),
            "max_x_px": round(self.max_x_px, 2),
            "angle_deg": round(self.angle_deg, 3),
            "strips_x_px": [round(s.center_x_px, 2) for s in self.strips],
        }
