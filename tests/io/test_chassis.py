"""SerialChassis against a board emulator on a real pseudo-terminal, and NullChassis."""

from __future__ import annotations

import math
import os

import pytest

from selfdrive.errors import ChassisError
from selfdrive.io import rrc
from selfdrive.io.chassis import NullChassis, SerialChassis, format_text_command
from selfdrive.types import STOP, Twist

ZERO_SETPOINT = {1: 0.0, 2: 0.0, 3: 0.0, 4: 0.0}


def test_a_twist_reaches_the_board_as_the_mecanum_wheel_speeds(board):
    cmd = Twist(0.15, 0.05, -0.45)
    with SerialChassis(board.port) as chassis:
        chassis.send(cmd)
        received = board.wait_for_setpoints(1)[0]
    expected = rrc.mecanum_board_rps(cmd)
    assert list(received) == [1, 2, 3, 4]
    # the wire carries float32: compare at float32 precision
    assert [received[m] for m in (1, 2, 3, 4)] == pytest.approx(expected, rel=1e-6)


def test_an_injected_kinematics_function_decides_the_wheel_speeds(board):
    with SerialChassis(board.port, twist_to_rps=lambda t: (1.0, 2.0, 3.0, 4.0)) as chassis:
        chassis.send(Twist(0.1, 0.0, 0.0))
        assert board.wait_for_setpoints(1)[0] == {1: 1.0, 2: 2.0, 3: 3.0, 4: 4.0}


def test_close_sends_a_zero_command_before_closing_the_port(board):
    chassis = SerialChassis(board.port)
    chassis.send(Twist(0.2, 0.0, 0.0))
    chassis.close()
    setpoints = board.wait_for_setpoints(2)
    assert setpoints[0][1] > 0.0
    assert setpoints[-1] == ZERO_SETPOINT
    with pytest.raises(ChassisError, match="is closed"):
        chassis.send(STOP)


def test_battery_and_imu_feedback_appear_in_telemetry(board):
    imu = (0.01, -0.02, 0.98, 1.5, -2.5, 30.0)
    with SerialChassis(board.port, clock=lambda: 12.5) as chassis:
        board.write(b"\x00\x13\xaa")  # line noise before the first frame
        board.send_battery(11_820)
        board.send_imu(imu)
        board.send_key(1, 1)
        got = chassis.wait_for_feedback(
            lambda t: t["imu"] is not None and t["last_key"] is not None, timeout_s=5.0
        )
        tel = chassis.telemetry()
    assert got
    assert tel["battery_mv"] == 11_820
    assert tel["battery_t_s"] == 12.5
    assert tel["low_battery"] is False
    assert tel["imu"] == pytest.approx(imu, rel=1e-6)
    assert tel["last_key"] == [1, 1]
    assert tel["rx_packets"] == 3


@pytest.mark.parametrize(("battery_mv", "low"), [(10_499, True), (10_500, False), (12_600, False)])
def test_low_battery_flag_is_set_below_the_threshold(board, battery_mv, low):
    with SerialChassis(board.port, low_battery_mv=10_500) as chassis:
        board.send_battery(battery_mv)
        assert chassis.wait_for_feedback(lambda t: t["battery_mv"] == battery_mv, timeout_s=5.0)
        assert chassis.telemetry()["low_battery"] is low


def test_bad_crc_feedback_is_counted_and_ignored(board):
    with SerialChassis(board.port) as chassis:
        board.write(bytes.fromhex("AA 55 00 03 04 10 27 00"))  # battery frame, CRC wrong
        board.send_battery(12_000)
        assert chassis.wait_for_feedback(lambda t: t["battery_mv"] is not None, timeout_s=5.0)
        tel = chassis.telemetry()
    assert tel["battery_mv"] == 12_000
    assert tel["rx_dropped"] == 1


def test_the_text_protocol_sends_one_line_per_command(text_board):
    with SerialChassis(text_board.port, baud=115_200, protocol="text") as chassis:
        chassis.send(Twist(0.15, -0.0, -0.45))
        chassis.send(Twist(0.1, 0.25, 1 / 3))
    assert text_board.wait_for_lines(3) == [
        "V 0.1500 0.0000 -0.4500",
        "V 0.1000 0.2500 0.3333",
        "V 0.0000 0.0000 0.0000",  # close() stops the robot
    ]


@pytest.mark.parametrize(
    ("cmd", "line"),
    [
        (Twist(), b"V 0.0000 0.0000 0.0000\n"),
        (Twist(-0.00001, 0.0, 0.0), b"V 0.0000 0.0000 0.0000\n"),
        (Twist(1.23456, -2.0, 0.5), b"V 1.2346 -2.0000 0.5000\n"),
    ],
)
def test_text_command_lines_have_four_decimals_and_no_negative_zero(cmd, line):
    assert format_text_command(cmd) == line


def test_a_non_finite_command_is_replaced_by_a_stop_and_reported(board):
    with SerialChassis(board.port) as chassis:
        chassis.send(Twist(0.2, 0.0, 0.0))
        with pytest.raises(ChassisError, match="non-finite command"):
            chassis.send(Twist(math.nan, 0.0, 0.0))
        assert board.wait_for_setpoints(2)[1] == ZERO_SETPOINT


def test_a_port_that_disappears_makes_the_next_send_fail_with_a_clear_error(board):
    chassis = SerialChassis(board.port)
    chassis.send(Twist(0.1, 0.0, 0.0))
    board.wait_for_setpoints(1)
    board.unplug()
    with pytest.raises(ChassisError, match=r"Lost serial port '/dev/pts/\d+'.*Check the USB cable"):
        chassis.send(Twist(0.1, 0.0, 0.0))
    assert chassis.wait_for_feedback(lambda t: t["port_ok"] is False, timeout_s=5.0)
    assert chassis.telemetry()["port_ok"] is False
    chassis.close()  # must not raise although the final stop cannot be delivered


def test_a_missing_device_names_the_port_and_what_to_check(tmp_path):
    missing = tmp_path / "ttyACM9"
    with pytest.raises(ChassisError, match=rf"'{missing}': no such device\. Check the USB cable"):
        SerialChassis(str(missing))


def test_a_plain_file_is_reported_as_not_a_serial_device(tmp_path):
    path = tmp_path / "not-a-tty"
    path.write_bytes(b"")
    with pytest.raises(ChassisError, match="not a serial device"):
        SerialChassis(str(path))


def test_an_unknown_protocol_is_rejected_by_name(board):
    with pytest.raises(ChassisError, match="protocol 'canbus' is unknown; use one of: rrc, text"):
        SerialChassis(board.port, protocol="canbus")


def _open_as_unprivileged_user(port: str) -> str:
    """Try SerialChassis(port) in a forked child that has given up root; return its error text."""
    read_fd, write_fd = os.pipe()
    pid = os.fork()
    if pid == 0:  # child: never return into pytest
        message = "opened"
        try:
            if os.geteuid() == 0:  # root ignores file modes: become 'nobody' first
                os.setgid(65534)
                os.setuid(65534)
            SerialChassis(port).close()
        except ChassisError as err:
            message = str(err)
        except BaseException as err:  # noqa: BLE001 - report anything to the parent
            message = f"unexpected {type(err).__name__}: {err}"
        os.write(write_fd, message.encode())
        os._exit(0)
    os.close(write_fd)
    with os.fdopen(read_fd, "rb") as pipe:
        message = pipe.read().decode()
    os.waitpid(pid, 0)
    return message


def test_permission_denied_tells_the_user_to_join_the_dialout_group():
    master_fd, slave_fd = os.openpty()
    try:
        port = os.ttyname(slave_fd)
        os.chmod(port, 0o600)
        assert _open_as_unprivileged_user(port) == (
            f"Could not open serial port '{port}': permission denied. Add your user to the "
            "dialout group (sudo usermod -aG dialout $USER) and log in again."
        )
    finally:
        os.close(slave_fd)
        os.close(master_fd)


def test_null_chassis_counts_commands_and_keeps_the_last_few():
    with NullChassis(history=2) as chassis:
        for vx in (0.1, 0.2, 0.3):
            chassis.send(Twist(vx, 0.0, 0.0))
        assert chassis.count == 3
        assert chassis.commands == (Twist(0.2, 0.0, 0.0), Twist(0.3, 0.0, 0.0))
        assert chassis.telemetry() == {
            "commands_sent": 3,
            "last_cmd": {"vx": 0.3, "vy": 0.0, "wz": 0.0},
        }
    assert chassis.closed


def test_null_chassis_accepts_anything_even_after_close():
    chassis = NullChassis()
    chassis.close()
    chassis.send(Twist(math.inf, 0.0, 0.0))
    assert chassis.count == 1
