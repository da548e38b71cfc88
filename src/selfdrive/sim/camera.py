"""A pinhole camera on the robot: intrinsics, mounting and world <-> pixel transforms.

Camera axes follow OpenCV: x right, y down, z forward (optical axis). The camera sits
``forward_m`` ahead of and ``lateral_m`` left of the robot centre, ``height_m`` above the
ground, looking along the robot's heading and pitched down by ``pitch_deg``.

Default calibration (an Orbbec Astra Pro class RGB camera: 66 deg horizontal field of
view, so fx = fy = 492.76 px; 0.25 m above the ground, 0.10 m ahead of the robot centre):
the pitch is solved so that, with the robot centred and aligned in a 0.40 m lane on a
straight road, the yellow line (0.20 m to the left) crosses the centre row of the far ROI
strip (row 345 of rows 330-360) at x = 80 px, the original controller's set-point (it acts
on the largest strip centre x, which on a straight is the far strip's). That gives
``pitch_deg = 24.52`` (solved: 24.516) and puts the horizon at row 15.

Ground seen (m ahead of the robot centre): bottom row 480: 0.306; near strip rows 450-480:
0.306-0.328 (centre row 465: 0.317); middle strip 390-420: 0.354-0.383 (405: 0.368); far
strip 330-360: 0.418-0.459 (345: 0.437). On a straight the line's centre is at x = 80 px on
row 345, 36 px on row 405 and -7 px on row 465: the near strip sees only the line's right
edge, a sliver in its top-left corner (blob centre about 14 px).

Signs: a face 0.11 m square with its bottom 0.06 m above the ground, 0.30 m right of the
camera's track, is entirely in the image from 0.665 m ahead of the robot centre outwards;
its box area passes 1500 px² at 1.68 m ahead, and its box centre passes x = 600 px (with
y > 150 px) at about 0.62 m ahead, as it leaves through the right edge.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from selfdrive.sim.world import Pose2D

#: Pitch (deg) that puts a line 0.20 m to the left at x = 80 px on row 345 (see module doc).
DEFAULT_PITCH_DEG = 24.52


@dataclass(frozen=True, slots=True)
class CameraSpec:
    """Camera size, field of view and mounting on the robot."""

    width_px: int = 640
    height_px: int = 480
    hfov_deg: float = 66.0
    height_m: float = 0.25
    pitch_deg: float = DEFAULT_PITCH_DEG  # down is positive
    forward_m: float = 0.10
    lateral_m: float = 0.0
    #: Turned about the optical axis, positive with the right side lower (the renderer picks
    #: texture levels per row as if there were none, which a few degrees do not upset).
    roll_deg: float = 0.0

    @property
    def fx_px(self) -> float:
        return (self.width_px / 2.0) / math.tan(math.radians(self.hfov_deg) / 2.0)

    @property
    def K(self) -> np.ndarray:  # noqa: N802 - the usual name of the intrinsic matrix
        """3x3 intrinsics (square pixels, principal point at the image centre)."""
        f = self.fx_px
        return np.array([[f, 0.0, self.width_px / 2.0],
                         [0.0, f, self.height_px / 2.0],
                         [0.0, 0.0, 1.0]])

    @property
    def horizon_row_px(self) -> float:
        """Image row of the horizon (the camera has no roll, so it is a horizontal line)."""
        return self.height_px / 2.0 - self.fx_px * math.tan(math.radians(self.pitch_deg))

    # -- extrinsics -------------------------------------------------------------------
    def rotation_world_to_camera(self, pose: Pose2D) -> np.ndarray:
        """3x3 R with p_cam = R @ (p_world - C)."""
        cy, sy = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
        p = math.radians(self.pitch_deg)
        cp, sp = math.cos(p), math.sin(p)
        x_c = np.array((sy, -cy, 0.0))                 # right
        y_c = np.array((-sp * cy, -sp * sy, -cp))       # down (tilted forward by the pitch)
        z_c = np.array((cp * cy, cp * sy, -sp))         # forward, pitched down
        if self.roll_deg:
            r = math.radians(self.roll_deg)
            x_c, y_c = math.cos(r) * x_c + math.sin(r) * y_c, -math.sin(r) * x_c + math.cos(r) * y_c
        return np.array([x_c, y_c, z_c])

    def position_world(self, pose: Pose2D) -> np.ndarray:
        """Camera centre C in world coordinates (x, y, z)."""
        cy, sy = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
        return np.array([pose.x_m + self.forward_m * cy - self.lateral_m * sy,
                         pose.y_m + self.forward_m * sy + self.lateral_m * cy,
                         self.height_m])

    def extrinsics(self, pose: Pose2D) -> tuple[np.ndarray, np.ndarray]:
        """(R, C) for ``pose``: :meth:`rotation_world_to_camera` and :meth:`position_world`,
        worked out once for the many projections of one frame."""
        return self.rotation_world_to_camera(pose), self.position_world(pose)

    def world_to_camera(self, pose: Pose2D, pts_world_xyz: np.ndarray,
                        extrinsics: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """Nx3 world points to Nx3 camera-frame points (``extrinsics``: :meth:`extrinsics` of
        ``pose``, if already at hand)."""
        pts = np.asarray(pts_world_xyz, dtype=float).reshape(-1, 3)
        r, c = extrinsics if extrinsics is not None else self.extrinsics(pose)
        return (pts - c) @ r.T

    def camera_to_world(self, pose: Pose2D, pts_cam_xyz: np.ndarray) -> np.ndarray:
        pts = np.asarray(pts_cam_xyz, dtype=float).reshape(-1, 3)
        return pts @ self.rotation_world_to_camera(pose) + self.position_world(pose)

    # -- projection -------------------------------------------------------------------
    def project_points(self, pose: Pose2D, pts_world_xyz: np.ndarray,
                       extrinsics: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates (Nx2, u right, v down) and depths (N, along the optical axis).

        Points with depth <= 0 are behind the camera; their pixels are meaningless.
        """
        pc = self.world_to_camera(pose, pts_world_xyz, extrinsics)
        z = pc[:, 2]
        safe = np.where(np.abs(z) < 1e-9, 1e-9, z)
        f = self.fx_px
        uv = np.stack([f * pc[:, 0] / safe + self.width_px / 2.0,
                       f * pc[:, 1] / safe + self.height_px / 2.0], axis=1)
        return uv, z

    def ground_homography(self, pose: Pose2D,
                          extrinsics: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """3x3 H mapping ground (x, y, 1) in metres to image pixels (homogeneous)."""
        r, c = extrinsics if extrinsics is not None else self.extrinsics(pose)
        m = np.column_stack([r[:, 0], r[:, 1], -r @ c])
        return self.K @ m

    def ground_to_pixel(self, pose: Pose2D, pts_ground_xy: np.ndarray) -> tuple[np.ndarray,
                                                                                 np.ndarray]:
        """Pixels and depths of ground points (Nx2 world x, y at z = 0)."""
        g = np.asarray(pts_ground_xy, dtype=float).reshape(-1, 2)
        return self.project_points(pose, np.column_stack([g, np.zeros(len(g))]))

    def pixel_to_ground(self, pose: Pose2D, uv_px: np.ndarray) -> np.ndarray:
        """World ground (x, y) seen at pixels (Nx2); rows at or above the horizon give NaN."""
        uv = np.asarray(uv_px, dtype=float).reshape(-1, 2)
        f = self.fx_px
        rays = np.column_stack([(uv[:, 0] - self.width_px / 2.0) / f,
                                (uv[:, 1] - self.height_px / 2.0) / f,
                                np.ones(len(uv))])
        rw = rays @ self.rotation_world_to_camera(pose)   # ray directions in the world
        c = self.position_world(pose)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = -c[2] / rw[:, 2]
        out = c[:2] + rw[:, :2] * t[:, None]
        out[~(t > 0)] = np.nan
        return out


def solve_pitch_for_line_px(target_x_px: float = 80.0, row_px: float = 345.0,
                            line_lateral_m: float = 0.20, height_m: float = 0.25,
                            width_px: int = 640, height_px: int = 480,
                            hfov_deg: float = 66.0) -> float:
    """Pitch (deg, down positive) at which a straight line ``line_lateral_m`` to the left of
    the camera's ground track appears at ``target_x_px`` on image row ``row_px``."""
    f = (width_px / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)
    z = f * line_lateral_m / (width_px / 2.0 - target_x_px)  # depth needed for that x
    y = z * (row_px - height_px / 2.0) / f                 # down offset in the camera frame
    # height = y cos(p) + z sin(p)  ->  r sin(p + phi) = height
    r = math.hypot(y, z)
    phi = math.atan2(y, z)
    return math.degrees(math.asin(height_m / r) - phi)
