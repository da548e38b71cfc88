"""selfdrive: camera-based driving for small robots on a track mat.

The library's public API::

    from selfdrive import Driver, load_config

    cfg = load_config("selfdrive.yaml")      # or load_config() for the defaults
    driver = Driver(cfg)
    state = driver.initial_state(t_s=0.0)
    lane = driver.perceive(bgr_frame)        # the lane perception its lane law needs
    state, cmd, debug = driver.step(state, lane, detections, t_s=0.033)
    # cmd.vx_mps, cmd.vy_mps, cmd.wz_radps: a ROS-convention Twist for the chassis
    # lane.road: both lines and the lane's centre on the ground (observe_road); the JetAuto
    # strip chain alone is observe_lane(bgr_frame, cfg.lane)
"""

from selfdrive.config import Config, load_config, load_lab_config
from selfdrive.control.driver import Driver, DriveState, StepDebug
from selfdrive.control.signs import Mode, Transition
from selfdrive.errors import ChassisError, ConfigError, DetectorError, SelfdriveError, SourceError
from selfdrive.perception.lane import observe_lane
from selfdrive.perception.road import observe_road
from selfdrive.types import (
    CLASS_NAMES,
    STOP,
    Detection,
    Frame,
    LaneObservation,
    LineObservation,
    LinesSeen,
    PathFit,
    RoadObservation,
    StripResult,
    Twist,
)

__version__ = "0.1.0"

__all__ = [
    "CLASS_NAMES",
    "STOP",
    "ChassisError",
    "Config",
    "ConfigError",
    "Detection",
    "DetectorError",
    "DriveState",
    "Driver",
    "Frame",
    "LaneObservation",
    "LineObservation",
    "LinesSeen",
    "Mode",
    "PathFit",
    "RoadObservation",
    "SelfdriveError",
    "SourceError",
    "StepDebug",
    "StripResult",
    "Transition",
    "Twist",
    "load_config",
    "load_lab_config",
    "observe_lane",
    "observe_road",
]
