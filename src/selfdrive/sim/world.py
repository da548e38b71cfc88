"""The simulated track: a route of straights and arcs, its painted markings and its objects.

World frame: metres, x east, y north, yaw counter-clockwise from +x in radians. A route is
chained from a start pose; positions along it are the arc length ``s_m`` and the lateral
offset (+ = left of the direction of travel).

The road is ``lane_width_m`` wide (0.40 m by default) with a yellow line on its left edge
(solid, or dashed with ``yellow_dash``: a centre line) and a solid white line on its right
edge, painted on a dark mat. Markings are painted
along *painted paths*: the route itself plus one straight branch per :class:`Intersection`.

Spec schema accepted by :meth:`World.from_spec` (all lengths in metres, angles in degrees)::

    {
      "lane_width_m": 0.40,            # optional
      "line_width_m": 0.028,           # optional, width of the painted lines
      "yellow_dash": {"dash_m": 0.08, "gap_m": 0.1},  # optional: the yellow line dashed
      "start": {"x_m": 0, "y_m": 0, "yaw_deg": 0},   # optional, default the origin heading east
      "closed": true,                  # optional; if true the route must end on its start pose
      "route": [                       # required, at least one segment
        {"straight": 1.2},             # or {"straight": {"length_m": 1.2}}
        {"arc": {"radius_m": 0.5, "angle_deg": 90}},   # + = left turn, - = right turn
      ],
      "mat": {"origin_m": [x0, y0], "size_m": [w, h]},  # optional; default bounding box + 0.4 m
      "mission_end_s_m": 9.5,          # optional; where the mission ends (e.g. the parking slot)
      "objects": [                     # optional
        {"type": "sign", "class_name": "go|right|park", "s_m": 0.5, "offset_m": -0.3,
         "size_m": 0.11, "pole_height_m": 0.06},
        {"type": "traffic_light", "s_m": 2.0, "offset_m": -0.3,
         "red_s": 6, "green_s": 6, "phase_s": 0},
        {"type": "crosswalk", "s_m": 2.1, "length_m": 0.25, "stop_gap_m": 0.06},
        {"type": "parking_slot", "s_m": 9.0, "offset_m": -0.3, "length_m": 0.45,
         "width_m": 0.3},
        {"type": "intersection", "s_m": 6.0, "branch_length_m": 0.8},
      ]
    }

Signs and lights may give ``"pose": {"x_m", "y_m", "yaw_deg"}`` instead of ``s_m``/``offset_m``;
the yaw is the travel direction of the robot that should see the face. An intersection's
``s_m`` must be the start of a right-turning arc of the route: the yellow line of the incoming
road continues straight from there for ``branch_length_m``.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from selfdrive.errors import ConfigError

TWO_PI = 2.0 * math.pi
SIGN_CLASSES: tuple[str, ...] = ("go", "right", "park")


def wrap_angle(a: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return (a + math.pi) % TWO_PI - math.pi


@dataclass(frozen=True, slots=True)
class Pose2D:
    """A planar pose in the world frame: position in metres, yaw in radians (CCW from +x)."""

    x_m: float
    y_m: float
    yaw_rad: float


@dataclass(frozen=True, slots=True)
class Straight:
    """A straight route segment."""

    length_m: float


@dataclass(frozen=True, slots=True)
class Arc:
    """A circular route segment; a positive angle turns left, a negative one right."""

    radius_m: float
    angle_deg: float

    @property
    def length_m(self) -> float:
        return self.radius_m * math.radians(abs(self.angle_deg))


Segment = Straight | Arc


@dataclass(frozen=True, slots=True)
class _Piece:
    """A segment placed in the world: start s, start pose, length and signed curvature."""

    s0_m: float
    x0_m: float
    y0_m: float
    yaw0_rad: float
    length_m: float
    curvature_1pm: float


class Route:
    """Segments chained from a start pose; positions are arc lengths ``s_m`` on the centre line."""

    __slots__ = ("segments", "start", "closed", "_pieces", "_s0", "_s0_list", "_x0", "_y0", "_yaw0", "_k", "length_m")

    def __init__(self, segments: Sequence[Segment], start: Pose2D = Pose2D(0.0, 0.0, 0.0),
                 closed: bool = False) -> None:
        if not segments:
            raise ConfigError("Route has no segments. Give at least one straight or arc.")
        self.segments: tuple[Segment, ...] = tuple(segments)
        self.start = start
        self.closed = bool(closed)
        pieces = []
        s, x, y, yaw = 0.0, start.x_m, start.y_m, start.yaw_rad
        for seg in self.segments:
            if isinstance(seg, Straight):
                k = 0.0
            else:
                k = math.copysign(1.0 / seg.radius_m, seg.angle_deg)
            piece = _Piece(s, x, y, yaw, seg.length_m, k)
            pieces.append(piece)
            x, y, yaw = _piece_pose(piece, seg.length_m)
            s += seg.length_m
        self._pieces: tuple[_Piece, ...] = tuple(pieces)
        self._s0 = np.array([p.s0_m for p in pieces])
        self._s0_list = [p.s0_m for p in pieces]
        # the pieces' start poses and curvatures as arrays, for evaluating many arc lengths at once
        self._x0 = np.array([p.x0_m for p in pieces])
        self._y0 = np.array([p.y0_m for p in pieces])
        self._yaw0 = np.array([p.yaw0_rad for p in pieces])
        self._k = np.array([p.curvature_1pm for p in pieces])
        self.length_m: float = s

    # -- evaluation ---------------------------------------------------------------------
    def end_pose(self) -> Pose2D:
        last = self._pieces[-1]
        return Pose2D(*_piece_pose(last, last.length_m))

    def _wrap_s(self, s_m: np.ndarray) -> np.ndarray:
        if self.closed:
            return np.mod(s_m, self.length_m)
        return np.clip(s_m, 0.0, self.length_m)

    def poses_at(self, s_m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Centre-line (x, y, yaw) arrays at the arc lengths ``s_m`` (wrapped if closed)."""
        return self._eval(self._wrap_s(np.asarray(s_m, dtype=float)))

    def _eval(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Poses at arc lengths already inside [0, length]."""
        idx = np.clip(np.searchsorted(self._s0, s, side="right") - 1, 0, len(self._pieces) - 1)
        x0, y0, t0, k = self._x0[idx], self._y0[idx], self._yaw0[idx], self._k[idx]
        u = s - self._s0[idx]
        yaw = t0 + k * u
        straight = k == 0.0
        ks = np.where(straight, 1.0, k)
        x = np.where(straight, x0 + u * np.cos(t0), x0 + (np.sin(yaw) - np.sin(t0)) / ks)
        y = np.where(straight, y0 + u * np.sin(t0), y0 - (np.cos(yaw) - np.cos(t0)) / ks)
        return x, y, yaw

    def pose_at(self, s_m: float) -> Pose2D:
        """The centre-line pose at arc length ``s_m``: :meth:`poses_at` of one arc length, the
        same operations on a scalar (numpy's sine and cosine, so the same bits) in a tenth of
        the time."""
        s = float(s_m)
        s = s % self.length_m if self.closed else min(max(s, 0.0), self.length_m)
        i = min(max(bisect.bisect_right(self._s0_list, s) - 1, 0), len(self._pieces) - 1)
        p = self._pieces[i]
        u = s - p.s0_m
        k = p.curvature_1pm
        yaw = p.yaw0_rad + k * u
        if k == 0.0:
            x = p.x0_m + u * float(np.cos(p.yaw0_rad))
            y = p.y0_m + u * float(np.sin(p.yaw0_rad))
        else:
            x = p.x0_m + (float(np.sin(yaw)) - float(np.sin(p.yaw0_rad))) / k
            y = p.y0_m - (float(np.cos(yaw)) - float(np.cos(p.yaw0_rad))) / k
        return Pose2D(x, y, float(wrap_angle(yaw)))

    def to_world(self, s_m: np.ndarray, lateral_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World (x, y) of route coordinates (s, lateral; + = left)."""
        x, y, yaw = self.poses_at(s_m)
        lat = np.asarray(lateral_m, dtype=float)
        return x - lat * np.sin(yaw), y + lat * np.cos(yaw)

    def curvature_at(self, s_m: float) -> float:
        """Signed curvature (1/m, + = turning left) at ``s_m``."""
        s = float(self._wrap_s(np.array([s_m]))[0])
        i = int(np.clip(np.searchsorted(self._s0, s, side="right") - 1, 0, len(self._pieces) - 1))
        return self._pieces[i].curvature_1pm

    def piece_bounds(self) -> tuple[tuple[float, float, float], ...]:
        """(s_start, s_end, curvature) of each segment."""
        return tuple((p.s0_m, p.s0_m + p.length_m, p.curvature_1pm) for p in self._pieces)

    def sample(self, step_m: float = 0.01) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """A dense polyline (s, x, y, yaw), at most ``step_m`` apart, segment ends included."""
        parts = []
        for p in self._pieces:
            n = max(1, int(math.ceil(p.length_m / step_m)))
            parts.append(p.s0_m + np.linspace(0.0, p.length_m, n + 1)[:-1])
        parts.append(np.array([self.length_m]))
        s = np.concatenate(parts)
        x, y, yaw = self._eval(s)  # no wrap: the last sample is the end, not the start
        return s, x, y, yaw

    # -- projection ---------------------------------------------------------------------
    def project(self, x_m: float, y_m: float,
                hint_s_m: float | None = None, window_m: float = 0.6) -> tuple[float, float, float]:
        """Nearest centre-line point: (s_m, lateral_m (+ = left), route heading in rad).

        With ``hint_s_m`` only segment points within ``window_m`` of the hint (around the loop
        if closed) are preferred, so close or crossing parts of the route do not steal the match.
        """
        pieces = self._pieces
        if hint_s_m is not None:
            # a piece wholly outside the hint window costs its distance + 1e3 below: it cannot
            # beat a piece in the window, so only those are tried (all of them if none is)
            near = self._pieces_near(hint_s_m - window_m, hint_s_m + window_m)
            pieces = near if near else pieces
        best = self._nearest(pieces, x_m, y_m, hint_s_m, window_m)
        if best[0] >= 1e3 and len(pieces) < len(self._pieces):
            best = self._nearest(self._pieces, x_m, y_m, hint_s_m, window_m)
        s = best[1]
        if self.closed:
            s = s % self.length_m
        pose = self.pose_at(s)
        c, sn = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
        lateral = -(x_m - pose.x_m) * sn + (y_m - pose.y_m) * c
        return s, lateral, pose.yaw_rad

    def _pieces_near(self, lo: float, hi: float) -> tuple[_Piece, ...]:
        """The pieces within a millimetre of the arc-length window [lo, hi] (around the loop
        if closed), in route order."""
        loop = self.length_m if self.closed else None
        return tuple(p for p in self._pieces if _clamp_u_to_window(p, lo - 1e-3, hi + 1e-3, loop) is not None)

    def _nearest(self, pieces: Sequence[_Piece], x_m: float, y_m: float, hint_s_m: float | None,
                 window_m: float) -> tuple[float, float]:
        """(cost, s) of the best of ``pieces`` for :meth:`project`: the nearest point's distance,
        or with a hint the distance of the piece's nearest point inside the window (+ 1e3 for a
        piece that does not reach into it)."""
        best: tuple[float, float] | None = None
        for p in pieces:
            u = _closest_on_piece(p, x_m, y_m)
            px, py, _ = _piece_pose(p, u)
            d = math.hypot(x_m - px, y_m - py)
            s = p.s0_m + u
            cost = d
            if hint_s_m is not None:
                ds = self._s_distance(s, hint_s_m)
                if ds > window_m:
                    # the nearest point of this piece to the hint window may still be close
                    lo, hi = hint_s_m - window_m, hint_s_m + window_m
                    u2 = _clamp_u_to_window(p, lo, hi, self.length_m if self.closed else None)
                    if u2 is not None:
                        px, py, _ = _piece_pose(p, u2)
                        d2 = math.hypot(x_m - px, y_m - py)
                        cost, s = d2, p.s0_m + u2
                    else:
                        cost = d + 1e3
            if best is None or cost < best[0]:
                best = (cost, s)
        assert best is not None
        return best

    def _s_distance(self, a: float, b: float) -> float:
        d = abs(a - b)
        if self.closed:
            d = d % self.length_m
            d = min(d, self.length_m - d)
        return d


def _piece_pose(p: _Piece, u: float) -> tuple[float, float, float]:
    k = p.curvature_1pm
    if k == 0.0:
        return (p.x0_m + u * math.cos(p.yaw0_rad), p.y0_m + u * math.sin(p.yaw0_rad), p.yaw0_rad)
    yaw = p.yaw0_rad + k * u
    return (p.x0_m + (math.sin(yaw) - math.sin(p.yaw0_rad)) / k,
            p.y0_m - (math.cos(yaw) - math.cos(p.yaw0_rad)) / k, yaw)


def _closest_on_piece(p: _Piece, x: float, y: float) -> float:
    k = p.curvature_1pm
    if k == 0.0:
        u = (x - p.x0_m) * math.cos(p.yaw0_rad) + (y - p.y0_m) * math.sin(p.yaw0_rad)
        return min(max(u, 0.0), p.length_m)
    cx = p.x0_m - math.sin(p.yaw0_rad) / k
    cy = p.y0_m + math.cos(p.yaw0_rad) / k
    phi = math.atan2(y - cy, x - cx)
    # heading of the arc point at polar angle phi
    yaw = phi + math.copysign(math.pi / 2.0, k)
    sweep = ((yaw - p.yaw0_rad) * math.copysign(1.0, k)) % TWO_PI
    radius = 1.0 / abs(k)
    u = sweep * radius
    if u <= p.length_m:
        return u
    # outside the arc: the nearer end
    e0 = _piece_pose(p, 0.0)
    e1 = _piece_pose(p, p.length_m)
    d0 = math.hypot(x - e0[0], y - e0[1])
    d1 = math.hypot(x - e1[0], y - e1[1])
    return 0.0 if d0 <= d1 else p.length_m


def _clamp_u_to_window(p: _Piece, lo: float, hi: float, loop_m: float | None) -> float | None:
    """The local coordinate of the piece point nearest to the window [lo, hi], if they overlap."""
    shifts = (0.0,) if loop_m is None else (-loop_m, 0.0, loop_m)
    a, b = p.s0_m, p.s0_m + p.length_m
    for sh in shifts:
        l2, h2 = lo + sh, hi + sh
        if l2 <= b and h2 >= a:
            return (min(max((l2 + h2) / 2.0, a), b)) - a
    return None


# -- objects -----------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Sign:
    """A road sign on a pole, facing the oncoming robot.

    ``s_m``/``offset_m`` place the pole in route coordinates (+ offset = left of the road
    centre); ``pose`` overrides them (its yaw is the travel direction that sees the face).
    ``pole_height_m`` is the height of the bottom of the sign face above the ground.
    """

    class_name: str
    s_m: float = 0.0
    offset_m: float = -0.3
    size_m: float = 0.11
    pole_height_m: float = 0.06
    pose: Pose2D | None = None


@dataclass(frozen=True, slots=True)
class TrafficLight:
    """A two-lamp light on a pole: red for ``red_s``, then green for ``green_s``, repeating.

    ``phase_s`` shifts the cycle: at ``t_s = -phase_s`` the red period begins.
    """

    s_m: float = 0.0
    offset_m: float = -0.3
    red_s: float = 6.0
    green_s: float = 6.0
    phase_s: float = 0.0
    housing_w_m: float = 0.06
    housing_h_m: float = 0.12
    pole_height_m: float = 0.06
    pose: Pose2D | None = None

    def state_at(self, t_s: float) -> str:
        """``"red"`` or ``"green"`` at time ``t_s``."""
        cycle = self.red_s + self.green_s
        if self.green_s <= 0.0:
            return "red"
        if self.red_s <= 0.0:
            return "green"
        tc = (t_s + self.phase_s) % cycle
        return "red" if tc < self.red_s else "green"


@dataclass(frozen=True, slots=True)
class Crosswalk:
    """White zebra stripes across the lane from ``s_m`` to ``s_m + length_m``, with a stop line
    ``stop_gap_m`` before it."""

    s_m: float
    length_m: float = 0.25
    stop_gap_m: float = 0.06
    stop_line_w_m: float = 0.03

    @property
    def stop_line_s_m(self) -> float:
        """Arc length of the stop line's centre."""
        return self.s_m - self.stop_gap_m


@dataclass(frozen=True, slots=True)
class ParkingSlot:
    """A white-outlined box: centre at route ``s_m``/``offset_m`` (negative = right), sides
    ``length_m`` along the road and ``width_m`` across it."""

    s_m: float
    offset_m: float = -0.3
    length_m: float = 0.45
    width_m: float = 0.30


@dataclass(frozen=True, slots=True)
class Intersection:
    """Where the route turns right on the arc starting at ``s_m``, while the incoming road's
    markings continue straight for ``branch_length_m``."""

    s_m: float
    branch_length_m: float = 0.8


WorldObject = Sign | TrafficLight | Crosswalk | ParkingSlot | Intersection

#: Colours (BGR) of the mat and its paint; the yellow passes Hiwonder's default LAB yellow
#: range (L,a,b ~ 193,140,205) while the mat and the white do not (a = b = 128).
YELLOW_BGR: tuple[int, int, int] = (10, 180, 240)
WHITE_BGR: tuple[int, int, int] = (232, 232, 232)
MAT_BGR: tuple[int, int, int] = (38, 36, 34)


@dataclass(frozen=True, slots=True)
class World:
    """Everything static about a track: the route, lane width, objects and the mat."""

    route: Route = field(repr=False)
    lane_width_m: float = 0.40
    line_width_m: float = 0.028
    objects: tuple[WorldObject, ...] = ()
    mat_origin_m: tuple[float, float] = (0.0, 0.0)
    mat_size_m: tuple[float, float] = (4.0, 4.0)
    mission_end_s_m: float | None = None
    #: The yellow line's dashes, (dash, gap) along the road in metres; None = solid.
    yellow_dash_m: tuple[float, float] | None = None

    # -- queries --------------------------------------------------------------------
    def objects_of(self, kind: type) -> tuple[Any, ...]:
        return tuple(o for o in self.objects if isinstance(o, kind))

    def painted_paths(self) -> tuple[Route, ...]:
        """The route plus one straight branch per intersection, each painted with both lines."""
        paths = [self.route]
        for inter in self.objects_of(Intersection):
            paths.append(Route([Straight(inter.branch_length_m)], self.route.pose_at(inter.s_m)))
        return tuple(paths)

    def upright_pose(self, obj: Sign | TrafficLight) -> Pose2D:
        """Where a sign's or light's pole stands; yaw = travel direction of the robot facing it."""
        if obj.pose is not None:
            return obj.pose
        x, y = self.route.to_world(np.array([obj.s_m]), np.array([obj.offset_m]))
        return Pose2D(float(x[0]), float(y[0]), self.route.pose_at(obj.s_m).yaw_rad)

    def slot_pose(self, slot: ParkingSlot) -> Pose2D:
        """The slot centre, with the road direction as yaw."""
        x, y = self.route.to_world(np.array([slot.s_m]), np.array([slot.offset_m]))
        return Pose2D(float(x[0]), float(y[0]), self.route.pose_at(slot.s_m).yaw_rad)

    def intersection_turn(self, inter: Intersection) -> tuple[float, float]:
        """(s at the start, s at the end) of the route's right-turn arc at an intersection."""
        for s0, s1, k in self.route.piece_bounds():
            if abs(s0 - inter.s_m) < 0.01 and k < 0.0:
                return s0, s1
        raise ConfigError(f"Intersection at s_m={inter.s_m} is not the start of a right arc.")

    # -- construction ---------------------------------------------------------------
    @staticmethod
    def from_spec(spec: Mapping[str, Any]) -> World:
        """Build a world from a plain dict (see the module docstring for the schema)."""
        return _world_from_spec(spec)


# -- spec parsing -------------------------------------------------------------------------

_TOP_KEYS = {"lane_width_m", "line_width_m", "start", "closed", "route", "mat", "objects",
             "mission_end_s_m", "yellow_dash"}


def _fail(key: str, msg: str) -> ConfigError:
    return ConfigError(f"World spec key '{key}' {msg}.")


def _num(d: Mapping[str, Any], key: str, path: str, default: float | None = None,
         lo: float | None = None, hi: float | None = None, positive: bool = False) -> float:
    full = f"{path}.{key}" if path else key
    if key not in d:
        if default is None:
            raise _fail(full, "is required")
        return default
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise _fail(full, f"must be a finite number, got {v!r}")
    v = float(v)
    if positive and v <= 0.0:
        raise _fail(full, f"must be > 0, got {v}")
    if lo is not None and v < lo:
        raise _fail(full, f"must be >= {lo}, got {v}")
    if hi is not None and v > hi:
        raise _fail(full, f"must be <= {hi}, got {v}")
    return v


def _check_keys(d: Any, allowed: set[str], path: str) -> Mapping[str, Any]:
    if not isinstance(d, Mapping):
        raise _fail(path, f"must be a mapping, got {type(d).__name__}")
    for k in d:
        if k not in allowed:
            raise _fail(f"{path}.{k}" if path else str(k), "is unknown; remove or rename it")
    return d


def _pose(d: Any, path: str) -> Pose2D:
    d = _check_keys(d, {"x_m", "y_m", "yaw_deg"}, path)
    return Pose2D(_num(d, "x_m", path, 0.0), _num(d, "y_m", path, 0.0),
                  math.radians(_num(d, "yaw_deg", path, 0.0)))


def _segment(item: Any, path: str) -> Segment:
    if not isinstance(item, Mapping) or len(item) != 1:
        raise _fail(path, "must be a one-key mapping: {straight: ...} or {arc: ...}")
    (kind, val), = item.items()
    if kind == "straight":
        if isinstance(val, Mapping):
            val = _check_keys(val, {"length_m"}, f"{path}.straight")
            return Straight(_num(val, "length_m", f"{path}.straight", positive=True))
        return Straight(_num({"straight": val}, "straight", path, positive=True))
    if kind == "arc":
        val = _check_keys(val, {"radius_m", "angle_deg"}, f"{path}.arc")
        r = _num(val, "radius_m", f"{path}.arc", positive=True)
        a = _num(val, "angle_deg", f"{path}.arc", lo=-360.0, hi=360.0)
        if a == 0.0:
            raise _fail(f"{path}.arc.angle_deg", "must not be 0")
        return Arc(r, a)
    raise _fail(f"{path}.{kind}", "is not a segment kind; use 'straight' or 'arc'")


def _world_from_spec(spec: Mapping[str, Any]) -> World:
    spec = _check_keys(spec, _TOP_KEYS, "")
    lane_w = _num(spec, "lane_width_m", "", 0.40, positive=True)
    line_w = _num(spec, "line_width_m", "", 0.028, positive=True)
    if line_w >= lane_w / 2:
        raise _fail("line_width_m", f"must be less than half the lane width, got {line_w}")
    dash = None
    if "yellow_dash" in spec:
        d = _check_keys(spec["yellow_dash"], {"dash_m", "gap_m"}, "yellow_dash")
        dash = (_num(d, "dash_m", "yellow_dash", positive=True), _num(d, "gap_m", "yellow_dash", positive=True))
    start = _pose(spec["start"], "start") if "start" in spec else Pose2D(0.0, 0.0, 0.0)
    closed = spec.get("closed", False)
    if not isinstance(closed, bool):
        raise _fail("closed", f"must be true or false, got {closed!r}")
    if "route" not in spec:
        raise _fail("route", "is required")
    items = spec["route"]
    if not isinstance(items, Sequence) or isinstance(items, (str, bytes)) or not items:
        raise _fail("route", "must be a non-empty list of segments")
    segments = [_segment(item, f"route[{i}]") for i, item in enumerate(items)]
    route = Route(segments, start, closed)
    if closed:
        end = route.end_pose()
        gap = math.hypot(end.x_m - start.x_m, end.y_m - start.y_m)
        turn = abs(wrap_angle(end.yaw_rad - start.yaw_rad))
        if gap > 0.01 or turn > math.radians(1.0):
            raise _fail("closed", f"is true but the route ends {gap:.3f} m and "
                        f"{math.degrees(turn):.1f} deg away from its start; fix the segments")

    objects = tuple(_object(o, f"objects[{i}]", route)
                    for i, o in enumerate(spec.get("objects", []) or []))
    end_s = None
    if "mission_end_s_m" in spec:
        end_s = _num(spec, "mission_end_s_m", "", lo=0.0, hi=route.length_m)

    if "mat" in spec:
        mat = _check_keys(spec["mat"], {"origin_m", "size_m"}, "mat")
        origin = _pair(mat, "origin_m", "mat", (0.0, 0.0))  # south-west corner
        size = _pair(mat, "size_m", "mat", None)
        if size[0] <= 0 or size[1] <= 0:
            raise _fail("mat.size_m", f"must be positive, got {list(size)}")
    else:
        origin, size = _auto_mat(route, objects)
    # an intersection snaps to the start of the right arc within 1 cm of its s_m
    snapped = list(objects)
    for i, o in enumerate(objects):
        if isinstance(o, Intersection):
            starts = [s0 for s0, _, k in route.piece_bounds() if k < 0.0 and abs(s0 - o.s_m) < 0.01]
            if not starts:
                raise _fail(f"objects[{i}].s_m", f"= {o.s_m} is not the start of a right-turn "
                            "arc of the route (within 0.01 m)")
            snapped[i] = Intersection(starts[0], o.branch_length_m)
    return World(route, lane_w, line_w, tuple(snapped), origin, size, end_s, dash)


def _pair(d: Mapping[str, Any], key: str, path: str,
          default: tuple[float, float] | None) -> tuple[float, float]:
    if key not in d:
        if default is None:
            raise _fail(f"{path}.{key}", "is required")
        return default
    v = d[key]
    ok = (isinstance(v, Sequence) and len(v) == 2
          and all(isinstance(a, (int, float)) and not isinstance(a, bool) for a in v))
    if not ok:
        raise _fail(f"{path}.{key}", f"must be a list of two numbers, got {v!r}")
    return (float(v[0]), float(v[1]))


_OBJECT_KEYS: dict[str, set[str]] = {
    "sign": {"class_name", "s_m", "offset_m", "size_m", "pole_height_m", "pose"},
    "traffic_light": {"s_m", "offset_m", "red_s", "green_s", "phase_s", "pose"},
    "crosswalk": {"s_m", "length_m", "stop_gap_m"},
    "parking_slot": {"s_m", "offset_m", "length_m", "width_m"},
    "intersection": {"s_m", "branch_length_m"},
}


def _object(o: Any, path: str, route: Route) -> WorldObject:
    if not isinstance(o, Mapping) or "type" not in o:
        raise _fail(f"{path}.type", "is required (sign, traffic_light, crosswalk, "
                    "parking_slot or intersection)")
    kind = o["type"]
    if kind not in _OBJECT_KEYS:
        raise _fail(f"{path}.type", f"has unknown value {kind!r}; use one of "
                    f"{', '.join(sorted(_OBJECT_KEYS))}")
    _check_keys(o, _OBJECT_KEYS[kind] | {"type"}, path)
    hi = route.length_m
    pose = _pose(o["pose"], f"{path}.pose") if "pose" in o else None
    s = 0.0 if pose is not None else _num(o, "s_m", path, lo=0.0, hi=hi)
    if kind == "sign":
        cls = o.get("class_name")
        if cls not in SIGN_CLASSES:
            raise _fail(f"{path}.class_name", f"must be one of {', '.join(SIGN_CLASSES)}, "
                        f"got {cls!r}")
        return Sign(cls, s, _num(o, "offset_m", path, -0.30),
                    _num(o, "size_m", path, 0.11, positive=True),
                    _num(o, "pole_height_m", path, 0.06, lo=0.0), pose)
    if kind == "traffic_light":
        red = _num(o, "red_s", path, 6.0, lo=0.0)
        green = _num(o, "green_s", path, 6.0, lo=0.0)
        if red + green <= 0.0:
            raise _fail(f"{path}.red_s", "and green_s must not both be 0")
        return TrafficLight(s, _num(o, "offset_m", path, -0.30), red, green,
                            _num(o, "phase_s", path, 0.0), pose=pose)
    if kind == "crosswalk":
        return Crosswalk(s, _num(o, "length_m", path, 0.25, positive=True),
                         _num(o, "stop_gap_m", path, 0.06, lo=0.0))
    if kind == "parking_slot":
        return ParkingSlot(s, _num(o, "offset_m", path, -0.30),
                           _num(o, "length_m", path, 0.45, positive=True),
                           _num(o, "width_m", path, 0.30, positive=True))
    return Intersection(s, _num(o, "branch_length_m", path, 0.8, positive=True))


def _auto_mat(route: Route, objects: tuple[WorldObject, ...]) -> tuple[tuple[float, float],
                                                                          tuple[float, float]]:
    """Bounding box of the paint: 0.4 m around centre lines, 0.15 m around parking slots."""
    _, x, y, _ = route.sample(0.02)
    pts = [(float(a), float(b), 0.4) for a, b in zip(x, y, strict=True)]
    for o in objects:
        if isinstance(o, Intersection):
            p = route.pose_at(o.s_m)
            pts.append((p.x_m + o.branch_length_m * math.cos(p.yaw_rad),
                        p.y_m + o.branch_length_m * math.sin(p.yaw_rad), 0.4))
        elif isinstance(o, ParkingSlot):
            for ds in (-o.length_m / 2, o.length_m / 2):
                for dl in (-o.width_m / 2, o.width_m / 2):
                    px, py = route.to_world(np.array([o.s_m + ds]), np.array([o.offset_m + dl]))
                    pts.append((float(px[0]), float(py[0]), 0.15))
    x0 = min(p[0] - p[2] for p in pts)
    y0 = min(p[1] - p[2] for p in pts)
    x1 = max(p[0] + p[2] for p in pts)
    y1 = max(p[1] + p[2] for p in pts)
    return (x0, y0), (x1 - x0, y1 - y0)


# -- the default mission --------------------------------------------------------------------


def default_full_mission_spec() -> dict[str, Any]:
    """A closed clockwise loop (10.975 m) of straights and right arcs, on a 4.73 x 3.35 m mat.

    Every curve turns right, so the yellow line on the robot's left is always the outer edge
    of the curve and sweeps right in the image, as on the JetAuto mat. Driving order (s in m):
    go sign 0.50; stop line 1.34, crosswalk 1.40-1.65, light 2.05 (red 6 s / green 6 s;
    fully in view of a robot waiting at the stop line); right R0.5 at 2.25 (the tightest
    lane curve); right sign 4.05; intersection 4.2354 (right R1/3, the radius of the
    original's fixed 0.15 m/s / 0.45 rad/s turn, with the incoming road painted straight on
    for 0.85 m); long straight 4.7590-7.7590 with the park trigger 5.764, the parking slot
    centre 6.014 (0.45 x 0.30 m, offset -0.25) and the park sign 6.33; right R0.6, R0.8 and
    back to the start. The mission ends at the slot. See ``_DEFAULT_OBJECTS`` for how the
    sign positions were chosen.
    """
    return {
        "lane_width_m": 0.40,
        "line_width_m": 0.028,
        "start": {"x_m": 0.0, "y_m": 0.0, "yaw_deg": 0.0},
        "closed": True,
        "route": [dict(seg) for seg in _DEFAULT_ROUTE],
        "objects": [dict(o) for o in _DEFAULT_OBJECTS],
        "mission_end_s_m": _DEFAULT_MISSION_END_S,
    }


#: Radius (m) of the original's fixed intersection turn: 0.15 m/s at 0.45 rad/s.
INTERSECTION_RADIUS_M: float = 0.15 / 0.45

# Clockwise loop (-360 deg) from the origin heading east. The two short straights are
# solved so that it closes exactly: x: 2.25 + 0.5 - 1/3 - 3.0 - 0.6 + 0.8 + S5 = 0 and
# y: -0.5 - 1.2 - 1/3 + 0.6 + S4 + 0.8 = 0.
_DEFAULT_ROUTE: tuple[dict[str, Any], ...] = (
    {"straight": 2.25},                                                 # S1 east: go, crossing, light
    {"arc": {"radius_m": 0.5, "angle_deg": -90}},                       # A1 -> south
    {"straight": 1.2},                                                  # S2: right sign
    {"arc": {"radius_m": INTERSECTION_RADIUS_M, "angle_deg": -90}},     # A2 intersection -> west
    {"straight": 3.0},                                                  # S3: park sign and slot
    {"arc": {"radius_m": 0.6, "angle_deg": -90}},                       # A3 -> north
    {"straight": 0.6 + 1.0 / 30.0},                                     # S4 (0.6333)
    {"arc": {"radius_m": 0.8, "angle_deg": -90}},                       # A4 -> east
    {"straight": 0.35 + 1.0 / 30.0},                                    # S5 (0.3833) to the start
)
_DEFAULT_OBJECTS: tuple[dict[str, Any], ...] = (
    {"type": "sign", "class_name": "go", "s_m": 0.50, "offset_m": -0.30},
    {"type": "crosswalk", "s_m": 1.40, "length_m": 0.25},
    # the crosswalk box centre enters y 440..460 at robot s 1.278 (slow-down from about 1.30);
    # at 1.25..1.40 the light 2.05 is fully in the image (x 506..627 px), so a robot waiting
    # before the stop line sees it; nearer than 2.0 it leaves the image when the robot stops
    {"type": "traffic_light", "s_m": 2.05, "offset_m": -0.30, "red_s": 6.0, "green_s": 6.0,
     "phase_s": 0.0},
    # 0.185 m before the intersection on the right; a robot centred on the line arms the turn
    # (box area first > 1500 px², the box cut by the right image edge) at s 2.882, on the
    # R0.5 curve; 2.83..2.95 with 3 cm and 5 deg of pose error. The intersection arc
    # starts at 4.2354: 1.353 m (9.0 s at 0.15 m/s) after arming.
    {"type": "sign", "class_name": "right", "s_m": 4.05, "offset_m": -0.30},
    {"type": "intersection", "s_m": 4.2354, "branch_length_m": 0.85},
    # the park sign's (clipped) box centre first has x > 600 px and y > 150 px when the robot
    # (centred) is at s 5.764, 1.005 m into the straight; 0.25 m forward and 0.25 m right
    # from there is the slot centre: s 6.014, offset -0.25
    {"type": "sign", "class_name": "park", "s_m": 6.33, "offset_m": -0.30},
    {"type": "parking_slot", "s_m": 6.014, "offset_m": -0.25, "length_m": 0.45, "width_m": 0.30},
)
_DEFAULT_MISSION_END_S: float = 6.014
