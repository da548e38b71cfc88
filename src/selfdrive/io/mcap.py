"""MCAP recordings: a run-loop sink that writes one, and a frame source that reads any MCAP with images.

Writing (:class:`McapRecorder`): a ROS 2-profile MCAP (see :mod:`selfdrive.io.mcap_schemas` for
the channels). Every frame's messages are closed into their own chunk and handed to the OS
before the next frame is recorded, so a process that is killed loses at most the frame it was
writing; a run stopped by Ctrl+C or SIGTERM finishes the file with its summary (the index
Foxglove and ``ros2 bag`` seek with).

Reading (:class:`McapSource`): the images of one channel (``sensor_msgs/msg/Image`` or
``CompressedImage``, CDR or ROS 1 encoded) of any MCAP. A selfdrive recording also gives back
each frame's exact time and index, the detections the core was given and the command it
decided, so a replay can feed the same inputs and check it decides the same. A file without
its summary (the recorder was killed) is read record by record up to where it stops; a file
that is cut inside a record or damaged yields the frames before the damage and then raises
:class:`~selfdrive.errors.SourceError`.

Needs the ``mcap`` and ``rosbags`` packages: ``pip install 'selfdrive[mcap]'``.
"""

from __future__ import annotations

import json
import math
import queue
import struct
import threading
import time
from collections import defaultdict
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import cv2
import numpy as np

from selfdrive.errors import SourceError
from selfdrive.io import mcap_schemas as S
from selfdrive.io.bag import one_line
from selfdrive.io.base import SourceBase, check_frame_image
from selfdrive.io.ros import image_from_compressed, image_from_raw
from selfdrive.types import Detection, Frame, Twist

#: JPEG quality of recorded frames unless told otherwise (image_transport's default is 80).
#: Measured on the noisy simulator frames by benchmarks/bench_record.py: the line's pixels move
#: 3.0 LAB levels on average at 90 (3.6 at 80, 2.5 at 95) for 93 KiB a frame (53, 149), and
#: lane perception puts the line within 0.35 px of where it saw it on the original (0.75 at 80).
#: 90 is the middle: colours close enough to calibrate on, at two thirds of q95's size.
DEFAULT_JPEG_QUALITY = 90
#: Frame times at or above this many seconds are taken as Unix time (a ROS stamp) and kept;
#: smaller ones (a video's 0-based clock, a monotonic clock) are placed after the wall-clock
#: time the recording started. 1e9 s is September 2001: no clock that starts at boot or at a
#: video's first frame gets there.
EPOCH_MIN_S = 1e9
#: Image message types a source reads (ROS 2 names) and whether each is compressed.
IMAGE_TYPES: dict[str, bool] = {S.IMAGE: False, S.COMPRESSED_IMAGE: True}

_LIBRARY = "selfdrive"


def _import_mcap() -> None:
    try:
        import mcap.reader  # noqa: F401
        import mcap.stream_reader  # noqa: F401
        import mcap.writer  # noqa: F401
        import rosbags.typesys  # noqa: F401
    except ImportError as err:
        raise SourceError(
            f"Python package '{err.name}' is not installed, and MCAP recordings need it; install "
            f"it with: {S.MCAP_INSTALL}"
        ) from err


@dataclass(frozen=True, slots=True)
class GroundTruthPose:
    """Where the robot really was (the simulator's pose): metres and radians in the map frame."""

    x_m: float
    y_m: float
    yaw_rad: float


# --- writing ----------------------------------------------------------------------------------


def _stamp(types: Mapping[str, Any], t_ns: int) -> Any:
    return types["builtin_interfaces/msg/Time"](sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)


def _color(types: Mapping[str, Any], bgr: tuple[int, int, int], alpha: float = 1.0) -> Any:
    b, g, r = bgr
    return types["foxglove_msgs/msg/Color"](r=r / 255.0, g=g / 255.0, b=b / 255.0, a=alpha)


class McapRecorder:
    """A run-loop sink that records every step to an MCAP file (see the module docstring).

    ``raw`` stores frames as ``sensor_msgs/msg/Image`` (bgr8) instead of JPEG at
    ``jpeg_quality``. ``ground_truth`` is called once per step, as the step is recorded, for
    the robot's true pose (the simulator passes one). ``metadata`` goes into the file's
    ``selfdrive`` metadata record, and ``config`` (the run's :class:`~selfdrive.config.Config`)
    into it as JSON, so a replay can drive with the same settings. Encoding and writing happen
    in a background thread unless ``background`` is false; :meth:`close` waits for every queued
    step and finishes the file.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        raw: bool = False,
        jpeg_quality: int = DEFAULT_JPEG_QUALITY,
        ground_truth: Callable[[], GroundTruthPose | None] | None = None,
        metadata: Mapping[str, str] | None = None,
        config: Any = None,
        background: bool = True,
    ) -> None:
        _import_mcap()
        from mcap.writer import CompressionType, Writer

        if not 1 <= int(jpeg_quality) <= 100:
            raise SourceError(f"JPEG quality {jpeg_quality} is out of range; give a value from 1 to 100.")
        self.path = Path(path)
        self.raw = raw
        self.jpeg_quality = int(jpeg_quality)
        self.ground_truth = ground_truth
        self.error: BaseException | None = None
        self.written = 0
        self._store = S.typestore()
        self._types = self._store.types
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._fh: IO[bytes] | None = self.path.open("wb")
        except OSError as err:
            raise SourceError(f"Could not record to '{self.path}': {err.strerror}.") from err
        # raw frames compress well (flat mat, smooth shading); JPEG data does not compress
        compression = CompressionType.ZSTD if raw else CompressionType.NONE
        # each frame is closed into its own chunk by flush(); the size only bounds one frame
        self._writer = Writer(self._fh, chunk_size=8 * 1024 * 1024, compression=compression)
        self._writer.start(profile="ros2", library=_LIBRARY)
        self.camera_topic = S.TOPIC_IMAGE_RAW if raw else S.TOPIC_IMAGE_COMPRESSED
        topics = [self.camera_topic, S.TOPIC_ANNOTATIONS, S.TOPIC_DETECTIONS, S.TOPIC_LANE, S.TOPIC_MODE,
                  S.TOPIC_STEP, S.TOPIC_CMD_VEL]
        if ground_truth is not None:
            topics.append(S.TOPIC_GROUND_TRUTH)
        schema_ids: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        for topic in topics:
            msgtype = S.TOPIC_TYPES[topic]
            if msgtype not in schema_ids:
                schema_ids[msgtype] = self._writer.register_schema(
                    msgtype, "ros2msg", S.schema_text(msgtype).encode()
                )
            self._channels[topic] = self._writer.register_channel(topic, "cdr", schema_ids[msgtype])
        info = {
            "library": f"selfdrive {_version()}",
            "camera_topic": self.camera_topic,
            "camera_encoding": "bgr8" if raw else f"jpeg quality {self.jpeg_quality}",
        }
        info.update(metadata or {})
        if config is not None:
            from selfdrive.config import config_to_dict

            info["config"] = json.dumps(config_to_dict(config), separators=(",", ":"))
        self._writer.add_metadata("selfdrive", {k: str(v) for k, v in info.items()})
        self._writer.flush()
        self._offset_ns: int | None = None
        self._last_ns = 0
        self._sequence = 0
        self._last_dets: tuple[Detection, ...] = ()
        self._queue: queue.Queue | None = None
        self._thread: threading.Thread | None = None
        if background:
            self._queue = queue.Queue()
            self._thread = threading.Thread(target=self._drain, name="selfdrive-mcap", daemon=True)
            self._thread.start()

    # -- the sink ----------------------------------------------------------------------------
    def __call__(self, rec: Any) -> None:  # rec: selfdrive.steps.StepRecord
        if self.error is not None:
            raise SourceError(f"Recording to '{self.path}' failed: {one_line(self.error)}.") from self.error
        if self._fh is None:
            raise SourceError(f"Recording to '{self.path}' is already closed.")
        t_ns = self._log_ns(rec.frame.t_s)
        pose = self.ground_truth() if self.ground_truth is not None else None
        if self._queue is not None:
            self._queue.put((rec, t_ns, pose))
        else:
            self._write(rec, t_ns, pose)

    def _log_ns(self, t_s: float) -> int:
        """The recording's time of a frame: its own time if it is Unix time, else after the start."""
        if not math.isfinite(t_s):
            return self._last_ns
        if self._offset_ns is None:
            self._offset_ns = 0 if t_s >= EPOCH_MIN_S else time.time_ns() - _ns(t_s)
        t_ns = self._offset_ns + _ns(t_s)
        # a log time never goes back, so the file stays in order for streaming readers
        t_ns = max(t_ns, self._last_ns)
        self._last_ns = t_ns
        return t_ns

    def _drain(self) -> None:
        assert self._queue is not None
        while True:
            item = self._queue.get()
            if item is None:
                return
            if self.error is not None:
                continue  # the file is broken; drop the rest, the next call reports it
            try:
                self._write(*item)
            except Exception as err:  # noqa: BLE001 - reported by the next __call__ and close()
                self.error = err

    def _write(self, rec: Any, t_ns: int, pose: GroundTruthPose | None) -> None:
        messages = self._messages(rec, t_ns, pose)
        for topic, msg in messages:
            data = self._store.serialize_cdr(msg, S.TOPIC_TYPES[topic])
            self._writer.add_message(self._channels[topic], log_time=t_ns, data=bytes(data),
                                     publish_time=t_ns, sequence=self._sequence)
        # close this frame's chunk and hand it to the OS: a crash loses at most the next frame
        self._writer.flush()
        self._sequence += 1
        self.written += 1

    def _messages(self, rec: Any, t_ns: int, pose: GroundTruthPose | None) -> list[tuple[str, Any]]:
        """The messages of one step, the frame's record first and its image last (a reader
        that meets the image has everything recorded about it)."""
        T = self._types
        header = T["std_msgs/msg/Header"](stamp=_stamp(T, t_ns), frame_id=S.CAMERA_FRAME)
        out: list[tuple[str, Any]] = [(S.TOPIC_STEP, self._step_msg(rec, header))]
        if rec.detections is not None:
            self._last_dets = tuple(rec.detections)
            out.append((S.TOPIC_DETECTIONS, self._detections_msg(rec.detections, header)))
        out.append((S.TOPIC_CMD_VEL, T[S.TWIST](
            linear=T["geometry_msgs/msg/Vector3"](x=rec.cmd.vx_mps, y=rec.cmd.vy_mps, z=0.0),
            angular=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=rec.cmd.wz_radps),
        )))
        out.append((S.TOPIC_MODE, T[S.MODE](
            header=header, mode=rec.state.mode.value, reason=rec.debug.reason,
            transitions=[T["selfdrive_msgs/msg/ModeTransition"](
                t_s=float(tr.t_s), from_mode=tr.from_mode.value, to_mode=tr.to_mode.value, cause=tr.cause.value,
                reason=tr.reason)
                for tr in rec.debug.transitions],
        )))
        out.append((S.TOPIC_LANE, self._lane_msg(rec.lane, header)))
        if pose is not None:
            out.append((S.TOPIC_GROUND_TRUTH, self._pose_msg(pose, t_ns)))
        out.append((S.TOPIC_ANNOTATIONS, self._annotations_msg(rec, t_ns)))
        out.append((self.camera_topic, self._image_msg(rec.frame.image, header)))
        return out

    def _step_msg(self, rec: Any, header: Any) -> Any:
        T = self._types
        pid = rec.debug.pid
        extra = [T["diagnostic_msgs/msg/KeyValue"](key=str(k), value=json.dumps(v, separators=(",", ":")))
                 for k, v in rec.extra.items()]
        return T[S.STEP](
            header=header, frame=int(rec.frame.index), t_s=float(rec.frame.t_s),
            detector_ran=rec.detections is not None, latency_ms=float(rec.latency_s * 1000.0),
            pid_ran=pid is not None, pid_p=float(pid.p) if pid else 0.0, pid_i=float(pid.i) if pid else 0.0,
            pid_d=float(pid.d) if pid else 0.0, pid_clipped=bool(pid.clipped) if pid else False, extra=extra,
        )

    def _detections_msg(self, detections: tuple[Detection, ...], header: Any) -> Any:
        T = self._types
        zero_pose = T["geometry_msgs/msg/PoseWithCovariance"](
            pose=T["geometry_msgs/msg/Pose"](
                position=T["geometry_msgs/msg/Point"](x=0.0, y=0.0, z=0.0),
                orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
            ),
            covariance=np.zeros(36, dtype=np.float64),
        )
        items = []
        for d in detections:
            x1, y1, x2, y2 = (float(v) for v in d.box_px)
            items.append(T["vision_msgs/msg/Detection2D"](
                header=header,
                results=[T["vision_msgs/msg/ObjectHypothesisWithPose"](
                    hypothesis=T["vision_msgs/msg/ObjectHypothesis"](class_id=d.class_name, score=float(d.score)),
                    pose=zero_pose,
                )],
                bbox=T["vision_msgs/msg/BoundingBox2D"](
                    center=T["vision_msgs/msg/Pose2D"](
                        position=T["vision_msgs/msg/Point2D"](x=(x1 + x2) / 2.0, y=(y1 + y2) / 2.0), theta=0.0),
                    size_x=x2 - x1, size_y=y2 - y1,
                ),
                id="",
            ))
        return T[S.DETECTION_2D_ARRAY](header=header, detections=items)

    def _lane_msg(self, lane: Any, header: Any) -> Any:
        T = self._types
        strips = [T["selfdrive_msgs/msg/LaneStrip"](
            y0_px=int(s.y0_px), y1_px=int(s.y1_px), x0_px=int(s.x0_px), x1_px=int(s.x1_px), weight=float(s.weight),
            found=bool(s.found), center_x_px=float(s.center_x_px), center_y_px=float(s.center_y_px),
            area_px2=float(s.area_px2), clipped=bool(s.clipped)) for s in lane.strips]
        return T[S.LANE](
            header=header, found=bool(lane.found), x_px=float(lane.x_px), max_x_px=float(lane.max_x_px),
            angle_deg=float(lane.angle_deg), width_px=int(lane.width_px), height_px=int(lane.height_px),
            strips=strips,
        )

    def _pose_msg(self, pose: GroundTruthPose, t_ns: int) -> Any:
        T = self._types
        half = pose.yaw_rad / 2.0
        return T[S.POSE_STAMPED](
            header=T["std_msgs/msg/Header"](stamp=_stamp(T, t_ns), frame_id=S.MAP_FRAME),
            pose=T["geometry_msgs/msg/Pose"](
                position=T["geometry_msgs/msg/Point"](x=float(pose.x_m), y=float(pose.y_m), z=0.0),
                orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(half), w=math.cos(half)),
            ),
        )

    def _annotations_msg(self, rec: Any, t_ns: int) -> Any:
        """What the Image panel draws over the frame: the lane strips and line centres, the
        newest detection boxes with their class and score, and the mode and command."""
        from selfdrive.annotate import CLASS_COLORS

        T = self._types
        stamp = _stamp(T, t_ns)
        P2 = T["foxglove_msgs/msg/Point2"]
        Points = T["foxglove_msgs/msg/PointsAnnotation"]
        clear = _color(T, (0, 0, 0), 0.0)
        points, circles, texts = [], [], []

        def box(x0: float, y0: float, x1: float, y1: float, bgr: tuple[int, int, int], thickness: float) -> Any:
            return Points(timestamp=stamp, type=2, points=[P2(x=x0, y=y0), P2(x=x1, y=y0), P2(x=x1, y=y1),
                                                          P2(x=x0, y=y1)],
                          outline_color=_color(T, bgr), outline_colors=[], fill_color=clear, thickness=thickness)

        def label(x: float, y: float, text: str, bgr: tuple[int, int, int], size: float) -> Any:
            return T["foxglove_msgs/msg/TextAnnotation"](
                timestamp=stamp, position=P2(x=x, y=y), text=text, font_size=size, text_color=_color(T, bgr),
                background_color=_color(T, (0, 0, 0), 0.6))

        for s in rec.lane.strips:
            points.append(box(s.x0_px, s.y0_px, s.x1_px, s.y1_px, (0, 220, 255) if s.found else (90, 90, 90), 1.0))
            if s.found:
                circles.append(T["foxglove_msgs/msg/CircleAnnotation"](
                    timestamp=stamp, position=P2(x=float(s.center_x_px), y=float(s.center_y_px)), diameter=8.0,
                    thickness=1.0, fill_color=_color(T, (0, 0, 255)), outline_color=_color(T, (0, 0, 255))))
        # the detector runs slower than the camera: show the newest boxes until new ones come
        for d in self._last_dets:
            x1, y1, x2, y2 = (float(v) for v in d.box_px)
            bgr = CLASS_COLORS.get(d.class_name, (200, 200, 200))
            points.append(box(x1, y1, x2, y2, bgr, 2.0))
            texts.append(label(x1, max(0.0, y1 - 16.0), f"{d.class_name} {d.score:.2f}", bgr, 12.0))
        c = rec.cmd
        texts.append(label(8.0, 8.0, f"{rec.state.mode.value}  vx {c.vx_mps:+.2f} vy {c.vy_mps:+.2f} m/s  "
                                     f"wz {c.wz_radps:+.2f} rad/s", (255, 255, 255), 14.0))
        return T[S.IMAGE_ANNOTATIONS](circles=circles, points=points, texts=texts)

    def _image_msg(self, image: np.ndarray, header: Any) -> Any:
        T = self._types
        if self.raw:
            h, w = image.shape[:2]
            return T[S.IMAGE](header=header, height=h, width=w, encoding="bgr8", is_bigendian=0, step=w * 3,
                              data=np.ascontiguousarray(image).reshape(-1))
        ok, jpeg = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, self.jpeg_quality])
        if not ok:
            raise SourceError(f"Could not encode frame as JPEG for '{self.path}'.")
        return T[S.COMPRESSED_IMAGE](header=header, format="jpeg", data=jpeg.reshape(-1))

    # -- closing ----------------------------------------------------------------------------
    def close(self) -> None:
        """Write what is queued, finish the file (summary and index) and close it.

        Raises SourceError if writing failed; the file then holds every step before the failure.
        """
        if self._thread is not None and self._thread.is_alive():
            assert self._queue is not None
            self._queue.put(None)
            self._thread.join()
        if self._fh is None:
            return
        try:
            self._writer.finish()
            self._fh.close()
        except (OSError, ValueError) as err:
            self.error = self.error or err
        finally:
            self._fh = None
        if self.error is not None:
            raise SourceError(f"Recording to '{self.path}' failed: {one_line(self.error)}.") from self.error

    def __enter__(self) -> McapRecorder:
        return self

    def __exit__(self, exc_type: object, *exc: object) -> None:
        if exc_type is None:
            self.close()
            return
        try:  # an error is already on its way out: finish the file, do not replace that error
            self.close()
        except SourceError:
            pass


def _ns(t_s: float) -> int:
    """Seconds as integer nanoseconds, exact to the float's precision (1.7e9 s keeps its ns)."""
    whole = math.floor(t_s)
    return int(whole) * 1_000_000_000 + round((t_s - whole) * 1e9)


def _version() -> str:
    from selfdrive import __version__

    return __version__


# --- reading ----------------------------------------------------------------------------------


def ros2_name(name: str) -> str:
    """``pkg/Name`` (ROS 1 style) as ``pkg/msg/Name``; ROS 2 names are returned unchanged."""
    parts = name.split("/")
    return f"{parts[0]}/msg/{parts[1]}" if len(parts) == 2 else name


class _Counted:
    """A read-only view of a file that counts the bytes read (where a damaged record begins)."""

    def __init__(self, fh: IO[bytes]) -> None:
        self._fh = fh
        self.pos = fh.tell()

    def read(self, n: int = -1) -> bytes:
        data = self._fh.read(n)
        self.pos += len(data)
        return data


def _mcap_errors() -> tuple[type[BaseException], ...]:
    from mcap.exceptions import McapError

    errors: list[type[BaseException]] = [McapError, ValueError, struct.error, KeyError, IndexError, RuntimeError,
                                         OSError, EOFError]
    try:
        import zstandard

        errors.append(zstandard.ZstdError)
    except ImportError:  # pragma: no cover - the mcap package installs it
        pass
    return tuple(errors)


@dataclass
class _ChannelInfo:
    topic: str
    msgtype: str
    schema_encoding: str
    schema_data: bytes
    message_encoding: str
    count: int = 0
    first_ns: int | None = None
    last_ns: int | None = None


class McapSource(SourceBase):
    """The images of one channel of an MCAP file, in recording order.

    ``topic`` defaults to the file's only image channel. A frame's ``t_s`` and ``index`` are
    the recorded ones for a selfdrive recording; otherwise ``t_s`` is the header stamp (the
    log time when the stamp is zero) and ``index`` counts the channel's messages from 0.

    For a selfdrive recording, :attr:`current_detections` holds the detections the core was
    given with the frame just read (None when the detector had no new result), and
    :meth:`recorded_command` the command it decided. :attr:`note` says, when set, that the
    file has no summary because the recording was interrupted.
    """

    def __init__(
        self,
        path: str | Path,
        topic: str | None = None,
        expect_size: tuple[int, int] | None = None,
    ) -> None:
        self.path = Path(path)
        self.expect_size = expect_size
        if not self.path.exists():
            raise SourceError(f"MCAP file '{self.path}' does not exist; check the path.")
        if not self.path.is_file():
            raise SourceError(f"MCAP file '{self.path}' is not a file; a recording is one .mcap file.")
        _import_mcap()
        self._errors = _mcap_errors()
        try:
            self._fh: IO[bytes] = self.path.open("rb")
        except OSError as err:
            raise SourceError(f"Could not open MCAP file '{self.path}': {err.strerror}.") from err
        self._closed = False
        self.note: str | None = None
        self.current_detections: tuple[Detection, ...] | None = None
        self._commands: dict[int, Twist] = {}
        try:
            self._open(topic)
        except BaseException:
            self.close()
            raise
        self._frames = self._iter_frames()

    # -- opening ---------------------------------------------------------------------------
    def _open(self, topic: str | None) -> None:
        from mcap.exceptions import InvalidMagic
        from mcap.reader import SeekingReader

        self._size = self.path.stat().st_size
        if self._size == 0:
            raise SourceError(f"MCAP file '{self.path}' is empty; the recording never started.")
        try:
            self._reader = SeekingReader(self._fh, validate_crcs=True, record_size_limit=self._size)
            self.profile = self._reader.get_header().profile
        except InvalidMagic:
            raise SourceError(
                f"'{self.path}' is not an MCAP file (it does not start with the MCAP magic bytes)."
            ) from None
        except self._errors as err:
            raise SourceError(
                f"MCAP file '{self.path}' is damaged at its start ({one_line(err)}); it holds no readable frames."
            ) from None
        self._damage: str | None = None
        self._interrupted = False
        summary = None
        try:
            summary = self._reader.get_summary()
        except self._errors:
            summary = None  # no footer: the recording was cut off; read it record by record below
        self.indexed = summary is not None and bool(summary.chunk_indexes)
        self.metadata: dict[str, dict[str, str]] = {}
        """The file's metadata records by name (a selfdrive recording has ``selfdrive``)."""
        if self.indexed:
            assert summary is not None
            self._channels = self._channels_from_summary(summary)
            try:
                self.metadata = {m.name: dict(m.metadata) for m in self._reader.iter_metadata()}
            except self._errors as err:
                raise SourceError(
                    f"The metadata of MCAP file '{self.path}' cannot be read ({one_line(err)}); the file is damaged."
                ) from None
        else:
            self._channels = self._scan()
        self.topic, info = self._pick_topic(topic)
        self.compressed = IMAGE_TYPES[info.msgtype]
        side = {S.TOPIC_STEP: S.STEP, S.TOPIC_DETECTIONS: S.DETECTION_2D_ARRAY, S.TOPIC_CMD_VEL: S.TWIST}
        self._side = {t: c for t, c in self._channels.items() if t in side and c.msgtype == side[t]}
        self.recorded = S.TOPIC_STEP in self._side
        """True for a selfdrive recording: frames carry their exact times, detections and commands."""
        self.has_recorded_detections = self.recorded and S.TOPIC_DETECTIONS in self._side
        self._store = self._typestore([info, *self._side.values()])
        self.frame_count = info.count
        """How many images the chosen channel holds."""
        span_s = ((info.last_ns or 0) - (info.first_ns or 0)) * 1e-9
        self.fps = (info.count - 1) / span_s if info.count > 1 and span_s > 0 else None
        """The channel's mean frame rate (frames per second), if it can tell."""
        if self._interrupted:
            self.note = (
                f"'{self.path}' has no summary section: the recording was interrupted. Its {info.count} "
                "frames up to the interruption are intact and are read in order."
            )

    def _channels_from_summary(self, summary: Any) -> dict[str, _ChannelInfo]:
        counts = summary.statistics.channel_message_counts if summary.statistics else {}
        start = summary.statistics.message_start_time if summary.statistics else None
        end = summary.statistics.message_end_time if summary.statistics else None
        out: dict[str, _ChannelInfo] = {}
        for cid, ch in summary.channels.items():
            schema = summary.schemas.get(ch.schema_id)
            self._add_channel(out, ch, schema, counts.get(cid, 0), start, end)
        return out

    def _add_channel(self, out: dict[str, _ChannelInfo], ch: Any, schema: Any, count: int,
                     first_ns: int | None, last_ns: int | None) -> _ChannelInfo:
        info = _ChannelInfo(
            ch.topic, ros2_name(schema.name) if schema is not None else "", schema.encoding if schema else "",
            bytes(schema.data) if schema is not None else b"", ch.message_encoding, count, first_ns, last_ns,
        )
        if ch.topic in out:
            raise SourceError(
                f"MCAP file '{self.path}' has two channels on topic '{ch.topic}'; selfdrive reads files with one "
                "channel per topic."
            )
        out[ch.topic] = info
        return info

    def _scan(self) -> dict[str, _ChannelInfo]:
        """Read a file without a summary once, record by record: its channels, how many
        messages each has, and where (if anywhere) the file is cut or damaged."""
        from mcap.exceptions import EndOfFile
        from mcap.records import Channel, DataEnd, Footer, Message, Metadata, Schema
        from mcap.stream_reader import StreamReader

        self._fh.seek(0)
        counted = _Counted(self._fh)
        reader = StreamReader(counted, validate_crcs=True, record_size_limit=self._size)
        schemas: dict[int, Any] = {}
        by_id: dict[int, _ChannelInfo] = {}
        out: dict[str, _ChannelInfo] = {}
        intact_end = 0
        try:
            for record in reader.records:
                intact_end = counted.pos
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    by_id[record.id] = self._add_channel(out, record, schemas.get(record.schema_id), 0, None, None)
                elif isinstance(record, Message):
                    info = by_id.get(record.channel_id)
                    if info is not None:
                        info.count += 1
                        info.first_ns = record.log_time if info.first_ns is None else info.first_ns
                        info.last_ns = record.log_time
                elif isinstance(record, Metadata):
                    self.metadata[record.name] = dict(record.metadata)
                elif isinstance(record, (DataEnd, Footer)):
                    break
        except EndOfFile:
            if intact_end == self._size:
                self._interrupted = True  # cut between two records: everything written is there
            else:
                self._damage = (
                    f"MCAP file '{self.path}' is truncated: it ends inside a record at byte {intact_end} of "
                    f"{self._size}; the frames before the cut were read."
                )
        except self._errors as err:
            self._damage = (
                f"MCAP file '{self.path}' is damaged after byte {intact_end} ({one_line(err)}); the frames "
                "before the damage were read."
            )
        if self._damage is not None and not any(i.count for i in out.values()):
            raise SourceError(self._damage.split(";")[0] + "; it holds no readable frames.")
        return out

    def _pick_topic(self, topic: str | None) -> tuple[str, _ChannelInfo]:
        images = {t: c for t, c in self._channels.items() if c.msgtype in IMAGE_TYPES}
        listing = ", ".join(sorted(images)) or "none"
        if topic is None:
            if not images:
                raise SourceError(
                    f"MCAP file '{self.path}' has no sensor_msgs/Image or CompressedImage channel; record the "
                    "camera's image topic."
                )
            if len(images) > 1:
                raise SourceError(
                    f"MCAP file '{self.path}' has {len(images)} image channels ({listing}); choose one with --topic."
                )
            topic = next(iter(images))
        info = self._channels.get(topic)
        if info is None:
            raise SourceError(f"MCAP file '{self.path}' has no topic '{topic}'; its image channels: {listing}.")
        if topic not in images:
            raise SourceError(
                f"Topic '{topic}' in MCAP file '{self.path}' carries {info.msgtype or 'schemaless data'}, not images; "
                f"its image channels: {listing}."
            )
        if info.message_encoding not in ("cdr", "ros1"):
            raise SourceError(
                f"Topic '{topic}' in MCAP file '{self.path}' is encoded as '{info.message_encoding}'; selfdrive "
                "reads images encoded as cdr (ROS 2) or ros1."
            )
        return topic, info

    def _typestore(self, channels: list[_ChannelInfo]) -> Any:
        """A type store that knows the types of ``channels``, from the definitions in the file
        (or ROS's standard ones when the file carries none)."""
        from rosbags.typesys import Stores, TypesysError, get_types_from_idl, get_types_from_msg, get_typestore

        types: dict[str, Any] = {}
        missing = False
        try:
            for info in channels:
                text = info.schema_data.decode("utf-8")
                if not text.strip():
                    missing = True
                elif info.schema_encoding in ("ros2msg", "ros1msg"):
                    types.update(get_types_from_msg(text, info.msgtype))
                elif info.schema_encoding == "ros2idl":
                    sep = "=" * 80 + "\n"
                    for part in (text.split(sep)[1:] if text.startswith(sep + "IDL: ") else [text]):
                        types.update(get_types_from_idl(part.split("\n", 1)[1] if part.startswith("IDL: ") else part))
                else:
                    raise SourceError(
                        f"Topic '{info.topic}' in MCAP file '{self.path}' has a '{info.schema_encoding}' schema; "
                        "selfdrive reads ros2msg, ros2idl and ros1msg schemas."
                    )
            if missing:
                default = get_typestore(Stores.ROS1_NOETIC if self.profile == "ros1" else Stores.ROS2_HUMBLE)
                types = {**default.fielddefs, **types}
            store = get_typestore(Stores.EMPTY)
            store.register(types)
        except (TypesysError, UnicodeDecodeError, ValueError) as err:
            raise SourceError(
                f"The message definitions in MCAP file '{self.path}' cannot be parsed ({one_line(err)})."
            ) from None
        return store

    # -- reading ---------------------------------------------------------------------------
    def _raw_messages(self) -> Iterator[tuple[str, int, bytes]]:
        """(topic, log time in ns, data) of the image and side channels, in log-time order."""
        from mcap.exceptions import EndOfFile

        topics = [self.topic, *self._side]
        try:
            if self.indexed:
                for _schema, channel, message in self._reader.iter_messages(topics=topics, log_time_order=True):
                    yield channel.topic, message.log_time, message.data
                return
            from mcap.records import Channel, DataEnd, Footer, Message
            from mcap.stream_reader import StreamReader

            self._fh.seek(0)
            reader = StreamReader(self._fh, validate_crcs=True, record_size_limit=self._size)
            channel_topics: dict[int, str] = {}
            for record in reader.records:
                if isinstance(record, Channel):
                    channel_topics[record.id] = record.topic
                elif isinstance(record, Message):
                    name = channel_topics.get(record.channel_id)
                    if name in topics:
                        yield name, record.log_time, record.data
                elif isinstance(record, (DataEnd, Footer)):
                    return
        except EndOfFile:
            if self._interrupted:
                return
            raise SourceError(self._damage or f"MCAP file '{self.path}' ends early.") from None
        except self._errors as err:
            raise SourceError(self._damage or (
                f"MCAP file '{self.path}' is damaged ({one_line(err)}); the frames before the damage were read."
            )) from None

    def _decode(self, topic: str, data: bytes) -> Any:
        info = self._channels[topic]
        try:
            if info.message_encoding == "ros1":
                return self._store.deserialize_ros1(data, info.msgtype)
            return self._store.deserialize_cdr(data, info.msgtype)
        except Exception as err:  # noqa: BLE001 - rosbags raises several kinds on bad bytes
            raise SourceError(
                f"A message on '{topic}' in MCAP file '{self.path}' cannot be decoded as {info.msgtype} "
                f"({one_line(err)}); the file is damaged."
            ) from None

    def _iter_frames(self) -> Iterator[tuple[Frame, dict[str, Any]]]:
        pending: dict[int, dict[str, Any]] = defaultdict(dict)
        count = 0
        for topic, log_ns, data in self._raw_messages():
            if topic != self.topic:
                pending[log_ns][topic] = self._decode(topic, data)
                continue
            side = pending.pop(log_ns, {})
            pending.clear()  # side records of frames whose image is missing are dropped
            msg = self._decode(topic, data)
            step = side.get(S.TOPIC_STEP)
            index = int(step.frame) if step is not None else count
            origin = f"image {count} of topic '{self.topic}' in '{self.path}'"
            if self.compressed:
                image = image_from_compressed(msg.data, msg.format, origin)
            else:
                image = image_from_raw(msg.encoding, msg.width, msg.height, msg.step, msg.data, origin)
            if step is not None:
                t_s = float(step.t_s)
            else:
                stamp = msg.header.stamp
                header_s = float(stamp.sec) + float(stamp.nanosec) * 1e-9
                t_s = header_s if header_s > 0 else log_ns * 1e-9
            count += 1
            yield Frame(check_frame_image(image, origin, self.expect_size), t_s, index), side

    def read(self) -> Frame | None:
        if self._closed:
            return None
        item = next(self._frames, None)
        if item is None:
            self.current_detections = None
            return None
        frame, side = item
        if self.recorded:
            dets = side.get(S.TOPIC_DETECTIONS)
            self.current_detections = None if dets is None else _detections_from_msg(dets)
            cmd = side.get(S.TOPIC_CMD_VEL)
            if cmd is not None:
                self._commands[frame.index] = Twist(float(cmd.linear.x), float(cmd.linear.y), float(cmd.angular.z))
        return frame

    @property
    def recorded_config(self) -> Any:
        """The :class:`~selfdrive.config.Config` the recorded run drove with, or None."""
        text = self.metadata.get("selfdrive", {}).get("config")
        if text is None:
            return None
        from selfdrive.config import config_from_dict
        from selfdrive.errors import ConfigError

        try:
            return config_from_dict(json.loads(text), f"the config recorded in '{self.path}'")
        except (json.JSONDecodeError, ConfigError) as err:
            raise SourceError(
                f"The config recorded in '{self.path}' cannot be used ({one_line(err)}); give --config."
            ) from None

    def recorded_command(self, index: int) -> Twist | None:
        """The command recorded with frame ``index`` (once: it is forgotten when asked)."""
        return self._commands.pop(index, None)

    def __len__(self) -> int:
        return self.frame_count

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._fh.close()


def _detections_from_msg(msg: Any) -> tuple[Detection, ...]:
    out = []
    for d in msg.detections:
        if not d.results:
            continue
        best = max(d.results, key=lambda r: r.hypothesis.score)
        c = d.bbox.center.position
        half_w, half_h = d.bbox.size_x / 2.0, d.bbox.size_y / 2.0
        out.append(Detection(best.hypothesis.class_id, (c.x - half_w, c.y - half_h, c.x + half_w, c.y + half_h),
                             float(best.hypothesis.score)))
    return tuple(out)


class RecordedDetector:
    """The detections a selfdrive recording holds, as a detector for the replay loop.

    ``detect`` returns what the core was given with the frame the source read last (None on a
    frame where the detector had no new result), so a replay sees the detector's output at the
    same frames as the recorded run, whatever model and timing that run had.
    """

    def __init__(self, source: Any) -> None:
        if not getattr(source, "recorded", False):
            name = getattr(source, "path", None) or type(source).__name__
            raise SourceError(
                f"'{name}' is not a selfdrive MCAP recording, so it holds no detections; give --detector with a "
                "model or none."
            )
        self.source = source

    def detect(self, image: np.ndarray) -> tuple[Detection, ...] | None:
        return self.source.current_detections


class CommandCheck:
    """A replay sink that compares each command with the one the recording holds for the frame."""

    def __init__(self, source: McapSource) -> None:
        self.source = source
        self.compared = 0
        self.matched = 0
        self.max_diff = 0.0
        self.first_mismatch: int | None = None

    def __call__(self, rec: Any) -> None:
        want = self.source.recorded_command(rec.frame.index)
        if want is None:
            return
        got = rec.cmd
        diff = max(abs(got.vx_mps - want.vx_mps), abs(got.vy_mps - want.vy_mps), abs(got.wz_radps - want.wz_radps))
        self.compared += 1
        if diff == 0.0:
            self.matched += 1
        elif self.first_mismatch is None:
            self.first_mismatch = rec.frame.index
        self.max_diff = max(self.max_diff, diff)

    def line(self) -> str:
        """One sentence for the closing summary."""
        if self.compared == 0:
            return "commands: none of the replayed frames has a recorded command to compare with"
        if self.matched == self.compared:
            return f"commands: all {self.compared} match the recording exactly"
        hint = ("; the frames were stored as JPEG, which perception sees slightly differently from the camera's "
                "(record with --record-raw for an exact replay)") if getattr(self.source, "compressed", False) else ""
        return (
            f"commands: {self.matched} of {self.compared} match the recording exactly; the first difference is at "
            f"frame {self.first_mismatch}, the largest is {self.max_diff:.3g} (m/s or rad/s){hint}"
        )

