"""Serial chassis costs: RRC encoding and parsing, and a command's trip over a pseudo-terminal.

Run: python benchmarks/bench_serial.py  (prints medians; nothing is asserted)
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "io"))

from board_emulator import BoardEmulator, battery_frame, imu_frame  # noqa: E402

from selfdrive.io import rrc  # noqa: E402
from selfdrive.io.chassis import SerialChassis  # noqa: E402
from selfdrive.types import Twist  # noqa: E402


def median_us(fn, repeats: int = 7, number: int = 2000) -> float:
    runs = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(number):
            fn()
        runs.append((time.perf_counter() - start) / number * 1e6)
    return statistics.median(runs)


def encode(twist: Twist) -> bytes:
    speeds = rrc.mecanum_board_rps(twist)
    return rrc.encode_set_motors(dict(zip(rrc.MOTOR_IDS, speeds, strict=True)))


def main() -> None:
    twist = Twist(0.15, 0.0, -0.45)
    body = encode(twist)[2:-1]
    stream = (battery_frame(11_800) + imu_frame((0, 0, 1, 0, 0, 0)) + b"\x00\x13") * 100
    crc_us = median_us(lambda: rrc.crc8_maxim(body))
    print(f"crc8 over a {len(body)}-byte body:          {crc_us:8.2f} us")
    print(f"twist -> set-motors frame:          {median_us(lambda: encode(twist)):8.2f} us")
    feed_us = median_us(lambda: rrc.FrameParser().feed(stream), number=50)
    print(f"parse {len(stream)} bytes (200 packets):  {feed_us:8.1f} us")

    with BoardEmulator() as board, SerialChassis(board.port) as chassis:
        trips = []
        for i in range(300):
            start = time.perf_counter()
            chassis.send(twist)
            board.wait_for_setpoints(i + 1)
            trips.append((time.perf_counter() - start) * 1e6)
        trip_us = statistics.median(trips)
        print(f"send -> decoded by board over a pty: {trip_us:7.1f} us (median of 300)")


if __name__ == "__main__":
    main()
