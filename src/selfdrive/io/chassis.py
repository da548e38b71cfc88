"""Chassis adapters: a serial motor board (Hiwonder RRC or a text line protocol) and a null one."""

from __future__ import annotations

import errno
import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable
from enum import Enum
from typing import Any

import serial

from selfdrive.errors import ChassisError
from selfdrive.io import rrc
from selfdrive.io.base import ChassisBase
from selfdrive.types import STOP, Twist

log = logging.getLogger(__name__)

#: Maps a body twist to wheel speeds for motors 1..4, in board order and sign, rev/s.
TwistToRps = Callable[[Twist], tuple[float, float, float, float]]


class SerialProtocol(Enum):
    """What goes over the wire: RRC board frames, or one ASCII line ``V vx vy wz`` per command."""

    RRC = "rrc"
    TEXT = "text"


def format_text_command(cmd: Twist) -> bytes:
    """The text protocol's line for ``cmd``: ``V <vx m/s> <vy m/s> <wz rad/s>\\n``, 4 decimals."""

    def fmt(value: float) -> str:
        return f"{round(value, 4) + 0.0:.4f}"  # + 0.0 turns -0.0 into 0.0

    return f"V {fmt(cmd.vx_mps)} {fmt(cmd.vy_mps)} {fmt(cmd.wz_radps)}\n".encode("ascii")


def _one_line(err: BaseException) -> str:
    return " ".join(str(err).split()) or type(err).__name__


def _open_error(device: str, err: BaseException) -> ChassisError:
    """A one-line ChassisError for a failure to open ``device``."""
    code = getattr(err, "errno", None)
    if code is None and isinstance(err.__context__, OSError):
        code = err.__context__.errno
    head = f"Could not open serial port '{device}'"
    if code in (errno.EACCES, errno.EPERM):
        return ChassisError(
            f"{head}: permission denied. Add your user to the dialout group "
            "(sudo usermod -aG dialout $USER) and log in again."
        )
    if code in (errno.ENOENT, errno.ENODEV, errno.ENXIO):
        return ChassisError(
            f"{head}: no such device. Check the USB cable and the board's power, "
            "or pass the right port (for example serial:/dev/ttyUSB0)."
        )
    if code == errno.EBUSY:
        return ChassisError(f"{head}: it is busy. Close the other program that uses it.")
    if code == errno.EISDIR or "Inappropriate ioctl" in str(err):
        return ChassisError(f"{head}: it is not a serial device. Pass the board's port.")
    return ChassisError(f"{head}: {_one_line(err)}. Check the port and the board.")


class SerialChassis(ChassisBase):
    """A motor board on a serial port.

    With ``protocol="rrc"`` each command becomes one RRC set-motors frame with the wheel speeds
    from ``twist_to_rps``, and a background thread reads the board's battery, IMU and key
    feedback into :meth:`telemetry`. With ``protocol="text"`` each command is one ASCII line
    ``V <vx> <vy> <wz>`` and nothing is read back.

    The board keeps driving at the last set-point, so :meth:`close` sends a zero command first.
    """

    def __init__(
        self,
        device: str = "/dev/ttyACM0",
        baud: int = 1_000_000,
        protocol: SerialProtocol | str = SerialProtocol.RRC,
        twist_to_rps: TwistToRps = rrc.mecanum_board_rps,
        low_battery_mv: int = 10_500,
        write_timeout_s: float = 0.5,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        try:
            self.protocol = SerialProtocol(protocol)
        except ValueError:
            known = ", ".join(p.value for p in SerialProtocol)
            raise ChassisError(
                f"Serial protocol '{protocol}' is unknown; use one of: {known}."
            ) from None
        if not isinstance(baud, int) or baud <= 0:
            raise ChassisError(f"Serial baud rate {baud!r} is not a positive integer.")
        self.device = device
        self.baud = baud
        self.low_battery_mv = low_battery_mv
        self._twist_to_rps = twist_to_rps
        self._clock = clock
        self._lock = threading.Lock()
        self._feedback = threading.Condition(self._lock)
        self._telemetry: dict[str, Any] = {
            "battery_mv": None,
            "battery_t_s": None,
            "low_battery": False,
            "imu": None,
            "imu_t_s": None,
            "last_key": None,
            "rx_packets": 0,
            "rx_dropped": 0,
            "commands_sent": 0,
            "port_ok": True,
        }
        self._closed = False
        self._lost: str | None = None
        self._stop_reading = threading.Event()
        self._parser = rrc.FrameParser()

        port = serial.Serial()
        port.port = device
        try:
            port.baudrate = baud
        except ValueError as err:
            raise ChassisError(f"Serial baud rate {baud} is not supported: {err}.") from err
        port.timeout = 0.05  # reader wakes this often to check for close()
        port.write_timeout = write_timeout_s
        # Clear RTS and DTR before opening, as the board's host driver does: on USB CDC boards
        # toggling them at open can reset the microcontroller.
        port.rts = False
        port.dtr = False
        try:
            port.open()
        except (serial.SerialException, OSError) as err:
            raise _open_error(device, err) from err
        self._port = port

        self._reader: threading.Thread | None = None
        if self.protocol is SerialProtocol.RRC:
            self._reader = threading.Thread(
                target=self._read_loop, name=f"rrc-reader {device}", daemon=True
            )
            self._reader.start()

    # -- commands ---------------------------------------------------------------------------

    def _stop_payload(self) -> bytes:
        if self.protocol is SerialProtocol.TEXT:
            return format_text_command(STOP)
        return rrc.encode_zero_motors()

    def _write(self, payload: bytes) -> None:
        if self._lost is not None:
            raise ChassisError(self._lost)
        try:
            self._port.write(payload)
        except (serial.SerialException, OSError) as err:
            self._lost = (
                f"Lost serial port '{self.device}' while sending a command: {_one_line(err)}. "
                "Check the USB cable and the board's power."
            )
            with self._lock:
                self._telemetry["port_ok"] = False
            raise ChassisError(self._lost) from err
        with self._lock:
            self._telemetry["commands_sent"] += 1

    def send(self, cmd: Twist) -> None:
        """Send one velocity command (m/s, m/s, rad/s). Raises ChassisError if it cannot."""
        if self._closed:
            raise ChassisError(f"Serial chassis '{self.device}' is closed; open it again.")
        if not cmd.is_finite():
            # never leave the wheels at an old set-point because of a bad command
            self._write(self._stop_payload())
            raise ChassisError(
                f"Refusing to send non-finite command {cmd.as_dict()} to '{self.device}'; "
                "sent a stop instead."
            )
        if self.protocol is SerialProtocol.TEXT:
            self._write(format_text_command(cmd))
            return
        speeds = tuple(float(v) for v in self._twist_to_rps(cmd))
        if len(speeds) != len(rrc.MOTOR_IDS) or not all(math.isfinite(v) for v in speeds):
            self._write(self._stop_payload())
            raise ChassisError(
                f"Wheel speeds {speeds} for command {cmd.as_dict()} are not four finite "
                "numbers; sent a stop instead. Check the kinematics function and its parameters."
            )
        self._write(rrc.encode_set_motors(dict(zip(rrc.MOTOR_IDS, speeds, strict=True))))

    def close(self) -> None:
        """Send a zero command, stop the reader and close the port. Never raises."""
        if self._closed:
            return
        self._closed = True
        try:
            self._write(self._stop_payload())
            self._port.flush()
        except ChassisError as err:
            log.warning("could not send the final stop to '%s': %s", self.device, err)
        except (serial.SerialException, OSError) as err:
            log.warning("could not flush the final stop to '%s': %s", self.device, err)
        self._stop_reading.set()
        if self._reader is not None:
            try:
                self._port.cancel_read()
            except (serial.SerialException, OSError, AttributeError, ValueError):
                pass
            self._reader.join(timeout=2.0)
        try:
            self._port.close()
        except (serial.SerialException, OSError) as err:
            log.warning("closing '%s' failed: %s", self.device, err)

    # -- feedback ---------------------------------------------------------------------------

    def _read_loop(self) -> None:
        port = self._port
        while not self._stop_reading.is_set():
            try:
                chunk = port.read(max(1, port.in_waiting))
            except (serial.SerialException, OSError, TypeError, ValueError) as err:
                if not self._stop_reading.is_set():
                    log.warning("stopped reading '%s': %s", self.device, _one_line(err))
                    with self._feedback:
                        self._telemetry["port_ok"] = False
                        self._feedback.notify_all()
                return
            if chunk:
                self._absorb(self._parser.feed(chunk))

    def _absorb(self, packets: list[rrc.Packet]) -> None:
        now_s = self._clock()
        with self._feedback:
            tel = self._telemetry
            tel["rx_dropped"] = self._parser.bad_crc_count + self._parser.unknown_func_count
            for packet in packets:
                tel["rx_packets"] += 1
                if (mv := rrc.decode_battery_mv(packet)) is not None:
                    low = mv < self.low_battery_mv
                    if low and not tel["low_battery"]:
                        log.warning(
                            "battery low: %.2f V (threshold %.2f V); charge it soon",
                            mv / 1000.0,
                            self.low_battery_mv / 1000.0,
                        )
                    tel.update(battery_mv=mv, battery_t_s=now_s, low_battery=low)
                elif (imu := rrc.decode_imu(packet)) is not None:
                    tel.update(imu=imu.as_list(), imu_t_s=now_s)
                elif (key := rrc.decode_key(packet)) is not None:
                    tel["last_key"] = [key.key_id, key.event]
            self._feedback.notify_all()

    def telemetry(self) -> dict[str, object]:
        """Latest feedback: ``battery_mv`` (mV), ``low_battery``, ``imu`` ([ax, ay, az] g and
        [gx, gy, gz] deg/s), ``last_key``, the clock time of each reading and counters."""
        with self._lock:
            snapshot = dict(self._telemetry)
        if snapshot["imu"] is not None:
            snapshot["imu"] = list(snapshot["imu"])
        return snapshot

    def wait_for_feedback(
        self, predicate: Callable[[dict[str, object]], bool], timeout_s: float
    ) -> bool:
        """Block until ``predicate(telemetry)`` is true or ``timeout_s`` passes; return which."""
        with self._feedback:
            return self._feedback.wait_for(
                lambda: predicate(dict(self._telemetry)) or not self._telemetry["port_ok"],
                timeout=timeout_s,
            ) and predicate(dict(self._telemetry))


class NullChassis(ChassisBase):
    """A chassis that drives nothing: it counts commands and keeps the last ``history`` of them."""

    def __init__(self, history: int = 100) -> None:
        self._history: deque[Twist] = deque(maxlen=max(1, history))
        self.count = 0
        self.closed = False

    def send(self, cmd: Twist) -> None:
        self.count += 1
        self._history.append(cmd)
        log.debug("null chassis: %s", cmd)

    @property
    def commands(self) -> tuple[Twist, ...]:
        """The most recent commands, oldest first."""
        return tuple(self._history)

    @property
    def last(self) -> Twist | None:
        return self._history[-1] if self._history else None

    def telemetry(self) -> dict[str, object]:
        last = self.last
        return {"commands_sent": self.count, "last_cmd": None if last is None else last.as_dict()}

    def close(self) -> None:
        self.closed = True
