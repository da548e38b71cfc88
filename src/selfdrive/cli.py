"""The ``selfdrive`` command: click commands only. They parse options, open adapters, call the app."""

from __future__ import annotations

import functools
import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import click

from selfdrive.errors import SelfdriveError, SourceError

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
            _fail(str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__)
        except KeyboardInterrupt:
            click.echo("Interrupted; the robot was sent a stop.", err=True)
            sys.exit(130)

    return wrapper


def _not_yet(name: str, issue: str) -> None:
    click.echo(f"Error: 'selfdrive {name}' is not available yet ({issue}).", err=True)
    sys.exit(1)


def _frame_total(source: Any) -> int | None:
    for attr in ("frame_count",):
        n = getattr(source, attr, None)
        if isinstance(n, int) and n > 0:
            return n
    try:
        n = len(source)
    except TypeError:
        return None
    return n if n > 0 else None


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="selfdrive")
def main() -> None:
    """Camera-based driving for small robots on a track mat: lane keeping, signs, lights, parking."""


@main.command()
@click.argument("clip")
@click.option("--out", "out_dir", required=True, type=click.Path(file_okay=False), help="Folder for telemetry.jsonl and annotated.mp4.")
@click.option("--config", "config_path", type=click.Path(dir_okay=False), default=None, help="selfdrive YAML config or a Hiwonder lab_config.yaml.")
@click.option("--max-frames", type=click.IntRange(min=1), default=None, help="Stop after this many frames.")
@click.option("--fps", type=click.FloatRange(min=0.1), default=None, help="Frame rate for an image folder without timestamps.")
@click.option("--video/--no-video", default=True, show_default=True, help="Write annotated.mp4.")
@handles_errors
def replay(clip: str, out_dir: str, config_path: str | None, max_frames: int | None, fps: float | None, video: bool) -> None:
    """Drive a recorded CLIP (a video file or a folder of images) through the pipeline.

    Writes OUT/telemetry.jsonl (one JSON object per frame) and OUT/annotated.mp4. The
    commands go to a dry-run chassis.
    """
    from selfdrive.app import run_loop
    from selfdrive.config import load_config
    from selfdrive.control.driver import Driver
    from selfdrive.io.chassis import NullChassis
    from selfdrive.io.registry import open_source
    from selfdrive.io.sinks import AnnotatedVideoSink, TelemetryWriter, VideoWriter

    cfg = load_config(config_path)
    driver = Driver(cfg)
    if not Path(clip).exists():
        raise SourceError(f"Clip '{clip}' does not exist. Give a video file or a folder of images.")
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
            with click.progressbar(length=total or 0, label="replay", file=sys.stderr, show_pos=True) as bar:
                sinks.append(lambda rec: bar.update(1))
                summary = run_loop(source, chassis, driver, sinks=sinks, max_frames=max_frames)
    (out / "summary.json").write_text(json.dumps(summary.as_dict(), indent=2) + "\n")
    _print_summary(summary, out)


def _print_summary(summary: Any, out: Path) -> None:
    click.echo(
        f"{summary.frames} frames, {summary.sim_or_clip_s:.1f} s of clip in {summary.wall_s:.1f} s "
        f"({summary.fps:.0f} fps); latency p50 {summary.latency_ms_p50:.2f} ms, p95 {summary.latency_ms_p95:.2f} ms"
    )
    if summary.transitions:
        modes = " -> ".join([summary.transitions[0].from_mode.value] + [t.to_mode.value for t in summary.transitions])
        click.echo(f"modes: {modes}")
    else:
        click.echo(f"mode: {summary.final_mode} throughout")
    click.echo(f"wrote {out}/")


@main.command(context_settings={"ignore_unknown_options": True, "allow_extra_args": True})
def run() -> None:
    """Drive a robot live from a camera, ROS topic or recording (not available yet)."""
    _not_yet("run", "the live robot IO issue")


@main.command(context_settings={"ignore_unknown_options": True, "allow_extra_args": True})
def sim() -> None:
    """Drive the whole mission in the built-in simulator (not available yet)."""
    _not_yet("sim", "the simulator issue")


@main.command(context_settings={"ignore_unknown_options": True, "allow_extra_args": True})
def detect() -> None:
    """Run the sign detector on images, folders or a video (not available yet)."""
    _not_yet("detect", "the sign detector issue")


@main.command(context_settings={"ignore_unknown_options": True, "allow_extra_args": True})
def calibrate() -> None:
    """Find LAB colour thresholds for the line (not available yet)."""
    _not_yet("calibrate", "the calibration issue")


@main.command(context_settings={"ignore_unknown_options": True, "allow_extra_args": True})
def bench() -> None:
    """Measure perception, detector and run-loop speed on this machine (not available yet)."""
    _not_yet("bench", "the benchmarks issue")


if __name__ == "__main__":  # pragma: no cover
    main()
