"""Tests of takegaki_control.ros.wire: the nodes' wire contract."""

from types import SimpleNamespace

import numpy as np
from takegaki_control.ros import wire


def test_adaptive_gain_names_and_values_decode_back_in_any_order():
    """Encoding the gains by name and decoding a shuffled message gives the same gains."""
    components = ('x', 'y')
    rng = np.random.default_rng(1)
    gains = {name: rng.normal(size=(2, 2)) for name in ('K1', 'K2', 'K3')}
    gains['k'] = rng.normal(size=2)
    names = wire.adaptive_gain_names(components)
    values = wire.adaptive_gain_values(gains)
    assert len(names) == len(values) == 3 * 4 + 2 and names[1] == 'K1.x.y'
    order = rng.permutation(len(names))
    layout = wire.adaptive_gain_layout([names[i] for i in order], components)
    decoded = wire.adaptive_gains_from(layout, values[order], len(components))
    for name in gains:
        np.testing.assert_array_equal(decoded[name], gains[name])


def test_an_incomplete_or_foreign_gain_list_has_no_layout():
    """A missing entry, an unknown component or another name gives None."""
    names = wire.adaptive_gain_names(('x',))
    assert wire.adaptive_gain_layout(names[:-1], ('x',)) is None
    assert wire.adaptive_gain_layout(names[:-1] + ['k.z'], ('x',)) is None
    assert wire.adaptive_gain_layout(names[:-1] + ['W.x'], ('x',)) is None


def test_stamps_convert_both_ways_and_status_names_follow_diagnostic_updater():
    """stamp_ns and stamp_parts are inverse; '<node name>: <task>' without the namespace."""
    stamp = SimpleNamespace(sec=12, nanosec=345)
    assert wire.stamp_ns(stamp) == 12_000_000_345
    assert wire.stamp_parts(12_000_000_345) == (12, 345)
    assert wire.status_name('/ns/servo', wire.SERVO_TASK) == 'servo: control loop'
    assert 'bridge' in wire.former_status_names('/servo')['bridge']
    assert wire.relative(wire.JOINT_STATES) == 'joint_states'


def test_sim_times_round_trip_through_a_stamp_in_integer_nanoseconds():
    """Sim time t_k = k·P (P = 1 ms) goes to a message stamp and back exactly (the bridge's)."""
    for k in (0, 1, 999, 1000, 123456789):
        sec, nanosec = wire.stamp_parts(k * 1_000_000)
        assert wire.stamp_ns(SimpleNamespace(sec=sec, nanosec=nanosec)) == k * 1_000_000


def test_stamp_seconds_are_the_seconds_a_node_reads_from_the_stamp():
    """stamp_seconds(t_ns) is bit for bit stamp_s of the stamp of t_ns (not k·P, not t_ns/1e9).

    For P = 50 ms, k·P and sec + nanosec·1e-9 differ in the last bit at some k (k = 3:
    0.15000000000000002 against 0.15): the servo node sees the latter.
    """
    period_ns = 50_000_000
    differs = 0
    for k in range(400):
        sec, nanosec = wire.stamp_parts(k * period_ns)
        seen = wire.stamp_s(SimpleNamespace(sec=sec, nanosec=nanosec))
        assert wire.stamp_seconds(k * period_ns) == seen
        differs += seen != k * 0.05
    assert differs > 0
