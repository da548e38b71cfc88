"""Detections put on the ground: where a sign stands, where a crosswalk begins and ends.

A detector gives boxes in pixels. The sign reactions act on distances on the ground, so each
box that can be placed is turned into a :class:`Sighting` in the robot frame (x forward,
y left, metres) with the camera model:

- a **sign** (``right``, ``park``, ``go``): the middle of its box's bottom edge is the bottom
  of the sign's face, ``face_bottom_m`` above the ground (``signs.face_bottom_m``: measure it on
  your signs); the ray through it meets that height at the sign;
- a **crosswalk**: it lies on the ground, so its box's bottom edge is its near edge and,
  when the whole crosswalk is in view, its top edge the far one.

A box cut by the image's bottom has lost the edge that places it and gives no sighting (the
robot is too close to see it whole); a sign's box cut by a side is placed from its other side
(the face taken as wide as it is high), and an uncut one less than half as wide as high
(:data:`MIN_FACE_ASPECT`) is no sign's face. It is pure: detections and configs in,
sightings out.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from selfdrive.config import CameraConfig, SignsConfig
from selfdrive.perception.ground import camera_model
from selfdrive.types import Detection

#: Classes placed as upright signs.
SIGN_CLASSES = ("right", "park", "go")
#: A box edge within this many pixels of the image's border is taken as cut by it.
EDGE_MARGIN_PX = 2.0
#: A sign is placed only where one image row of its box's bottom spans at most this much
#: ground ahead (with the default camera about 1.5 m): farther, a few pixels of box jitter
#: move it by decimetres.
MAX_M_PER_ROW = 0.02
#: A sign's box not cut by the image's sides is at least this fraction as wide as it is high:
#: a square or round face seen up to 60 deg off its front (cos 60 deg), and a sign faces the road
#: it serves. Narrower boxes are something else (measured: the narrowest true sign box in
#: placing range over 7258 oracle views of 30 generated missions is 0.61 of its height; the
#: shipped model's false `right` on a traffic light's back, 0.26-0.36).
MIN_FACE_ASPECT = 0.5
#: A crosswalk's far edge counts only this far below the horizon (pixels): nearer the
#: horizon a pixel spans centimetres of ground, and the box's top is cut by the detector's range.
FAR_EDGE_BELOW_HORIZON_PX = 40.0


@dataclass(frozen=True, slots=True)
class Sighting:
    """One detection on the ground: ``kind`` is its class, ``x_m``/``y_m`` where it stands
    (robot frame) and ``far_x_m`` the far edge ahead (crosswalks seen whole, else None)."""

    kind: str
    x_m: float
    y_m: float
    far_x_m: float | None = None


def _ground(cam: CameraConfig, width_px: int, height_px: int, height_m: float,
            u_px: float, v_px: float) -> tuple[float, float] | None:
    """Where the ray through pixel (u, v) meets the plane ``height_m`` above the ground."""
    lifted = cam if height_m == 0.0 else dataclasses.replace(cam, height_m=cam.height_m - height_m)
    if lifted.height_m <= 0.0:
        return None
    model = camera_model(lifted, width_px, height_px)
    x, y, ok = model.pixels_to_ground(np.array([u_px]), np.array([v_px]))
    if not ok[0] or x[0] <= 0.0:
        return None
    return float(x[0]), float(y[0])


@lru_cache(maxsize=16)
def _near_rows(cam: CameraConfig, width_px: int, height_px: int, height_m: float) -> float:
    """The highest image row at which one row of a box's bottom edge at ``height_m`` spans at
    most ``MAX_M_PER_ROW`` of ground ahead (rows above it are too far to place a sign by)."""
    lifted = cam if height_m == 0.0 else dataclasses.replace(cam, height_m=max(1e-3, cam.height_m - height_m))
    model = camera_model(lifted, width_px, height_px)
    v = np.arange(0.0, float(height_px))
    x, _, ok = model.pixels_to_ground(np.full_like(v, width_px / 2.0), v)
    step = np.abs(np.diff(np.where(ok, x, np.nan)))
    good = np.flatnonzero(step <= MAX_M_PER_ROW)
    return float(v[good[0]]) if len(good) else float(height_px)


def sightings(
    dets: tuple[Detection, ...], signs: SignsConfig, cam: CameraConfig, width_px: int, height_px: int
) -> tuple[Sighting, ...]:
    """The sightings of the confident detections that can be placed on the ground."""
    out: list[Sighting] = []
    bottom = height_px - EDGE_MARGIN_PX
    for d in dets:
        if d.score < signs.confidence.of(d.class_name):
            continue
        x1, y1, x2, y2 = d.box_px
        if y2 >= bottom:
            continue
        u = (x1 + x2) / 2.0
        if d.class_name in SIGN_CLASSES and y2 < _near_rows(cam, width_px, height_px, signs.face_bottom_m):
            continue  # too far: a pixel of the box's bottom spans too much ground
        if d.class_name in SIGN_CLASSES:
            # a box cut by the image's side lost part of its width: the face is taken as wide
            # as it is high (square and round signs), from the edge that is still its own
            cut_left, cut_right = x1 <= EDGE_MARGIN_PX, x2 >= width_px - EDGE_MARGIN_PX
            if cut_left and cut_right:
                continue
            if not (cut_left or cut_right) and x2 - x1 < MIN_FACE_ASPECT * (y2 - y1):
                continue  # far narrower than a face: not a sign
            if cut_right:
                u = x1 + (y2 - y1) / 2.0
            elif cut_left:
                u = x2 - (y2 - y1) / 2.0
            p = _ground(cam, width_px, height_px, signs.face_bottom_m, u, y2)
            if p is not None:
                out.append(Sighting(d.class_name, p[0], p[1]))
        elif d.class_name == "crosswalk":
            near = _ground(cam, width_px, height_px, 0.0, u, y2)
            if near is None:
                continue
            far_x = None
            horizon = camera_model(cam, width_px, height_px).ground_to_pixels(np.array([1e4]), np.array([0.0]))
            if horizon[2][0] and y1 > float(horizon[1][0]) + FAR_EDGE_BELOW_HORIZON_PX and y1 > EDGE_MARGIN_PX:
                far = _ground(cam, width_px, height_px, 0.0, u, y1)
                far_x = far[0] if far is not None else None
            out.append(Sighting("crosswalk", near[0], near[1], far_x))
    return tuple(out)
