"""Tests of takegaki_control.runners.inprocess_runner: the Servo steps the emulated arm."""

import json
import math
import os
from types import SimpleNamespace

import numpy as np
import pytest

from takegaki_control.analysis import compute_metrics, TimeSeries
from takegaki_control.errors import ConfigError, InputError
from takegaki_control.law.servo import Servo
from takegaki_control.ros import wire
from takegaki_control.runners import inprocess_runner
from takegaki_control.runners.inprocess_runner import (component_units, run_inprocess,
                                                       run_scenario_inprocess, servo_times)
from takegaki_control.runners.scenario import Scenario

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENARIOS = os.path.join(ROOT, 'config', 'scenarios')
THETA4 = {'name': 'theta4', 'weights': {'joint2': 1, 'joint3': 1, 'joint4': 1}}
BASE = {
    'name': 'short',
    'arm': {'urdf': 'si_4dof.urdf', 'initial_positions': [0.0, -0.3, 1.2, 1.57],
            'initial_positions_frame': 'absolute'},
    'servo': {'system': ['x', 'y', 'z', THETA4],
              'gains': {'W': [30, 30, 30, 5], 'Q2': [15, 20, 15, 5]},
              'reference': {'kind': 'step', 'delta': [0.1, 0.05, 0.05, 0.0]}},
    'duration_s': 0.3,
}


def _scenario(**overrides):
    return Scenario.from_dict(BASE).variant(overrides) if overrides else Scenario.from_dict(BASE)


def _without_timing(series):
    return {name: series[name] for name in series.columns if name != 'cycle_latency_s'}


def test_run_is_deterministic():
    """Two runs of one scenario give bit-identical series (compute times aside)."""
    first, second = run_inprocess(_scenario()).series, run_inprocess(_scenario()).series
    a, b = _without_timing(first), _without_timing(second)
    assert a.keys() == b.keys()
    for name in a:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)


def test_servo_steps_at_the_times_the_servo_node_reads_from_the_stamps():
    """The in-process servo clock is the servo node's: sec + nanosec·1e-9 of k·P in ns.

    A 50 ms period over 3 s: the sample times equal, bit for bit, what a servo node reads
    from the bridge's integer-nanosecond stamps (some differ from k·P in the last bit),
    so a lock-step run over ROS can equal the in-process run exactly.
    """
    scenario = _scenario(period_s=0.05, duration_s=3.0)
    t_s = run_inprocess(scenario).series.t_s
    stamps = [wire.stamp_s(SimpleNamespace(sec=sec, nanosec=nanosec)) for sec, nanosec in
              (wire.stamp_parts(k * 50_000_000) for k in range(len(t_s)))]
    assert len(t_s) == 61
    assert t_s.tolist() == stamps
    assert np.any(t_s != np.arange(len(t_s)) * 0.05)


@pytest.mark.parametrize('period_s,count', [
    (0.001, 200_001), (0.0098, 20_001), (0.0198, 10_001), (0.05, 10_001),
    (0.000123457, 50_001)])
def test_servo_times_equal_stamp_seconds_bit_for_bit(period_s, count):
    """The vectorised servo times equal stamp_seconds(k P) of every cycle, to the last bit.

    Up to 200 s (seconds > 2^31 ns) at the shipped periods and an odd one; some
    differ from k P, so the test sees the stamp arithmetic, not k P.
    """
    period_ns = round(period_s * 1e9)
    times = servo_times(period_ns, count)
    expected = [wire.stamp_seconds(k * period_ns) for k in range(count)]
    assert type(times[0]) is float and len(times) == count
    assert times == expected
    assert any(t != k * period_s for k, t in enumerate(expected))


class _RecordingServo(Servo):
    """A Servo that keeps a deep copy of every record it returns (and of its inputs)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.kept = []

    def step(self, t_s, q, q_dot=None, measured=None):
        """Step, and keep copies of the state in and the record out."""
        q_in, q_dot_in = np.array(q), np.array(q_dot)
        torque, record = super().step(t_s, q, q_dot, measured)
        copies = {name: np.array(getattr(record, name)) for name in (
            'y', 'y_dot', 'y_ref', 'y_ref_dot', 'y_ref_ddot', 'error', 'integral',
            'torque_unclamped', 'torque', 'saturated')}
        copies.update(potential_energy=record.potential_energy, q=q_in, q_dot=q_dot_in)
        self.kept.append(copies)
        return torque, record


def _crank_scenario(duration_s=1.0):
    return _scenario(
        duration_s=duration_s,
        arm={'initial_positions': [0.0, -0.7, 1.5, 1.57]},
        crank={'radius_m': 0.175, 'initial_angle_rad': math.pi},
        servo={'system': [{'name': 'crank', 'type': 'measured_crank', 'radius_m': 1.0}, 'z',
                          THETA4],
               'gains': {'W': [3, 100, 3], 'Q2': [1, 50, 3], 'Q1': 0.5},
               'reference': {'kind': 'crank_carrot', 'delta': [1.0, 0.0, 0.0],
                             'angle_index': 0, 'lead_rad': 0.1}})


@pytest.mark.parametrize('case', ['plain', 'delayed', 'adaptive', 'periodic', 'target',
                                  'amplifier', 'crank'])
def test_series_rows_equal_what_each_cycle_computed(monkeypatch, case):
    """Every row equals that cycle's servo record and state, bit for bit (the loop packs them).

    Covers the compiled law and the numpy ones (adaptive, periodic phi), the
    'target' bias, a delay, the emulated arm with amplifiers (their saturation
    ORed in) and the crank. The energies are the per-cycle ones: the kinetic
    part is RobotModel.kinetic_energy of the row, H adds the record's spring
    part and, for 'target', V(x) - V(x_bar) - g(x_bar)^T (x - x_bar).
    """
    scenario = {
        'plain': lambda: _scenario(),
        'delayed': lambda: _scenario(computation_delay_cycles=2),
        'adaptive': lambda: Scenario.from_file(os.path.join(SCENARIOS, 'fig6_13.yaml')).variant(
            {'duration_s': 0.2}),
        'periodic': lambda: Scenario.from_file(os.path.join(SCENARIOS, 'fig6_7.yaml')).variant(
            {'duration_s': 0.2}),
        'target': lambda: Scenario.from_file(os.path.join(SCENARIOS, 'fig6_2.yaml')).variant(
            {'duration_s': 0.3}),
        'amplifier': lambda: _scenario(devices={'amplifier': {
            'torque_constant_nm_per_a': 1.0, 'current_limit_a': 5.0}}),
        'crank': lambda: _crank_scenario(duration_s=0.2),
    }[case]()
    servos = []

    def recording_servo(*args, **kwargs):
        servos.append(_RecordingServo(*args, **kwargs))
        return servos[-1]
    monkeypatch.setattr(inprocess_runner, 'Servo', recording_servo)
    series = run_inprocess(scenario).series
    kept = servos[0].kept
    assert len(kept) == len(series) == scenario.cycles + 1
    model = scenario.model
    for name in ('y', 'y_dot', 'y_ref', 'y_ref_dot', 'y_ref_ddot', 'error', 'integral',
                 'torque_unclamped', 'torque', 'potential_energy'):
        expected = np.array([row[name] for row in kept])
        assert series[name].dtype == expected.dtype, name
        np.testing.assert_array_equal(series[name], expected, err_msg=name)
    record_saturated = np.array([row['saturated'] for row in kept])
    assert np.all(series['saturated'] >= record_saturated)  # the devices' flags ORed in
    if case == 'amplifier':
        assert np.any(series['saturated'] != record_saturated)
    else:
        np.testing.assert_array_equal(series['saturated'], record_saturated)
    if scenario.devices.enabled('potentiometer') or case in ('amplifier', 'crank'):
        assert not series.metadata['direct']
    else:  # the servo saw the true state, as recorded
        np.testing.assert_array_equal(series['q'], [row['q'] for row in kept])
    np.testing.assert_array_equal(series['q_dot'], [row['q_dot'] for row in kept])
    kinetic = [model.kinetic_energy(q, q_dot) for q, q_dot in zip(series['q'], series['q_dot'])]
    np.testing.assert_array_equal(series['kinetic_energy'], kinetic)
    lyapunov = [energy + row['potential_energy'] for energy, row in zip(kinetic, kept)]
    if case == 'target':
        q_bar = np.linalg.solve(inprocess_runner.joint_space_map(servos[0].task),
                                servos[0].reference.target)
        bias = model.potential(q_bar), model.gravity(q_bar)
        lyapunov = [value + (model.potential(q) - bias[0] - float(bias[1] @ (q - q_bar)))
                    for value, q in zip(lyapunov, series['q'])]
        assert not np.array_equal(lyapunov, series['kinetic_energy'] + series['potential_energy'])
    np.testing.assert_array_equal(series['lyapunov'], lyapunov)
    assert series['t_s'].tolist() == [wire.stamp_seconds(k * round(scenario.period_s * 1e9))
                                      for k in range(len(series))]


def test_strided_record_arrays_are_recorded_as_they_are(monkeypatch):
    """A record array that is a strided view (no contiguous bytes) is recorded by value."""
    class Strided(Servo):
        def step(self, *args, **kwargs):
            torque, record = super().step(*args, **kwargs)
            record.y = np.repeat(record.y, 2)[::2]
            assert not record.y.flags.c_contiguous
            return torque, record
    plain = run_inprocess(_scenario()).series
    monkeypatch.setattr(inprocess_runner, 'Servo', Strided)
    strided = run_inprocess(_scenario()).series
    for name in _without_timing(plain):
        np.testing.assert_array_equal(strided[name], plain[name], err_msg=name)


def test_a_record_array_of_another_size_is_an_error(monkeypatch):
    """A servo record whose y has the wrong size cannot be packed: InputError, not a bad series."""
    class Misshapen(Servo):
        def step(self, *args, **kwargs):
            torque, record = super().step(*args, **kwargs)
            if record.t_s > 0.1:
                record.y = np.append(record.y, 0.0)
            return torque, record
    monkeypatch.setattr(inprocess_runner, 'Servo', Misshapen)
    with pytest.raises(InputError) as error:
        run_inprocess(_scenario())
    assert error.value.field == 'series.row'


def test_direct_plant_path_equals_the_emulated_arm():
    """The ideal-arm fast path gives the same series, bit for bit, as stepping EmulatedArm."""
    scenario = _scenario(period_s=0.002, computation_delay_cycles=1)
    direct, emulated = run_inprocess(scenario), run_inprocess(scenario, direct=False)
    assert direct.series.metadata['direct'] and not emulated.series.metadata['direct']
    a, b = _without_timing(direct.series), _without_timing(emulated.series)
    for name in a:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    with pytest.raises(ConfigError):
        run_inprocess(_scenario(devices={'potentiometer': {'resolution_rad': 0.001}}),
                      direct=True)


def test_series_layout():
    """N + 1 samples at t = k P, the documented columns, names, units and metadata."""
    result = run_inprocess(_scenario())
    series = result.series
    assert len(series) == 301
    np.testing.assert_allclose(series.t_s, 1e-3 * np.arange(301), atol=1e-15)
    for name, shape in (('q', (4,)), ('q_dot', (4,)), ('torque', (4,)), ('saturated', (4,)),
                        ('y', (4,)), ('y_ref', (4,)), ('y_ref_ddot', (4,)), ('error', (4,)),
                        ('lyapunov', ()), ('kinetic_energy', ()), ('potential_energy', ()),
                        ('cycle_latency_s', ())):
        assert series[name].shape == (301,) + shape, name
    assert series.component_names == ('x', 'y', 'z', 'theta4')
    assert series.joint_names == ('joint1', 'joint2', 'joint3', 'joint4')
    assert series.metadata['component_units'] == {'x': 'm', 'y': 'm', 'z': 'm',
                                                  'theta4': 'rad'}
    assert series.metadata['period_s'] == 1e-3 and series.metadata['scenario'] == 'short'
    assert 'K1' not in series and 'hand_position' not in series
    np.testing.assert_allclose(series['y'][0], [0.5887073, 0.0, -0.7546197, 1.57], atol=1e-6)
    assert result.real_time_factor > 0.0 and result.cycle_wall_time_s > 0.0
    assert np.all(series['cycle_latency_s'] > 0.0)
    assert not series['missed'].any()  # no deadline in-process, whatever the host's load
    assert compute_metrics(series)['run']['missed_cycles'] == 0


def test_kinetic_energy_uses_the_model_inertia():
    """The kinetic part of H equals 1/2 x_dot^T R(x) x_dot with R = RobotModel.mass_matrix."""
    scenario = _scenario()
    series = run_inprocess(scenario).series
    for k in (10, 150, 300):
        q, q_dot = series['q'][k], series['q_dot'][k]
        expected = 0.5 * q_dot @ scenario.model.mass_matrix(q) @ q_dot
        assert series['kinetic_energy'][k] == pytest.approx(expected, rel=1e-12, abs=1e-15)
    np.testing.assert_allclose(series['lyapunov'],
                               series['kinetic_energy'] + series['potential_energy'])


def test_computation_delay_shifts_the_command_by_one_period():
    """With a one-cycle delay the first period gets the first command, then commands lag by P."""
    plain = run_inprocess(_scenario()).series
    delayed = run_inprocess(_scenario(computation_delay_cycles=1)).series
    np.testing.assert_array_equal(plain['q'][:2], delayed['q'][:2])
    assert not np.array_equal(plain['q'][2], delayed['q'][2])
    assert np.max(np.abs(delayed['error'] - plain['error'])) < 0.01


def test_coarse_servo_period_with_physics_substeps():
    """A 5 ms servo period over 1 ms physics steps samples every 5 ms and still converges."""
    series = run_inprocess(_scenario(period_s=0.005, physics_step_s=0.001,
                                     duration_s=2.0)).series
    np.testing.assert_allclose(np.diff(series.t_s), 0.005)
    assert np.max(np.abs(series['error'][-1, :3])) < 0.005


def test_payload_event_reaches_the_plant():
    """A 2 kg payload at t = 0, unknown to g(x), makes the hand sag below the held target."""
    hold = {'servo': {'reference': {'delta': [0.0, 0.0, 0.0, 0.0]}}}
    free = run_inprocess(_scenario(**hold)).series
    loaded = run_inprocess(_scenario(**hold, events=[
        {'type': 'payload', 'time_s': 0.0, 'link': 'hand', 'mass_kg': 2.0}])).series
    assert np.max(np.abs(free['error'][:, 2])) < 1e-6
    assert loaded['error'][-1, 2] < -0.05


def test_potentiometer_quantises_what_the_servo_sees():
    """With potentiometers of resolution pi/2048 the servo's joint-servo y are multiples of it."""
    resolution = math.pi / 2048
    scenario = Scenario.from_file(os.path.join(SCENARIOS, 'fig6_2.yaml')).variant(
        {'duration_s': 0.2, 'devices': {'potentiometer': {'resolution_rad': resolution}}})
    series = run_inprocess(scenario).series
    steps = series['y'] / resolution
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-6)
    assert not np.allclose(series['q'] / resolution, np.round(series['q'] / resolution))


def test_amplifier_saturation_is_flagged():
    """A current limit below the gravity torque saturates; the series flags those cycles.

    The last sample only records the final state (no period follows), so only
    the servo's own effort limit can flag it.
    """
    series = run_inprocess(_scenario(devices={'amplifier': {
        'torque_constant_nm_per_a': 1.0, 'current_limit_a': 5.0}})).series
    assert np.all(series['saturated'][:-1, 1])
    assert not np.any(series['saturated'][:, 0])


def test_crank_scenario_records_the_crank_angle():
    """A crank at the hand, measured-crank servo and carrot reference: the crank turns."""
    series = run_inprocess(_crank_scenario()).series
    np.testing.assert_array_equal(series['crank_angle'], series['y'][:, 0])
    assert series['crank_angle'][-1] - series['crank_angle'][0] > 0.1
    hand = series['hand_position']
    centre = hand[0] + [0.175, 0.0, 0.0]
    np.testing.assert_allclose(np.hypot(*(hand[:, :2] - centre[:2]).T), 0.175, atol=1e-3)


def test_phi_error_passes_pi_without_a_jump():
    """fig6_7 starts at phi = pi: y wraps to -pi, the phi error stays small and continuous."""
    scenario = Scenario.from_file(os.path.join(SCENARIOS, 'fig6_7.yaml')).variant(
        {'duration_s': 1.0})
    series = run_inprocess(scenario).series
    phi, error = series['y'][:, 1], series['error'][:, 1]
    assert phi[0] == pytest.approx(math.pi)
    assert -math.pi < phi[-1] < 0.0  # passed +pi, wrapped
    assert np.max(np.abs(error)) < 0.05
    assert np.max(np.abs(np.diff(error))) < 1e-3


def test_component_units():
    """Units: hand position and r in m, angles in rad, orientation components unitless."""
    from takegaki_control import RobotModel, TaskSpace
    model = RobotModel.from_urdf(os.path.join(ROOT, 'config', 'urdf', 'arm_6dof.urdf'))
    task = TaskSpace.from_spec(model, ['x', 'r', 'phi', 'e2x', 'joint1', 'crank'])
    assert component_units(task) == {'x': 'm', 'r': 'm', 'phi': 'rad', 'e2x': '',
                                     'joint1': 'rad', 'crank': 'rad'}


def test_run_scenario_inprocess_writes_outputs(tmp_path):
    """metrics.json, figures and series are written, the comparison's own criteria checked."""
    import yaml

    values = dict(BASE, pass_criteria={'x.max_error': {'max': 1.0}, 'x.final_error': {'max': 0.0}},
                  compare={'label': 'soft', 'servo': {'gains': {'W': [10, 10, 10, 5]}},
                           'pass_criteria': {'x.max_error': {'max': 0.0}}})
    path = tmp_path / 'short.yaml'
    path.write_text(yaml.safe_dump(values))
    out = tmp_path / 'out'
    metrics = run_scenario_inprocess(str(path), str(out))
    with open(out / 'metrics.json') as stream:
        assert json.load(stream) == metrics
    assert set(metrics['components']) == {'x', 'y', 'z', 'theta4'}
    assert metrics['scenario']['name'] == 'short'
    assert metrics['compare']['label'] == 'soft'
    assert metrics['pass']['passed'] is False
    assert metrics['pass']['criteria']['x.max_error']['passed'] is True
    soft = metrics['pass']['criteria']['compare.x.max_error']  # the comparison's own criterion
    assert soft['passed'] is False
    assert soft['value'] == metrics['compare']['components']['x']['max_error']
    assert metrics['figures'] == ['summary.png', 'response.png', 'errors.png', 'torques.png',
                                  'xy_trace.png', 'lyapunov.png']
    assert metrics['inprocess']['real_time_factor'] > 0.0
    for name in metrics['figures'] + ['series.npz', 'series_soft.npz']:
        assert (out / name).stat().st_size > 0
    series = TimeSeries.load(str(out / 'series.npz'))
    assert len(series) == 301 and series.metadata['scenario'] == 'short'


def test_the_plant_simulates_arm_plant_urdf_while_the_servo_keeps_arm_urdf(tmp_path):
    """arm.plant_urdf (heavier links) changes the motion; the servo's model stays arm.urdf's."""
    from takegaki_control.sweeps.plant_urdf import scaled_mass_urdf

    nominal = Scenario.from_file(os.path.join(SCENARIOS, 'fig6_2.yaml')).variant(
        {'duration_s': 0.3, 'analysis': {'figures': False, 'save_series': False}})
    heavy = tmp_path / 'heavy.urdf'
    heavy.write_text(scaled_mass_urdf(nominal.urdf_path, {'link3': 1.5, 'link4': 1.5}),
                     encoding='utf-8')
    loaded = nominal.variant({'arm': {'plant_urdf': str(heavy)}})
    assert loaded.plant_urdf_path == str(heavy) and loaded.urdf_path == nominal.urdf_path
    np.testing.assert_array_equal(loaded.model.body_masses, nominal.model.body_masses)
    q_nominal = run_inprocess(nominal).series['q']
    q_loaded = run_inprocess(loaded).series['q']
    assert np.max(np.abs(q_loaded - q_nominal)) > 1e-3        # the plant is heavier
    other = tmp_path / 'other.urdf'
    other.write_text(open(nominal.urdf_path, encoding='utf-8').read().replace(
        'name="joint4"', 'name="wrist"'), encoding='utf-8')
    with pytest.raises(ConfigError) as error:
        nominal.variant({'arm': {'plant_urdf': str(other)}})
    assert str(error.value.field) == 'arm.plant_urdf'
