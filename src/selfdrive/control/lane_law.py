"""The lane laws' one interface: how lane keeping turns what the camera sees into steering.

Each law lives in its own module (``lane_original``, ``lane_geometric``) and is chosen once,
when the :class:`~selfdrive.control.driver.Driver` is built, by ``steering.law``; the driver
never asks which one it has. A law says which perception it needs (:meth:`LaneLaw.perceive`),
keeps its own small frozen state, and returns its command with a log of its terms.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from selfdrive.control.pid import PidOutput
from selfdrive.types import LaneObservation, Twist


@dataclass(frozen=True, slots=True)
class LawOutput:
    """A law's command for one frame and why.

    ``state`` is the law's new state, ``reason`` a short sentence for telemetry, ``pid``
    the PID terms when a PID ran, ``measurement`` the quantity the law acted on (the
    original's line x as a fraction of the width; the geometric law's commanded curvature,
    1/m) and ``target_m`` the pursued path point (robot frame, metres) when there is one.
    """

    state: Any
    cmd: Twist
    reason: str
    pid: PidOutput | None = None
    measurement: float | None = None
    target_m: tuple[float, float] | None = None
    #: The speed cap (m/s) when it held the speed below the mode's (a curve's turn-rate limit).
    speed_cap_mps: float | None = None
    #: The law gives up: the driver holds the robot (a lost line that a search did not find).
    hold: bool = False


class LaneLaw(Protocol):
    """What the driver needs from a lane law."""

    def perceive(self, bgr: np.ndarray) -> LaneObservation:
        """Lane perception for this law (the original's strips, or road perception)."""
        ...

    def initial_state(self) -> Any:
        """The law's state before the first frame."""
        ...

    def reset(self, state: Any) -> Any:
        """The state when lane keeping starts again after a manoeuvre (a turn, a hold): what
        was learnt about the road itself (its width) is kept, the rest cleared."""
        ...

    def lost(self, state: Any, moved_m: float, lost_s: float, speed_mps: float, last_cmd: Twist,
             t_s: float) -> LawOutput:
        """The command for a frame at ``t_s`` without a lane, ``lost_s`` after the last one with
        it (the robot coasted ``moved_m`` since the previous frame, under ``last_cmd``): coast
        for a while, then stop (and the geometric law then searches)."""
        ...

    def follow(self, state: Any, lane: LaneObservation, speed_mps: float, t_s: float, moved_m: float) -> LawOutput:
        """The command that keeps the lane, for a lane that was found; ``moved_m`` is the
        distance driven since the previous frame (from the command that was in force)."""
        ...

    def reacquired(self, lane: LaneObservation) -> bool:
        """The lane lies ahead again, as a right turn needs before it hands back."""
        ...


def make_lane_law(cfg: Any) -> LaneLaw:
    """The law ``cfg.steering.law`` names, built for this config."""
    from selfdrive.control.lane_geometric import GeometricLaw
    from selfdrive.control.lane_original import OriginalLaw

    laws: dict[str, type] = {"original": OriginalLaw, "geometric": GeometricLaw}
    return laws[cfg.steering.law](cfg)
