"""The Hiwonder RRC controller board protocol, as bytes in and bytes out (no serial port here).

Every frame, in both directions, is ``0xAA 0x55 | func | len | data[len] | crc8`` with the
CRC-8/MAXIM of ``func, len, data``. Multi-byte fields are little-endian. See REFERENCE.md section 2.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Mapping
from dataclasses import dataclass
from enum import IntEnum

from selfdrive.types import Twist

HEADER = b"\xaa\x55"
#: Largest payload a frame can carry (the length field is one byte).
MAX_DATA_LEN = 255
MOTOR_IDS = (1, 2, 3, 4)


class Func(IntEnum):
    """Function codes of the RRC board."""

    SYS = 0
    LED = 1
    BUZZER = 2
    MOTOR = 3
    PWM_SERVO = 4
    BUS_SERVO = 5
    KEY = 6
    IMU = 7
    GAMEPAD = 8
    SBUS = 9
    OLED = 10


_MAX_FUNC = max(Func)

# Motor sub-commands (first data byte of a MOTOR frame).
_MOTOR_SET_ONE = 0x00
_MOTOR_SET_MANY = 0x01
_MOTOR_STOP_ONE = 0x02
_MOTOR_STOP_MASK = 0x03

# SYS sub-code carrying the battery voltage.
_SYS_BATTERY = 0x04


def _make_crc8_table() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            # reflected polynomial: shift right, fold in 0x8C when a one falls out
            crc = (crc >> 1) ^ 0x8C if crc & 1 else crc >> 1
        table.append(crc)
    return tuple(table)


_CRC8_TABLE = _make_crc8_table()


def crc8_maxim(data: bytes | bytearray | memoryview) -> int:
    """CRC-8/MAXIM (reflected poly 0x8C, init 0, no final xor) of ``data``."""
    crc = 0
    table = _CRC8_TABLE
    for byte in bytes(data):
        crc = table[crc ^ byte]
    return crc


def encode_frame(func: int, data: bytes = b"") -> bytes:
    """One complete frame: header, ``func``, length, ``data`` and CRC."""
    if not 0 <= func <= _MAX_FUNC:
        raise ValueError(f"RRC function code {func} is unknown; use 0..{int(_MAX_FUNC)}.")
    if len(data) > MAX_DATA_LEN:
        raise ValueError(
            f"RRC frame payload is {len(data)} bytes; the board takes at most {MAX_DATA_LEN}."
        )
    body = bytes((func, len(data))) + bytes(data)
    return HEADER + body + bytes((crc8_maxim(body),))


def _check_motor_id(motor_id: int) -> None:
    if motor_id not in MOTOR_IDS:
        raise ValueError(f"Motor id {motor_id} is not on the board; use 1..4.")


def _check_rps(motor_id: int, rps: float) -> None:
    if not math.isfinite(rps):
        raise ValueError(f"Speed {rps!r} rev/s for motor {motor_id} is not a finite number.")


def encode_set_motors(rps_by_motor: Mapping[int, float]) -> bytes:
    """Set several motors at once: ``{motor_id (1..4): wheel revolutions per second}``.

    Motors are sent in increasing id order; ids go on the wire as 0..3.
    """
    if not rps_by_motor:
        raise ValueError("Set-motors needs at least one motor; got none.")
    data = bytearray((_MOTOR_SET_MANY, len(rps_by_motor)))
    for motor_id in sorted(rps_by_motor):
        rps = float(rps_by_motor[motor_id])
        _check_motor_id(motor_id)
        _check_rps(motor_id, rps)
        data += struct.pack("<Bf", motor_id - 1, rps)
    return encode_frame(Func.MOTOR, bytes(data))


def encode_set_motor(motor_id: int, rps: float) -> bytes:
    """Set one motor (sub-command 0x00) to ``rps`` wheel revolutions per second."""
    _check_motor_id(motor_id)
    _check_rps(motor_id, rps)
    return encode_frame(Func.MOTOR, struct.pack("<BBf", _MOTOR_SET_ONE, motor_id - 1, rps))


def encode_stop_motor(motor_id: int) -> bytes:
    """Stop one motor (sub-command 0x02)."""
    _check_motor_id(motor_id)
    return encode_frame(Func.MOTOR, bytes((_MOTOR_STOP_ONE, motor_id - 1)))


def encode_stop_motors(motor_ids: tuple[int, ...] = MOTOR_IDS) -> bytes:
    """Stop the given motors by bitmask (sub-command 0x03; bit 0 is motor 1)."""
    mask = 0
    for motor_id in motor_ids:
        _check_motor_id(motor_id)
        mask |= 1 << (motor_id - 1)
    return encode_frame(Func.MOTOR, bytes((_MOTOR_STOP_MASK, mask)))


def encode_zero_motors() -> bytes:
    """Set all four motors to 0 rev/s: the stop the firmware is known to obey."""
    return encode_set_motors(dict.fromkeys(MOTOR_IDS, 0.0))


def _u16(name: str, value: int) -> int:
    if not 0 <= value <= 0xFFFF:
        raise ValueError(f"{name} {value} does not fit the board's 16-bit field (0..65535).")
    return value


def encode_led(led_id: int, on_ms: int, off_ms: int, repeat: int) -> bytes:
    """Blink LED ``led_id``: ``on_ms`` on, ``off_ms`` off, ``repeat`` times."""
    if not 0 <= led_id <= 0xFF:
        raise ValueError(f"LED id {led_id} does not fit one byte (0..255).")
    return encode_frame(
        Func.LED,
        struct.pack(
            "<BHHH",
            led_id,
            _u16("LED on time (ms)", on_ms),
            _u16("LED off time (ms)", off_ms),
            _u16("LED repeat count", repeat),
        ),
    )


def encode_buzzer(freq_hz: int, on_ms: int, off_ms: int, repeat: int) -> bytes:
    """Beep at ``freq_hz``: ``on_ms`` on, ``off_ms`` off, ``repeat`` times."""
    return encode_frame(
        Func.BUZZER,
        struct.pack(
            "<HHHH",
            _u16("Buzzer frequency (Hz)", freq_hz),
            _u16("Buzzer on time (ms)", on_ms),
            _u16("Buzzer off time (ms)", off_ms),
            _u16("Buzzer repeat count", repeat),
        ),
    )


@dataclass(frozen=True, slots=True)
class Packet:
    """One frame that passed the CRC check: its function code and payload."""

    func: int
    data: bytes


@dataclass(frozen=True, slots=True)
class ImuSample:
    """Accelerations in g and angular rates in deg/s, in the board's axes."""

    ax_g: float
    ay_g: float
    az_g: float
    gx_dps: float
    gy_dps: float
    gz_dps: float

    def as_list(self) -> list[float]:
        return [self.ax_g, self.ay_g, self.az_g, self.gx_dps, self.gy_dps, self.gz_dps]


@dataclass(frozen=True, slots=True)
class KeyEvent:
    """A button on the board: its id and the board's event code (press, release, ...)."""

    key_id: int
    event: int


class FrameParser:
    """Turns a byte stream from the board into packets.

    ``feed()`` never raises. Frames with a bad CRC or an unknown function code are dropped and
    the parser resynchronises on the next ``0xAA 0x55``. Splitting the stream into chunks at any
    boundary yields the same packets.
    """

    def __init__(self) -> None:
        self._buf = bytearray()
        #: Frames dropped because their CRC did not match.
        self.bad_crc_count = 0
        #: Headers dropped because their function code is unknown.
        self.unknown_func_count = 0
        #: Bytes thrown away while looking for a header.
        self.skipped_byte_count = 0

    def feed(self, chunk: bytes | bytearray | memoryview) -> list[Packet]:
        buf = self._buf
        buf += chunk
        packets: list[Packet] = []
        while True:
            start = buf.find(HEADER)
            if start < 0:
                # keep a trailing 0xAA: it may be the first half of the next header
                keep = 1 if buf[-1:] == b"\xaa" else 0
                self.skipped_byte_count += len(buf) - keep
                del buf[: len(buf) - keep]
                break
            if start:
                self.skipped_byte_count += start
                del buf[:start]
            if len(buf) < 4:
                break
            func, length = buf[2], buf[3]
            if func > _MAX_FUNC:
                self.unknown_func_count += 1
                del buf[:1]  # rescan from the byte after this 0xAA
                continue
            end = 4 + length + 1
            if len(buf) < end:
                break
            if crc8_maxim(buf[2 : end - 1]) != buf[end - 1]:
                self.bad_crc_count += 1
                del buf[:1]
                continue
            packets.append(Packet(func, bytes(buf[4 : end - 1])))
            del buf[:end]
        return packets


def decode_battery_mv(packet: Packet) -> int | None:
    """Battery voltage in mV from a SYS battery packet, else None."""
    if packet.func != Func.SYS or len(packet.data) < 3 or packet.data[0] != _SYS_BATTERY:
        return None
    return int(struct.unpack_from("<H", packet.data, 1)[0])


def decode_imu(packet: Packet) -> ImuSample | None:
    """IMU reading from an IMU packet (six little-endian float32), else None."""
    if packet.func != Func.IMU or len(packet.data) != 24:
        return None
    return ImuSample(*struct.unpack("<6f", packet.data))


def decode_key(packet: Packet) -> KeyEvent | None:
    """Button event from a KEY packet, else None."""
    if packet.func != Func.KEY or len(packet.data) < 2:
        return None
    return KeyEvent(packet.data[0], packet.data[1])


def mecanum_board_rps(
    twist: Twist,
    wheelbase_m: float = 0.216,
    track_m: float = 0.195,
    wheel_diameter_m: float = 0.097,
) -> tuple[float, float, float, float]:
    """JetAuto mecanum wheel speeds for motors 1..4, in board order and sign, in rev/s.

    Motors are front-left, rear-left, front-right, rear-right; the right side is negated
    because its motors are mounted mirrored (REFERENCE.md section 3). The kinematics are
    :mod:`selfdrive.control.kinematics`'; this only binds the geometry.
    """
    from selfdrive.config import ChassisConfig
    from selfdrive.control.kinematics import twist_to_board_rps

    cfg = ChassisConfig(wheelbase_m=wheelbase_m, track_m=track_m, wheel_diameter_m=wheel_diameter_m)
    return twist_to_board_rps(twist, cfg)
