"""Speed work must not change how the robot drives: the full mission, with the oracle and with
the shipped model, gives the report it gave before the loop, the renderer, the oracle and the
detector's pre- and postprocessing were made faster.

The pinned values are what ``selfdrive sim --no-video`` reported before those changes (metrics
rounded as report.json rounds them; the command stream hashed at telemetry's rounding). Change
them only with a change that is meant to change the driving, say so in its commit, and print
the new ones with ``python tests/sim/test_driving_pinned.py``.
"""

from __future__ import annotations

import hashlib
import json

import pytest

from selfdrive.io.onnx import OnnxDetector
from selfdrive.sim.runner import run_scenario
from selfdrive.sim.scenario import load_scenario
from selfdrive.types import CLASS_NAMES

PINNED = {
    "oracle": {
        "frames": 1522, "ended_by": "parked", "success": True,
        "metrics": {"crosswalk_speed_mps": {"mean": 0.1, "max": 0.1}, "distance_m": 6.019, "lane_departures": 0,
                    "max_lateral_error_m": 0.0078, "red_light_violations": 0, "right_turn_taken": True,
                    "rms_heading_error_deg": 0.52, "rms_lateral_error_m": 0.0026, "stop_before_line_m": 0.222,
                    "survival_time_s": 50.73, "time_out_of_lane_s": 0.0},
        "events": [[7.433, "crosswalk_slow"], [7.467, "red_stop"], [12.533, "green_go"],
                   [19.033, "crosswalk_done"], [35.467, "right_turn"], [38.9, "right_turn_done"],
                   [45.733, "park_start"], [49.7, "parked"]],
        "park": {"inside": True, "lateral_error_m": 0.0009, "longitudinal_error_m": 0.0054, "heading_error_deg": 0.15},
        "commands_sha256": "e5b0eb98009a3a6ee3c0f23b829ddfccbe94217b8f804921fcf2157e05057e2d",
    },
    "model": {
        "frames": 1524, "ended_by": "parked", "success": True,
        "metrics": {"crosswalk_speed_mps": {"mean": 0.1, "max": 0.1}, "distance_m": 6.024, "lane_departures": 0,
                    "max_lateral_error_m": 0.0123, "red_light_violations": 0, "right_turn_taken": True,
                    "rms_heading_error_deg": 0.62, "rms_lateral_error_m": 0.0038, "stop_before_line_m": 0.222,
                    "survival_time_s": 50.8, "time_out_of_lane_s": 0.0},
        "events": [[7.433, "crosswalk_slow"], [7.467, "red_stop"], [12.533, "green_go"],
                   [19.033, "crosswalk_done"], [35.5, "right_turn"], [38.9, "right_turn_done"],
                   [45.8, "park_start"], [49.767, "parked"]],
        "park": {"inside": True, "lateral_error_m": -0.001, "longitudinal_error_m": 0.0096, "heading_error_deg": -0.23},
        "commands_sha256": "ad099e94a79ab044f931d9f6acb52724796217bc468ff21fed617b0021255263",
    },
}


def drive(kind: str) -> dict:
    """The full mission as ``selfdrive sim --detector oracle|onnx`` drives it, as plain data."""
    scenario = load_scenario("full-mission")
    cfg = scenario.build_config()
    detector = "oracle" if kind == "oracle" else OnnxDetector(
        conf={c: cfg.signs.confidence.of(c) for c in CLASS_NAMES}, iou=cfg.detector.iou,
        pad_value=cfg.detector.letterbox_pad)
    digest = hashlib.sha256()
    report, _ = run_scenario(scenario, detector=detector,
                             sinks=[lambda rec: digest.update(json.dumps(rec.telemetry()["cmd"]).encode())])
    metrics = {k: v for k, v in report.metrics.items() if k != "real_time_factor"}
    return {
        "frames": report.frames, "ended_by": report.ended_by, "success": report.success, "metrics": metrics,
        "events": [[e["t_s"], e["kind"]] for e in report.events], "park": report.park,
        "commands_sha256": digest.hexdigest(),
    }


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["oracle", "model"])
def test_the_full_mission_drives_as_it_did_before_the_speed_work(kind):
    got = drive(kind)
    pin = PINNED[kind]
    for key in ("frames", "ended_by", "success", "metrics", "events", "park"):
        assert got[key] == pin[key], key
    assert got["commands_sha256"] == pin["commands_sha256"]  # every command of every frame


if __name__ == "__main__":
    print(json.dumps({kind: drive(kind) for kind in PINNED}, indent=1))
