"""Recorded ROS bags (rosbag1 files and rosbag2 folders) written here with rosbags' writers."""

from __future__ import annotations

import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pytest
from ros_helpers import expected_rgb, skip_or_fail

from selfdrive.errors import SourceError
from selfdrive.io.bag import BagSource, is_bag_path
from selfdrive.io.registry import open_source

try:
    from rosbags.rosbag1 import Writer as Writer1
    from rosbags.rosbag2 import Writer as Writer2
    from rosbags.typesys import Stores, get_typestore
except ImportError:
    skip_or_fail("rosbags not installed: pip install rosbags")

IMAGE = "sensor_msgs/msg/Image"
COMPRESSED = "sensor_msgs/msg/CompressedImage"
STRING = "std_msgs/msg/String"
W, H = 16, 12


@dataclass(frozen=True)
class Record:
    """One message to write: its topic, the bag's time in ns, and what it carries."""

    topic: str
    bag_ns: int
    k: int = 0  # image number: pixels are expected_rgb(k)
    stamp_s: float = 0.0  # header stamp; 0 = unstamped
    encoding: str = "rgb8"  # rgb8, bgr8, mono8, png (a CompressedImage) or text (a String)


def _msgtype(record: Record) -> str:
    return {"png": COMPRESSED, "text": STRING}.get(record.encoding, IMAGE)


def _message(store, record: Record, ros1: bool):  # noqa: ANN001, ANN202
    types = store.types
    if record.encoding == "text":
        return types[STRING](data=f"message {record.k}")
    sec = int(record.stamp_s)
    stamp = types["builtin_interfaces/msg/Time"](
        sec=sec, nanosec=round((record.stamp_s - sec) * 1e9)
    )
    header_fields = {"seq": record.k} if ros1 else {}
    header = types["std_msgs/msg/Header"](**header_fields, stamp=stamp, frame_id="camera")
    rgb = expected_rgb(record.k, W, H)
    if record.encoding == "png":
        data = cv2.imencode(".png", rgb[..., ::-1])[1].ravel()
        return types[COMPRESSED](header=header, format="png", data=data)
    if record.encoding == "mono8":
        pixels, step = rgb[..., 0], W
    else:
        pixels, step = (rgb if record.encoding == "rgb8" else rgb[..., ::-1]), W * 3
    return types[IMAGE](
        header=header,
        height=H,
        width=W,
        encoding=record.encoding,
        is_bigendian=0,
        step=step,
        data=np.ascontiguousarray(pixels).ravel(),
    )


def write_bag(folder: Path, version: int, records: list[Record]) -> Path:
    """Write ``records`` as a rosbag1 file (version 1) or a rosbag2 folder (version 2)."""
    ros1 = version == 1
    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    path = folder / ("recording.bag" if ros1 else "recording")
    writer = Writer1(path) if ros1 else Writer2(path, version=9)
    with writer:
        connections = {}
        for record in records:
            key = (record.topic, _msgtype(record))
            if key not in connections:
                connections[key] = writer.add_connection(*key, typestore=store)
            msg = _message(store, record, ros1)
            data = store.serialize_ros1(msg, key[1]) if ros1 else store.serialize_cdr(msg, key[1])
            writer.write(connections[key], record.bag_ns, data)
    return path


def _frames(source) -> list:  # noqa: ANN001
    with source:
        return list(source)


# three camera images written out of time order, with a text topic between them
CAMERA = [
    Record("/cam", 2_000_000_000, k=1, stamp_s=1700000000.5),
    Record("/log", 2_500_000_000, encoding="text"),
    Record("/cam", 1_000_000_000, k=0, stamp_s=1700000000.25),
    Record("/cam", 3_000_000_000, k=2, stamp_s=1700000000.75),
]


@pytest.mark.parametrize("version", [1, 2])
@pytest.mark.parametrize(
    "opener",
    [
        BagSource,
        lambda path: open_source(str(path)),
        lambda path: open_source(f"rosbag:{path}"),
        lambda path: open_source(f"file:{path}"),
        lambda path: open_source(f"rosbag:{path}?topic=/cam"),
    ],
    ids=["BagSource", "path", "rosbag-uri", "file-uri", "topic-option"],
)
def test_a_bag_plays_its_images_in_time_order_as_bgr_with_header_stamps(
    tmp_path: Path, version: int, opener
) -> None:  # noqa: ANN001
    path = write_bag(tmp_path, version, CAMERA)
    source = opener(path)
    assert isinstance(source, BagSource) and (source.topic, len(source)) == ("/cam", 3)
    frames = _frames(source)
    assert [f.index for f in frames] == [0, 1, 2]
    assert [f.t_s for f in frames] == pytest.approx([1700000000.25, 1700000000.5, 1700000000.75])
    for k, frame in enumerate(frames):
        np.testing.assert_array_equal(frame.image, expected_rgb(k, W, H)[..., ::-1])


@pytest.mark.parametrize("version", [1, 2])
@pytest.mark.parametrize("encoding", ["bgr8", "png"])
def test_bgr8_and_compressed_images_read_the_same_pixels(
    tmp_path: Path, version: int, encoding: str
) -> None:
    path = write_bag(tmp_path, version, [Record("/cam/x", 5, k=7, encoding=encoding)])
    (frame,) = _frames(BagSource(path))
    np.testing.assert_array_equal(frame.image, expected_rgb(7, W, H)[..., ::-1])


@pytest.mark.parametrize("version", [1, 2])
def test_an_unstamped_image_gets_the_time_the_bag_recorded(tmp_path: Path, version: int) -> None:
    path = write_bag(tmp_path, version, [Record("/cam", 1_234_500_000_000)])
    (frame,) = _frames(BagSource(path))
    assert frame.t_s == pytest.approx(1234.5)


@pytest.mark.parametrize("version", [1, 2])
def test_a_topic_picks_one_of_several_image_topics(tmp_path: Path, version: int) -> None:
    records = [Record("/left", 1, k=1), Record("/right", 2, k=2), Record("/right", 3, k=3)]
    path = write_bag(tmp_path, version, records)
    frames = _frames(BagSource(path, topic="/right"))
    assert [round(float(f.image[0, 0, 0])) for f in frames] == [253, 252]  # blue = 255 - k


@pytest.mark.parametrize(
    ("records", "topic", "message"),
    [
        (
            [Record("/left", 1), Record("/right", 2)],
            None,
            "has 2 image topics \\(/left, /right\\); choose one with topic=",
        ),
        ([Record("/log", 1, encoding="text")], None, "has no sensor_msgs/Image or Compressed"),
        ([Record("/cam", 1)], "/depth", "has no topic '/depth'; its image topics: /cam"),
        (
            [Record("/cam", 1), Record("/log", 2, encoding="text")],
            "/log",
            "Topic '/log' .* carries std_msgs/msg/String, not images; its image topics: /cam",
        ),
    ],
)
@pytest.mark.parametrize("version", [1, 2])
def test_a_topic_that_is_missing_or_ambiguous_is_an_error(
    tmp_path: Path, version: int, records: list[Record], topic: str | None, message: str
) -> None:
    path = write_bag(tmp_path, version, records)
    with pytest.raises(SourceError, match=message):
        BagSource(path, topic=topic)


@pytest.mark.parametrize("version", [1, 2])
@pytest.mark.parametrize(
    ("kwargs", "encoding", "message"),
    [
        ({}, "mono8", "image 0 of topic '/cam' in '.*' has encoding 'mono8'"),
        ({"expect_size": (640, 480)}, "rgb8", "is 16x12 px but 640x480 px was expected"),
    ],
)
def test_an_image_that_is_not_the_expected_colour_frame_is_refused(
    tmp_path: Path, version: int, kwargs: dict, encoding: str, message: str
) -> None:
    path = write_bag(tmp_path, version, [Record("/cam", 1, encoding=encoding)])
    with BagSource(path, **kwargs) as source, pytest.raises(SourceError, match=message):
        source.read()


def test_a_closed_bag_reads_nothing(tmp_path: Path) -> None:
    source = BagSource(write_bag(tmp_path, 1, CAMERA))
    source.close()
    source.close()
    assert source.read() is None


def test_missing_and_damaged_bags_are_errors(tmp_path: Path) -> None:
    garbage = tmp_path / "garbage.bag"
    garbage.write_bytes(b"#ROSBAG V2.0\nnot really a bag")
    folder = tmp_path / "broken"
    folder.mkdir()
    (folder / "metadata.yaml").write_text("rosbag2_bagfile_information: [unclosed\n")
    plain = tmp_path / "plain"
    plain.mkdir()
    cases = [
        (tmp_path / "missing.bag", "ROS bag '.*missing.bag' does not exist; check the path"),
        (garbage, "Could not read ROS bag '.*garbage.bag': .* not damaged"),
        (folder, "Could not read ROS bag '.*broken': .* not damaged"),
        (plain, "'.*plain' is not a ROS bag: a rosbag1 recording is a .bag file"),
    ]
    for path, message in cases:
        with pytest.raises(SourceError, match=message):
            BagSource(path)


@pytest.mark.parametrize(
    ("uri", "message"),
    [
        ("rosbag:", "Source 'rosbag:' names no bag; give one, as in rosbag:run.bag"),
        ("rosbag:nowhere.bag", "ROS bag 'nowhere.bag' does not exist"),
        ("rosbag:x.bag?fps=3", "Unknown option 'fps' for 'rosbag:x.bag\\?fps=3'; known options: "),
    ],
)
def test_bad_rosbag_uris_are_errors(uri: str, message: str) -> None:
    with pytest.raises(SourceError, match=message):
        open_source(uri)


def test_bags_are_recognised_by_their_shape(tmp_path: Path) -> None:
    rosbag1 = write_bag(tmp_path, 1, [Record("/cam", 1)])
    rosbag2 = write_bag(tmp_path, 2, [Record("/cam", 1)])
    video = tmp_path / "clip.mp4"
    video.write_bytes(b"")
    assert (is_bag_path(rosbag1), is_bag_path(rosbag2)) == (True, True)
    assert (is_bag_path(video), is_bag_path(tmp_path), is_bag_path(tmp_path / "x.bag")) == (
        False,
        False,
        False,
    )


_WITHOUT_ROSBAGS = """
import sys
class NoRosbags:
    def find_spec(self, name, path=None, target=None):
        if name == "rosbags" or name.startswith("rosbags."):
            raise ModuleNotFoundError(f"No module named {name!r}")
        return None
sys.meta_path.insert(0, NoRosbags())
from selfdrive.errors import SourceError
from selfdrive.io.registry import open_source
try:
    open_source(sys.argv[1])
except SourceError as err:
    print(err)
"""


def test_without_rosbags_a_bag_fails_with_one_install_line(tmp_path: Path) -> None:
    bag = tmp_path / "run.bag"
    bag.write_bytes(b"#ROSBAG V2.0\n")
    result = subprocess.run(
        [sys.executable, "-c", _WITHOUT_ROSBAGS, str(bag)],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.splitlines() == [
        "Python package 'rosbags' is not installed (No module named 'rosbags'), and reading a "
        "ROS bag needs it; install it with: pip install rosbags"
    ]
