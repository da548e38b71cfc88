"""The RRC board protocol: CRC, encoders, the streaming parser and the mecanum wheel mapping."""

from __future__ import annotations

import math
import struct
import subprocess
import sys

import pytest
from board_emulator import battery_frame, board_frame, crc8_bitwise, imu_frame, key_frame
from hypothesis import given, settings
from hypothesis import strategies as st

from selfdrive.io import rrc
from selfdrive.types import Twist

REFERENCE_FRAME = bytes.fromhex(
    "AA 55 03 16 01 04 00 0000003F 01 0000003F 02 000000BF 03 000000BF 15"
)


def test_crc8_matches_the_maxim_check_value():
    assert rrc.crc8_maxim(b"123456789") == 0xA1


@given(st.binary(max_size=64))
def test_crc8_table_agrees_with_a_bitwise_crc(data):
    assert rrc.crc8_maxim(data) == crc8_bitwise(data)


def test_set_motors_reproduces_the_reference_frame_byte_for_byte():
    assert rrc.encode_set_motors({1: 0.5, 2: 0.5, 3: -0.5, 4: -0.5}) == REFERENCE_FRAME


def test_set_motors_sends_motors_in_id_order_whatever_the_dict_order():
    assert rrc.encode_set_motors({4: -0.5, 3: -0.5, 2: 0.5, 1: 0.5}) == REFERENCE_FRAME


@pytest.mark.parametrize(
    ("frame", "func", "data"),
    [
        (rrc.encode_set_motor(2, 1.5), 3, struct.pack("<BBf", 0x00, 1, 1.5)),
        (rrc.encode_stop_motor(3), 3, bytes([0x02, 2])),
        (rrc.encode_stop_motors(), 3, bytes([0x03, 0x0F])),
        (rrc.encode_stop_motors((1, 3)), 3, bytes([0x03, 0b0101])),
        (
            rrc.encode_zero_motors(),
            3,
            bytes([0x01, 4]) + b"".join(struct.pack("<Bf", i, 0.0) for i in range(4)),
        ),
        (rrc.encode_led(1, 100, 200, 3), 1, struct.pack("<BHHH", 1, 100, 200, 3)),
        (rrc.encode_buzzer(2400, 50, 50, 2), 2, struct.pack("<HHHH", 2400, 50, 50, 2)),
    ],
)
def test_commands_are_framed_as_header_func_len_data_crc(frame, func, data):
    assert frame == board_frame(func, data)


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: rrc.encode_set_motors({5: 0.1}), "Motor id 5"),
        (lambda: rrc.encode_set_motors({0: 0.1}), "Motor id 0"),
        (lambda: rrc.encode_set_motors({}), "at least one motor"),
        (lambda: rrc.encode_set_motors({1: math.nan}), "not a finite number"),
        (lambda: rrc.encode_set_motor(1, math.inf), "not a finite number"),
        (lambda: rrc.encode_frame(11, b""), "function code 11"),
        (lambda: rrc.encode_frame(1, bytes(256)), "256 bytes"),
        (lambda: rrc.encode_led(1, 70_000, 0, 1), "LED on time"),
        (lambda: rrc.encode_buzzer(-1, 0, 0, 1), "Buzzer frequency"),
    ],
)
def test_bad_command_arguments_are_rejected_by_name(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_parser_decodes_battery_imu_and_key_packets():
    imu_values = (0.0, 0.5, 1.0, -2.0, 10.0, 90.0)
    packets = rrc.FrameParser().feed(
        battery_frame(11_850) + imu_frame(imu_values) + key_frame(1, 2)
    )
    assert [p.func for p in packets] == [rrc.Func.SYS, rrc.Func.IMU, rrc.Func.KEY]
    assert rrc.decode_battery_mv(packets[0]) == 11_850
    assert rrc.decode_imu(packets[1]) == rrc.ImuSample(*imu_values)
    assert rrc.decode_key(packets[2]) == rrc.KeyEvent(1, 2)


@pytest.mark.parametrize(
    ("packet", "decoder"),
    [
        (rrc.Packet(0, bytes([0x05, 1, 2])), rrc.decode_battery_mv),  # another SYS sub-code
        (rrc.Packet(0, bytes([0x04, 1])), rrc.decode_battery_mv),  # too short
        (rrc.Packet(7, bytes(23)), rrc.decode_imu),
        (rrc.Packet(6, bytes([1])), rrc.decode_key),
        (rrc.Packet(3, bytes(24)), rrc.decode_imu),  # wrong func
    ],
)
def test_decoders_return_none_for_packets_that_are_not_theirs(packet, decoder):
    assert decoder(packet) is None


@pytest.mark.parametrize(
    ("noise", "counter"),
    [
        (board_frame(0, bytes([4, 1, 2]))[:-1] + b"\x00", "bad_crc_count"),  # CRC corrupted
        (b"\xaa\x55\x0b\x02\x01\x02\x00", "unknown_func_count"),  # func 11 does not exist
        (b"\x01\x02\x03", "skipped_byte_count"),
    ],
)
def test_parser_drops_bad_frames_and_recovers_the_next_good_one(noise, counter):
    parser = rrc.FrameParser()
    packets = parser.feed(noise + battery_frame(12_000))
    assert [rrc.decode_battery_mv(p) for p in packets] == [12_000]
    assert getattr(parser, counter) >= 1


def test_parser_recovers_a_frame_swallowed_by_a_false_header_claiming_a_long_payload():
    parser = rrc.FrameParser()
    # the false header says 255 data bytes follow; the real frame sits inside that span
    stream = b"\xaa\x55\x01\xff" + battery_frame(11_000) + bytes(300)
    assert [rrc.decode_battery_mv(p) for p in parser.feed(stream)] == [11_000]


def test_parser_keeps_a_trailing_half_header_for_the_next_chunk():
    parser = rrc.FrameParser()
    frame = battery_frame(10_000)
    assert parser.feed(b"\x13" + frame[:1]) == []
    assert [rrc.decode_battery_mv(p) for p in parser.feed(frame[1:])] == [10_000]


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=600))
def test_parser_never_raises_on_random_bytes_and_only_yields_known_funcs(data):
    for packet in rrc.FrameParser().feed(data):
        assert 0 <= packet.func <= 10


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=300).map(lambda b: b.replace(b"\xaa\x55", b"\xaa\x56")))
def test_a_valid_frame_after_garbage_without_a_header_is_recovered(garbage):
    parser = rrc.FrameParser()
    packets = parser.feed(garbage) + parser.feed(battery_frame(11_111))
    assert packets == [rrc.Packet(0, bytes([4]) + struct.pack("<H", 11_111))]


@settings(max_examples=100, deadline=None)
@given(
    st.lists(
        st.one_of(
            st.builds(battery_frame, st.integers(0, 0xFFFF)),
            st.builds(key_frame, st.integers(0, 255), st.integers(0, 255)),
            st.binary(max_size=12),
        ),
        max_size=8,
    ).map(b"".join)
)
def test_splitting_the_stream_at_any_byte_gives_the_same_packets(stream):
    whole = rrc.FrameParser().feed(stream)
    for cut in range(len(stream) + 1):
        parser = rrc.FrameParser()
        assert parser.feed(stream[:cut]) + parser.feed(stream[cut:]) == whole
    one_by_one = rrc.FrameParser()
    assert [p for i in range(len(stream)) for p in one_by_one.feed(stream[i : i + 1])] == whole


PER_REV_M = math.pi * 0.097
K_M = (0.216 + 0.195) / 2


@pytest.mark.parametrize(
    ("twist", "expected_mps"),
    [
        (Twist(0.2, 0.0, 0.0), (0.2, 0.2, -0.2, -0.2)),  # forward: right side mirrored
        (Twist(0.0, 0.1, 0.0), (-0.1, 0.1, -0.1, 0.1)),  # strafe left
        (Twist(0.0, 0.0, 1.0), (-K_M, -K_M, -K_M, -K_M)),  # spin left: all board values equal
        (
            Twist(0.1, -0.05, 0.3),
            (0.15 - 0.3 * K_M, 0.05 - 0.3 * K_M, -(0.05 + 0.3 * K_M), -(0.15 + 0.3 * K_M)),
        ),
    ],
)
def test_mecanum_board_rps_follows_the_jetauto_kinematics(twist, expected_mps):
    assert rrc.mecanum_board_rps(twist) == pytest.approx([v / PER_REV_M for v in expected_mps])


def test_mecanum_board_rps_uses_the_given_geometry():
    rps = rrc.mecanum_board_rps(
        Twist(0.0, 0.0, 1.0), wheelbase_m=0.206, track_m=0.194, wheel_diameter_m=0.0965
    )
    assert rps[0] == pytest.approx(-0.2 / (math.pi * 0.0965))


def test_the_protocol_module_and_the_io_package_do_not_import_pyserial():
    probe = "import sys, selfdrive.io, selfdrive.io.rrc; print('serial' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
