"""The one run loop: frame feed -> perception -> detection feed -> core -> chassis, plus sinks.

:func:`run` is the only loop. What differs between a recording, the simulator and a live
camera is the *frame feed* that hands it frames and the *detection feed* that runs the
detector:

- :class:`SequentialFeed` hands over every frame in order. In *stepped* time (replay, the
  simulator) the loop asks for the next frame when it is done with the last, and the run's
  clock is the frames' own timestamps, so a run is deterministic whatever the machine's load.
  In *real* time (a recording driving a robot) frames are handed over at their own rate on
  the wall clock.
- :class:`LatestFrameFeed` reads a live source (a camera, a ROS topic) in its own thread and
  keeps only the newest frame: the loop never works through a backlog.
- :class:`InlineDetection` runs the detector on every frame (deterministic), in the loop's
  thread or beside lane perception of the same frame; :class:`DetectorWorker` runs it in its
  own thread on the newest frame, so lane control keeps the camera's rate.

In real time the loop also guards the robot: a camera gap (no frame for ``run.watchdog_s``)
gets a zero command and a held stop, the run goes on, and driving resumes only after
``run.resume_after_s`` of fresh frames, with the PID started over. A watchdog thread stops the
robot if the loop itself stalls. One place (:meth:`Pipeline.step`) decides about non-finite
commands: a held stop and a logged fault. Whatever happens, the chassis gets a zero command
at start-up and before the loop returns or raises.

The loop is handed built adapters and feeds and never constructs adapters itself. It is the
only holder of mutable state.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import queue
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from selfdrive.config import RunConfig
from selfdrive.control.driver import Driver, DriveState, StepDebug
from selfdrive.control.signs import Cause, Transition
from selfdrive.errors import FrameTimeout, LoopFault, SelfdriveError, SourceError
from selfdrive.io.base import (
    Chassis,
    ClosedLoopSource,
    Detector,
    FrameSource,
    ReportsTelemetry,
    ReportsWaiting,
    check_frame_image,
)
from selfdrive.steps import Sink, StepRecord
from selfdrive.types import STOP, Detection, Frame, Twist

log = logging.getLogger(__name__)

__all__ = [
    "Arrival",
    "DetectorWorker",
    "FrameFeed",
    "GuardedChassis",
    "InlineDetection",
    "LatestFrameFeed",
    "Pipeline",
    "RunSummary",
    "SequentialFeed",
    "Sink",
    "StepRecord",
    "Watchdog",
    "run",
    "run_live",
    "run_loop",
]

#: While the loop waits for frames (at start-up or in a gap) it says what it waits for this often.
STATUS_PERIOD_S = 2.0
#: The loop wakes at least this often while it waits, to notice a stop request or a fault.
POLL_S = 0.05
#: A command may follow the previous one after this fraction of the command period: frames
#: of a 30 fps camera that come a little early must not lose their commands to a 30 Hz limit.
RATE_SLACK = 0.9
#: A recording played in real time that falls behind by more than this restarts its schedule
#: from the late frame.
RESYNC_S = 0.25
#: On the way out the loop waits this long for a feed's read in flight (after the zero command).
JOIN_S = 0.5


@dataclass(frozen=True, slots=True)
class RunSummary:
    """What a run did, for the closing summary.

    ``sim_or_clip_s`` is the span of the frames' own timestamps; ``wall_s`` the wall-clock
    time of the run. ``gaps`` counts camera gaps (``longest_gap_s`` the longest), ``faults``
    the steps whose command was not finite.
    """

    frames: int
    sim_or_clip_s: float
    wall_s: float
    latency_ms_p50: float
    latency_ms_p95: float
    latency_ms_max: float
    transitions: tuple[Transition, ...]
    final_mode: str
    stopped_by: str
    gaps: int = 0
    longest_gap_s: float = 0.0
    faults: int = 0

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
            "gaps": self.gaps,
            "longest_gap_s": round(self.longest_gap_s, 3),
            "faults": self.faults,
        }


def check_frame(frame: Frame, expect_size: tuple[int, int] | None) -> None:
    """A frame the loop can use: BGR uint8 (the adapters' own check), of the run's size."""
    check_frame_image(frame.image, f"frame {frame.index}")
    if expect_size is not None and frame.size_px != tuple(expect_size):
        w, h = frame.size_px
        raise SourceError(
            f"Frame {frame.index} is {w}x{h} but the run expects {expect_size[0]}x{expect_size[1]}; "
            "set the camera size or the expected size to match."
        )


# --- perception and the core, with the run's holds --------------------------------------


class Pipeline:
    """Perception and the core for one frame at a time; holds the drive state between frames.

    It also owns the holds: ``held_by`` says who put the robot into a held stop (``operator``,
    ``gap``, ``fault``), so a camera coming back never releases a stop the operator pressed.
    Transitions made between frames (a hold, a resume) are reported with the next step.
    """

    def __init__(self, driver: Driver) -> None:
        self.driver = driver
        self.state: DriveState | None = None
        self.transitions: list[Transition] = []
        self.first_t_s: float | None = None
        self.last_t_s: float | None = None
        self.held_by: str | None = None
        self.faults = 0
        self._between: list[Transition] = []
        self._faulting = False

    def step(
        self,
        frame: Frame,
        detections: tuple[Detection, ...] | None | Callable[[], tuple[Detection, ...] | None],
        t0_s: float,
        clock: Callable[[], float],
        extra: dict | None = None,
    ) -> StepRecord:
        """Perceive ``frame``, step the core, and return the record (latency from ``t0_s``).

        ``detections`` may be a callable that gives them: it is called once lane perception is
        done (a detector working beside perception is waited for only then).
        """
        if self.state is None:
            self.state = self.driver.initial_state(frame.t_s)
            self.first_t_s = frame.t_s
        self.last_t_s = frame.t_s
        lane = self.driver.perceive(frame.image, self.state)
        if callable(detections):
            detections = detections()
        state, cmd, dbg = self.driver.step(self.state, lane, detections, frame.t_s)
        self.transitions.extend(dbg.transitions)
        extra = dict(extra) if extra else {}
        if cmd.is_finite():
            self._faulting = False
        else:
            # the one place that decides: a non-finite command from anywhere is a held stop
            values = ", ".join(f"{k}={v!r}" for k, v in cmd.as_dict().items())
            extra["fault"] = f"non-finite command ({values})"
            if not self._faulting:
                log.error("fault at frame %d (t %.3f s): the core commanded %s; the robot is stopped and held",
                          frame.index, frame.t_s, values)
            self._faulting = True
            self.faults += 1
            state, tr = self.driver.hold(state, frame.t_s, "non-finite command", Cause.FAULT)
            own = dbg.transitions
            if tr is not None:
                self.transitions.append(tr)
                self.held_by = "fault"
                own = own + (tr,)
            cmd = STOP
            dbg = StepDebug(state.mode, own, "non-finite command: held")
        if self._between:
            dbg = dataclasses.replace(dbg, transitions=tuple(self._between) + dbg.transitions)
            self._between.clear()
        self.state = state
        return StepRecord(frame, lane, detections, state, cmd, dbg, clock() - t0_s, extra)

    def hold(self, t_s: float, reason: str, by: str = "operator") -> None:
        """Put the robot into a held stop (the stop button, a camera gap); ``by`` says who."""
        if self.state is None:
            return
        cause = Cause.CAMERA_GAP if by == "gap" else Cause.OPERATOR
        self.state, tr = self.driver.hold(self.state, t_s, reason, cause)
        if tr is not None:
            self.transitions.append(tr)
            self._between.append(tr)
            self.held_by = by
        elif by == "operator":
            self.held_by = "operator"  # the operator takes over a hold: only they release it

    def resume(self, t_s: float, reason: str = "resumed", by: str = "operator") -> None:
        """Leave a held stop. A gap's hold ends only by the gap's own confirmation (``by="gap"``,
        back to what the gap interrupted), and a gap never ends the operator's hold."""
        if self.state is None:
            return
        if by == "gap" and self.held_by != "gap":
            return
        if by != "gap" and self.held_by == "gap":
            log.warning("resume ignored: the robot waits for the camera (a gap); it drives on once frames are back")
            return
        cause = Cause.CAMERA_GAP if by == "gap" else Cause.OPERATOR
        self.state, tr = self.driver.resume(self.state, t_s, reason, restore=by == "gap", cause=cause)
        if tr is not None:
            self.transitions.append(tr)
            self._between.append(tr)
            self.held_by = None

    def summary(self, frames: int, wall_s: float, latencies_s: list[float], stopped_by: str,
                gaps_s: Iterable[float] = ()) -> RunSummary:
        lat_ms = np.array(latencies_s) * 1000.0 if latencies_s else np.zeros(1)
        span = 0.0 if self.first_t_s is None or self.last_t_s is None else self.last_t_s - self.first_t_s
        gaps = list(gaps_s)
        return RunSummary(
            frames=frames,
            sim_or_clip_s=max(0.0, span),
            wall_s=wall_s,
            latency_ms_p50=float(np.percentile(lat_ms, 50)),
            latency_ms_p95=float(np.percentile(lat_ms, 95)),
            latency_ms_max=float(lat_ms.max()),
            transitions=tuple(self.transitions),
            final_mode=self.state.mode.value if self.state is not None else "none",
            stopped_by=stopped_by,
            gaps=len(gaps),
            longest_gap_s=max(gaps, default=0.0),
            faults=self.faults,
        )


# --- the chassis side: one serialised door, and a watchdog -------------------------------


class GuardedChassis:
    """Serialises commands to a chassis from the loop and the watchdog, and remembers them.

    ``send`` raises the chassis' error; after one the guard refuses further commands except
    stops (which it tries, and swallows failures of, because the port may be gone).
    """

    def __init__(self, chassis: Chassis, clock: Callable[[], float]) -> None:
        self._chassis = chassis
        self._clock = clock
        self._lock = threading.Lock()
        self.last_send_s: float | None = None
        self.last_cmd: Twist | None = None
        self.sent = 0
        self.failed: BaseException | None = None

    def send(self, cmd: Twist) -> None:
        with self._lock:
            if self.failed is not None:
                return
            try:
                self._chassis.send(cmd)
            except BaseException as err:
                self.failed = err
                raise
            self.last_send_s = self._clock()
            self.last_cmd = cmd
            self.sent += 1

    def stop(self) -> None:
        """Send a zero command, whatever state the chassis is in."""
        with self._lock:
            try:
                self._chassis.send(STOP)
                self.last_cmd = STOP
                self.last_send_s = self._clock()
                self.sent += 1
            except Exception as err:  # noqa: BLE001 - the port may already be gone; nothing more to do
                if self.failed is None:
                    self.failed = err
                log.warning("could not send the stop command: %s", err)


class Watchdog(threading.Thread):
    """Sends a zero command when the robot moves on a command older than ``timeout_s``.

    The loop stops the robot itself when frames stop coming (a gap); this thread catches what
    the loop cannot: the loop stuck in perception, a detector or a sink.
    """

    def __init__(self, guard: GuardedChassis, timeout_s: float, clock: Callable[[], float]) -> None:
        super().__init__(name="selfdrive-watchdog", daemon=True)
        self.guard = guard
        self.timeout_s = timeout_s
        self.clock = clock
        self.fresh_s = clock()
        self.fired = 0
        self._halt = threading.Event()
        # armed by the first command from a fresh frame: before it the robot is stopped anyway
        self._armed = False

    def feed(self) -> None:
        self.fresh_s = self.clock()
        self._armed = True

    def run(self) -> None:
        period = min(0.02, self.timeout_s / 4)
        tripped = False
        while not self._halt.wait(period):
            stale = self._armed and self.clock() - self.fresh_s > self.timeout_s
            moving = self.guard.last_cmd is not None and not self.guard.last_cmd.is_zero()
            if stale and not tripped and moving:
                self.guard.stop()
                self.fired += 1
                log.warning("watchdog: no fresh command for %.0f ms, robot stopped", self.timeout_s * 1000)
            tripped = stale

    def halt(self) -> None:
        self._halt.set()


# --- frame feeds -----------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Arrival:
    """A frame as the feed hands it over, with the wall-clock time it did (latency starts there)."""

    frame: Frame
    wall_s: float


class FrameFeed(Protocol):
    """Hands the run loop its frames.

    ``realtime``: frames come on the wall clock, so the loop watches for gaps and the
    watchdog guards the robot; otherwise the run is stepped and its clock is the frames' own.
    ``next`` returns the next frame, or None when none came within ``timeout_s`` (or the
    source ended: see ``ended``); it raises the source's errors. ``silent_since_s`` is the
    wall-clock time since which the feed has been waiting for the source (None if it is not
    waiting).
    """

    source: FrameSource
    realtime: bool
    ended: bool

    def start(self) -> None: ...

    def next(self, timeout_s: float | None) -> Arrival | None: ...

    def silent_since_s(self) -> float | None: ...

    def close(self) -> None: ...


def _read(source: FrameSource, halted: Callable[[], bool]) -> Frame | None:
    """``source.read()``, read again after a FrameTimeout (the stream may go on) until halted."""
    while True:
        try:
            return source.read()
        except FrameTimeout:
            if halted():
                return None


class SequentialFeed:
    """Every frame of ``source`` in order, none dropped.

    Stepped (``realtime=False``): the frame is read when the loop asks, in the loop's thread;
    with ``pace`` it is held until its own time has come on the wall clock (for a person
    watching), which changes nothing else. Real time (``realtime=True``): a reader thread
    reads one frame per request and hands it over at its due time on the wall clock, so the
    loop can notice a source that blocks (a paused or unplugged one) while it waits.
    """

    def __init__(
        self,
        source: FrameSource,
        *,
        realtime: bool = False,
        pace: bool = False,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        self.source = source
        self.realtime = realtime
        self.pace = pace or realtime
        self.clock = clock
        self.sleep = sleep
        self.ended = False
        self._origin: tuple[float, float] | None = None  # (first frame t_s, wall time it was due)
        self._cond = threading.Condition()
        self._requested = False
        self._ready: Arrival | None = None
        self._reading_since_s: float | None = None
        self._error: BaseException | None = None
        self._halt = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        if self.realtime and self._thread is None:
            self._thread = threading.Thread(target=self._reader, name="selfdrive-reader", daemon=True)
            self._thread.start()

    def _due_in_s(self, frame: Frame) -> float:
        now = self.clock()
        if self._origin is None:
            self._origin = (frame.t_s, now)
            return 0.0
        return self._origin[1] + (frame.t_s - self._origin[0]) - now

    def next(self, timeout_s: float | None = None) -> Arrival | None:
        if not self.realtime:
            if self.ended:
                return None
            frame = _read(self.source, self._halt.is_set)
            if frame is None:
                self.ended = True
                return None
            if self.pace:
                ahead_s = self._due_in_s(frame)
                if ahead_s > 0:
                    self.sleep(ahead_s)
            return Arrival(frame, self.clock())
        with self._cond:
            if not self._requested and self._ready is None and not self.ended:
                self._requested = True
                self._reading_since_s = self.clock()  # the source owes a frame from now on
                self._cond.notify_all()
            self._cond.wait_for(lambda: self._ready is not None or self.ended or self._error is not None,
                                timeout=timeout_s)
            if self._error is not None:
                raise self._error
            item, self._ready = self._ready, None
            return item

    def silent_since_s(self) -> float | None:
        with self._cond:
            return self._reading_since_s

    def _reader(self) -> None:
        try:
            while not self._halt.is_set():
                with self._cond:
                    self._cond.wait_for(lambda: self._requested or self._halt.is_set())
                    if self._halt.is_set():
                        return
                frame = _read(self.source, self._halt.is_set)
                with self._cond:
                    self._reading_since_s = None
                if frame is None:
                    break
                due_s = self._due_in_s(frame)
                if due_s < -RESYNC_S:
                    # late by more than a stutter (the source blocked, or paused): play on at the
                    # recording's rate from now instead of rushing through the frames it owes
                    self._origin = (frame.t_s, self.clock())
                elif due_s > 0 and self._halt.wait(due_s):
                    return
                with self._cond:
                    self._ready = Arrival(frame, self.clock())
                    self._requested = False
                    self._cond.notify_all()
        except BaseException as err:  # noqa: BLE001 - handed to the loop, which stops the robot
            with self._cond:
                self._error = err
                self._cond.notify_all()
        finally:
            with self._cond:
                self.ended = True
                self._reading_since_s = None
                self._cond.notify_all()

    def close(self) -> None:
        self._halt.set()
        with self._cond:
            self._cond.notify_all()
        if self._thread is not None and self._thread is not threading.current_thread():
            # let a read in flight finish before the caller closes the source under it
            self._thread.join(JOIN_S)


class LatestFrameFeed(threading.Thread):
    """Reads a live source continuously in its own thread and keeps only the newest frame."""

    realtime = True

    def __init__(self, source: FrameSource, clock: Callable[[], float] = time.monotonic) -> None:
        super().__init__(name="selfdrive-grabber", daemon=True)
        self.source = source
        self.clock = clock
        self._cond = threading.Condition()
        self._latest: Arrival | None = None
        self.ended = False
        self.error: BaseException | None = None
        self.grabbed = 0
        self.dropped = 0
        self._started_s = clock()
        self._last_arrival_s: float | None = None
        self._halt = threading.Event()

    def start(self) -> None:
        self._started_s = self.clock()
        super().start()

    def run(self) -> None:
        try:
            while not self._halt.is_set():
                frame = _read(self.source, self._halt.is_set)
                if frame is None:
                    break
                with self._cond:
                    if self._latest is not None:
                        self.dropped += 1
                    now = self.clock()
                    self._latest = Arrival(frame, now)
                    self._last_arrival_s = now
                    self.grabbed += 1
                    self._cond.notify_all()
        except BaseException as err:  # noqa: BLE001 - handed to the loop, which stops the robot
            self.error = err
        finally:
            with self._cond:
                self.ended = True
                self._cond.notify_all()

    def next(self, timeout_s: float | None = None) -> Arrival | None:
        """The newest frame not taken yet, waiting up to ``timeout_s``; None if there is none."""
        with self._cond:
            if self._latest is None and not self.ended:
                self._cond.wait(timeout_s)
            if self.error is not None and self._latest is None:
                raise self.error
            item, self._latest = self._latest, None
            return item

    def silent_since_s(self) -> float | None:
        with self._cond:
            if self._latest is not None or self.ended:
                return None  # a frame is waiting, or the source has ended: nothing is owed
            return self._last_arrival_s if self._last_arrival_s is not None else self._started_s

    def close(self) -> None:
        self._halt.set()
        if self.is_alive() and self is not threading.current_thread():
            self.join(JOIN_S)  # a read in flight finishes before the caller closes the source


# --- detection feeds -------------------------------------------------------------------------


class InlineDetection:
    """Runs the detector on every frame: the same frames give the same detections, so replay
    and the simulator stay deterministic.

    The loop calls :meth:`begin` with a frame's image before lane perception and
    :meth:`finish` after it, for that frame's detections. Without ``overlap`` the detector runs
    in :meth:`finish`, in the loop's thread. With ``overlap`` it runs in a thread of its own
    from :meth:`begin` on, beside lane perception of the same frame, and :meth:`finish` waits
    for it: the same detections, a frame sooner by the time perception takes, for a detector
    that lets go of the GIL while it works (onnxruntime does; the simulator's oracle does not,
    so it gains nothing there).
    """

    def __init__(self, detector: Detector, overlap: bool = False) -> None:
        self.detector = detector
        self.overlap = overlap
        self.error: BaseException | None = None
        self._image: np.ndarray | None = None
        self._inbox: queue.SimpleQueue[np.ndarray | None] = queue.SimpleQueue()
        self._outbox: queue.SimpleQueue[tuple[bool, object]] = queue.SimpleQueue()
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        if self.overlap and self._thread is None:
            self._thread = threading.Thread(target=self._work, name="selfdrive-detector", daemon=True)
            self._thread.start()

    def _work(self) -> None:
        while (image := self._inbox.get()) is not None:
            try:
                result: tuple[bool, object] = (True, self.detector.detect(image))
            except BaseException as err:  # noqa: BLE001 - handed to the loop by finish()
                result = (False, err)
            image = None  # the frame is let go here, not after the wait for the next one
            self._outbox.put(result)

    def begin(self, image: np.ndarray) -> None:
        """Start on ``image`` (the frame perception is about to see)."""
        if self._thread is not None:
            self._inbox.put(image)
        else:
            self._image = image

    def finish(self) -> tuple[Detection, ...] | None:
        """The detections of the image given to :meth:`begin`; None when the detector has none
        for this frame (a recording's detector where the detector did not run)."""
        try:
            if self._thread is not None:
                ok, value = self._outbox.get()
                if not ok:
                    raise value  # type: ignore[misc]
                dets = value
            else:
                image, self._image = self._image, None
                dets = self.detector.detect(image)  # type: ignore[arg-type]
            return None if dets is None else tuple(dets)  # type: ignore[arg-type]
        except SelfdriveError:
            raise
        except Exception as err:
            raise LoopFault(f"The detector failed: {err}") from err

    def detect(self, image: np.ndarray) -> tuple[Detection, ...] | None:
        """:meth:`begin` and :meth:`finish` in one."""
        self.begin(image)
        return self.finish()

    def close(self) -> None:
        if self._thread is not None:
            self._inbox.put(None)
            if self._thread is not threading.current_thread():
                self._thread.join(JOIN_S)  # a detection in flight finishes before the detector closes
            self._thread = None


class DetectorWorker(threading.Thread):
    """Runs the detector on the newest submitted image in its own thread.

    Lane control keeps the camera's rate; each detector result is handed to the core once.
    """

    def __init__(self, detector: Detector, max_rate_hz: float, clock: Callable[[], float]) -> None:
        super().__init__(name="selfdrive-detector", daemon=True)
        self.detector = detector
        self.min_period_s = 1.0 / max_rate_hz
        self.clock = clock
        self._cond = threading.Condition()
        self._image: np.ndarray | None = None
        self._result: tuple[Detection, ...] | None = None
        self.error: BaseException | None = None
        self.runs = 0
        self.latencies_s: list[float] = []
        self._halt = threading.Event()

    def submit(self, image: np.ndarray) -> None:
        with self._cond:
            self._image = image
            self._cond.notify_all()

    def result(self) -> tuple[Detection, ...] | None:
        """The newest result not handed out yet, or None."""
        with self._cond:
            out, self._result = self._result, None
            return out

    def detect(self, image: np.ndarray) -> tuple[Detection, ...] | None:
        """Submit ``image`` and return the newest result not handed out yet (None if none)."""
        if self.error is not None:
            if isinstance(self.error, SelfdriveError):
                raise self.error
            raise LoopFault(f"The detector failed: {self.error}") from self.error
        self.submit(image)
        return self.result()

    def begin(self, image: np.ndarray) -> None:
        """Hand ``image`` over (the run loop's side of :class:`InlineDetection`'s protocol)."""
        if self.error is not None:
            self.detect(image)  # raises the worker's error
        self.submit(image)

    def finish(self) -> tuple[Detection, ...] | None:
        """The newest result not handed out yet: the loop never waits for the detector."""
        return self.result()

    def run(self) -> None:
        last = -math.inf
        try:
            while not self._halt.is_set():
                with self._cond:
                    while self._image is None and not self._halt.is_set():
                        self._cond.wait(0.1)
                    image, self._image = self._image, None
                if image is None:
                    continue
                wait = self.min_period_s - (self.clock() - last)
                if wait > 0 and self._halt.wait(wait):
                    break
                t0 = self.clock()
                dets = self.detector.detect(image)
                last = self.clock()
                self.latencies_s.append(last - t0)
                with self._cond:
                    self._result = None if dets is None else tuple(dets)
                    self.runs += 1
        except BaseException as err:  # noqa: BLE001 - handed to the loop, which stops the robot
            self.error = err

    def halt(self) -> None:
        self._halt.set()
        with self._cond:
            self._cond.notify_all()

    def close(self) -> None:
        self.halt()


class _NoDetection:
    error = None

    def start(self) -> None:
        pass

    def detect(self, image: np.ndarray) -> None:
        return None

    def begin(self, image: np.ndarray) -> None:
        pass

    def finish(self) -> None:
        return None

    def close(self) -> None:
        pass


# --- the loop --------------------------------------------------------------------------------


def waiting_status(source: FrameSource) -> str:
    """What ``source`` says it waits for and sees (its ``waiting_status()``), never raising."""
    if isinstance(source, ReportsWaiting):
        try:
            return str(source.waiting_status())
        except Exception as err:  # noqa: BLE001 - a status line must not end the run
            return f"{type(source).__name__} cannot say ({err})"
    return f"{type(source).__name__} has delivered nothing"


class _Gaps:
    """What a real-time run watches between frames: the start-up wait, camera gaps and the
    confirmation after one, ``--duration`` and ``--source-timeout`` (see :func:`run`)."""

    def __init__(self, feed: FrameFeed, guard: GuardedChassis, pipe: Pipeline, cfg: RunConfig,
                 say: Callable[[str], None], duration_s: float | None, source_timeout_s: float | None) -> None:
        self.feed, self.guard, self.pipe, self.say = feed, guard, pipe, say
        self.watchdog_s, self.resume_after_s = cfg.watchdog_s, cfg.resume_after_s
        self.duration_s, self.source_timeout_s = duration_s, source_timeout_s
        self.last: Arrival | None = None  # the newest frame handed to the loop
        self.first_wall_s: float | None = None
        self.since_s: float | None = None  # wall time the current gap's silence began
        self.since_t_s = 0.0  # the same on the source's clock (estimated)
        self.confirming_since_s: float | None = None
        self.next_status_s: float | None = None
        self.durations_s: list[float] = []

    def duration_over(self, now: float) -> bool:
        return self.duration_s is not None and self.first_wall_s is not None \
            and now - self.first_wall_s >= self.duration_s

    def before_wait(self, now: float) -> float:
        """Start a gap, say what the run waits for, give up at the source timeout; return how
        long the loop may wait for the next frame before it must look again."""
        timeout_s = POLL_S
        if self.duration_s is not None and self.first_wall_s is not None:
            timeout_s = min(timeout_s, max(0.0, self.first_wall_s + self.duration_s - now))
        silent_s = self.feed.silent_since_s()
        if silent_s is None:  # nothing owed yet: the next read starts the count
            return timeout_s if self.last is None or self.since_s is not None else min(timeout_s, self.watchdog_s)
        waited_s = now - silent_s
        if self.last is not None and self.since_s is None:
            if waited_s <= self.watchdog_s:
                return min(timeout_s, silent_s + self.watchdog_s - now)
            self._start_gap(silent_s, now)
        if self.source_timeout_s is not None:
            if waited_s >= self.source_timeout_s:
                what = "No first frame came" if self.last is None else \
                    f"No frame came after frame {self.last.frame.index}"
                raise LoopFault(f"{what} in {waited_s:.1f} s (the source timeout is {self.source_timeout_s:g} s): "
                                f"{waiting_status(self.feed.source)}.")
            timeout_s = min(timeout_s, silent_s + self.source_timeout_s - now)
        if self.next_status_s is None:
            self.next_status_s = silent_s + STATUS_PERIOD_S
        if now >= self.next_status_s:
            head = "the first frame" if self.last is None else "frames (camera gap)"
            self.say(f"waiting for {head}, {waited_s:.0f} s: {waiting_status(self.feed.source)}")
            while self.next_status_s <= now:
                self.next_status_s += STATUS_PERIOD_S
        return max(0.0, min(timeout_s, self.next_status_s - now))

    def _start_gap(self, silent_s: float, now: float) -> None:
        """No frame for ``watchdog_s``: a zero command now, and a held stop until frames are back."""
        assert self.last is not None
        self.guard.stop()
        self.since_s, self.confirming_since_s = silent_s, None
        self.next_status_s = silent_s + STATUS_PERIOD_S
        # the hold is stamped on the source's clock: the last frame's time plus the silence
        self.since_t_s = self.last.frame.t_s + (now - self.last.wall_s)
        self.pipe.hold(self.since_t_s, f"camera gap: no frame for {now - silent_s:.2f} s", by="gap")
        self.say(f"no frame for {now - silent_s:.2f} s after frame {self.last.frame.index}: the robot is stopped "
                 "and held until frames come back")

    def on_frame(self, item: Arrival, line: dict) -> tuple[dict, float | None]:
        """A frame came: end a gap (its telemetry goes in ``line``), resume once frames came for
        ``resume_after_s``. Returns the line and, while confirming, for how long frames came."""
        if self.first_wall_s is None:
            self.first_wall_s = item.wall_s
        self.last = item
        if self.since_s is not None:
            gap_s = item.wall_s - self.since_s
            self.durations_s.append(gap_s)
            line = {**line, "gap": {"s": round(gap_s, 3), "since_t_s": round(self.since_t_s, 4)}}
            self.since_s, self.next_status_s = None, None
            self.confirming_since_s = item.wall_s
            self.say(f"frames are back after a {gap_s:.2f} s gap; driving again after {self.resume_after_s:g} s "
                     "of frames")
        if self.confirming_since_s is None:
            return line, None
        confirming_s = item.wall_s - self.confirming_since_s
        if confirming_s < self.resume_after_s:
            return line, confirming_s
        self.pipe.resume(item.frame.t_s, f"frames back for {confirming_s:.2f} s", by="gap")
        self.confirming_since_s = None
        return line, None

    def all_gaps_s(self, now: float) -> list[float]:
        return self.durations_s + ([now - self.since_s] if self.since_s is not None else [])


def run(
    feed: FrameFeed,
    chassis: Chassis,
    driver: Driver,
    *,
    detection: InlineDetection | DetectorWorker | None = None,
    sinks: Iterable[Sink] = (),
    max_frames: int | None = None,
    duration_s: float | None = None,
    source_timeout_s: float | None = None,
    expect_size: tuple[int, int] | None = None,
    stop: threading.Event | None = None,
    controls: Callable[[Pipeline, float], None] | None = None,
    extra: Callable[[Frame], dict] | None = None,
    notify: Callable[[str], None] | None = None,
    clock: Callable[[], float] = time.monotonic,
) -> RunSummary:
    """Drive ``chassis`` from the frames of ``feed`` until one of the ways out.

    Ways out: the source ends, ``stop`` is set (Ctrl+C, SIGTERM, the caller), ``max_frames``,
    ``duration_s`` (counted from the first frame on the run's clock: the wall clock in real
    time, the frames' own time when stepped), ``source_timeout_s`` (no frame for that long, at
    start-up or in a gap: raises :class:`LoopFault`), or a fault (perception, the detector or
    the source failing raises LoopFault; a bad frame the source's SourceError; a failing
    chassis its own error). Every way out sends a zero command first.

    ``detection`` runs the detector (None: no detector). ``controls`` is called once per frame
    with the pipeline (the live view's buttons). ``extra`` adds keys to each telemetry line.
    ``notify`` gets the lines that say what the loop waits for (default: logged as warnings).
    A closed-loop source (the simulator) sees every record first, through its ``observe``.
    """
    cfg = driver.cfg.run
    sinks = list(sinks)
    if isinstance(feed.source, ClosedLoopSource):
        sinks.insert(0, feed.source.observe)  # the simulator's end (parked) needs the mode
    det = detection if detection is not None else _NoDetection()
    stop = stop if stop is not None else threading.Event()
    realtime = feed.realtime
    guard = GuardedChassis(chassis, clock)
    watchdog = Watchdog(guard, cfg.watchdog_s, clock) if realtime else None
    pipe = Pipeline(driver)
    gaps = _Gaps(feed, guard, pipe, cfg, notify if notify is not None else log.warning, duration_s,
                 source_timeout_s)
    reports_telemetry = isinstance(chassis, ReportsTelemetry)
    min_cmd_period_s = RATE_SLACK / cfg.command_rate_hz
    latencies: list[float] = []
    frames = 0
    stopped_by = "end of source"
    last_sent_at: float | None = None
    wall0 = clock()
    guard.stop()  # the original publishes a zero Twist at start-up too
    try:
        feed.start()
        det.start()
        if watchdog is not None:
            watchdog.start()
        while True:
            if stop.is_set():
                stopped_by = "stop requested"
                break
            if max_frames is not None and frames >= max_frames:
                stopped_by = "max frames"
                break
            for failed, what in ((guard.failed, "The chassis"), (det.error, "The detector")):
                if isinstance(failed, SelfdriveError):
                    raise failed
                if failed is not None:  # a thread that failed, even while no frame comes
                    raise LoopFault(f"{what} failed: {failed}") from failed
            timeout_s: float | None = None
            if realtime:
                if gaps.duration_over(clock()):
                    stopped_by = "duration"
                    break
                timeout_s = gaps.before_wait(clock())
            try:
                item = feed.next(timeout_s)
            except SelfdriveError:
                raise  # a bad frame or a source that failed: the source's own words
            except Exception as err:
                raise LoopFault(f"The frame source failed: {err}") from err
            if item is None:
                if feed.ended:
                    break
                continue
            frame = item.frame
            check_frame(frame, expect_size)
            if expect_size is None:
                expect_size = frame.size_px
            if not realtime and duration_s is not None and pipe.first_t_s is not None \
                    and frame.t_s - pipe.first_t_s >= duration_s:
                stopped_by = "duration"
                break
            line, confirming_s = gaps.on_frame(item, extra(frame) if extra is not None else {})
            try:
                det.begin(frame.image)  # an overlapping detector works beside lane perception
                if controls is not None:
                    controls(pipe, frame.t_s)
                rec = pipe.step(frame, det.finish, item.wall_s, clock, line)
            except SelfdriveError:
                raise
            except Exception as err:
                guard.stop()
                raise LoopFault(f"Perception or control failed on frame {frame.index}: {err}") from err
            if confirming_s is not None and pipe.held_by == "gap":
                reason = f"camera gap: frames back for {confirming_s:.2f} of {gaps.resume_after_s:g} s"
                rec = dataclasses.replace(rec, debug=dataclasses.replace(rec.debug, reason=reason))
            sent_at = clock() if realtime else frame.t_s
            if rec.cmd.is_zero() or last_sent_at is None or sent_at - last_sent_at >= min_cmd_period_s:
                guard.send(rec.cmd)
                last_sent_at = sent_at
            if watchdog is not None:
                watchdog.feed()
            latency_s = clock() - item.wall_s  # from the frame's arrival to its command gone out
            rec = dataclasses.replace(rec, latency_s=latency_s)
            latencies.append(latency_s)
            frames += 1
            if reports_telemetry:
                tel = chassis.telemetry()  # type: ignore[union-attr]
                if tel:
                    rec.extra["chassis"] = tel  # battery, IMU: the chassis warns of a low battery itself
            for sink in sinks:
                sink(rec)
    finally:
        if watchdog is not None:
            watchdog.halt()
        guard.stop()
        feed.close()
        det.close()
    end_s = clock()
    return pipe.summary(frames, end_s - wall0, latencies, stopped_by, gaps.all_gaps_s(end_s))


# --- the two ways callers usually want it ---------------------------------------------------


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
    controls: Callable[[Pipeline, float], None] | None = None,
    stop: threading.Event | None = None,
    pace: bool = False,
    overlap_detector: bool = False,
    clock: Callable[[], float] = time.perf_counter,
    sleep: Callable[[float], None] = time.sleep,
) -> RunSummary:
    """:func:`run` stepped: every frame of ``source`` in order, the detector on every frame, the
    run's clock the frames' own (replay, the simulator). Deterministic: the same frames give the
    same commands on any machine. ``pace`` holds each frame until its time on the wall clock (for
    a person watching); ``duration_s`` counts the frames' time. ``overlap_detector`` runs the
    detector in its own thread beside lane perception of the same frame (the same results,
    sooner for a detector that releases the GIL: see :class:`InlineDetection`)."""
    feed = SequentialFeed(source, pace=pace, clock=clock, sleep=sleep)
    detection = InlineDetection(detector, overlap=overlap_detector) if detector is not None else None
    return run(feed, chassis, driver, detection=detection,
               sinks=sinks, max_frames=max_frames, duration_s=duration_s, expect_size=expect_size,
               stop=stop, controls=controls, extra=extra, clock=clock)


def run_live(
    source: FrameSource,
    chassis: Chassis,
    driver: Driver,
    *,
    detector: Detector | None = None,
    sinks: Iterable[Sink] = (),
    max_frames: int | None = None,
    duration_s: float | None = None,
    source_timeout_s: float | None = None,
    expect_size: tuple[int, int] | None = None,
    stop: threading.Event | None = None,
    controls: Callable[[Pipeline, float], None] | None = None,
    notify: Callable[[str], None] | None = None,
    pace: bool = False,
    clock: Callable[[], float] = time.monotonic,
) -> RunSummary:
    """:func:`run` in real time: a robot on the wall clock. A live source's newest frame wins
    (``pace=False``); a recording (``pace=True``) plays in order at its own rate. The detector
    has its own thread; gaps hold the robot; ``duration_s`` counts wall-clock seconds from the
    first frame."""
    feed: FrameFeed = SequentialFeed(source, realtime=True, clock=clock) if pace else LatestFrameFeed(source, clock)
    worker = DetectorWorker(detector, driver.cfg.detector.max_rate_hz, clock) if detector is not None else None
    return run(feed, chassis, driver, detection=worker, sinks=sinks, max_frames=max_frames,
               duration_s=duration_s, source_timeout_s=source_timeout_s, expect_size=expect_size,
               stop=stop, controls=controls, notify=notify, clock=clock)

