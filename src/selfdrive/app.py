"""The one run loop: source -> perception -> detector -> core -> chassis, plus telemetry.

It is handed built adapters and never constructs them itself, so ``run``, ``replay`` and
``sim`` share it. It is the only holder of mutable state. Whatever happens inside, the
chassis is sent a zero command before the loop returns or raises.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import numpy as np

from selfdrive.control.driver import Driver, DriveState, StepDebug
from selfdrive.control.signs import Transition
from selfdrive.errors import SourceError
from selfdrive.io.base import Chassis, Detector, FrameSource
from selfdrive.perception.lane import observe_lane
from selfdrive.types import STOP, Detection, Frame, LaneObservation, Twist


@dataclass(frozen=True, slots=True)
class StepRecord:
    """Everything one cycle saw and decided; sinks turn it into files, video or a live view."""

    frame: Frame
    lane: LaneObservation
    detections: tuple[Detection, ...] | None
    state: DriveState
    cmd: Twist
    debug: StepDebug
    latency_s: float
    extra: dict = field(default_factory=dict)

    def telemetry(self) -> dict[str, object]:
        """The JSON line for this frame (see docs/architecture.md for the schema)."""
        rec: dict[str, object] = {
            "t_s": round(self.frame.t_s, 4),
            "frame": self.frame.index,
            "lane": self.lane.as_dict(),
            "detections": [d.as_dict() for d in (self.detections or ())],
            "detector_ran": self.detections is not None,
            "mode": self.state.mode.value,
            "cmd": {k: round(v, 5) for k, v in self.cmd.as_dict().items()},
            "reason": self.debug.reason,
            "latency_ms": round(self.latency_s * 1000.0, 3),
        }
        if self.debug.pid is not None:
            rec["pid"] = self.debug.as_dict()["pid"]
        if self.debug.transitions:
            rec["transitions"] = [t.as_dict() for t in self.debug.transitions]
        rec.update(self.extra)
        return rec


Sink = Callable[[StepRecord], None]


@dataclass(frozen=True, slots=True)
class RunSummary:
    """What a run did, for the closing summary."""

    frames: int
    sim_or_clip_s: float
    wall_s: float
    latency_ms_p50: float
    latency_ms_p95: float
    latency_ms_max: float
    transitions: tuple[Transition, ...]
    final_mode: str
    stopped_by: str

    @property
    def fps(self) -> float:
        return self.frames / self.wall_s if self.wall_s > 0 else 0.0

    def as_dict(self) -> dict[str, object]:
        return {
            "frames": self.frames,
            "duration_s": round(self.sim_or_clip_s, 3),
            "wall_s": round(self.wall_s, 3),
            "fps": round(self.fps, 2),
            "latency_ms": {
                "p50": round(self.latency_ms_p50, 3),
                "p95": round(self.latency_ms_p95, 3),
                "max": round(self.latency_ms_max, 3),
            },
            "transitions": [t.as_dict() for t in self.transitions],
            "final_mode": self.final_mode,
            "stopped_by": self.stopped_by,
        }


def check_frame(frame: Frame, expect_size: tuple[int, int] | None) -> None:
    img = frame.image
    if not isinstance(img, np.ndarray) or img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 3:
        shape = getattr(img, "shape", None)
        raise SourceError(
            f"Frame {frame.index} has shape {shape} and type {getattr(img, 'dtype', type(img))}; "
            "selfdrive needs 8-bit BGR colour frames (HxWx3 uint8)."
        )
    if expect_size is not None and frame.size_px != tuple(expect_size):
        w, h = frame.size_px
        raise SourceError(
            f"Frame {frame.index} is {w}x{h} but the run expects {expect_size[0]}x{expect_size[1]}; "
            "set the camera size or the expected size to match."
        )


def run_loop(
    source: FrameSource,
    chassis: Chassis,
    driver: Driver,
    *,
    detector: Detector | None = None,
    sinks: Iterable[Sink] = (),
    max_frames: int | None = None,
    duration_s: float | None = None,
    expect_size: tuple[int, int] | None = None,
    extra: Callable[[Frame], dict] | None = None,
    clock: Callable[[], float] = time.perf_counter,
) -> RunSummary:
    """Drive until the source ends, ``max_frames`` or ``duration_s`` (of frame time) is reached.

    Detections run synchronously on every frame here (deterministic for replay and sim).
    A non-finite command is replaced by a stop and the robot held. The chassis gets a zero
    command on every way out.
    """
    sinks = list(sinks)
    state: DriveState | None = None
    latencies: list[float] = []
    transitions: list[Transition] = []
    frames = 0
    first_t = last_t = 0.0
    stopped_by = "end of source"
    wall0 = clock()
    try:
        while True:
            if max_frames is not None and frames >= max_frames:
                stopped_by = "max frames"
                break
            frame = source.read()
            if frame is None:
                break
            t0 = clock()
            check_frame(frame, expect_size)
            if expect_size is None:
                expect_size = frame.size_px
            if state is None:
                state = driver.initial_state(frame.t_s)
                first_t = frame.t_s
            if duration_s is not None and frame.t_s - first_t >= duration_s:
                stopped_by = "duration"
                break
            last_t = frame.t_s
            lane = observe_lane(frame.image, driver.cfg.lane)
            dets = detector.detect(frame.image) if detector is not None else None
            state, cmd, dbg = driver.step(state, lane, dets, frame.t_s)
            if not cmd.is_finite():
                state, tr = driver.hold(state, frame.t_s, "non-finite command")
                cmd = STOP
                if tr is not None:
                    dbg = StepDebug(state.mode, dbg.transitions + (tr,), "non-finite command held")
            chassis.send(cmd)
            latency = clock() - t0
            latencies.append(latency)
            transitions.extend(dbg.transitions)
            frames += 1
            rec = StepRecord(frame, lane, dets, state, cmd, dbg, latency, extra(frame) if extra else {})
            for sink in sinks:
                sink(rec)
    finally:
        # the robot must not keep driving on the last command, whatever happened above
        chassis.send(STOP)
    wall = clock() - wall0
    lat_ms = np.array(latencies) * 1000.0 if latencies else np.zeros(1)
    return RunSummary(
        frames=frames,
        sim_or_clip_s=max(0.0, last_t - first_t),
        wall_s=wall,
        latency_ms_p50=float(np.percentile(lat_ms, 50)),
        latency_ms_p95=float(np.percentile(lat_ms, 95)),
        latency_ms_max=float(lat_ms.max()),
        transitions=tuple(transitions),
        final_mode=state.mode.value if state is not None else "none",
        stopped_by=stopped_by,
    )


