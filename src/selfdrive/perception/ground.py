"""From line pixels to the line's shape on the ground, with a pinhole camera model.

The robot frame is x forward, y left, z up, origin on the ground under the robot's
centre. The camera sits ``forward_m`` ahead, ``lateral_m`` to the left and ``height_m`` up,
looking forward and pitched down by ``pitch_deg``; it has square pixels and its principal
point at the image centre, with horizontal field of view ``hfov_deg``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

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


def strips_to_ground(
    strips: Sequence[StripResult], cam: CameraConfig, width_px: int, height_px: int, with_weights: bool = False
) -> list:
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
                out.append((g, s.weight) if with_weights else g)
    return out


def pursuit_curvature(
    points_m: Sequence[tuple[float, float]], weights: Sequence[float], offset_m: float
) -> tuple[float, float] | None:
    """Pure pursuit of the path ``offset_m`` to the right of a line seen at ``points_m``.

    Each line point is moved ``offset_m`` along the right normal of the line's direction
    there (the chord through its neighbours) onto the path; the arc from the robot, tangent to its
    heading, through that path point has curvature ``2 y / (x² + y²)``. On a straight or a
    circular path a robot on the path gets exactly the path's curvature back, so there is no
    steady-state error in curves. Returns (weighted mean curvature 1/m, mean lateral offset
    of the path points m), or None without points.
    """
    pairs = sorted(zip(points_m, weights), key=lambda pw: pw[0][0])  # nearest first
    if not pairs:
        return None
    pts = [p for p, _ in pairs]
    k_sum = w_sum = y_sum = 0.0
    for i, ((x, y), w) in enumerate(pairs):
        # the line's direction here: from the neighbouring points (a chord centred on this one)
        a, b = pts[max(0, i - 1)], pts[min(len(pts) - 1, i + 1)]
        theta = math.atan2(b[1] - a[1], b[0] - a[0]) if len(pts) >= 2 else 0.0
        px, py = x + offset_m * math.sin(theta), y - offset_m * math.cos(theta)  # right normal
        d2 = px * px + py * py
        if d2 < 1e-6:
            continue
        k_sum += w * 2.0 * py / d2
        y_sum += w * py
        w_sum += w
    if w_sum <= 0.0:
        return None
    return k_sum / w_sum, y_sum / w_sum
