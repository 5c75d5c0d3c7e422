"""Tests of takegaki_control.law.servo_watchdog: the age of the last valid state."""

from takegaki_control.law.servo_watchdog import ServoWatchdog

S = 1_000_000_000


def test_the_watchdog_trips_once_holds_and_resumes_on_a_valid_state():
    """Past the timeout: 'trip' once, then 'hold'; a valid state resumes it."""
    watchdog = ServoWatchdog(0.5)
    assert watchdog.state == 'waiting' and watchdog.check(10 * S) is None
    watchdog.valid_state(10 * S, stamp_ns=3 * S)
    assert watchdog.check(10 * S + S // 2) is None
    assert watchdog.check(11 * S) == 'trip' and watchdog.state == 'tripped'
    assert watchdog.check(12 * S) == 'hold'
    assert watchdog.safe_stamp_ns(12 * S) == 5 * S
    assert watchdog.valid_state(12 * S, stamp_ns=5 * S) is True
    assert watchdog.state == 'ok'


def test_a_clock_going_back_restarts_the_age_and_zero_is_off():
    """A node clock before the last valid state counts the age from then; timeout 0 is off."""
    watchdog = ServoWatchdog(0.5)
    watchdog.valid_state(100 * S, stamp_ns=0)
    assert watchdog.check(2 * S) is None and watchdog.last_valid_ns == 2 * S
    assert ServoWatchdog(0.0).state == 'off'
