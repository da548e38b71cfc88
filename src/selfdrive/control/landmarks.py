"""Where things are on the ground, remembered while the robot drives: odometry and landmarks.

The robot's pose is integrated from the commands it sent (:class:`Odom`, in the frame of
where the run started). A cue seen in one frame (a sign, the stop line, the end of the
right edge line) is a point in the robot frame; put into the odometry frame it stays put
while the robot moves, so sightings from many frames can be compared and combined.

A :class:`Landmark` collects the sightings of one thing. It is **confirmed** when it was
seen in at least ``hits`` frames over at least ``confirm_s`` and its sightings agree: their
median absolute distance from their median is within ``spread_m``. Its position is the
median of its sightings, so dropouts only thin it out and a jittered box moves it little.
A single false positive is one sighting: it never confirms anything. The driver's seen
reactions (control/seen.py) forget landmarks unseen for ``signs.cue_forget_s`` unless confirmed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from selfdrive.types import Twist

#: At most this many sightings are kept per landmark (the newest).
MAX_SIGHTINGS = 24
#: A landmark's value is known when its sightings' values agree within this fraction.
VALUE_AGREE = 0.25


@dataclass(frozen=True, slots=True)
class Odom:
    """The robot's pose in the odometry frame (metres, radians; yaw counter-clockwise)."""

    x_m: float = 0.0
    y_m: float = 0.0
    yaw_rad: float = 0.0

    def advance(self, cmd: Twist, dt_s: float) -> Odom:
        """The pose after holding ``cmd`` for ``dt_s`` (exactly, on its arc)."""
        if dt_s <= 0.0:
            return self
        w = cmd.wz_radps
        dyaw = w * dt_s
        if abs(dyaw) < 1e-9:
            dx, dy = cmd.vx_mps * dt_s, cmd.vy_mps * dt_s
        else:
            s, c = math.sin(dyaw), math.cos(dyaw)
            dx = (cmd.vx_mps * s - cmd.vy_mps * (1.0 - c)) / w
            dy = (cmd.vx_mps * (1.0 - c) + cmd.vy_mps * s) / w
        ct, st = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        return Odom(self.x_m + ct * dx - st * dy, self.y_m + st * dx + ct * dy, self.yaw_rad + dyaw)

    def to_odom(self, x_m: float, y_m: float) -> tuple[float, float]:
        """A point in the robot frame, in the odometry frame."""
        ct, st = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        return self.x_m + ct * x_m - st * y_m, self.y_m + st * x_m + ct * y_m

    def to_robot(self, x_m: float, y_m: float) -> tuple[float, float]:
        """A point in the odometry frame, in the robot frame (x ahead, y left)."""
        dx, dy = x_m - self.x_m, y_m - self.y_m
        ct, st = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        return ct * dx + st * dy, -st * dx + ct * dy


@dataclass(frozen=True, slots=True)
class Landmark:
    """The sightings of one thing in the odometry frame: (x, y, value, t) each, oldest first.
    ``value`` is whatever else a sighting measures (a radius, a far edge), NaN if nothing."""

    kind: str
    points: tuple[tuple[float, float, float, float], ...]
    used: bool = False
    # the position and spread, worked out once when first asked for (a landmark never changes;
    # the driver asks every frame of every landmark it keeps)
    _position: tuple[float, float] | None = field(default=None, init=False, repr=False, compare=False)
    _spread_m: float | None = field(default=None, init=False, repr=False, compare=False)

    @property
    def first_t_s(self) -> float:
        return self.points[0][3]

    @property
    def last_t_s(self) -> float:
        return self.points[-1][3]

    @property
    def position(self) -> tuple[float, float]:
        pos = self._position
        if pos is None:
            pos = _median([p[0] for p in self.points]), _median([p[1] for p in self.points])
            object.__setattr__(self, "_position", pos)
        return pos

    @property
    def value(self) -> float:
        """The median of the sightings' values (NaN when none has one)."""
        vals = [p[2] for p in self.points if not math.isnan(p[2])]
        return _median(vals) if vals else math.nan

    def agreed_value(self, within: float = VALUE_AGREE) -> float:
        """The median value where at least three sightings have one and they agree within
        ``within`` of it (median absolute deviation); NaN otherwise (not known)."""
        vals = [p[2] for p in self.points if not math.isnan(p[2])]
        if len(vals) < 3:
            return math.nan
        med = _median(vals)
        return med if _median([abs(v - med) for v in vals]) <= within * abs(med) else math.nan

    @property
    def spread_m(self) -> float:
        """Median distance of the sightings from their median position."""
        spread = self._spread_m
        if spread is None:
            mx, my = self.position
            spread = _median([math.hypot(p[0] - mx, p[1] - my) for p in self.points])
            object.__setattr__(self, "_spread_m", spread)
        return spread

    def confirmed(self, hits: int, confirm_s: float, spread_m: float) -> bool:
        return (len(self.points) >= hits and self.last_t_s - self.first_t_s >= confirm_s
                and self.spread_m <= spread_m)


def _median(v: list[float]) -> float:
    s = sorted(v)
    n = len(s)
    return s[n // 2] if n % 2 else 0.5 * (s[n // 2 - 1] + s[n // 2])


def observe(
    marks: tuple[Landmark, ...],
    kind: str,
    points: list[tuple[float, float, float]],
    t_s: float,
    gate_m: float,
) -> tuple[Landmark, ...]:
    """Add this frame's sightings of ``kind`` (odometry-frame x, y, value) to the landmarks:
    each joins the nearest landmark of its kind within ``gate_m`` (a used one stays used: the
    sign that started a turn does not start another), or starts one."""
    out = list(marks)
    for x, y, val in points:
        best, best_d = -1, gate_m
        for i, m in enumerate(out):
            if m.kind != kind:
                continue
            mx, my = m.position
            d = math.hypot(x - mx, y - my)
            if d <= best_d:
                best, best_d = i, d
        if best < 0:
            out.append(Landmark(kind, ((x, y, val, t_s),)))
        else:
            m = out[best]
            out[best] = Landmark(kind, (m.points + ((x, y, val, t_s),))[-MAX_SIGHTINGS:], m.used)
    return tuple(out)


def best(marks: tuple[Landmark, ...], kind: str, hits: int, confirm_s: float, spread_m: float,
         rivals: tuple[str, ...] = (), rival_gate_m: float = 0.0) -> Landmark | None:
    """The confirmed, unused landmark of ``kind`` seen most often (None if none is confirmed).

    With ``rivals`` (other classes the same thing may be taken for), a landmark is not
    counted while a landmark of a rival kind within ``rival_gate_m`` of it has been seen at
    least as often: one sign read as two classes is the class it was read as most."""
    good = [m for m in marks if m.kind == kind and not m.used and m.confirmed(hits, confirm_s, spread_m)
            and not _outvoted(m, marks, rivals, rival_gate_m)]
    return max(good, key=lambda m: len(m.points)) if good else None


def _outvoted(m: Landmark, marks: tuple[Landmark, ...], rivals: tuple[str, ...], gate_m: float) -> bool:
    if not rivals:
        return False
    mx, my = m.position
    return any(r.kind in rivals and len(r.points) >= len(m.points) and math.dist(r.position, (mx, my)) <= gate_m
               for r in marks)


def mark_used(marks: tuple[Landmark, ...], used: Landmark) -> tuple[Landmark, ...]:
    return tuple(Landmark(m.kind, m.points, True) if m is used else m for m in marks)
