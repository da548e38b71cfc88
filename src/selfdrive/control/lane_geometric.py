"""The geometric lane law: pure pursuit of the lane's centre path, with curvature feed-forward.

Road perception (:mod:`selfdrive.perception.road`) gives the lane's centre path on the
ground, in the robot frame. Pure pursuit alone steers onto the arc through the path point
``lookahead_m`` away (curvature ``2 y / L²``): exact on a straight or an arc, but where the
curvature changes it turns early, because the camera sees a curve before the robot is in it
(and sees nothing of the 0.3 m just in front of the robot).

So the law remembers what it saw. Each frame, the curvature of the nearest stretch of lane in
view is stored against the distance the robot will have driven when it gets there (an
odometer of the commands sent: a distance, never a pose, so turn and drift errors do not
enter). Every stretch is seen in some 40 frames as it comes near, and the memory averages
them. The command is the remembered curvature under the robot (the feed-forward) plus pure
pursuit of what is left: the gap between the path point seen at ``L`` and where that point
would be for a robot exactly on the remembered path,
``kappa = kappa_0 + 2 (y_seen - y_ideal) / L²``. On a straight or an arc that is plain pure
pursuit; at a change of curvature the robot turns where the lane does; an offset or a
heading error is taken out over about one look-ahead (damping 0.7). Without a memory (the
first 0.4 m, after a manoeuvre) the visible curvature is taken to reach back to the robot,
which is plain pure pursuit again.

With one line seen, the centre is half the lane width from it; the width is the one
measured while both lines were seen (smoothed over ``WIDTH_TAU_S``), or the configured
width before any was measured.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np

from selfdrive.config import Config
from selfdrive.control.lane_law import LawOutput
from selfdrive.perception.road import NEAR_SPAN_M, observe_road
from selfdrive.types import STOP, LaneObservation, PathFit, Twist

#: Time constant of the measured lane width's smoothing (seconds): many frames, so one
#: frame's error does not move the centre, yet a change of road is followed within a second.
WIDTH_TAU_S = 0.5
#: Remembered curvatures are averaged over this distance (a Gaussian's sigma, metres): short
#: against a curve, long against the 5 mm the robot drives per frame.
TRAIL_SIGMA_M = 0.03
#: They are forgotten once this far behind the robot ...
TRAIL_BEHIND_M = 0.1
#: ... and at most this many are kept (over 1 m of road at 30 frames/s and 0.15 m/s).
TRAIL_MAX = 240
#: Step of the integration of the remembered path (metres along it).
PROFILE_STEP_M = 0.01
#: A right turn hands back once the lane ahead runs within this angle of the robot's heading
#: (the turn's last few degrees are then driven by lane keeping).
REACQUIRE_HEADING_DEG = 10.0


@dataclass(frozen=True, slots=True)
class GeometricState:
    """What the law has learnt: the lane width (None: not measured yet) and when it was last
    updated; the distance driven while lane keeping (``odometer_m``, from the commands); and
    the remembered curvatures of the lane (``trail_1pm``) with the odometer reading at which
    each applies (``trail_m``), in order."""

    width_m: float | None = None
    width_t_s: float | None = None
    odometer_m: float = 0.0
    trail_m: tuple[float, ...] = ()
    trail_1pm: tuple[float, ...] = ()


@dataclass(frozen=True, slots=True)
class Pursuit:
    """The terms of one command: the curvature, its feed-forward part, the pursued point and
    where a robot exactly on the remembered path would see that point (lateral, m)."""

    kappa_1pm: float
    feed_forward_1pm: float
    target_m: tuple[float, float] | None
    ideal_y_m: float | None


class GeometricLaw:
    """``steering.law: geometric``."""

    def __init__(self, cfg: Config) -> None:
        self.cfg = cfg

    def perceive(self, bgr: np.ndarray) -> LaneObservation:
        return observe_road(bgr, self.cfg.lane, self.cfg.camera)

    def initial_state(self) -> GeometricState:
        return GeometricState()

    def reset(self, state: GeometricState) -> GeometricState:
        # a manoeuvre drove off the remembered lane; its width is still the road's
        return GeometricState(state.width_m, state.width_t_s)

    def lost(
        self, state: GeometricState, moved_m: float, lost_s: float, speed_mps: float, last_cmd: Twist
    ) -> LawOutput:
        """Without a lane in view the robot drives on along the lane it remembers, as far as it
        saw it (the camera sees nothing of the last 0.3 m before it, so a lane that ends, or a
        glare, is still known there); beyond, it coasts ``line_lost_s`` on the last steering,
        then stops."""
        state = GeometricState(state.width_m, state.width_t_s, state.odometer_m + moved_m,
                               state.trail_m, state.trail_1pm)
        if state.trail_m and state.odometer_m < state.trail_m[-1] + NEAR_SPAN_M / 2.0:
            kappa = self.profile(state, np.zeros(1))
            assert kappa is not None
            wz = min(max(speed_mps * float(kappa[0]), -self.cfg.steering.wz_limit_radps),
                     self.cfg.steering.wz_limit_radps)
            return LawOutput(state, Twist(speed_mps, 0.0, wz), "line lost: following the remembered lane",
                             measurement=float(kappa[0]))
        if lost_s <= self.cfg.steering.line_lost_s:
            return LawOutput(state, Twist(speed_mps, 0.0, last_cmd.wz_radps), "line lost: coasting")
        return LawOutput(state, STOP, "line lost: stopped")

    # -- the command ----------------------------------------------------------------------

    def follow(
        self, state: GeometricState, lane: LaneObservation, speed_mps: float, t_s: float, moved_m: float = 0.0
    ) -> LawOutput:
        st = self.cfg.steering
        road = lane.road
        state = self._learn(state, lane, t_s, moved_m)
        path = self.centre(state, lane)
        if road is None:
            return LawOutput(state, Twist(speed_mps, 0.0, 0.0),
                             "lane keeping: no road observation (perceive with Driver.perceive)")
        if path is None:
            return LawOutput(state, Twist(speed_mps, 0.0, 0.0), "lane keeping: no centre path")
        reach = max(st.lookahead_m, road.range_m[0])
        # the pursued point is measured on the fit of the nearest stretch: the whole view's
        # fit bends it towards a curve far ahead
        near = self.near_centre(state, lane)
        p = self.pursue(state, near if near is not None else path, reach)
        wz = min(max(speed_mps * p.kappa_1pm, -st.wz_limit_radps), st.wz_limit_radps)
        return LawOutput(state, Twist(speed_mps, 0.0, wz), f"lane keeping ({road.seen.value})",
                         measurement=p.kappa_1pm, target_m=p.target_m)

    def pursue(self, state: GeometricState, path: PathFit, reach_m: float) -> Pursuit:
        """The curvature to command for centre path ``path`` and the remembered curvatures."""
        target = path.point_at_range(reach_m)
        kappa = self.profile(state, np.arange(0.0, 1.5 * reach_m, PROFILE_STEP_M))
        if kappa is None:
            # no memory: the visible curvature reaches back to the robot (plain pure pursuit)
            k0 = path.curvature_1pm
            if target is None:
                return Pursuit(k0, k0, None, None)
            return Pursuit(2.0 * target[1] / (reach_m * reach_m), k0, target, None)
        k0 = float(kappa[0])
        if target is None:
            return Pursuit(k0, k0, None, None)
        # the remembered path from the robot, tangent to its heading: where is it at range L?
        theta = np.concatenate([[0.0], np.cumsum(kappa[:-1]) * PROFILE_STEP_M])
        xs = np.cumsum(np.cos(theta)) * PROFILE_STEP_M
        ys = np.cumsum(np.sin(theta)) * PROFILE_STEP_M
        rng = np.hypot(xs, ys)
        beyond = np.flatnonzero(rng >= reach_m)
        if len(beyond) == 0 or beyond[0] == 0:
            return Pursuit(k0, k0, target, None)  # a circle tighter than the look-ahead
        i = int(beyond[0])
        f = (reach_m - rng[i - 1]) / max(1e-12, rng[i] - rng[i - 1])
        y_ideal = float(ys[i - 1] + f * (ys[i] - ys[i - 1]))
        return Pursuit(k0 + 2.0 * (target[1] - y_ideal) / (reach_m * reach_m), k0, target, y_ideal)

    def profile(self, state: GeometricState, s_m: np.ndarray) -> np.ndarray | None:
        """The remembered curvature (1/m) at distances ``s_m`` ahead along the lane, a Gaussian
        average of the memories around each; beyond the newest memory the newest holds, behind
        the oldest the oldest. None without memories."""
        if not state.trail_m:
            return None
        d = np.asarray(state.trail_m)
        k = np.asarray(state.trail_1pm)
        q = np.clip(state.odometer_m + s_m, d[0], d[-1])
        w = np.exp(-0.5 * ((q[:, None] - d[None, :]) / TRAIL_SIGMA_M) ** 2)
        return (w @ k) / np.maximum(w.sum(axis=1), 1e-300)

    # -- what it learns -------------------------------------------------------------------

    def _learn(self, state: GeometricState, lane: LaneObservation, t_s: float, moved_m: float) -> GeometricState:
        road = lane.road
        odo = state.odometer_m + moved_m
        width, width_t = state.width_m, state.width_t_s
        if road is not None and road.width_measured:
            if width is None or width_t is None:
                width = road.width_m
            else:
                alpha = 1.0 - math.exp(-max(0.0, t_s - width_t) / WIDTH_TAU_S)
                width += alpha * (road.width_m - width)
            width_t = t_s
        d, k = list(state.trail_m), list(state.trail_1pm)
        if road is not None and road.near_curvature_1pm is not None:
            at = odo + road.near_at_m
            i = bisect.bisect_right(d, at)
            d.insert(i, at)
            k.insert(i, road.near_curvature_1pm)
        start = bisect.bisect_left(d, odo - TRAIL_BEHIND_M)
        start = max(start, len(d) - TRAIL_MAX)
        return GeometricState(width, width_t, odo, tuple(d[start:]), tuple(k[start:]))

    def centre(self, state: GeometricState, lane: LaneObservation) -> PathFit | None:
        """The path to follow: the lane centre (with the learnt width if one line is seen),
        moved by ``lane_offset_m``."""
        return self._path(state, lane, near=False)

    def near_centre(self, state: GeometricState, lane: LaneObservation) -> PathFit | None:
        """The centre of the nearest stretch, as :meth:`centre` (learnt width, offset)."""
        return self._path(state, lane, near=True)

    def _path(self, state: GeometricState, lane: LaneObservation, near: bool) -> PathFit | None:
        road = lane.road
        if road is None:
            return None
        if state.width_m is None:
            path = road.near_centre if near else road.centre
        else:
            path = road.near_centre_for_width(state.width_m) if near else road.centre_for_width(state.width_m)
        if path is not None and self.cfg.steering.lane_offset_m:
            path = path.offset(self.cfg.steering.lane_offset_m)
        return path

    def reacquired(self, lane: LaneObservation) -> bool:
        """The lane's line on the left is seen and the lane ahead runs within
        ``REACQUIRE_HEADING_DEG`` of the robot's heading, inside the lane's half width."""
        road = lane.road
        if road is None or road.left is None or road.centre is None:
            return False
        reach = max(self.cfg.steering.lookahead_m, road.range_m[0])
        target = road.centre.point_at_range(reach)
        if target is None:
            return False
        heading = road.centre.heading_at(target[0])
        return (heading is not None and abs(math.degrees(heading)) <= REACQUIRE_HEADING_DEG
                and abs(target[1]) <= road.width_m / 2.0)
