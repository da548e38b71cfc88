"""From line pixels to the line's shape on the ground, with a pinhole camera model.

The robot frame is x forward, y left, z up, origin on the ground under the robot's
centre. The camera sits ``forward_m`` ahead, ``lateral_m`` to the left and ``height_m`` up,
looking forward and pitched down by ``pitch_deg``; it has square pixels and its principal
point at the image centre, with horizontal field of view ``hfov_deg``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from selfdrive.config import CameraConfig
from selfdrive.types import StripResult


def pixel_to_ground(
    u_px: float, v_px: float, cam: CameraConfig, width_px: int, height_px: int
) -> tuple[float, float] | None:
    """The ground point (x forward, y left, metres) seen at pixel (u, v), or None above the horizon."""
    f = (width_px / 2.0) / math.tan(math.radians(cam.hfov_deg) / 2.0)
    rx = (u_px - width_px / 2.0) / f
    ry = (v_px - height_px / 2.0) / f
    p = math.radians(cam.pitch_deg)
    sp, cp = math.sin(p), math.cos(p)
    down = sp + ry * cp  # downward component of the ray per unit depth
    if down <= 1e-9:
        return None
    t = cam.height_m / down
    return cam.forward_m + t * (cp - ry * sp), cam.lateral_m - t * rx


def ground_to_pixel(
    x_m: float, y_m: float, cam: CameraConfig, width_px: int, height_px: int
) -> tuple[float, float] | None:
    """The pixel (u, v) where ground point (x forward, y left) appears, or None if behind the camera."""
    f = (width_px / 2.0) / math.tan(math.radians(cam.hfov_deg) / 2.0)
    p = math.radians(cam.pitch_deg)
    sp, cp = math.sin(p), math.cos(p)
    dx, dy, dz = x_m - cam.forward_m, y_m - cam.lateral_m, -cam.height_m
    z = dx * cp - dz * sp  # depth along the optical axis
    if z <= 1e-9:
        return None
    xc = -dy
    yc = -dx * sp - dz * cp
    return width_px / 2.0 + f * xc / z, height_px / 2.0 + f * yc / z


@dataclass(frozen=True, slots=True)
class LinePose:
    """The desired path (the line shifted ``offset`` to its right) relative to the robot.

    ``lateral_error_m`` is positive when the robot is left of the path, ``heading_error_rad``
    positive when the robot points left of the path's direction, ``path_curvature_1pm`` the
    path's signed curvature (positive = it bends left). ``points`` is how many strips saw it.
    """

    lateral_error_m: float
    heading_error_rad: float
    path_curvature_1pm: float
    points: int


def _menger_curvature(a: tuple[float, float], b: tuple[float, float], c: tuple[float, float]) -> float:
    """Signed curvature of the circle through three points (positive = turning left from a to c)."""
    cross = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
    ab = math.dist(a, b)
    bc = math.dist(b, c)
    ca = math.dist(c, a)
    denom = ab * bc * ca
    return 0.0 if denom < 1e-12 else 2.0 * cross / denom


def line_pose(
    points_m: Sequence[tuple[float, float]], offset_m: float, max_curvature_1pm: float = 5.0
) -> LinePose | None:
    """Where the robot is relative to the path ``offset_m`` to the right of a line seen at ``points_m``.

    Three points give a circle (exact on arcs and straights alike); two give a straight line;
    one gives a straight line parallel to the robot.
    """
    pts = sorted(points_m)  # nearest first
    n = len(pts)
    if n == 0:
        return None
    kappa = 0.0
    if n >= 3:
        kappa = _menger_curvature(pts[0], pts[n // 2], pts[-1])
        kappa = max(-max_curvature_1pm, min(max_curvature_1pm, kappa))
    if abs(kappa) < 1e-3:
        if n >= 2:
            (x0, y0), (x1, y1) = pts[0], pts[-1]
            theta = math.atan2(y1 - y0, x1 - x0)
        else:
            (x0, y0), theta = pts[0], 0.0
        # the line through (x0, y0) at heading theta; its lateral offset where it passes the robot
        dist_left = (y0 * math.cos(theta) - x0 * math.sin(theta))  # signed distance of the robot to the line
        return LinePose(offset_m - dist_left, -theta, 0.0, n)
    a, b, c = pts[0], pts[n // 2], pts[-1]
    # circumcentre of the three points
    d = 2.0 * (a[0] * (b[1] - c[1]) + b[0] * (c[1] - a[1]) + c[0] * (a[1] - b[1]))
    a2, b2, c2 = a[0] ** 2 + a[1] ** 2, b[0] ** 2 + b[1] ** 2, c[0] ** 2 + c[1] ** 2
    cx = (a2 * (b[1] - c[1]) + b2 * (c[1] - a[1]) + c2 * (a[1] - b[1])) / d
    cy = (a2 * (c[0] - b[0]) + b2 * (a[0] - c[0]) + c2 * (b[0] - a[0])) / d
    s = 1.0 if kappa > 0 else -1.0
    radius = 1.0 / abs(kappa)
    path_r = max(1e-3, radius + s * offset_m)  # the path runs outside a left bend, inside a right one
    dc = math.hypot(cx, cy)
    lateral = s * (path_r - dc)
    rx, ry = -cx / dc, -cy / dc  # unit vector from the centre to the robot
    tx, ty = (-ry, rx) if s > 0 else (ry, -rx)  # path direction at the point nearest the robot
    return LinePose(lateral, -math.atan2(ty, tx), s / path_r, n)


def strips_to_ground(
    strips: Sequence[StripResult], cam: CameraConfig, width_px: int, height_px: int
) -> list[tuple[float, float]]:
    """Ground points (x forward, y left) of the strip centres that found the line.

    Blobs cut by a strip's side are left out while an uncut one exists: their centre lies
    inside the strip, not on the line.
    """
    out = []
    whole = [s for s in strips if s.found and not s.clipped]
    for s in whole or strips:
        if s.found:
            g = pixel_to_ground(s.center_x_px, s.center_y_px, cam, width_px, height_px)
            if g is not None:
                out.append(g)
    return out
