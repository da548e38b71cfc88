"""PID: terms, dt from timestamps, derivative on measurement, anti-windup, stale resets, limits."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from selfdrive.control.pid import PidGains, PidState, pid_reset, pid_step


def run(gains: PidGains, steps: list[tuple[float, float, float]], state: PidState | None = None):
    """Feed (t_s, setpoint, measurement) rows; return the states and outputs of every step."""
    state = state if state is not None else pid_reset()
    states, outs = [], []
    for t_s, setpoint, measurement in steps:
        state, out = pid_step(gains, state, setpoint, measurement, t_s)
        states.append(state)
        outs.append(out)
    return states, outs


@pytest.mark.parametrize(
    ("kp", "setpoint", "measurement", "expected"),
    [
        (1.0, 0.0, 0.0, 0.0),
        (2.0, 1.0, 0.0, 2.0),
        (0.5, 0.0, 4.0, -2.0),
        (6.4, 0.125, 0.25, -0.8),  # a line 80 px right of the set-point at 640 px
    ],
)
def test_proportional_only_output_is_kp_times_error(kp, setpoint, measurement, expected):
    _, outs = run(PidGains(kp), [(0.0, setpoint, measurement), (0.1, setpoint, measurement)])
    for out in outs:
        assert out.output == pytest.approx(expected)
        assert out.p == pytest.approx(expected)
        assert (out.i, out.d, out.clipped) == (0.0, 0.0, False)


def test_first_call_has_no_integral_or_derivative_term():
    _, (out,) = run(PidGains(kp=1.0, ki=5.0, kd=5.0), [(10.0, 1.0, 0.0)])
    assert (out.p, out.i, out.d, out.output) == (1.0, 0.0, 0.0, 1.0)


def test_integral_accumulates_error_times_dt_from_the_timestamps():
    gains = PidGains(kp=0.0, ki=2.0)
    states, outs = run(gains, [(0.0, 1.0, 0.0), (0.1, 1.0, 0.0), (0.3, 1.0, 0.0), (0.35, 1.0, 0.5)])
    assert [o.i for o in outs] == pytest.approx([0.0, 0.2, 0.6, 0.65])
    assert [s.integral for s in states] == pytest.approx([0.0, 0.2, 0.6, 0.65])
    assert states[-1].last_t_s == 0.35 and states[-1].last_measurement == 0.5


@pytest.mark.parametrize(
    ("m0", "m1", "dt_s", "kd", "expected_d"),
    [
        (0.0, 1.0, 0.1, 0.5, -5.0),  # measurement rising: the derivative term pushes down
        (1.0, 0.0, 0.5, 1.0, 2.0),
        (3.0, 3.0, 0.2, 9.0, 0.0),
    ],
)
def test_derivative_acts_on_the_measurement_rate(m0, m1, dt_s, kd, expected_d):
    _, outs = run(PidGains(kp=0.0, kd=kd), [(1.0, 0.0, m0), (1.0 + dt_s, 0.0, m1)])
    assert outs[1].d == pytest.approx(expected_d)


def test_setpoint_step_gives_no_derivative_kick():
    _, outs = run(PidGains(kp=1.0, kd=10.0), [(0.0, 0.0, 2.0), (0.1, 0.0, 2.0), (0.2, 5.0, 2.0)])
    assert outs[2].d == 0.0
    assert outs[2].output == pytest.approx(3.0)


def test_integral_stops_growing_while_clipped_and_unwinds_when_the_error_reverses():
    gains = PidGains(kp=0.1, ki=1.0, out_min=-1.0, out_max=1.0)
    # error +5 until the integral reaches 0.5 (output at the +1 limit), then +8 for a second:
    # p = 0.8 alone keeps the output clipped and the integral must not grow any further
    rows = [(0.0, 5.0, 0.0), (0.1, 5.0, 0.0)] + [(i * 0.1, 8.0, 0.0) for i in range(2, 11)]
    states, outs = run(gains, rows)
    assert [o.i for o in outs[:2]] == pytest.approx([0.0, 0.5])
    assert all(o.i == pytest.approx(0.5) for o in outs[2:])
    assert all(o.output == 1.0 and o.clipped for o in outs[2:])
    # the error reverses: integration resumes at once, in the unwinding direction
    _, (back,) = run(gains, [(1.1, 0.0, 1.0)], state=states[-1])
    assert back.i == pytest.approx(0.5 - 0.1)
    assert back.output == pytest.approx(-0.1 + 0.4)
    assert not back.clipped


def test_integral_stops_growing_while_clipped_low():
    gains = PidGains(kp=0.1, ki=1.0, out_min=-1.0, out_max=1.0)
    rows = [(0.0, -5.0, 0.0), (0.1, -5.0, 0.0)] + [(i * 0.1, -8.0, 0.0) for i in range(2, 11)]
    _, outs = run(gains, rows)
    assert all(o.i == pytest.approx(-0.5) for o in outs[1:])
    assert outs[-1].output == -1.0 and outs[-1].clipped


@pytest.mark.parametrize(
    ("t2_s", "why"),
    [(1.2, "gap above stale_s"), (0.05, "time went backwards"), (0.1, "same timestamp again")],
)
def test_stale_or_backwards_time_resets_the_integral_and_the_derivative(t2_s, why):
    gains = PidGains(kp=0.0, ki=1.0, kd=1.0, stale_s=0.5)
    states, outs = run(gains, [(0.0, 1.0, 0.0), (0.1, 1.0, 0.0)])
    assert states[-1].integral == pytest.approx(0.1)
    state, out = pid_step(gains, states[-1], 1.0, 0.9, t2_s)
    assert (out.i, out.d) == (0.0, 0.0), why
    assert state.last_t_s == t2_s
    # and the next regular step integrates again from zero
    _, nxt = pid_step(gains, state, 1.0, 0.9, t2_s + 0.1)
    assert nxt.i == pytest.approx(0.1 * 0.1)


def test_gap_within_stale_s_keeps_the_integral():
    gains = PidGains(kp=0.0, ki=1.0, stale_s=0.5)
    _, outs = run(gains, [(0.0, 1.0, 0.0), (0.5, 1.0, 0.0)])
    assert outs[1].i == pytest.approx(0.5)


def test_reset_forgets_everything():
    assert pid_reset() == PidState(0.0, None, None)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"kp": 1.0, "out_min": 1.0, "out_max": 1.0}, "min < max"),
        ({"kp": 1.0, "out_min": 2.0, "out_max": -2.0}, "min < max"),
        ({"kp": -1.0}, "must not be negative"),
        ({"kp": 1.0, "ki": -0.1}, "must not be negative"),
        ({"kp": 1.0, "kd": -0.1}, "must not be negative"),
    ],
)
def test_bad_gains_are_rejected(kwargs, match):
    with pytest.raises(ValueError, match=match):
        PidGains(**kwargs)


# --- properties ------------------------------------------------------------------------

finite = st.floats(-1e3, 1e3, allow_nan=False)
gain = st.floats(0.0, 100.0, allow_nan=False)


@st.composite
def gains_strategy(draw):
    lo = draw(st.floats(-10.0, 10.0, allow_nan=False))
    hi = lo + draw(st.floats(1e-3, 20.0, allow_nan=False))
    stale = draw(st.one_of(st.just(math.inf), st.floats(0.01, 2.0)))
    return PidGains(draw(gain), draw(gain), draw(gain), lo, hi, stale)


steps_strategy = st.lists(
    st.tuples(st.floats(-0.5, 2.0, allow_nan=False), finite, finite), min_size=1, max_size=30
)


@settings(max_examples=200, deadline=None)
@given(gains=gains_strategy(), steps=steps_strategy, t0=st.floats(-1e4, 1e4))
def test_output_always_stays_within_the_limits(gains, steps, t0):
    state, t_s = pid_reset(), t0
    for dt_s, setpoint, measurement in steps:
        t_s += dt_s
        state, out = pid_step(gains, state, setpoint, measurement, t_s)
        assert gains.out_min <= out.output <= gains.out_max
        assert math.isfinite(out.output)


@settings(max_examples=200, deadline=None)
@given(gains=gains_strategy(), steps=steps_strategy)
def test_terms_add_up_to_the_output_unless_clipped(gains, steps):
    state, t_s = pid_reset(), 0.0
    for dt_s, setpoint, measurement in steps:
        t_s += dt_s
        state, out = pid_step(gains, state, setpoint, measurement, t_s)
        raw = out.p + out.i + out.d
        if out.clipped:
            assert out.output == (gains.out_max if raw > gains.out_max else gains.out_min)
        else:
            assert out.output == pytest.approx(raw, rel=1e-12, abs=1e-12)
