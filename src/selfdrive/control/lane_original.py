"""The JetAuto program's lane law, unchanged: a PID on the yellow line's pixel x.

Perception is the original strip chain (the yellow line in three strips over the left
half of the image). The PID acts on the largest strip centre x (or the centroid) against a
set-point in frame widths; when the line sweeps right beyond ``curve_x_frac`` of the width,
the robot turns right at the fixed ``curve_wz_radps`` instead.
"""

from __future__ import annotations

import numpy as np

from selfdrive.config import Config
from selfdrive.control.lane_law import LawOutput
from selfdrive.control.pid import PidGains, PidState, pid_step
from selfdrive.perception.lane import observe_lane
from selfdrive.types import STOP, LaneObservation, Twist


class OriginalLaw:
    """``steering.law: original``."""

    def __init__(self, cfg: Config) -> None:
        self.cfg = cfg
        st = cfg.steering
        self.gains = PidGains(
            kp=st.kp,
            ki=st.ki,
            kd=st.kd,
            out_min=-st.wz_limit_radps,
            out_max=st.wz_limit_radps,
            stale_s=st.stale_s,
        )

    def perceive(self, bgr: np.ndarray) -> LaneObservation:
        return observe_lane(bgr, self.cfg.lane)

    def initial_state(self) -> PidState:
        return PidState()

    def reset(self, state: PidState) -> PidState:
        return PidState()

    def lost(self, state: PidState, moved_m: float, lost_s: float, speed_mps: float, last_cmd: Twist,
             t_s: float = 0.0) -> LawOutput:
        # no line: the PID starts over; coast on the last steering briefly, then stop
        if lost_s <= self.cfg.steering.line_lost_s:
            return LawOutput(PidState(), Twist(speed_mps, 0.0, last_cmd.wz_radps), "line lost: coasting")
        return LawOutput(PidState(), STOP, "line lost: stopped")

    def follow(
        self, state: PidState, lane: LaneObservation, speed_mps: float, t_s: float, moved_m: float = 0.0
    ) -> LawOutput:
        st = self.cfg.steering
        w = lane.width_px
        if lane.max_x_px > st.curve_x_frac * w:
            # the line sweeps right: a right curve, taken at the fixed rate
            return LawOutput(PidState(), Twist(speed_mps, 0.0, st.curve_wz_radps), "right curve",
                             measurement=lane.max_x_px / w)
        x = lane.max_x_px if st.measure == "max_x" else lane.x_px
        meas = x / w
        pid, out = pid_step(self.gains, state, st.setpoint_frac, meas, t_s)
        return LawOutput(pid, Twist(speed_mps, 0.0, out.output), "lane keeping", pid=out, measurement=meas)

    def reacquired(self, lane: LaneObservation) -> bool:
        # the line is back on the left of the curve threshold
        return lane.found and lane.max_x_px <= self.cfg.steering.curve_x_frac * lane.width_px
