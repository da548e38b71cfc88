"""The CLI end to end with click's CliRunner on real files written with OpenCV."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from selfdrive.cli import main

YELLOW_BGR = (0, 180, 255)


def line_frame(x_bottom_px: int, w: int = 640, h: int = 480) -> np.ndarray:
    img = np.full((h, w, 3), 45, np.uint8)
    cv2.line(img, (x_bottom_px, h), (x_bottom_px + w // 16, int(h * 0.6)), YELLOW_BGR, max(4, w // 50))
    return img


@pytest.fixture()
def clip(tmp_path):
    path = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 20.0, (640, 480))
    assert writer.isOpened()
    for i in range(12):
        writer.write(line_frame(60 + 4 * i))
    writer.release()
    return path


def test_help_lists_every_command():
    result = CliRunner().invoke(main, ["--help"])
    assert result.exit_code == 0
    for name in ("run", "replay", "sim", "detect", "calibrate", "bench"):
        assert f"  {name} " in result.output


def test_replay_writes_telemetry_and_annotated_video(clip, tmp_path):
    out = tmp_path / "out"
    result = CliRunner().invoke(main, ["replay", str(clip), "--out", str(out)])
    assert result.exit_code == 0, result.output
    lines = (out / "telemetry.jsonl").read_text().splitlines()
    assert len(lines) == 12
    rec = json.loads(lines[5])
    assert rec["frame"] == 5
    assert rec["t_s"] == pytest.approx(5 / 20.0, abs=1e-3)
    assert set(rec["lane"]) >= {"found", "x_px", "angle_deg"}
    assert rec["lane"]["found"] is True
    assert rec["detections"] == []
    assert rec["mode"] == "lane"
    assert set(rec["cmd"]) == {"vx", "vy", "wz"}
    assert rec["cmd"]["vx"] == pytest.approx(0.15)
    cap = cv2.VideoCapture(str(out / "annotated.mp4"))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 12
    ok, img = cap.read()
    cap.release()
    assert ok and img.shape == (480, 640, 3)
    assert "12 frames" in result.output


def test_replay_of_an_image_folder_steers_towards_the_line(tmp_path):
    folder = tmp_path / "frames"
    folder.mkdir()
    for i in range(5):
        # the line far right of the setpoint (80 px): the robot must turn right
        cv2.imwrite(str(folder / f"f{i:03d}.png"), line_frame(150))
    out = tmp_path / "out"
    result = CliRunner().invoke(main, ["replay", str(folder), "--out", str(out), "--no-video"])
    assert result.exit_code == 0, result.output
    recs = [json.loads(x) for x in (out / "telemetry.jsonl").read_text().splitlines()]
    assert len(recs) == 5
    assert all(r["cmd"]["wz"] < 0 for r in recs)
    assert not (out / "annotated.mp4").exists()


def test_replay_max_frames_stops_early(clip, tmp_path):
    out = tmp_path / "out"
    result = CliRunner().invoke(main, ["replay", str(clip), "--out", str(out), "--max-frames", "3"])
    assert result.exit_code == 0, result.output
    assert len((out / "telemetry.jsonl").read_text().splitlines()) == 3


@pytest.mark.parametrize(
    "make_args, message",
    [
        (lambda p, c: ["replay", str(p / "nope.mp4"), "--out", str(p / "o")], "does not exist"),
        (lambda p, c: ["replay", str(c), "--out", str(p / "o"), "--config", str(p / "missing.yaml")], "does not exist"),
    ],
)
def test_replay_bad_input_prints_one_line_and_exits_2(tmp_path, clip, make_args, message):
    result = CliRunner().invoke(main, make_args(tmp_path, clip))
    assert result.exit_code == 2
    err = result.stderr if hasattr(result, "stderr") else result.output
    assert message in err
    assert "Traceback" not in result.output
    assert len(err.strip().splitlines()) == 1


@pytest.mark.parametrize(
    "yaml_text, message",
    [
        ("lane: [1, 2\n", "not valid YAML"),
        ("lane:\n  colour: yellow\n", "unknown key 'lane.colour'"),
        ("steering:\n  kp: fast\n", "steering.kp"),
        ("steering:\n  wz_limit_radps: -1\n", "steering.wz_limit_radps"),
    ],
)
def test_replay_bad_config_names_the_key(tmp_path, clip, yaml_text, message):
    cfg = tmp_path / "bad.yaml"
    cfg.write_text(yaml_text)
    result = CliRunner().invoke(main, ["replay", str(clip), "--out", str(tmp_path / "o"), "--config", str(cfg)])
    assert result.exit_code == 2
    assert message in result.stderr
    assert str(cfg) in result.stderr
    assert not (tmp_path / "o").exists()


def test_replay_of_an_unreadable_clip_exits_2(tmp_path):
    bad = tmp_path / "broken.mp4"
    bad.write_bytes(b"this is not a video")
    result = CliRunner().invoke(main, ["replay", str(bad), "--out", str(tmp_path / "o")])
    assert result.exit_code == 2
    assert "Error:" in result.stderr
    assert "Traceback" not in result.output


def test_a_paced_run_holds_each_frame_until_its_time(clip):
    """run_loop's pace: with a clock that only moves when the loop sleeps, the loop sleeps
    exactly until each frame's time (12 frames at 20 fps: the last is due at 0.55 s)."""
    from selfdrive.app import run_loop
    from selfdrive.control.driver import Driver
    from selfdrive.io.chassis import NullChassis
    from selfdrive.io.registry import open_source

    now = [0.0]
    sleeps: list[float] = []

    def sleep(s: float) -> None:
        sleeps.append(s)
        now[0] += s

    with open_source(str(clip)) as source, NullChassis() as chassis:
        summary = run_loop(source, chassis, Driver(), pace=True, clock=lambda: now[0], sleep=sleep)
    assert summary.frames == 12
    assert len(sleeps) == 11  # every frame after the first waited for its turn
    assert sum(sleeps) == pytest.approx(11 / 20.0, abs=1e-3)


def test_a_bad_view_host_is_one_line_and_exit_2(clip, tmp_path):
    result = CliRunner().invoke(main, ["replay", str(clip), "--out", str(tmp_path / "o"), "--view", "0",
                                       "--view-host", "not a host"])
    assert result.exit_code == 2
    assert "Error: View host 'not a host' is not a host name" in result.stderr
    assert "Traceback" not in result.output


@pytest.mark.parametrize(
    "args, message",
    [(["--fps", "30"], "Unknown option 'fps' for 'sim:parking'; known options: seed"),
     (["--topic", "/x"], "Unknown option 'topic' for 'sim:parking'"),
     (["--chassis", "none", "--detector", "oracle", "--source", "CLIP"], "The oracle detector needs the simulator")],
)
def test_run_says_which_options_a_source_does_not_take(clip, args, message):
    args = [str(clip) if a == "CLIP" else a for a in args]
    if "--source" not in args:
        args = ["--source", "sim:parking", "--chassis", "sim", *args]
    result = CliRunner().invoke(main, ["run", *args, "--max-frames", "2"])
    assert result.exit_code == 2, result.output
    assert message in result.stderr


@pytest.mark.parametrize("args", [["sim", "--no-video"], ["suite"], ["run", "--source", "frames", "--chassis", "none"]])
def test_detector_int8_says_in_one_line_that_none_is_shipped_and_why(args, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # no file called int8 here
    (tmp_path / "frames").mkdir()
    cv2.imwrite(str(tmp_path / "frames" / "0000.png"), np.zeros((480, 640, 3), np.uint8))
    result = CliRunner().invoke(main, [*args, "--detector", "int8"])
    assert result.exit_code == 2, result.output
    assert result.stderr.strip().splitlines() == [
        "Error: No int8 sign model is shipped: the int8 copy measured 3.4 ms a frame against the 1.5 ms target "
        "(docs/models.md); make one with 'python -m selfdrive.train.quantize' and give its path."
    ]
    assert "Traceback" not in result.output
