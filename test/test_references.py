"""Tests of takegaki_control.references (SPEC §2.4)."""

import math

import numpy as np
import pytest

from takegaki_control.errors import ConfigError, InputError
from takegaki_control.references import (
    CircleReference, CrankCarrotReference, CubicReference, LinearReference, make_reference,
    RampReference, REFERENCE_KINDS, reference_parameters, ReferenceSample, StepReference)

START = np.array([0.1, -0.2, 0.3])
TARGET = np.array([0.4, 0.6, -0.5])
DELTA = TARGET - START

PARAMS = {
    'step': {},
    'ramp': {'steps_n': 4, 'cycles_per_step': 5, 'period_s': 0.01},
    'linear': {'duration_s': 2.0},
    'cubic': {'duration_s': 2.0},
    'circle': {'angle_index': 1, 'period_s': 2.0},
    'crank_carrot': {'angle_index': 1, 'lead_rad': 0.1},
}


def _make(kind, start=START, target=TARGET, start_time_s=0.0):
    return make_reference(kind, start, target, start_time_s, **PARAMS[kind])


@pytest.mark.parametrize('kind', REFERENCE_KINDS)
def test_sample_shapes_and_fresh_arrays(kind):
    """Every kind returns three float64 (m,) arrays that the caller may modify."""
    reference = _make(kind)
    sample = reference.sample(0.5, measured=START)
    assert isinstance(sample, ReferenceSample)
    for array in (sample.position, sample.velocity, sample.acceleration):
        assert array.shape == (3,)
        assert array.dtype == np.float64
    kept = sample.position.copy()
    sample.position[:] = 99.0
    sample.velocity[:] = 99.0
    sample.acceleration[:] = 99.0
    again = reference.sample(0.5, measured=START)
    np.testing.assert_array_equal(again.position, kept)
    assert not np.any(again.velocity == 99.0)
    np.testing.assert_array_equal(reference.target[[0, 2]], TARGET[[0, 2]])


def test_reference_kinds_listed():
    """REFERENCE_KINDS names exactly the six kinds of SPEC §2.4."""
    assert set(REFERENCE_KINDS) == {'step', 'ramp', 'linear', 'cubic', 'circle',
                                    'crank_carrot'}


def test_inputs_are_copied():
    """Changing the caller's start/target arrays after construction has no effect."""
    start, target = START.copy(), TARGET.copy()
    reference = LinearReference(start, target, 1.0)
    start[:] = 0.0
    target[:] = 0.0
    np.testing.assert_array_equal(reference.sample(0.0).position, START)
    np.testing.assert_array_equal(reference.sample(5.0).position, TARGET)


def test_step_values():
    """Step holds start before start_time and target from start_time on, at rest."""
    reference = StepReference(START, TARGET, start_time_s=1.0)
    np.testing.assert_array_equal(reference.sample(0.999).position, START)
    for t_s in (1.0, 1.5, 100.0):
        sample = reference.sample(t_s)
        np.testing.assert_array_equal(sample.position, TARGET)
        np.testing.assert_array_equal(sample.velocity, 0.0)
        np.testing.assert_array_equal(sample.acceleration, 0.0)
    assert reference.duration_s == 0.0


def test_linear_values_and_velocity():
    """Linear: ȳ = y0 + Δy·τ/T, ẏ̄ = Δy/T before T; ȳ = target, ẏ̄ = 0 from T on."""
    t0, duration = 0.5, 2.0
    reference = LinearReference(START, TARGET, duration, start_time_s=t0)
    assert reference.duration_s == duration
    np.testing.assert_array_equal(reference.sample(0.0).position, START)
    np.testing.assert_array_equal(reference.sample(0.0).velocity, 0.0)
    np.testing.assert_allclose(reference.sample(t0).position, START, atol=1e-15)
    np.testing.assert_allclose(reference.sample(t0 + duration / 2).position,
                               START + DELTA / 2, atol=1e-15)
    for tau in (0.0, 0.3, 1.0, 1.999):
        sample = reference.sample(t0 + tau)
        np.testing.assert_allclose(sample.velocity, DELTA / duration, rtol=1e-15)
        np.testing.assert_array_equal(sample.acceleration, 0.0)
    for tau in (duration, duration + 3.0):
        sample = reference.sample(t0 + tau)
        np.testing.assert_array_equal(sample.position, TARGET)
        np.testing.assert_array_equal(sample.velocity, 0.0)


def test_cubic_values():
    """Cubic: y0 at 0, midpoint at T/2 with peak speed 1.5Δy/T, target at rest from T."""
    duration = 2.0
    reference = CubicReference(START, TARGET, duration)
    start = reference.sample(0.0)
    np.testing.assert_array_equal(start.position, START)
    np.testing.assert_array_equal(start.velocity, 0.0)
    np.testing.assert_allclose(start.acceleration, 6.0 * DELTA / duration ** 2)
    middle = reference.sample(duration / 2)
    np.testing.assert_allclose(middle.position, START + DELTA / 2, atol=1e-15)
    np.testing.assert_allclose(middle.velocity, 1.5 * DELTA / duration)
    np.testing.assert_allclose(middle.acceleration, 0.0, atol=1e-15)
    for t_s in (duration, duration + 1.0):
        sample = reference.sample(t_s)
        np.testing.assert_array_equal(sample.position, TARGET)
        np.testing.assert_array_equal(sample.velocity, 0.0)
        np.testing.assert_array_equal(sample.acceleration, 0.0)


@pytest.mark.parametrize('tau', [0.05, 0.4, 0.77, 1.0, 1.3, 1.95])
def test_cubic_derivatives_match_finite_differences(tau):
    """Cubic ẏ̄ is the central difference of ȳ and ÿ̄ that of ẏ̄ (to 1e-6)."""
    t0, h = 0.25, 1e-5
    reference = CubicReference(START, TARGET, 2.0, start_time_s=t0)
    t_s = t0 + tau
    before, now, after = (reference.sample(t_s + d) for d in (-h, 0.0, h))
    np.testing.assert_allclose(now.velocity, (after.position - before.position) / (2 * h),
                               atol=1e-6)
    np.testing.assert_allclose(now.acceleration,
                               (after.velocity - before.velocity) / (2 * h), atol=1e-6)


@pytest.mark.parametrize('accumulate', [False, True])
def test_ramp_jumps_at_exact_cycles(accumulate):
    """Ramp stepped at period_s jumps by Δy/n exactly every n_c cycles and ends on target."""
    steps_n, cycles_per_step, period_s, t0 = 5, 3, 0.001, 0.1
    reference = RampReference(START, TARGET, steps_n, cycles_per_step, period_s, t0)
    assert reference.duration_s == pytest.approx(steps_n * cycles_per_step * period_s)
    t_s = t0
    for cycle in range(steps_n * cycles_per_step + 10):
        if not accumulate:
            t_s = t0 + cycle * period_s
        sample = reference.sample(t_s)
        steps = min(cycle // cycles_per_step, steps_n)
        np.testing.assert_allclose(sample.position, START + DELTA * steps / steps_n,
                                   atol=1e-15)
        np.testing.assert_array_equal(sample.velocity, 0.0)
        np.testing.assert_array_equal(sample.acceleration, 0.0)
        if cycle >= steps_n * cycles_per_step:
            np.testing.assert_array_equal(sample.position, TARGET)
        t_s += period_s


def test_ramp_between_cycles_and_before_start():
    """Ramp holds start before start_time and holds each stair until the next boundary."""
    reference = RampReference(START, TARGET, 2, 10, 0.01, start_time_s=1.0)
    np.testing.assert_array_equal(reference.sample(0.5).position, START)
    np.testing.assert_array_equal(reference.sample(1.0995).position, START)
    np.testing.assert_allclose(reference.sample(1.1).position, START + DELTA / 2)
    np.testing.assert_allclose(reference.sample(1.1995).position, START + DELTA / 2)
    np.testing.assert_array_equal(reference.sample(1.2).position, TARGET)


@pytest.mark.parametrize('direction', [1, -1])
def test_circle_one_turn(direction):
    """Circle: angle rate ±2π/period, one period later start ± 2π, r and z held at target."""
    start = np.array([0.2, 0.5, 0.0])
    target = np.array([0.175, 123.0, 0.3])
    reference = CircleReference(start, target, angle_index=1, period_s=10.0,
                                direction=direction)
    assert reference.duration_s == 10.0
    quarter = reference.sample(2.5)
    np.testing.assert_allclose(quarter.position, [0.175, 0.5 + direction * math.pi / 2, 0.3])
    np.testing.assert_allclose(quarter.velocity, [0.0, direction * 2 * math.pi / 10.0, 0.0])
    np.testing.assert_array_equal(quarter.acceleration, 0.0)
    for t_s in (10.0, 15.0):
        done = reference.sample(t_s)
        np.testing.assert_allclose(done.position, [0.175, 0.5 + direction * 2 * math.pi, 0.3])
        np.testing.assert_array_equal(done.velocity, 0.0)
    np.testing.assert_allclose(reference.target, [0.175, 0.5 + direction * 2 * math.pi, 0.3])


def test_circle_several_turns():
    """Circle with turns=2 is at start + 2π after one period and still moving."""
    reference = CircleReference([0.175, 1.0, 0.0], [0.175, 0.0, 0.0], 1, period_s=4.0,
                                turns=2.0, start_time_s=1.0)
    assert reference.duration_s == 8.0
    np.testing.assert_array_equal(reference.sample(0.5).position, [0.175, 1.0, 0.0])
    sample = reference.sample(5.0)
    assert sample.position[1] == pytest.approx(1.0 + 2 * math.pi, abs=1e-12)
    assert sample.velocity[1] == pytest.approx(2 * math.pi / 4.0)
    assert reference.sample(9.0).position[1] == pytest.approx(1.0 + 4 * math.pi, abs=1e-12)


@pytest.mark.parametrize('direction', [1, -1])
def test_circle_ramp_turns_the_same_angle_smoothly(direction):
    """Ramped circle: rate 0 -> ±2π/period -> 0, same angle turned, T = turns·period + ramp."""
    reference = CircleReference([0.2, 0.5, 0.0], [0.2, 0.0, 0.1], 1, period_s=10.0,
                                direction=direction, ramp_s=1.0, start_time_s=2.0)
    rate = direction * 2 * math.pi / 10.0
    assert reference.duration_s == 11.0
    start = reference.sample(2.0)
    assert start.velocity[1] == 0.0 and start.acceleration[1] == 0.0
    assert start.position[1] == 0.5
    assert reference.sample(2.5).velocity[1] == pytest.approx(0.5 * rate)
    cruise = reference.sample(7.0)
    assert cruise.velocity[1] == pytest.approx(rate)
    assert cruise.position[1] == pytest.approx(0.5 + rate * 4.5)
    assert cruise.acceleration[1] == 0.0
    assert reference.sample(12.5).velocity[1] == pytest.approx(0.5 * rate)
    end = reference.sample(13.0 - 1e-12)
    assert end.velocity[1] == pytest.approx(0.0, abs=1e-9)
    assert end.position[1] == pytest.approx(0.5 + direction * 2 * math.pi, abs=1e-9)
    np.testing.assert_allclose(reference.sample(13.0).position,
                               [0.2, 0.5 + direction * 2 * math.pi, 0.1])


@pytest.mark.parametrize('tau', [0.2, 0.5, 0.999, 1.0, 1.001, 5.0, 9.9, 10.0, 10.6])
def test_circle_ramp_derivatives_match_finite_differences(tau):
    """Ramped circle: ẏ̄ and ÿ̄ are the central differences of ȳ and ẏ̄, across the blends."""
    h = 1e-6
    reference = CircleReference([0.2, 0.5, 0.0], [0.2, 0.0, 0.1], 1, period_s=4.0,
                                turns=2.5, ramp_s=1.0)
    before, now, after = (reference.sample(tau + d) for d in (-h, 0.0, h))
    np.testing.assert_allclose(now.velocity, (after.position - before.position) / (2 * h),
                               atol=1e-6)
    np.testing.assert_allclose(now.acceleration,
                               (after.velocity - before.velocity) / (2 * h), atol=1e-4)


def test_carrot_advances_only_when_passed_and_never_beyond_final():
    """Carrot: φ̄ = φ + Δφ, moved only when φ reaches it, clamped at the final angle."""
    reference = CrankCarrotReference([0.175, 0.0, 0.0], [0.175, 1.0, 0.1], 1, 0.3)
    assert reference.duration_s == math.inf

    def carrot(phi):
        return reference.sample(0.0, measured=[0.17, phi, 0.0]).position

    np.testing.assert_allclose(carrot(0.0), [0.175, 0.3, 0.1])
    assert carrot(0.1)[1] == pytest.approx(0.3)
    assert carrot(0.299)[1] == pytest.approx(0.3)
    assert carrot(-0.5)[1] == pytest.approx(0.3)
    assert carrot(0.3)[1] == pytest.approx(0.6)
    assert carrot(0.65)[1] == pytest.approx(0.95)
    assert carrot(0.96)[1] == 1.0
    assert carrot(1.5)[1] == 1.0
    assert carrot(0.2)[1] == 1.0
    sample = reference.sample(0.0, measured=[0.17, 0.2, 0.0])
    np.testing.assert_array_equal(sample.velocity, 0.0)
    np.testing.assert_array_equal(sample.acceleration, 0.0)


def test_carrot_decreasing_direction():
    """Carrot toward a smaller final angle leads by −Δφ and stops at the final angle."""
    reference = CrankCarrotReference([0.0], [-0.5], 0, 0.2)
    assert reference.sample(0.0, measured=[0.0]).position[0] == pytest.approx(-0.2)
    assert reference.sample(0.0, measured=[-0.1]).position[0] == pytest.approx(-0.2)
    assert reference.sample(0.0, measured=[-0.2]).position[0] == pytest.approx(-0.4)
    assert reference.sample(0.0, measured=[-0.45]).position[0] == -0.5


def test_carrot_at_final_angle_stays():
    """A carrot whose start angle is already the final angle holds the final angle."""
    reference = CrankCarrotReference([0.0, 0.7], [0.0, 0.7], 1, 0.2)
    for phi in (0.0, 0.7, 2.0):
        assert reference.sample(0.0, measured=[0.0, phi]).position[1] == 0.7


def test_carrot_before_start_and_needs_measured():
    """Carrot holds start before start_time; after it, a missing or bad y is an InputError."""
    reference = CrankCarrotReference([0.0, 0.0], [1.0, 2.0], 1, 0.2, start_time_s=1.0)
    np.testing.assert_array_equal(reference.sample(0.5).position, [0.0, 0.0])
    for measured in (None, [0.0], [0.0, math.nan]):
        with pytest.raises(InputError) as info:
            reference.sample(1.0, measured=measured)
        assert info.value.field == 'measured'
    assert reference.carrot_angle == 0.0


@pytest.mark.parametrize('kind', REFERENCE_KINDS)
@pytest.mark.parametrize('restart_s', [0.3, 0.9, 5.0])
def test_restarted_is_continuous(kind, restart_s):
    """restarted() keeps kind and parameters and starts from ȳ(t) toward the new target."""
    new_target = np.array([-0.3, 1.4, 0.2])
    measured = np.array([0.0, 0.1, 0.0])
    reference = _make(kind, start_time_s=0.1)
    if kind == 'crank_carrot':
        reference.sample(0.2, measured=measured)
    before = reference.sample(restart_s, measured=measured).position
    restarted = reference.restarted(restart_s, new_target, measured=measured)
    assert type(restarted) is type(reference)
    assert restarted.start_time_s == restart_s
    np.testing.assert_array_equal(restarted.start, before)
    if kind != 'circle':
        np.testing.assert_array_equal(restarted.target, new_target)
    after = restarted.sample(restart_s, measured=measured).position
    if kind == 'step':
        expected = new_target  # a step is at its target from its start on
    elif kind in ('circle', 'crank_carrot'):
        expected = new_target.copy()  # angle continuous, r and z held at the target
        expected[1] = before[1]
    else:
        expected = before
    np.testing.assert_allclose(after, expected, atol=1e-12)
    for name in PARAMS[kind]:
        assert getattr(restarted, name) == getattr(reference, name)


def test_restarted_cubic_reaches_new_target():
    """A restarted cubic reaches the new target one duration after the restart."""
    reference = CubicReference(START, TARGET, 2.0)
    restarted = reference.restarted(1.0, [0.0, 0.0, 0.0])
    np.testing.assert_array_equal(restarted.sample(3.0).position, 0.0)
    np.testing.assert_allclose(restarted.sample(1.0).position, START + DELTA / 2)


def test_restarted_carrot_does_not_change_state():
    """restarted() on a carrot leaves the old reference's carrot where it was."""
    reference = CrankCarrotReference([0.0], [1.0], 0, 0.2)
    reference.sample(0.0, measured=[0.0])
    reference.restarted(0.1, [2.0], measured=[0.5])
    assert reference.carrot_angle == pytest.approx(0.2)


def test_restarted_rejects_bad_target():
    """restarted() rejects a mis-shaped or non-finite target with InputError('target')."""
    reference = LinearReference(START, TARGET, 1.0)
    for bad in ([1.0, 2.0], [1.0, math.inf, 0.0], 'abc'):
        with pytest.raises(InputError) as info:
            reference.restarted(0.5, bad)
        assert info.value.field == 'target'
    with pytest.raises(InputError) as info:
        reference.restarted(math.nan, TARGET)
    assert info.value.field == 't_s'


@pytest.mark.parametrize('kind, start, target, params, field', [
    ('linear', [0.0, math.nan], [1.0, 1.0], {'duration_s': 1.0}, 'reference.start'),
    ('linear', [[0.0, 1.0]], [1.0, 1.0], {'duration_s': 1.0}, 'reference.start'),
    ('linear', [], [], {'duration_s': 1.0}, 'reference.start'),
    ('linear', ['a', 'b'], [1.0, 1.0], {'duration_s': 1.0}, 'reference.start'),
    ('step', [0.0, 0.0], [1.0], {}, 'reference.target'),
    ('step', [0.0, 0.0], [1.0, math.inf], {}, 'reference.target'),
    ('linear', [0.0], [1.0], {'duration_s': 0.0}, 'reference.duration_s'),
    ('cubic', [0.0], [1.0], {'duration_s': math.inf}, 'reference.duration_s'),
    ('cubic', [0.0], [1.0], {'duration_s': -1.0}, 'reference.duration_s'),
    ('cubic', [0.0], [1.0], {'duration_s': '2'}, 'reference.duration_s'),
    ('cubic', [0.0], [1.0], {}, 'reference.duration_s'),
    ('ramp', [0.0], [1.0], {'steps_n': 0, 'cycles_per_step': 1, 'period_s': 0.01},
     'reference.steps_n'),
    ('ramp', [0.0], [1.0], {'steps_n': 2.0, 'cycles_per_step': 1, 'period_s': 0.01},
     'reference.steps_n'),
    ('ramp', [0.0], [1.0], {'steps_n': 2, 'cycles_per_step': True, 'period_s': 0.01},
     'reference.cycles_per_step'),
    ('ramp', [0.0], [1.0], {'steps_n': 2, 'cycles_per_step': -3, 'period_s': 0.01},
     'reference.cycles_per_step'),
    ('ramp', [0.0], [1.0], {'steps_n': 2, 'cycles_per_step': 1, 'period_s': math.nan},
     'reference.period_s'),
    ('circle', [0.0, 0.0], [0.0, 0.0], {'angle_index': 2}, 'reference.angle_index'),
    ('circle', [0.0, 0.0], [0.0, 0.0], {'angle_index': -1}, 'reference.angle_index'),
    ('circle', [0.0, 0.0], [0.0, 0.0], {'angle_index': 1, 'period_s': 0},
     'reference.period_s'),
    ('circle', [0.0, 0.0], [0.0, 0.0], {'angle_index': 1, 'turns': 0.0}, 'reference.turns'),
    ('circle', [0.0, 0.0], [0.0, 0.0], {'angle_index': 1, 'direction': 2},
     'reference.direction'),
    ('circle', [0.0, 0.0], [0.0, 0.0], {'angle_index': 1, 'period_s': 2.0, 'ramp_s': 2.5},
     'reference.ramp_s'),
    ('circle', [0.0, 0.0], [0.0, 0.0], {'angle_index': 1, 'ramp_s': -0.1},
     'reference.ramp_s'),
    ('crank_carrot', [0.0, 0.0], [0.0, 1.0], {'angle_index': 1, 'lead_rad': 0.0},
     'reference.lead_rad'),
    ('crank_carrot', [0.0, 0.0], [0.0, 1.0], {'angle_index': 1.0, 'lead_rad': 0.1},
     'reference.angle_index'),
    ('crank_carrot', [0.0, 0.0], [0.0, 1.0], {'lead_rad': 0.1}, 'reference.angle_index'),
    ('step', [0.0], [1.0], {'duration_s': 1.0}, 'reference.duration_s'),
    ('linear', [0.0], [1.0], {'duration_s': 1.0, 'bogus': 3}, 'reference.bogus'),
])
def test_validation_errors_name_the_field(kind, start, target, params, field):
    """Every invalid, missing or unknown configuration value is rejected naming its field."""
    with pytest.raises((ConfigError, TypeError)) as info:
        make_reference(kind, start, target, **params)
    assert info.value.field == field


def test_unknown_kind_lists_valid_kinds():
    """An unknown kind raises ConfigError('reference.kind') listing every valid kind."""
    with pytest.raises(ConfigError) as info:
        make_reference('spline', [0.0], [1.0])
    assert info.value.field == 'reference.kind'
    for kind in REFERENCE_KINDS:
        assert kind in str(info.value)
    with pytest.raises(TypeError) as info:
        make_reference(None, [0.0], [1.0])
    assert info.value.field == 'reference.kind'


def test_bad_start_time_names_field():
    """A non-finite start time is rejected as reference.start_time_s."""
    with pytest.raises(ConfigError) as info:
        make_reference('step', [0.0], [1.0], start_time_s=math.inf)
    assert info.value.field == 'reference.start_time_s'


def test_reference_parameters_lists_defaults():
    """reference_parameters() reports each kind's parameters, None where required."""
    assert reference_parameters('circle') == {
        'angle_index': None, 'period_s': 10.0, 'turns': 1.0, 'direction': 1, 'ramp_s': 0.0}
    assert reference_parameters('step') == {}


def test_sample_rejects_non_finite_time():
    """sample() with a non-finite time raises InputError('t_s')."""
    reference = CubicReference(START, TARGET, 1.0)
    with pytest.raises(InputError) as info:
        reference.sample(math.nan)
    assert info.value.field == 't_s'
