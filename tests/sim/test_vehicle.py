import math

import pytest

from selfdrive.errors import ConfigError
from selfdrive.sim.vehicle import ChassisModel, Vehicle, VehicleSpec, integrate_pose
from selfdrive.sim.world import Pose2D
from selfdrive.types import Twist


def _drive(vehicle: Vehicle, cmd: Twist, duration_s: float, dt_s: float) -> Pose2D:
    n = int(round(duration_s / dt_s))
    for i in range(n):
        vehicle.step(cmd, i * dt_s, dt_s)
    return vehicle.pose


@pytest.mark.parametrize("dt_s", [0.01, 0.1, 1.0])
def test_straight_line_covers_speed_times_time(dt_s):
    pose = _drive(Vehicle(Pose2D(1.0, 2.0, math.radians(30))), Twist(0.2, 0, 0), 2.0, dt_s)
    assert (pose.x_m, pose.y_m) == pytest.approx(
        (1.0 + 0.4 * math.cos(math.radians(30)), 2.0 + 0.4 * math.sin(math.radians(30))))


@pytest.mark.parametrize("steps", [1, 2, 300])
def test_constant_turn_follows_a_circle_of_radius_v_over_w(steps):
    v, w = 0.2, 0.5  # radius 0.4 m, quarter turn after pi s
    pose = _drive(Vehicle(Pose2D(0, 0, 0)), Twist(v, 0, w), math.pi, math.pi / steps)
    assert (pose.x_m, pose.y_m, pose.yaw_rad) == pytest.approx((0.4, 0.4, math.pi / 2), abs=1e-9)


def test_strafing_moves_sideways_without_turning():
    pose = _drive(Vehicle(Pose2D(0, 0, math.pi / 2)), Twist(0, -0.15, 0), 2.0, 0.02)
    assert (pose.x_m, pose.y_m, pose.yaw_rad) == pytest.approx((0.3, 0.0, math.pi / 2), abs=1e-9)


def test_single_big_step_equals_many_small_ones_for_a_mecanum_twist():
    cmd = Twist(0.1, 0.05, -0.8)
    one = integrate_pose(Pose2D(0, 0, 0.2), cmd, 1.5)
    many = _drive(Vehicle(Pose2D(0, 0, 0.2)), cmd, 1.5, 0.001)
    assert (one.x_m, one.y_m, one.yaw_rad) == pytest.approx((many.x_m, many.y_m, many.yaw_rad))


def test_differential_ignores_sideways_commands():
    pose = _drive(Vehicle(Pose2D(0, 0, 0), VehicleSpec(ChassisModel.DIFFERENTIAL)),
                  Twist(0.1, 0.3, 0), 1.0, 0.1)
    assert (pose.x_m, pose.y_m) == pytest.approx((0.1, 0.0))


@pytest.mark.parametrize("wz, radius_m", [
    (0.5, 0.4),                                     # within the steering limit: R = v / w
    (2.0, 0.213 / math.tan(math.radians(37))),      # clamped at 37 deg: R = L / tan(37)
])
def test_ackermann_turns_on_the_radius_its_steering_allows(wz, radius_m):
    veh = Vehicle(Pose2D(0, 0, 0), VehicleSpec("ackermann"))
    v = 0.2
    half_turn_s = math.pi * radius_m / v
    pose = _drive(veh, Twist(v, 0.1, wz), half_turn_s, half_turn_s / 50)
    assert (pose.x_m, pose.y_m) == pytest.approx((0.0, 2 * radius_m), abs=1e-9)


def test_ackermann_cannot_turn_on_the_spot():
    veh = Vehicle(Pose2D(0, 0, 0), VehicleSpec("ackermann"))
    veh.step(Twist(0, 0, 1.0), 0.0, 0.5)
    assert veh.pose == Pose2D(0, 0, 0)


def test_delay_holds_the_previous_command_for_delay_seconds():
    veh = Vehicle(Pose2D(0, 0, 0), VehicleSpec(delay_s=0.1))
    speeds = []
    for i in range(10):
        veh.step(Twist(0.2, 0, 0), i * 0.02, 0.02)
        speeds.append(veh.twist.vx_mps)
    assert speeds == [0.0] * 5 + [0.2] * 5
    assert veh.pose.x_m == pytest.approx(0.2 * 0.1)


def test_lag_is_a_first_order_step_response():
    tau, dt = 0.2, 0.01
    veh = Vehicle(Pose2D(0, 0, 0), VehicleSpec(tau_s=tau))
    _drive(veh, Twist(0.3, 0, 0), 0.2, dt)
    assert veh.twist.vx_mps == pytest.approx(0.3 * (1 - math.exp(-0.2 / tau)))


@pytest.mark.parametrize("kwargs, match", [({"model": "hover"}, "model"),
                                           ({"delay_s": -0.1}, "delay_s"),
                                           ({"tau_s": float("nan")}, "tau_s")])
def test_bad_vehicle_specs_raise_config_error(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        VehicleSpec(**kwargs)
