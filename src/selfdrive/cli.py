"""The ``selfdrive`` command: click commands only. They parse options, open adapters, call the app."""

from __future__ import annotations

import functools
import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import click

from selfdrive.cli_tools import view_option
from selfdrive.errors import LoopFault, SelfdriveError, SourceError
from selfdrive.types import CLASS_NAMES

#: Exit code for usage and input errors (bad config, missing file, unknown URI, ...).
EXIT_INPUT = 2


def _fail(msg: str, code: int = EXIT_INPUT) -> None:
    click.echo(f"Error: {msg}", err=True)
    sys.exit(code)


def handles_errors(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Turn a SelfdriveError into one line on stderr and exit code 2, with no traceback."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except SelfdriveError as err:
            msg = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
            if isinstance(err, LoopFault):
                _fail(f"{msg} The robot was stopped.", code=1)
            _fail(msg)
        except KeyboardInterrupt:
            click.echo("Interrupted; the robot was sent a stop.", err=True)
            sys.exit(130)

    return wrapper


def _not_yet(name: str, issue: str) -> None:
    click.echo(f"Error: 'selfdrive {name}' is not available yet ({issue}).", err=True)
    sys.exit(1)


def _frame_total(source: Any) -> int | None:
    """How many frames a recording holds (for the progress bar), if it can tell."""
    n = getattr(source, "frame_count", None)
    if n is None:
        try:
            n = len(source)
        except TypeError:
            return None
    return n if isinstance(n, int) and n > 0 else None


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="selfdrive")
def main() -> None:
    """Camera-based driving for small robots on a track mat: lane keeping, signs, lights, parking."""
    import logging

    # warnings from the run loop (watchdog, low battery) go to stderr as one line each
    if not logging.getLogger().handlers:
        logging.basicConfig(level=logging.WARNING, format="warning: %(message)s")


@main.command()
@click.argument("clip")
@click.option("--out", "out_dir", required=True, type=click.Path(file_okay=False),
              help="Folder for telemetry.jsonl and annotated.mp4.")
@click.option("--config", "config_path", type=click.Path(dir_okay=False), default=None,
              help="selfdrive YAML config or a Hiwonder lab_config.yaml.")
@click.option("--max-frames", type=click.IntRange(min=1), default=None, help="Stop after this many frames.")
@click.option("--fps", type=click.FloatRange(min=0.1), default=None,
              help="Frame rate for an image folder without timestamps.")
@click.option("--video/--no-video", default=True, show_default=True, help="Write annotated.mp4.")
@click.option("--detector", "detector_spec", default=None,
              help="An ONNX model (YOLOv5 or YOLOv8 export), or 'none'. Default: the shipped model.")
@view_option
@handles_errors
def replay(
    clip: str, out_dir: str, config_path: str | None, max_frames: int | None, fps: float | None, video: bool,
    detector_spec: str | None, view: str | None,
) -> None:
    """Drive a recorded CLIP (a video file or a folder of images) through the pipeline.

    Writes OUT/telemetry.jsonl (one JSON object per frame), OUT/annotated.mp4 and
    OUT/summary.png (steering, speed, modes and detections over time). The commands go to
    a dry-run chassis.
    """
    from selfdrive.app import run_loop
    from selfdrive.cli_tools import live_view
    from selfdrive.config import load_config
    from selfdrive.control.driver import Driver
    from selfdrive.io.chassis import NullChassis
    from selfdrive.io.registry import open_source
    from selfdrive.io.sinks import AnnotatedVideoSink, TelemetryWriter, VideoWriter
    from selfdrive.plots import read_telemetry, summary_png

    cfg = load_config(config_path)
    driver = Driver(cfg)
    if not Path(clip).exists():
        raise SourceError(f"Clip '{clip}' does not exist. Give a video file or a folder of images.")
    detector = _open_detector(detector_spec, cfg)
    opts = {"fps": fps} if fps is not None else {}
    out = Path(out_dir)
    with open_source(clip, **opts) as source, NullChassis() as chassis:
        out.mkdir(parents=True, exist_ok=True)
        src_fps = getattr(source, "fps", None) or 30.0
        total = _frame_total(source)
        if max_frames is not None and total is not None:
            total = min(total, max_frames)
        with TelemetryWriter(out / "telemetry.jsonl") as tel, VideoWriter(out / "annotated.mp4", fps=src_fps) as vw:
            sinks: list[Any] = [tel]
            if video:
                sinks.append(AnnotatedVideoSink(vw, cfg.steering.setpoint_frac))
            with live_view(view, cfg) as viewer, click.progressbar(
                length=total or 0, label="replay", file=sys.stderr, show_pos=True
            ) as bar:
                sinks.append(lambda rec: bar.update(1))
                if viewer is not None:
                    sinks.append(viewer.sink)
                summary = run_loop(source, chassis, driver, detector=detector, sinks=sinks, max_frames=max_frames,
                                   controls=viewer.controls if viewer is not None else None,
                                   pace=viewer is not None)  # someone is watching: at the clip's rate
    (out / "summary.json").write_text(json.dumps(summary.as_dict(), indent=2) + "\n")
    summary_png(read_telemetry(out / "telemetry.jsonl"), out / "summary.png", title=f"replay {Path(clip).name}")
    _print_summary(summary, out)


def _print_summary(summary: Any, out: Path | None) -> None:
    click.echo(
        f"{summary.frames} frames, {summary.sim_or_clip_s:.1f} s of clip in {summary.wall_s:.1f} s "
        f"({summary.fps:.0f} fps); latency p50 {summary.latency_ms_p50:.2f} ms, p95 {summary.latency_ms_p95:.2f} ms"
    )
    if summary.transitions:
        modes = " -> ".join([summary.transitions[0].from_mode.value] + [t.to_mode.value for t in summary.transitions])
        click.echo(f"modes: {modes}")
    else:
        click.echo(f"mode: {summary.final_mode} throughout")
    if out is not None:
        click.echo(f"wrote {out}/")


def _open_detector(spec: str | None, cfg: Any, providers: str | None = None) -> Any:
    """``none`` -> no detector; a path -> that ONNX model; default -> the shipped model if any."""
    if spec is not None and spec.lower() == "none":
        return None
    try:
        from selfdrive.io import onnx as onnx_io
    except ImportError:  # pragma: no cover - onnxruntime is a hard dependency
        return None
    path = spec or cfg.detector.model
    if path is None:
        shipped = getattr(onnx_io, "SHIPPED_MODEL_PATH", None)
        if shipped is None or not Path(shipped).exists():
            click.echo("note: no sign model is shipped yet; driving with lane keeping only.", err=True)
            return None
        path = str(shipped)
    conf = {name: cfg.signs.confidence.of(name) for name in CLASS_NAMES}
    return onnx_io.OnnxDetector(path, conf=conf, iou=cfg.detector.iou, providers=providers)


@main.command()
@click.option("--source", "source_uri", required=True,
              help="Camera (/dev/video0 or an index), video file, image folder, ros:/topic or a bag.")
@click.option("--chassis", "chassis_uri", default="none", show_default=True,
              help="serial[:DEVICE][?baud=N&protocol=rrc|text], ros[:TOPIC] or none (dry run).")
@click.option("--config", "config_path", type=click.Path(dir_okay=False), default=None,
              help="selfdrive YAML config or a Hiwonder lab_config.yaml.")
@click.option("--detector", "detector_spec", default=None,
              help="An ONNX model (YOLOv5 or YOLOv8 export), or 'none'. Default: the shipped model.")
@click.option("--duration", "duration_s", type=click.FloatRange(min=0.0, min_open=True), default=None,
              help="Stop after this many seconds.")
@click.option("--max-frames", type=click.IntRange(min=1), default=None, help="Stop after this many frames.")
@click.option("--record", "record_dir", type=click.Path(file_okay=False), default=None,
              help="Save raw frames with timestamps and telemetry here (replay them with 'selfdrive replay DIR').")
@click.option("--size", "size", default=None,
              help="Frame size WxH, e.g. 640x480: asked of a camera, checked on any other source.")
@click.option("--fps", type=click.FloatRange(min=0.1), default=None, help="Camera frame rate.")
@click.option("--topic", default=None, help="Image topic inside a rosbag (a live topic goes in ros:/TOPIC).")
@view_option
@handles_errors
def run(
    source_uri: str,
    chassis_uri: str,
    config_path: str | None,
    detector_spec: str | None,
    duration_s: float | None,
    max_frames: int | None,
    record_dir: str | None,
    size: str | None,
    fps: float | None,
    topic: str | None,
    view: str | None,
) -> None:
    """Drive a robot live from a camera, a ROS topic or a recording.

    The newest frame always wins, the detector runs in its own thread, and a watchdog
    stops the robot if commands go stale. Ctrl+C or SIGTERM stop the robot and exit.
    """
    import signal
    import threading

    from selfdrive.app import run_live
    from selfdrive.config import load_config
    from selfdrive.control.driver import Driver
    from selfdrive.control.kinematics import twist_to_board_rps
    from selfdrive.io.registry import open_chassis, open_source
    from selfdrive.io.sinks import FrameRecorder, TelemetryWriter

    cfg = load_config(config_path)
    driver = Driver(cfg)
    src_opts: dict[str, Any] = {}
    is_camera = source_uri.isdigit() or source_uri.startswith(("/dev/video", "camera:"))
    is_ros = source_uri.startswith("ros:")
    if size is not None:
        try:
            w, h = (int(v) for v in size.lower().split("x"))
        except ValueError:
            raise click.BadParameter(f"size '{size}' is not WxH, e.g. 640x480", param_hint="--size") from None
        # a camera is asked for the size; any other source is checked against it
        src_opts.update(width=w, height=h) if is_camera else src_opts.update(expect_size=(w, h))
    if fps is not None:
        if not is_camera:
            raise click.BadParameter("only a camera takes a frame rate", param_hint="--fps")
        src_opts["fps"] = fps
    if topic is not None:
        if is_ros:
            raise click.BadParameter("give the topic in the URI, e.g. ros:/usb_cam/image_raw", param_hint="--topic")
        src_opts["topic"] = topic
    chassis_opts: dict[str, Any] = {}
    if chassis_uri.split(":", 1)[0].split("?", 1)[0] == "serial" and "protocol=text" not in chassis_uri:
        import functools

        chassis_opts["twist_to_rps"] = functools.partial(twist_to_board_rps, cfg=cfg.chassis)
    is_sim = source_uri == "sim" or source_uri.startswith("sim:")
    if detector_spec == "oracle" and not is_sim:
        raise SourceError("The oracle detector needs the simulator: use --source sim (or sim:SCENARIO).")
    detector = None if detector_spec == "oracle" else _open_detector(detector_spec, cfg)
    stop = threading.Event()

    def on_signal(signum: int, _frame: Any) -> None:
        stop.set()

    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        with open_chassis(chassis_uri, **chassis_opts) as chassis, open_source(source_uri, **src_opts) as source:
            sinks: list[Any] = []
            if is_sim:
                from selfdrive.sim.oracle import OracleNoise
                from selfdrive.sim.runner import SimOracle, SimSession

                if isinstance(source, SimSession):
                    sinks.append(source.observe)  # the scenario's end (parked) needs the mode
                    if detector_spec in (None, "oracle"):
                        detector = SimOracle(source, OracleNoise(), source.scenario.oracle.max_range_m, 0.95)
            recorder = telemetry = None
            if record_dir is not None:
                recorder = FrameRecorder(record_dir)
                telemetry = TelemetryWriter(Path(record_dir) / "telemetry.jsonl")
                sinks += [recorder, telemetry]
            try:
                from selfdrive.cli_tools import live_view
                from selfdrive.io.sources import CameraSource

                live = isinstance(source, CameraSource) or source_uri.startswith("ros:")
                with live_view(view, cfg) as viewer:
                    if viewer is not None:
                        sinks.append(viewer.sink)
                    summary = run_live(source, chassis, driver, detector=detector, sinks=sinks,
                                       max_frames=max_frames, duration_s=duration_s, stop=stop, pace=not live,
                                       controls=viewer.controls if viewer is not None else None)
            finally:
                if recorder is not None:
                    recorder.close()
                if telemetry is not None:
                    telemetry.close()
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    _print_summary(summary, Path(record_dir) if record_dir else None)
    click.echo(f"stopped: {summary.stopped_by}")


def _sim_detector(spec: str, cfg: Any) -> Any:
    """``oracle`` -> the simulator's ground truth; ``onnx`` -> the shipped model; else a model path."""
    if spec == "oracle":
        return "oracle"
    if spec == "onnx":
        det = _open_detector(None, cfg)
        if det is None:
            raise SourceError("No sign model is shipped yet; use --detector oracle or give a model path.")
        return det
    if not Path(spec).exists():
        raise SourceError(f"Detector '{spec}' is neither oracle, onnx nor an existing model file.")
    return _open_detector(spec, cfg)


def _run_one_scenario(name: str, detector_spec: str, out: Path, seed: int, video: bool,
                      config_path: str | None, quiet: bool = False, viewer: Any = None) -> Any:
    from selfdrive.config import load_config
    from selfdrive.plots import TelemetryCollector, summary_png
    from selfdrive.sim.report import write_outputs
    from selfdrive.sim.runner import run_scenario
    from selfdrive.sim.scenario import load_scenario
    from selfdrive.sim.video import SimVideoSink

    scenario = load_scenario(name)
    base = load_config(config_path) if config_path else None
    cfg = scenario.build_config(base)
    detector = _sim_detector(detector_spec, cfg)
    out.mkdir(parents=True, exist_ok=True)
    total = int(scenario.time_limit_s * scenario.fps)
    video_sink: list[Any] = []

    def hook(session: Any) -> list[Any]:
        if video:
            video_sink.append(SimVideoSink(session, out / "run.mp4", cfg.steering.setpoint_frac))
        return list(video_sink)

    label = f"sim {scenario.name}"
    collector = TelemetryCollector()
    with click.progressbar(length=total, label=label, file=sys.stderr, show_percent=False,
                           show_pos=False, hidden=quiet) as bar:
        sinks: list[Any] = [lambda rec: bar.update(1), collector]
        if viewer is not None:
            sinks.append(viewer.sink)
        report, session = run_scenario(scenario, seed=seed, detector=detector, config=cfg, sinks=sinks,
                                       session_hook=hook, controls=viewer.controls if viewer else None,
                                       pace=viewer is not None)  # someone is watching: real time
    for v in video_sink:
        v.close()
    write_outputs(report, session, out)
    summary_png(collector.records, out / "summary.png", title=f"sim {scenario.name}")
    return report


@main.command()
@click.option("--scenario", "scenario_name", default="full-mission", show_default=True,
              help="A built-in scenario name or a scenario YAML file.")
@click.option("--all", "run_all", is_flag=True, help="Run every built-in scenario and print a table.")
@click.option("--list", "list_only", is_flag=True, help="List the built-in scenarios and exit.")
@click.option("--detector", "detector_spec", default="onnx", show_default=True,
              help="onnx (the shipped sign model), oracle (the simulator's ground truth) or a model path.")
@click.option("--out", "out_dir", type=click.Path(file_okay=False), default="selfdrive-sim", show_default=True,
              help="Folder for report.json, run.mp4 and trajectory.png.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of every random choice.")
@click.option("--video/--no-video", default=True, show_default=True, help="Write run.mp4.")
@click.option("--config", "config_path", type=click.Path(dir_okay=False), default=None,
              help="A selfdrive config to drive with (the scenario's own settings still apply).")
@view_option
@handles_errors
def sim(scenario_name: str, run_all: bool, list_only: bool, detector_spec: str, out_dir: str, seed: int,
        video: bool, config_path: str | None, view: str | None) -> None:
    """Drive a mission in the built-in simulator and report how well it went.

    Writes OUT/report.json, OUT/run.mp4 (camera view beside the map), OUT/trajectory.png and
    OUT/summary.png (steering, speed, modes and detections over time).
    With --all, every built-in scenario runs into OUT/<scenario>/ and the command fails if any
    scenario fails.
    """
    from selfdrive.sim.scenario import builtin_scenarios, load_scenario

    if list_only:
        for name in builtin_scenarios():
            click.echo(f"{name:28s} {load_scenario(name).description.strip().splitlines()[0][:70]}")
        return
    from selfdrive.cli_tools import live_view
    from selfdrive.config import load_config

    out = Path(out_dir)
    with live_view(view, load_config(config_path)) as viewer:
        _sim(scenario_name, run_all, detector_spec, out, seed, video, config_path, viewer)


def _sim(scenario_name: str, run_all: bool, detector_spec: str, out: Path, seed: int, video: bool,
         config_path: str | None, viewer: Any) -> None:
    from selfdrive.sim.report import summary_lines, table
    from selfdrive.sim.scenario import builtin_scenarios

    if run_all:
        reports = []
        for name in builtin_scenarios():
            reports.append(_run_one_scenario(name, detector_spec, out / name, seed, video, config_path,
                                             viewer=viewer))
        click.echo(table(reports))
        failed = [r.scenario for r in reports if not r.success]
        if failed:
            click.echo(f"{len(failed)} of {len(reports)} scenarios failed: {', '.join(failed)}", err=True)
            sys.exit(1)
        click.echo(f"all {len(reports)} scenarios succeeded; reports in {out}/")
        return
    report = _run_one_scenario(scenario_name, detector_spec, out, seed, video, config_path, viewer=viewer)
    for line in summary_lines(report):
        click.echo(line)
    click.echo(f"wrote {out}/report.json" + (", run.mp4" if video else "") + ", trajectory.png, summary.png")
    if not report.success:
        sys.exit(1)


@main.command()
@click.argument("inputs", nargs=-1, required=True)
@click.option("--model", "model_path", default=None,
              help="An ONNX model (YOLOv5 or YOLOv8 export). Default: the shipped one.")
@click.option("--conf", type=click.FloatRange(0.0, 1.0), default=0.5, show_default=True,
              help="Smallest score to report.")
@click.option("--iou", type=click.FloatRange(0.0, 1.0), default=0.4, show_default=True, help="NMS IoU per class.")
@click.option("--providers", default=None, help="onnxruntime providers, e.g. cuda,cpu (default cpu).")
@click.option("--out", "out_dir", type=click.Path(file_okay=False), default=None,
              help="Write annotated images here.")
@handles_errors
def detect(inputs: tuple[str, ...], model_path: str | None, conf: float, iou: float, providers: str | None,
           out_dir: str | None) -> None:
    """Run the sign detector on images, folders of images or videos.

    Prints one JSON line per detection: source, frame, class_name, score, box [x1, y1, x2, y2]
    in the image's pixels. With --out, writes each image annotated.
    """
    import cv2

    from selfdrive.annotate import annotate
    from selfdrive.io import onnx as onnx_io

    path = model_path or str(onnx_io.SHIPPED_MODEL_PATH)
    detector = onnx_io.OnnxDetector(path, conf=conf, iou=iou, providers=providers)
    out = Path(out_dir) if out_dir else None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    for item in inputs:
        p = Path(item)
        if not p.exists():
            raise SourceError(f"Input '{item}' does not exist; give images, folders of images or videos.")
        single = p.is_file() and p.suffix.lower() in (".png", ".jpg", ".jpeg", ".bmp")
        for index, image in _images_of(p, single):
            dets = detector.detect(image)
            for d in dets:
                click.echo(json.dumps({"source": item, "frame": index, **d.as_dict()}))
            if out is not None:
                name = f"{p.stem}.jpg" if single else f"{p.stem}_{index:06d}.jpg"
                cv2.imwrite(str(out / name), annotate(image, detections=dets))


def _images_of(p: Path, single: bool) -> Any:
    """(frame index, BGR image) of one image file, or streamed from a folder or video."""
    import cv2

    from selfdrive.io.registry import open_source

    if single:
        image = cv2.imread(str(p), cv2.IMREAD_COLOR)
        if image is None:
            raise SourceError(f"Image '{p}' cannot be read; is it an image file?")
        yield 0, image
        return
    with open_source(str(p)) as source:
        for f in source:
            yield f.index, f.image


def _register_tools() -> None:
    # calibrate and bench live in their own module; they share this group's error handling
    from selfdrive.cli_tools import bench, calibrate

    main.add_command(calibrate)
    main.add_command(bench)


_register_tools()


if __name__ == "__main__":  # pragma: no cover
    main()
