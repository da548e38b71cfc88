"""The driving core: one pure step from (state, lane, detections, time) to (state, command, debug).

The run loop holds the :class:`DriveState` and calls :meth:`Driver.step` once per frame.
Detections arrive at the detector's own pace: pass ``None`` when no new detector result
came with this frame, and a (possibly empty) tuple when one did.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from selfdrive.config import Config
from selfdrive.control import landmarks, maneuver, seen
from selfdrive.control.kinematics import limit_twist
from selfdrive.control.lane_law import LaneLaw, LawOutput, make_lane_law
from selfdrive.control.pid import PidOutput
from selfdrive.control.seen import ParkGoal, SeenState, Turn
from selfdrive.control.signs import Cause, CueEvent, Debounce, Mode, SignCues, Transition, cues_from_detections
from selfdrive.errors import ConfigError
from selfdrive.perception.sightings import sightings
from selfdrive.perception.slot import observe_slot
from selfdrive.types import STOP, Detection, LaneObservation, Twist

#: Modes a held robot can go back to (see :meth:`Driver.resume`).
_RESTORABLE = (Mode.LANE, Mode.SLOW, Mode.RED_STOP, Mode.TURN_RIGHT)


@dataclass(frozen=True, slots=True)
class DriveState:
    """Everything the core remembers between frames. Build it with :meth:`Driver.initial_state`."""

    mode: Mode = Mode.LANE
    mode_since_s: float = 0.0
    last_t_s: float | None = None
    last_cmd: Twist = STOP
    #: The lane law's own state (its PID, the lane width it learnt); see control/lane_law.py.
    law: Any = None
    last_line_t_s: float | None = None
    # debounced cues
    red: Debounce = field(default_factory=Debounce)
    green: Debounce = field(default_factory=Debounce)
    crosswalk: Debounce = field(default_factory=Debounce)
    right: Debounce = field(default_factory=Debounce)
    park: Debounce = field(default_factory=Debounce)
    #: The crosswalk must leave the near band before it can start another slow-down.
    crosswalk_armed: bool = True
    #: Distance covered since the slow-down began (from the commands sent).
    slow_travelled_m: float = 0.0
    #: A right turn is armed and waits ``right_delay_m`` before turning.
    right_pending: bool = False
    right_pending_m: float = 0.0
    turned_rad: float = 0.0
    line_back: Debounce = field(default_factory=Debounce)
    right_done_s: float | None = None
    plan: maneuver.PlanState | None = None
    held_from: Mode | None = None
    #: The mode a red stop returns to (slow at a crosswalk; lane with red_anywhere).
    red_from: Mode = Mode.SLOW
    parked_once: bool = False
    #: The seen reactions' memory (odometry, landmarks, the turn, the stop line, the slot).
    seen: SeenState = field(default_factory=SeenState)


@dataclass(frozen=True, slots=True)
class StepDebug:
    """Why the core commanded what it did (for telemetry and overlays)."""

    mode: Mode
    transitions: tuple[Transition, ...]
    reason: str
    pid: PidOutput | None = None
    cues: SignCues | None = None
    #: What the lane law acted on: the original's line x (fraction of the width), the
    #: geometric law's curvature (1/m).
    measurement_frac: float | None = None
    #: The path point the geometric law pursued (robot frame, metres).
    target_m: tuple[float, float] | None = None
    #: The speed cap (m/s) of a curve's turn-rate limit, when it held the speed down.
    speed_cap_mps: float | None = None
    #: What the sign logic decided without a change of mode (a turn armed or given up).
    events: tuple[CueEvent, ...] = ()

    def as_dict(self) -> dict[str, object]:
        out: dict[str, object] = {"mode": self.mode.value, "reason": self.reason}
        if self.events:
            out["events"] = [e.as_dict() for e in self.events]
        if self.pid is not None:
            out["pid"] = {
                "p": round(self.pid.p, 5),
                "i": round(self.pid.i, 5),
                "d": round(self.pid.d, 5),
                "clipped": self.pid.clipped,
            }
        if self.transitions:
            out["transitions"] = [t.as_dict() for t in self.transitions]
        return out


class Driver:
    """The core step, configured once. Holds no mutable state of its own."""

    def __init__(self, cfg: Config | None = None) -> None:
        self.cfg = cfg if cfg is not None else Config()
        #: chosen once: the step never asks which law it has
        self.law: LaneLaw = make_lane_law(self.cfg)
        # fail at construction, not in the middle of a run, if the plan cannot work
        try:
            self.park_plan = maneuver.park_plan(self.cfg.park, self.cfg.chassis.kind)
        except ValueError as err:
            raise ConfigError(f"park: {err}") from None
        reactions = self.cfg.signs.reactions
        if reactions == "auto":
            reactions = "original" if self.cfg.steering.law == "original" else "seen"
        #: chosen once, as the law: the JetAuto's reactions (box sizes, a pixel band, a fixed
        #: park) or those on the ground (control/seen.py)
        self.reactions = reactions

    def initial_state(self, t_s: float = 0.0) -> DriveState:
        return DriveState(mode=Mode.LANE, mode_since_s=t_s, law=self.law.initial_state())

    def perceive(self, bgr: np.ndarray, state: DriveState | None = None) -> LaneObservation:
        """Lane perception as this driver's lane law needs it, for one BGR frame; with the
        driver's ``state``, also the parking slot while the robot approaches one."""
        lane = self.law.perceive(bgr)
        if state is not None and self.reactions == "seen" and state.seen.park is not None:
            if state.seen.park.phase == "approach":
                lane = dataclasses.replace(lane, slot=observe_slot(bgr, self.cfg.lane, self.cfg.camera))
        return lane

    # -- operator requests ------------------------------------------------------------

    def hold(
        self, state: DriveState, t_s: float, reason: str = "operator stop", cause: Cause = Cause.OPERATOR
    ) -> tuple[DriveState, Transition | None]:
        """Put the robot into a held stop (from the live view or a fault); aborts any plan."""
        if state.mode is Mode.HELD:
            return state, None
        plan = maneuver.abort(state.plan) if state.plan is not None else None
        tr = Transition(t_s, state.mode, Mode.HELD, reason, cause)
        return dataclasses.replace(
            state, mode=Mode.HELD, mode_since_s=t_s, held_from=state.mode, plan=plan, last_cmd=STOP
        ), tr

    def resume(
        self, state: DriveState, t_s: float, reason: str = "resumed", *, restore: bool = False,
        cause: Cause = Cause.OPERATOR,
    ) -> tuple[DriveState, Transition | None]:
        """Leave a held stop and go back to lane keeping (a parked robot stays parked).

        With ``restore`` the robot goes back to what the hold interrupted when that can go on
        (lane keeping, a crosswalk slow-down, a red stop, a right turn): after a camera gap it
        must not drive through the red light it was waiting at. An aborted park plan cannot
        go on, so a hold during parking resumes to lane keeping either way. The lane law starts over
        (what it learnt about the road itself, the lane width, is kept).
        """
        if state.mode is not Mode.HELD:
            return state, None
        to = Mode.PARKED if state.parked_once else Mode.LANE
        if restore and not state.parked_once and state.held_from in _RESTORABLE:
            to = state.held_from
        tr = Transition(t_s, Mode.HELD, to, reason, cause)
        return dataclasses.replace(
            state, mode=to, mode_since_s=t_s, held_from=None, law=self.law.reset(state.law)
        ), tr

    # -- the step -----------------------------------------------------------------------

    def step(
        self,
        state: DriveState,
        lane: LaneObservation,
        detections: tuple[Detection, ...] | None,
        t_s: float,
    ) -> tuple[DriveState, Twist, StepDebug]:
        if self.reactions == "seen":
            return self._step_seen(state, lane, detections, t_s)
        cfg = self.cfg
        sc = cfg.signs
        w, h = lane.width_px, lane.height_px
        transitions: list[Transition] = []

        # distance and turn covered since the last step, from the command that was in force
        dt, moved_m = self._since_last(state, t_s)
        turned = abs(state.last_cmd.wz_radps) * dt

        cues = None
        if detections is not None:
            cues = cues_from_detections(detections, sc, w, h)
            clear = sc.light_clear_s
            state = dataclasses.replace(
                state,
                red=state.red.update(cues.red, t_s, clear),
                green=state.green.update(cues.green, t_s, clear),
                crosswalk=state.crosswalk.update(cues.crosswalk_near, t_s, clear),
                right=state.right.update(cues.right_big, t_s, clear),
                park=state.park.update(cues.park_passing, t_s, clear),
            )
        if lane.found:
            state = dataclasses.replace(state, last_line_t_s=t_s)

        red_on = state.red.active(t_s, sc.light_confirm_s, sc.light_clear_s)
        green_on = state.green.active(t_s, sc.light_confirm_s, sc.light_clear_s)

        def go(to: Mode, reason: str, cause: Cause) -> None:
            nonlocal state
            transitions.append(Transition(t_s, state.mode, to, reason, cause))
            state = dataclasses.replace(state, mode=to, mode_since_s=t_s)

        # re-arm the crosswalk once it has left the near band
        if not state.crosswalk_armed and state.crosswalk.since_s is None:
            state = dataclasses.replace(state, crosswalk_armed=True)

        mode = state.mode
        # --- transitions that can interrupt lane keeping, most important first
        if mode in (Mode.LANE, Mode.SLOW):
            if state.park.active(t_s, sc.park_confirm_s, sc.light_clear_s) and not state.parked_once:
                state = dataclasses.replace(state, plan=maneuver.start(self.park_plan, t_s))
                go(Mode.PARKING, "park sign passing the right edge", Cause.PARK_SIGN)
            elif sc.red_anywhere and red_on and not green_on:
                state = dataclasses.replace(state, red_from=mode)
                go(Mode.RED_STOP, "red light", Cause.RED_LIGHT)
            elif (
                mode is Mode.SLOW
                and red_on
                and not green_on
                and (sc.red_window_m is None or state.slow_travelled_m <= sc.red_window_m)
            ):
                state = dataclasses.replace(state, red_from=Mode.SLOW)
                go(Mode.RED_STOP, "red light at the crosswalk", Cause.RED_LIGHT)
            elif (
                mode is Mode.LANE
                and state.crosswalk_armed
                and state.crosswalk.active(t_s, sc.crosswalk_confirm_s, sc.light_clear_s)
            ):
                state = dataclasses.replace(state, slow_travelled_m=0.0, crosswalk_armed=False)
                go(Mode.SLOW, "crosswalk ahead", Cause.CROSSWALK_AHEAD)
            elif mode is Mode.SLOW:
                state = dataclasses.replace(state, slow_travelled_m=state.slow_travelled_m + moved_m)
                if state.slow_travelled_m >= sc.crosswalk_distance_m:
                    go(Mode.LANE, f"crosswalk passed ({state.slow_travelled_m:.2f} m)", Cause.CROSSWALK_PASSED)

            cooled = state.right_done_s is None or t_s - state.right_done_s > sc.right_cooldown_s
            if (
                state.mode in (Mode.LANE, Mode.SLOW)
                and not state.right_pending
                and cooled
                and state.right.active(t_s, sc.right_confirm_s, sc.light_clear_s)
            ):
                state = dataclasses.replace(state, right_pending=True, right_pending_m=0.0)
            if state.right_pending and state.mode in (Mode.LANE, Mode.SLOW):
                state = dataclasses.replace(state, right_pending_m=state.right_pending_m + moved_m)
                if state.right_pending_m >= sc.right_delay_m:
                    state = dataclasses.replace(
                        state, right_pending=False, turned_rad=0.0, line_back=Debounce()
                    )
                    go(Mode.TURN_RIGHT, "right-turn sign", Cause.RIGHT_TURN)
        elif mode is Mode.RED_STOP:
            if green_on:
                go(state.red_from, "green light", Cause.GREEN_LIGHT)
            elif state.red.unseen_for_s(t_s) >= sc.red_lost_s:
                go(state.red_from, f"red light unseen for {sc.red_lost_s:g} s", Cause.RED_TIMEOUT)
        elif mode is Mode.TURN_RIGHT:
            state = dataclasses.replace(state, turned_rad=state.turned_rad + turned)
            back = self.law.reacquired(lane)
            line_back = state.line_back.update(True, t_s, math.inf) if back else Debounce()
            state = dataclasses.replace(state, line_back=line_back)
            if state.turned_rad >= math.radians(sc.right_min_turn_deg) and line_back.active(
                t_s, sc.right_end_s, math.inf
            ):
                state = dataclasses.replace(state, right_done_s=t_s, law=self.law.reset(state.law))
                go(Mode.LANE, f"lane re-acquired after {math.degrees(state.turned_rad):.0f} deg", Cause.RIGHT_TURN_DONE)
            elif t_s - state.mode_since_s > sc.right_timeout_s:
                state = dataclasses.replace(state, right_done_s=t_s, law=self.law.reset(state.law))
                go(Mode.LANE, "right turn timed out", Cause.RIGHT_TURN_TIMEOUT)

        # --- the command for the mode we are now in
        out: LawOutput | None = None
        mode = state.mode
        if mode is Mode.PARKING:
            plan_state, cmd = maneuver.advance(state.plan, t_s)
            state = dataclasses.replace(state, plan=plan_state)
            reason = f"park: {plan_state.segment.label}" if plan_state.segment else "park: done"
            if plan_state.done:
                state = dataclasses.replace(state, parked_once=True)
                go(Mode.PARKED, "park manoeuvre complete", Cause.PARKED)
                cmd = STOP
        elif mode in (Mode.PARKED, Mode.HELD, Mode.RED_STOP):
            cmd, reason = STOP, mode.value
        elif mode is Mode.TURN_RIGHT:
            v = cfg.steering.cruise_speed_mps
            wz = -v / sc.right_turn_radius_m if sc.right_turn_radius_m else sc.right_turn_wz_radps
            cmd = Twist(v, 0.0, wz)
            reason = "turning right"
        else:
            speed = cfg.steering.slow_speed_mps if mode is Mode.SLOW else cfg.steering.cruise_speed_mps
            state, out = self._follow(state, lane, speed, t_s, moved_m)
            cmd, reason = out.cmd, out.reason
            if out.hold:  # the law gave up (a lost line not found again): a held stop
                state = dataclasses.replace(state, held_from=state.mode)
                go(Mode.HELD, reason, Cause.LINE_LOST)

        cmd = limit_twist(cmd, cfg.chassis)
        state = dataclasses.replace(state, last_t_s=t_s, last_cmd=cmd)
        if out is None:
            return state, cmd, StepDebug(state.mode, tuple(transitions), reason, None, cues)
        return state, cmd, StepDebug(
            state.mode, tuple(transitions), reason, out.pid, cues, out.measurement, out.target_m, out.speed_cap_mps
        )

    def _since_last(self, state: DriveState, t_s: float) -> tuple[float, float]:
        """Time since the last step (at most ``steering.stale_s``) and the distance the command
        in force covered in it."""
        dt = 0.0 if state.last_t_s is None else max(0.0, t_s - state.last_t_s)
        dt = min(dt, self.cfg.steering.stale_s)
        return dt, math.hypot(state.last_cmd.vx_mps, state.last_cmd.vy_mps) * dt

    def _step_seen(
        self,
        state: DriveState,
        lane: LaneObservation,
        detections: tuple[Detection, ...] | None,
        t_s: float,
    ) -> tuple[DriveState, Twist, StepDebug]:
        """The step with the reactions on the ground (control/seen.py explains them)."""
        cfg = self.cfg
        sc = cfg.signs
        w, h = lane.width_px, lane.height_px
        transitions: list[Transition] = []
        events: list[CueEvent] = []

        dt, moved_m = self._since_last(state, t_s)
        ss = state.seen
        ss = dataclasses.replace(ss, odom=ss.odom.advance(state.last_cmd, dt), odometer_m=ss.odometer_m + moved_m)

        cues = None
        spotted = None
        if detections is not None:
            cues = cues_from_detections(detections, sc, w, h)
            clear = sc.light_clear_s
            state = dataclasses.replace(
                state, red=state.red.update(cues.red, t_s, clear), green=state.green.update(cues.green, t_s, clear)
            )
            spotted = sightings(detections, sc, cfg.camera, w, h)
        ss = seen.update_marks(ss, cfg, spotted, lane, t_s)
        if lane.found:
            state = dataclasses.replace(state, last_line_t_s=t_s)
        # a light is a cue like the others: seen over ``cue_confirm_s`` before it counts, so a
        # single false box never stops the robot (or starts it)
        light_s = max(sc.light_confirm_s, sc.cue_confirm_s)
        red_on = state.red.active(t_s, light_s, sc.light_clear_s)
        green_on = state.green.active(t_s, light_s, sc.light_clear_s)
        road = lane.road
        width_m = road.width_m if road is not None else cfg.lane.width_m

        def go(to: Mode, reason: str, cause: Cause) -> None:
            nonlocal state
            transitions.append(Transition(t_s, state.mode, to, reason, cause))
            state = dataclasses.replace(state, mode=to, mode_since_s=t_s)
            if to is Mode.TURN_RIGHT:
                # the arc is driven without the lane law: what it remembers of the road it
                # leaves (line points, curvatures, carried by its own commands) is stale once
                # it follows the new road; the lane width is kept
                state = dataclasses.replace(state, law=self.law.reset(state.law))

        def note(cause: Cause, reason: str) -> None:
            events.append(CueEvent(t_s, cause, reason))

        odom = ss.odom
        mode = state.mode
        if mode in (Mode.LANE, Mode.SLOW):
            # a park sign seen across a junction the robot is about to turn at belongs to the
            # road after the turn: parking waits until the turn is over
            busy = ss.armed_sign is not None or ss.turn is not None
            sign = seen.confirmed(ss, cfg, "park") if not (state.parked_once or busy) else None
            if sign is not None:
                target = seen.park_target(sign, odom, lane, cfg)
                target = seen.slot_target(ss, cfg, target)
                ss = dataclasses.replace(ss, park=None if target is None else ParkGoal(*target, "approach", t_s))
            if ss.park is not None and not busy and seen.slot_beside(ss.park, odom, lane, cfg):
                go(Mode.PARKING, "park sign: the slot is beside", Cause.PARK_SIGN)
            elif sc.red_anywhere and red_on and not green_on:
                ss = dataclasses.replace(ss, line=None)
                state = dataclasses.replace(state, red_from=mode)
                go(Mode.RED_STOP, "red light", Cause.RED_LIGHT)
            else:
                found = seen.stop_line(ss, cfg)
                if mode is Mode.LANE and found is not None:
                    d = seen.ahead_m(odom, found[0])
                    if 0.0 < d <= sc.slow_distance_m:
                        ss = dataclasses.replace(ss, line=found[0], far_m=found[1], red_ignored=False)
                        go(Mode.SLOW, f"stop line {d:.2f} m ahead", Cause.CROSSWALK_AHEAD)
                elif mode is Mode.SLOW and found is not None and ss.line is not None:
                    if math.dist(found[0], ss.line) <= sc.cue_gate_m:
                        ss = dataclasses.replace(ss, line=found[0], far_m=found[1])  # seen better now
                if state.mode is Mode.SLOW and ss.line is not None:
                    d = seen.ahead_m(odom, ss.line)
                    far = ss.far_m if not math.isnan(ss.far_m) else sc.crosswalk_distance_m
                    if red_on and not green_on and d > 0.0:
                        state = dataclasses.replace(state, red_from=Mode.SLOW)
                        go(Mode.RED_STOP, f"red light, stop line {d:.2f} m ahead", Cause.RED_LIGHT)
                    elif red_on and not green_on and not ss.red_ignored:
                        ss = dataclasses.replace(ss, red_ignored=True)
                        note(Cause.RED_IGNORED, f"red seen {-d:.2f} m past the stop line: clearing the crossing")
                    elif -d >= far + sc.crosswalk_clear_m:
                        ss = dataclasses.replace(ss, line=None, marks=tuple(
                            m for m in ss.marks if m.kind not in ("crosswalk", "crossing")
                            or seen.ahead_m(odom, m.position) > 0.0))
                        go(Mode.LANE, f"crosswalk cleared ({-d:.2f} m past the line)", Cause.CROSSWALK_PASSED)

            cooled = state.right_done_s is None or t_s - state.right_done_s > sc.right_cooldown_s
            if state.mode in (Mode.LANE, Mode.SLOW) and ss.armed_sign is None and cooled:
                rs = seen.confirmed(ss, cfg, "right")
                rx, ry = odom.to_robot(*rs.position) if rs is not None else (0.0, 0.0)
                if rs is not None and rx > 0.0 and ry < 0.0:  # a sign ahead on the right
                    ss = dataclasses.replace(ss, armed_sign=rs.position, armed_at_m=ss.odometer_m,
                                             marks=landmarks.mark_used(ss.marks, rs))
                    note(Cause.RIGHT_ARMED, f"right sign {seen.ahead_m(odom, rs.position):.2f} m ahead: turn armed")
            if state.mode in (Mode.LANE, Mode.SLOW) and ss.armed_sign is not None:
                corner = seen.confirmed(ss, cfg, "corner")
                past_sign_m = -seen.ahead_m(odom, ss.armed_sign)
                radius = None
                if corner is not None and seen.ahead_m(odom, corner.position) <= 0.0:
                    radius = seen.turn_radius(corner, width_m, cfg)
                    why = f"the road opens to the right (turn radius {radius:.2f} m)"
                    ss = dataclasses.replace(ss, marks=landmarks.mark_used(ss.marks, corner))
                elif sc.right_delay_m > 0.0 and ss.odometer_m - ss.armed_at_m >= sc.right_delay_m:
                    radius = sc.right_turn_radius_m or width_m
                    why = f"{sc.right_delay_m:.2f} m after the sign (right_delay_m)"
                elif past_sign_m >= sc.right_arm_timeout_m:
                    ss = dataclasses.replace(ss, armed_sign=None)
                    note(Cause.RIGHT_ARM_TIMEOUT,
                         f"no opening to the right {past_sign_m:.2f} m past the sign: turn given up")
                if radius is not None:
                    ss = dataclasses.replace(ss, armed_sign=None, turn=Turn(odom, radius))
                    state = dataclasses.replace(state, line_back=Debounce())
                    go(Mode.TURN_RIGHT, why, Cause.RIGHT_TURN)
        elif mode is Mode.RED_STOP:
            if green_on:
                go(state.red_from, "green light", Cause.GREEN_LIGHT)
            elif state.red.unseen_for_s(t_s) >= sc.red_lost_s:
                go(state.red_from, f"red light unseen for {sc.red_lost_s:g} s", Cause.RED_TIMEOUT)
        elif mode is Mode.TURN_RIGHT and ss.turn is not None:
            turned = -(odom.yaw_rad - ss.turn.start.yaw_rad)
            # the new lane's heading where the camera sees it nearest: a road that bends away
            # just past the corner has its arc's tangent at the robot (extrapolated over ground
            # not in view) turned the other way by the bend, and the robot would turn on past it
            heading = (road.centre.heading_at(road.range_m[0])
                       if road is not None and road.centre is not None else None)
            if (not ss.turn.following and heading is not None and lane.found
                    and turned >= math.radians(sc.right_min_turn_deg)
                    and abs(heading) <= math.radians(seen.TURN_FOLLOW_MAX_HEADING_DEG)):
                ss = dataclasses.replace(ss, turn=dataclasses.replace(ss.turn, following=True))
            aligned = ss.turn.following and lane.found
            line_back = state.line_back.update(True, t_s, math.inf) if aligned else Debounce()
            state = dataclasses.replace(state, line_back=line_back)
            if line_back.active(t_s, sc.right_end_s, math.inf):
                # the sign turned for may be seen again from the new road: it is spent
                ss = dataclasses.replace(ss, turn=None, marks=tuple(
                    dataclasses.replace(m, used=True) if m.kind == "right" else m for m in ss.marks))
                state = dataclasses.replace(state, right_done_s=t_s)
                go(Mode.LANE, f"aligned with the new lane after {math.degrees(turned):.0f} deg",
                   Cause.RIGHT_TURN_DONE)
            elif t_s - state.mode_since_s > sc.right_timeout_s:
                ss = dataclasses.replace(ss, turn=None)
                state = dataclasses.replace(state, right_done_s=t_s, law=self.law.reset(state.law))
                go(Mode.LANE, "right turn timed out", Cause.RIGHT_TURN_TIMEOUT)

        # --- the command for the mode we are now in
        out: LawOutput | None = None
        mode = state.mode
        steer = cfg.steering
        if mode is Mode.PARKING and ss.park is not None:
            state, ss, cmd, reason = self._park_seen(state, ss, lane, t_s, moved_m)
            if ss.park is None:
                state = dataclasses.replace(state, parked_once=True)
                go(Mode.PARKED, "in the slot", Cause.PARKED)
                cmd = STOP
        elif mode is Mode.RED_STOP and ss.line is not None:
            left = seen.ahead_m(odom, ss.line) - sc.stop_gap_m
            v = seen.brake_speed(left, steer.slow_speed_mps)
            if v > 0.0:
                state, out = self._follow(state, lane, v, t_s, moved_m)
                cmd, reason = out.cmd, f"braking for red: {left:.3f} m to the stop point"
            else:
                cmd, reason = STOP, "red_stop"
        elif mode in (Mode.PARKED, Mode.HELD, Mode.RED_STOP, Mode.PARKING):
            cmd, reason = STOP, mode.value
        elif mode is Mode.TURN_RIGHT and ss.turn is not None and not ss.turn.following:
            v = steer.cruise_speed_mps
            cmd = Twist(v, 0.0, -v / ss.turn.radius_m)
            reason = f"turning right on R {ss.turn.radius_m:.2f} m"
        else:
            speed = steer.slow_speed_mps if mode is Mode.SLOW else steer.cruise_speed_mps
            state, out = self._follow(state, lane, speed, t_s, moved_m)
            cmd, reason = out.cmd, out.reason
            if mode is Mode.TURN_RIGHT:
                reason = f"turning right along the new lane: {reason}"
            if out.hold:  # the law gave up (a lost line not found again): a held stop
                state = dataclasses.replace(state, held_from=state.mode)
                go(Mode.HELD, reason, Cause.LINE_LOST)

        cmd = limit_twist(cmd, cfg.chassis)
        state = dataclasses.replace(state, last_t_s=t_s, last_cmd=cmd, seen=ss)
        if out is None:
            return state, cmd, StepDebug(state.mode, tuple(transitions), reason, None, cues, events=tuple(events))
        return state, cmd, StepDebug(
            state.mode, tuple(transitions), reason, out.pid, cues, out.measurement, out.target_m, out.speed_cap_mps,
            tuple(events),
        )

    def _park_seen(
        self, state: DriveState, ss: SeenState, lane: LaneObservation, t_s: float, moved_m: float
    ) -> tuple[DriveState, SeenState, Twist, str]:
        """One step of the park on the ground: up beside the slot, settle, in; ``ss.park`` is
        None once in the slot."""
        goal = ss.park
        assert goal is not None
        pc = self.cfg.park
        odom = ss.odom
        if goal.phase == "approach":
            # the painted slot, still in view, places the goal better than the sign
            x, y, yaw = seen.slot_target(ss, self.cfg, (goal.x_m, goal.y_m, goal.yaw_rad))
            goal = dataclasses.replace(goal, x_m=x, y_m=y, yaw_rad=yaw)
            ss = dataclasses.replace(ss, park=goal)
            left = seen.ahead_m(odom, (goal.x_m, goal.y_m))
            v = seen.brake_speed(left, pc.forward_speed_mps)
            if v > 0.0:
                state, out = self._follow(state, lane, v, t_s, moved_m)
                return state, ss, out.cmd, f"park: up beside the slot, {left:.3f} m"
            goal = dataclasses.replace(goal, phase="settle", phase_since_s=t_s)
        if goal.phase == "settle":
            if t_s - goal.phase_since_s < seen.SETTLE_S:
                return state, dataclasses.replace(ss, park=goal), STOP, "park: settle"
            if self.park_plan.name == "strafe":
                goal = dataclasses.replace(goal, phase="in", phase_since_s=t_s)
            else:
                x, y = odom.to_robot(goal.x_m, goal.y_m)
                park = dataclasses.replace(pc, forward_m=max(0.0, x), strafe_m=max(0.0, -y))
                plan = maneuver.two_arc_park_plan(park, settle_s=0.0)
                goal = dataclasses.replace(goal, phase="plan", phase_since_s=t_s)
                state = dataclasses.replace(state, plan=maneuver.start(plan, t_s))
        if goal.phase == "in":
            cmd, arrived = seen.strafe_command(goal, odom, self.cfg)
            if arrived:
                return state, dataclasses.replace(ss, park=None), STOP, "park: done"
            return state, dataclasses.replace(ss, park=goal), cmd, "park: into the slot"
        plan_state, cmd = maneuver.advance(state.plan, t_s)
        state = dataclasses.replace(state, plan=plan_state)
        if plan_state.done:
            return state, dataclasses.replace(ss, park=None), STOP, "park: done"
        return state, dataclasses.replace(ss, park=goal), cmd, f"park: {plan_state.segment.label}"

    def _follow(
        self, state: DriveState, lane: LaneObservation, speed_mps: float, t_s: float, moved_m: float
    ) -> tuple[DriveState, LawOutput]:
        if not lane.found:
            lost_s = math.inf if state.last_line_t_s is None else t_s - state.last_line_t_s
            # no lane: the law coasts (as far as it knows the lane), then stops
            out = self.law.lost(state.law, moved_m, lost_s, speed_mps, state.last_cmd, t_s)
        else:
            out = self.law.follow(state.law, lane, speed_mps, t_s, moved_m)
        return dataclasses.replace(state, law=out.state), out
