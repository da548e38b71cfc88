"""Overlays for videos and the live view: what the robot saw and what it decided."""

from __future__ import annotations

import cv2
import numpy as np

from selfdrive.types import Detection, LaneObservation, Twist

#: BGR colours per class, chosen to be told apart at a glance.
CLASS_COLORS: dict[str, tuple[int, int, int]] = {
    "go": (80, 200, 80),
    "right": (255, 160, 0),
    "park": (255, 80, 200),
    "red": (40, 40, 255),
    "green": (60, 255, 60),
    "crosswalk": (255, 255, 255),
}
#: BGR per driving mode, for timelines and map trails (readable on white paper and dark mats).
MODE_COLORS: dict[str, tuple[int, int, int]] = {
    "lane": (120, 190, 90),
    "slow": (60, 200, 240),
    "red_stop": (60, 60, 220),
    "turn_right": (220, 150, 40),
    "parking": (200, 90, 200),
    "parked": (150, 150, 150),
    "held": (90, 90, 200),
}
_FONT = cv2.FONT_HERSHEY_SIMPLEX


def _text(img: np.ndarray, text: str, org: tuple[int, int], scale: float, color: tuple[int, int, int]) -> None:
    # a dark outline keeps the text readable on any background
    cv2.putText(img, text, org, _FONT, scale, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.putText(img, text, org, _FONT, scale, color, 1, cv2.LINE_AA)


def annotate(
    image: np.ndarray,
    lane: LaneObservation | None = None,
    detections: tuple[Detection, ...] = (),
    mode: str | None = None,
    cmd: Twist | None = None,
    setpoint_px: float | None = None,
    extra: str | None = None,
) -> np.ndarray:
    """A copy of ``image`` with the ROIs, line centres, boxes, mode and command drawn on it."""
    out = image.copy()
    h, w = out.shape[:2]
    scale = max(0.4, w / 1280.0)
    if lane is not None:
        for s in lane.strips:
            color = (0, 220, 255) if s.found else (90, 90, 90)
            cv2.rectangle(out, (s.x0_px, s.y0_px), (s.x1_px - 1, s.y1_px - 1), color, 1)
            if s.found:
                cv2.circle(out, (int(round(s.center_x_px)), int(round(s.center_y_px))), 4, (0, 0, 255), -1)
        if lane.found:
            cx = int(round(lane.x_px))
            cv2.line(out, (cx, int(h * 0.65)), (cx, h - 1), (255, 0, 255), 1)
    if setpoint_px is not None:
        sx = int(round(setpoint_px))
        cv2.line(out, (sx, int(h * 0.9)), (sx, h - 1), (0, 255, 0), 2)
    for d in detections:
        x1, y1, x2, y2 = (int(round(v)) for v in d.box_px)
        color = CLASS_COLORS.get(d.class_name, (200, 200, 200))
        cv2.rectangle(out, (x1, y1), (x2, y2), color, 2)
        _text(out, f"{d.class_name} {d.score:.2f}", (x1, max(12, y1 - 4)), scale, color)
    line_h = int(22 * scale / 0.5)
    y = line_h
    if mode is not None:
        _text(out, f"mode: {mode}", (8, y), scale * 1.2, (255, 255, 255))
        y += line_h
    if cmd is not None:
        _text(
            out,
            f"vx {cmd.vx_mps:+.2f} vy {cmd.vy_mps:+.2f} m/s  wz {cmd.wz_radps:+.2f} rad/s",
            (8, y),
            scale,
            (255, 255, 255),
        )
        y += line_h
    if extra:
        _text(out, extra, (8, y), scale, (200, 255, 200))
    return out
