"""Finding a lost line again: a small state machine the geometric lane law runs once it stopped.

Without a lane in view the law drives on along the lane it remembers, coasts
``steering.line_lost_s`` and stops. A robot that stands still never sees the line again, so
it then searches (``search:`` in the config):

1. **wait** ``wait_s`` stopped: a dash gap, a glare or a passing shadow is over by then;
2. **turn** on the spot at ``wz_radps`` towards the side where the lane was last seen, up to
   ``angle_deg`` from the heading where the search began, then back the other way to
   ``angle_deg`` on that side, and so on (an Ackermann chassis cannot turn on the spot: it
   waits, stopped);
3. **confirm**: a lane seen for ``confirm_s`` without a break ends the search, and lane
   keeping takes over; a lane that vanishes again sends the robot back to turning. A robot
   that can turn on the spot first turns until the lane runs within
   :data:`ALIGN_DEG` of its heading, or seems to lie the other way (driving off at 45
   degrees to the lane would cross it);
4. **give up** after ``total_s`` from the stop without a confirmed lane: a held stop, with
   the reason in telemetry.

It is pure: the time and what was turned come in as arguments (the turn integrated from the
commands sent), the state is frozen, and every change of phase says why.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from enum import Enum

from selfdrive.config import SearchConfig
from selfdrive.types import STOP, Twist

#: A found lane is driven once it runs within this angle of the robot's heading (the angle at
#: which the law hands back after a right turn, too).
ALIGN_DEG = 10.0
#: A lane that drops out of view for up to this long while the robot turns to it (a line at
#: the edge of the view, seen in every other frame) is still being turned to: six frames at
#: 30 fps.
GRACE_S = 0.2


class Phase(Enum):
    IDLE = "idle"
    WAIT = "wait"
    TURN = "turn"
    CONFIRM = "confirm"
    GAVE_UP = "gave up"


@dataclass(frozen=True, slots=True)
class SearchState:
    """Where the search is: its phase, when it began (the stop, s), the time of the last step,
    the angle turned since it began (rad, + = left), the way it turns now (+1 left, -1 right),
    and since when a lane has been seen (the confirmation)."""

    phase: Phase = Phase.IDLE
    since_s: float = 0.0
    last_t_s: float = 0.0
    turned_rad: float = 0.0
    direction: float = 1.0
    seen_since_s: float | None = None
    seen_last_s: float | None = None
    #: The way the robot turns to a found lane (+1 left, -1 right; 0: not turning to one).
    align_dir: float = 0.0

    @property
    def active(self) -> bool:
        """The robot stopped for a lost line and is waiting, turning or confirming."""
        return self.phase in (Phase.WAIT, Phase.TURN, Phase.CONFIRM)


@dataclass(frozen=True, slots=True)
class SearchStep:
    """One step's outcome: the new state, the command (None: lane keeping may go on), the
    reason for telemetry, and whether the robot is to be held (the search gave up)."""

    state: SearchState
    cmd: Twist | None
    reason: str
    hold: bool = False


def start(t_s: float, side: float) -> SearchState:
    """The search once the robot has stopped at ``t_s``; ``side`` is where the lane was last
    seen (+ left, - right)."""
    return SearchState(Phase.WAIT, t_s, t_s, 0.0, 1.0 if side >= 0.0 else -1.0, None)


def lost(state: SearchState, cfg: SearchConfig, t_s: float, wz_sent_radps: float, can_turn: bool) -> SearchStep:
    """A frame without a lane during the search. ``wz_sent_radps`` is the turn rate commanded
    since the previous step (it turned the robot by that times the time between them)."""
    dt = max(0.0, t_s - state.last_t_s)
    turned = state.turned_rad + wz_sent_radps * dt
    elapsed = t_s - state.since_s
    if (state.phase is Phase.CONFIRM and state.seen_last_s is not None and t_s - state.seen_last_s <= GRACE_S
            and elapsed < cfg.total_s):
        # a flicker: keep turning to (or standing by) the lane just seen
        return SearchStep(replace(state, last_t_s=t_s, turned_rad=turned), Twist(0.0, 0.0, wz_sent_radps),
                          "line lost: a line in view, confirming")
    state = replace(state, last_t_s=t_s, turned_rad=turned, seen_since_s=None, align_dir=0.0)
    if state.phase is Phase.GAVE_UP or elapsed >= cfg.total_s:
        return _give_up(state, cfg)
    if elapsed < cfg.wait_s:
        return SearchStep(replace(state, phase=Phase.WAIT), STOP, f"line lost: waiting {cfg.wait_s:g} s for it")
    if not can_turn:
        return SearchStep(replace(state, phase=Phase.WAIT), STOP,
                          "line lost: stopped (this chassis cannot turn on the spot to search)")
    limit = math.radians(cfg.angle_deg)
    direction = state.direction
    # turn to the limit on one side, then back to the limit on the other
    if direction * turned >= limit:
        direction = -direction
    side = "left" if direction > 0 else "right"
    state = replace(state, phase=Phase.TURN, direction=direction)
    return SearchStep(state, Twist(0.0, 0.0, direction * cfg.wz_radps),
                      f"line lost: searching, turning {side} ({math.degrees(turned):+.0f} deg)")


def seen(state: SearchState, cfg: SearchConfig, t_s: float, wz_sent_radps: float,
         lane_heading_rad: float | None = None, can_turn: bool = True) -> SearchStep:
    """A frame with a lane during the search: stand still (or turn towards the lane, whose
    heading relative to the robot is ``lane_heading_rad``) until it has been seen for
    ``confirm_s`` and runs within ``ALIGN_DEG`` of the heading, then hand back (cmd None)."""
    if state.phase is Phase.GAVE_UP:
        return _give_up(state, cfg)
    dt = max(0.0, t_s - state.last_t_s)
    since = t_s if state.seen_since_s is None else state.seen_since_s
    state = replace(state, phase=Phase.CONFIRM, last_t_s=t_s, turned_rad=state.turned_rad + wz_sent_radps * dt,
                    seen_since_s=since, seen_last_s=t_s)
    if t_s - state.since_s >= cfg.total_s:
        return _give_up(state, cfg)
    if (can_turn and lane_heading_rad is not None
            and abs(state.turned_rad + lane_heading_rad) > math.radians(cfg.angle_deg)):
        # a line that runs this far from where the search began is not the lane it lost (seen
        # across, it is another road; seen back to front, the lane driven backwards): sweep on
        return lost(replace(state, phase=Phase.TURN, seen_last_s=None), cfg, t_s, 0.0, can_turn)
    if can_turn and lane_heading_rad is not None and abs(lane_heading_rad) > math.radians(ALIGN_DEG):
        way = 1.0 if lane_heading_rad > 0 else -1.0
        # once the lane seems to lie the other way, the turn has crossed it (in a tight curve
        # the lane's heading depends on which of its lines are seen): lane keeping takes over
        if state.align_dir in (0.0, way):
            return SearchStep(replace(state, align_dir=way), Twist(0.0, 0.0, way * cfg.wz_radps),
                              f"line found: turning to the lane ({math.degrees(lane_heading_rad):+.0f} deg)")
    if t_s - since >= cfg.confirm_s:
        return SearchStep(SearchState(), None,
                          f"line found again after {t_s - state.since_s:.1f} s "
                          f"({math.degrees(state.turned_rad):+.0f} deg)")
    return SearchStep(state, STOP, "line lost: a line in view, confirming")


def _give_up(state: SearchState, cfg: SearchConfig) -> SearchStep:
    return SearchStep(replace(state, phase=Phase.GAVE_UP), STOP,
                      f"line lost: no line found in {cfg.total_s:g} s of search, holding", hold=True)
