"""bag_replay: a recorded run back as a TimeSeries, from bags written here without ROS.

Each bag is what the bridge, the servo and the recorder leave for a run,
written with ``Rosbag2Writer`` from an in-process run of the same scenario
(no DDS, no domain). The messages go in by name in another joint order,
commands before the states they answer, with a later duplicate command
stamp (the servo's watchdog) and the bridge's diagnostics every 50 steps.
"""

import json
import math
import os

from conftest import ROOT
import numpy as np
import pytest
from takegaki_control import cli
from takegaki_control.analysis import compute_metrics
from takegaki_control.bag import Rosbag2Writer
from takegaki_control.errors import ConfigError
from takegaki_control.runners.bag_replay import (CUSTOM_DATA_MODE, CUSTOM_DATA_SCENARIO,
                                                 CUSTOM_DATA_SCENARIO_PATH, scenario_from_bag,
                                                 series_from_bag, wrap_periodic, write_bag_outputs)
from takegaki_control.runners.inprocess_runner import run_inprocess
from takegaki_control.runners.scenario import Scenario
from takegaki_control.task import TaskSpace
import yaml

SCENARIOS = os.path.join(ROOT, 'config', 'scenarios')
TYPES = {
    '/joint_states': 'sensor_msgs/msg/JointState',
    '/joint_commands': 'sensor_msgs/msg/JointState',
    '/servo/task_state': 'sensor_msgs/msg/JointState',
    '/servo/reference': 'sensor_msgs/msg/JointState',
    '/servo/adaptive_gains': 'sensor_msgs/msg/JointState',
    '/bridge/true_joint_states': 'sensor_msgs/msg/JointState',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
    '/parameter_events': 'rcl_interfaces/msg/ParameterEvent',
    '/crank/joint_states': 'sensor_msgs/msg/JointState',
    '/crank/grip_wrench': 'geometry_msgs/msg/WrenchStamped',
}
DOUBLE_ARRAY = 8
#: The bridge's /diagnostics status (diagnostic_updater's '<node name>: <task>').
BRIDGE_STATUS = 'bridge: simulation'


def _stamp(t_ns):
    return {'sec': t_ns // 1_000_000_000, 'nanosec': t_ns % 1_000_000_000}


def _header(t_ns):
    return {'stamp': _stamp(t_ns), 'frame_id': ''}


def _diagnostics(t_ns, name, values):
    return {'header': _header(t_ns), 'status': [
        {'level': 0, 'name': name, 'message': '', 'hardware_id': '',
         'values': [{'key': k, 'value': v} for k, v in values.items()]}]}


def _parameter_event(t_ns, node, name, value):
    return {'stamp': _stamp(t_ns), 'node': node, 'new_parameters': [], 'deleted_parameters': [],
            'changed_parameters': [{'name': name, 'value': {'type': DOUBLE_ARRAY,
                                                            'double_array_value': value}}]}


def latency_us(k):
    """The synthetic state-to-command latency of step k, us."""
    return 400.0 + (k % 7) * 10.0


def adaptive_names(components):
    """The servo's /servo/adaptive_gains names: K1.<row>.<column> ... then k.<component>."""
    return ([f'{gain}.{row}.{column}' for gain in ('K1', 'K2', 'K3') for row in components
             for column in components] + [f'k.{component}' for component in components])


def record(bag_dir, scenario, series, velocity=True, scenario_text=True, events=(),
           amplifier=None, torque=None, mode='lockstep', true_state=False, reading_offset=0.0,
           bridge_status=BRIDGE_STATUS):
    """Write the bag of ``series`` as the three nodes would; ``events``: (log ns, message).

    With ``true_state`` the true q, q_dot go to /bridge/true_joint_states and
    /joint_states carries q + ``reading_offset`` (a potentiometer's reading).
    ``bridge_status`` names the bridge's /diagnostics status.
    """
    model = scenario.model
    joints = list(model.joint_names)
    shuffled = list(reversed(joints)) + ['gripper']
    order = [joints.index(name) for name in reversed(joints)]
    names = list(series.component_names)
    period_ns = round(scenario.period_s * 1e9)
    custom = {CUSTOM_DATA_MODE: mode}
    if scenario_text:
        custom[CUSTOM_DATA_SCENARIO] = yaml.safe_dump(scenario.raw, sort_keys=False)
        custom[CUSTOM_DATA_SCENARIO_PATH] = scenario.source_path or ''
    torques = series['torque'] if torque is None else torque
    pending = sorted(events, key=lambda event: event[0])
    with Rosbag2Writer(bag_dir, custom_data=custom) as writer:
        for topic, type_name in TYPES.items():
            writer.add_topic(topic, type_name)
        samples = []
        for k, t_s in enumerate(series.t_s):
            t_ns = k * period_ns
            assert abs(t_s - t_ns * 1e-9) < 1e-12
            while pending and pending[0][0] <= t_ns:
                log_ns, (topic, message) = pending.pop(0)
                writer.write_message(topic, message, log_ns)
            q, q_dot = series['q'][k], series['q_dot'][k]
            if true_state:
                writer.write_message('/bridge/true_joint_states', {
                    'header': _header(t_ns), 'name': joints, 'position': list(q),
                    'velocity': list(q_dot)}, t_ns + 2)
            state = {'header': _header(t_ns), 'name': shuffled,
                     'position': [float(q[i]) + reading_offset for i in order] + [0.5],
                     'velocity': ([float(q_dot[i]) for i in order] + [0.0]) if velocity else []}
            command = {'header': _header(t_ns), 'name': joints,
                       'effort': [float(v) for v in torques[k]]}
            # The answer is logged before its state; a watchdog command repeats the stamp.
            writer.write_message('/joint_commands', command, t_ns + 1)
            writer.write_message('/joint_states', state, t_ns + 2)
            if 'crank_angle' in series:  # the bridge's crank reading and grip force
                _record_crank(writer, series, k, t_ns, velocity)
            if k == 10:
                junk = dict(command, effort=[99.0] * len(joints))
                writer.write_message('/joint_commands', junk, t_ns + 3)
            writer.write_message('/servo/task_state', {
                'header': _header(t_ns), 'name': names, 'position': list(series['y'][k]),
                'velocity': list(series['y_dot'][k])}, t_ns + 4)
            writer.write_message('/servo/reference', {
                'header': _header(t_ns), 'name': names, 'position': list(series['y_ref'][k]),
                'velocity': list(series['y_ref_dot'][k]),
                'effort': list(series['y_ref_ddot'][k])}, t_ns + 5)
            if 'K1' in series:
                values = np.concatenate([series[gain][k].ravel() for gain in
                                         ('K1', 'K2', 'K3', 'k')])
                writer.write_message('/servo/adaptive_gains', {
                    'header': _header(t_ns), 'name': adaptive_names(names),
                    'position': [float(v) for v in values]}, t_ns + 5)
            samples.append(f'{k}:{latency_us(k):.1f}')
            if k % 50 == 49 or k == len(series) - 1:
                values = {'mode': mode, 'step': str(k), 'sim_time_s': repr(t_ns * 1e-9),
                          'latency_samples_us': ' '.join(samples), 'wall_time_s': '2.0'}
                if amplifier:
                    values['amplifier_saturated_steps'] = ' '.join(
                        f'{step}:{bits}' for step, bits in amplifier.items())
                writer.write_message('/diagnostics', _diagnostics(t_ns, bridge_status, values),
                                     t_ns + 6)
                samples = []
    return bag_dir


def _record_crank(writer, series, k, t_ns, velocity):
    writer.write_message('/crank/joint_states', {
        'header': _header(t_ns), 'name': ['crank'],
        'position': [float(series['crank_angle'][k])],
        'velocity': [float(series['crank_rate_rad_s'][k])] if velocity else []}, t_ns + 1)
    x, y, z = (float(v) for v in series['handle_force_n'][k])
    writer.write_message('/crank/grip_wrench', {
        'header': {'stamp': _stamp(t_ns), 'frame_id': 'world'},
        'wrench': {'force': {'x': x, 'y': y, 'z': z},
                   'torque': {'x': 0.0, 'y': 0.0, 'z': 0.0}}}, t_ns + 1)


@pytest.fixture(scope='module')
def run():
    """fig6_5 for 0.2 s in-process: (scenario, series)."""
    scenario = Scenario.from_file(os.path.join(SCENARIOS, 'fig6_5.yaml')).variant(
        {'duration_s': 0.2}, name='fig6_5_replay')
    return scenario, run_inprocess(scenario).series


def test_replay_reproduces_the_inprocess_columns(run, tmp_path):
    """Aligned by stamp and mapped by name, the bag gives the in-process columns back exactly."""
    scenario, series = run
    replay = series_from_bag(record(tmp_path / 'bag', scenario, series), scenario)
    assert len(replay) == len(series)
    # t_s = stamp ns / 1e9, the in-process k P: equal to within an ulp.
    np.testing.assert_allclose(replay.t_s, series.t_s, rtol=1e-15, atol=0.0)
    for column in ('q', 'q_dot', 'torque', 'y', 'y_dot', 'y_ref', 'y_ref_dot',
                   'y_ref_ddot', 'error', 'potential_energy', 'saturated'):
        np.testing.assert_array_equal(replay[column], series[column], err_msg=column)
    for column in ('kinetic_energy', 'lyapunov'):
        np.testing.assert_allclose(replay[column], series[column], rtol=1e-12, atol=1e-14)
    expected = [latency_us(k) * 1e-6 for k in range(len(series))]
    np.testing.assert_allclose(replay['cycle_latency_s'], expected, rtol=1e-12)
    assert not replay['missed'].any()
    ros = replay.metadata['ros']
    assert ros['cycles_recorded'] == len(series) and ros['cycles_without_command'] == 0
    assert ros['real_time_factor'] == pytest.approx(0.2 / 2.0)


def test_replay_metrics_equal_the_inprocess_metrics(run, tmp_path):
    """The error metrics of the replayed series are the in-process run's."""
    scenario, series = run
    replay = series_from_bag(record(tmp_path / 'bag', scenario, series), scenario)
    assert (compute_metrics(replay, scenario.analysis['tolerance'])['components']
            == compute_metrics(series, scenario.analysis['tolerance'])['components'])


def test_without_published_velocity_q_dot_is_the_gradient_of_q(run, tmp_path):
    """No JointState.velocity (velocity source 'difference'): q_dot = np.gradient(q, t)."""
    scenario, series = run
    replay = series_from_bag(record(tmp_path / 'bag', scenario, series, velocity=False),
                             scenario)
    np.testing.assert_allclose(replay['q_dot'], np.gradient(series['q'], series.t_s, axis=0),
                               rtol=1e-12, atol=1e-12)


def test_periodic_error_is_wrapped_as_the_servo_wraps_it(tmp_path):
    """An error in phi across +-pi comes back wrapped to [-pi, pi) (Servo._periodic), r is not."""
    scenario = Scenario.from_file(os.path.join(SCENARIOS, 'fig6_7.yaml')).variant(
        {'duration_s': 0.003}, name='wrap')
    task = TaskSpace.from_spec(scenario.model, scenario.servo.system,
                               scenario.servo.cylinder_centre)
    phi = task.names.index('phi')
    assert task.periodic[phi] and not task.periodic[task.names.index('r')]
    series = run_inprocess(scenario).series
    y, y_ref = series['y'].copy(), series['y_ref'].copy()
    y[:, phi], y_ref[:, phi] = math.pi - 0.05, -math.pi + 0.05
    y_ref[:, 0] = y[:, 0] + 2 * math.pi  # r: never wrapped
    columns = {name: series[name] for name in series.columns}
    columns.update(y=y, y_ref=y_ref)
    edited = type(series)(columns, series.component_names, series.joint_names, series.metadata)
    replay = series_from_bag(record(tmp_path / 'bag', scenario, edited), scenario)
    np.testing.assert_allclose(replay['error'][:, phi], -0.1, atol=1e-12)
    np.testing.assert_allclose(replay['error'][:, 0], -2 * math.pi, atol=1e-12)
    np.testing.assert_allclose(wrap_periodic([3 * math.pi, 0.5], [True, False]),
                               [-math.pi, 0.5], atol=1e-12)


def _w_events(scenario, k_marker, value, marker=True, node='/servo', marker_name=None):
    period_ns = round(scenario.period_s * 1e9)
    if marker_name is None:
        marker_name = f"{node.rsplit('/', 1)[-1]}: parameters"   # diagnostic_updater's
    event_ns = k_marker * period_ns
    events = [(event_ns, ('/parameter_events',
                          _parameter_event(event_ns, node, 'W', value)))]
    if marker:
        events.append((event_ns, ('/diagnostics', _diagnostics(
            event_ns, marker_name,
            {'changed': 'W', 'applies_after_stamp_ns': str(k_marker * period_ns)}))))
    return events


def test_gain_change_applies_from_the_cycle_after_the_servo_says(run, tmp_path):
    """W from /parameter_events applies to the cycles after the servo's parameters marker.

    A set that changes nothing and another node's W are ignored.
    """
    scenario, series = run
    new_w = [60.0, 50.0, 40.0, 10.0]
    events = (_w_events(scenario, 80, new_w)
              + _w_events(scenario, 120, new_w)  # the same value again: no change
              + _w_events(scenario, 30, [1.0, 1.0, 1.0, 1.0], marker=False, node='/other'))
    replay = series_from_bag(record(tmp_path / 'bag', scenario, series, events=events),
                             scenario)
    error = series['error']
    old = 0.5 * np.einsum('ki,ij,kj->k', error, np.diag([30.0, 30.0, 30.0, 5.0]), error)
    new = 0.5 * np.einsum('ki,ij,kj->k', error, np.diag(new_w), error)
    np.testing.assert_allclose(replay['potential_energy'][:81], old[:81], rtol=1e-12)
    np.testing.assert_allclose(replay['potential_energy'][81:], new[81:], rtol=1e-12)
    changes = replay.metadata['ros']['parameter_changes']
    assert changes == [{'applies_after_t_s': pytest.approx(0.08), 'parameters': {'W': new_w}}]


def test_bags_with_the_former_status_names_replay_the_same(run, tmp_path):
    """A bag with 'bridge' and '/servo: parameters' (before '<node>: <task>') replays alike."""
    scenario, series = run
    new_w = [60.0, 50.0, 40.0, 10.0]
    replays = []
    for label, bridge_status, marker_name in (('new', BRIDGE_STATUS, 'servo: parameters'),
                                              ('old', 'bridge', '/servo: parameters')):
        bag = record(tmp_path / label, scenario, series, bridge_status=bridge_status,
                     events=_w_events(scenario, 80, new_w, marker_name=marker_name))
        replays.append(series_from_bag(bag, scenario))
    new, old = replays
    expected = [latency_us(k) * 1e-6 for k in range(len(series))]
    for replay in replays:
        np.testing.assert_allclose(replay['cycle_latency_s'], expected, rtol=1e-12)
        assert replay.metadata['ros']['parameter_changes'] == [
            {'applies_after_t_s': pytest.approx(0.08), 'parameters': {'W': new_w}}]
    np.testing.assert_array_equal(new['potential_energy'], old['potential_energy'])


def test_gain_change_without_marker_applies_after_its_event_stamp(run, tmp_path):
    """Without the servo's marker a change applies to the cycles stamped after its event."""
    scenario, series = run
    events = _w_events(scenario, 50, [60.0, 50.0, 40.0, 10.0], marker=False)
    replay = series_from_bag(record(tmp_path / 'bag', scenario, series, events=events),
                             scenario)
    error = series['error']
    new = 0.5 * np.einsum('ki,ij,kj->k', error, np.diag([60.0, 50.0, 40.0, 10.0]), error)
    np.testing.assert_allclose(replay['potential_energy'][51:], new[51:], rtol=1e-12)
    np.testing.assert_array_equal(replay['potential_energy'][:51],
                                  series['potential_energy'][:51])


def test_saturation_from_effort_limits_and_amplifier_flags(run, tmp_path):
    """A torque at its effort limit and the bridge's amplifier flags mark the joint saturated."""
    scenario, series = run
    torque = series['torque'].copy()
    limits = scenario.model.effort_limits
    torque[5, 1] = -limits[1]
    # One flag per /joint_states name (joint4, joint3, joint2, joint1, gripper here):
    # joint4 limited at step 20.
    amplifier = {20: '10000'}
    replay = series_from_bag(record(tmp_path / 'bag', scenario, series, torque=torque,
                                    amplifier=amplifier), scenario)
    saturated = np.zeros_like(series['saturated'])
    saturated[5, 1] = True
    saturated[20, 3] = True
    np.testing.assert_array_equal(replay['saturated'], saturated)


def test_scenario_comes_from_custom_data_or_the_file_beside_the_bag(run, tmp_path):
    """custom_data's scenario first, else scenario.yaml next to the bag, else a ConfigError."""
    scenario, series = run
    assert scenario_from_bag(record(tmp_path / 'a' / 'bag', scenario, series)).raw == scenario.raw
    bare = record(tmp_path / 'b' / 'bag', scenario, series, scenario_text=False)
    with pytest.raises(ConfigError) as caught:
        scenario_from_bag(bare)
    assert caught.value.field == 'bag'
    (tmp_path / 'b' / 'scenario.yaml').write_text(yaml.safe_dump(scenario.raw))
    assert scenario_from_bag(bare).name == scenario.name


def test_custom_data_keys_are_the_recorded_contract():
    """The custom_data keys stay those bags carry (docs/recorder.md), not module paths.

    A bag recorded before the modules moved into runners/ keeps its scenario
    under ``takegaki_control.scenario``; renaming the key would orphan it.
    """
    assert (CUSTOM_DATA_SCENARIO, CUSTOM_DATA_SCENARIO_PATH, CUSTOM_DATA_MODE) == (
        'takegaki_control.scenario', 'takegaki_control.scenario_path', 'takegaki_control.mode')
    with open(os.path.join(ROOT, 'docs', 'recorder.md'), encoding='utf-8') as stream:
        documented = stream.read()
    for key in (CUSTOM_DATA_SCENARIO, CUSTOM_DATA_SCENARIO_PATH, CUSTOM_DATA_MODE):
        assert f'`{key}=' in documented


def test_analyze_command_writes_metrics_and_figures_from_the_bag(run, tmp_path):
    """`takegaki analyze BAG` (default out: the bag's parent) = write_bag_outputs of the bag."""
    scenario, series = run
    bag = record(tmp_path / 'run' / 'bag', scenario, series)
    assert cli.main(['analyze', str(bag)]) in (0, 1)
    with open(tmp_path / 'run' / 'metrics.json', encoding='utf-8') as stream:
        written = json.load(stream)
    again = write_bag_outputs(bag, tmp_path / 'again')
    assert written == again
    assert written['components'] == compute_metrics(
        series, scenario.analysis['tolerance'])['components']
    assert written['ros']['mode'] == 'lockstep'
    for figure in written['figures']:
        assert (tmp_path / 'run' / figure).is_file()


def test_adaptive_gains_and_their_potential_come_back(tmp_path):
    """/servo/adaptive_gains gives K1, K2, K3, k; the potential energy uses the cycle's K2."""
    scenario = Scenario.from_file(os.path.join(SCENARIOS, 'fig6_13.yaml')).variant(
        {'duration_s': 0.1}, name='adaptive_replay')
    series = run_inprocess(scenario).series
    replay = series_from_bag(record(tmp_path / 'bag', scenario, series), scenario)
    for column in ('K1', 'K2', 'K3', 'k', 'potential_energy'):
        np.testing.assert_array_equal(replay[column], series[column], err_msg=column)
    np.testing.assert_allclose(replay['lyapunov'], series['lyapunov'], rtol=1e-12)


def test_true_state_is_preferred_to_the_readings(run, tmp_path):
    """With /bridge/true_joint_states, q and q_dot are the true state, not the readings."""
    scenario, series = run
    replay = series_from_bag(record(tmp_path / 'bag', scenario, series, velocity=False,
                                    true_state=True, reading_offset=0.01), scenario)
    np.testing.assert_array_equal(replay['q'], series['q'])
    np.testing.assert_array_equal(replay['q_dot'], series['q_dot'])


@pytest.mark.parametrize('velocity', [True, False])
def test_crank_reading_rate_and_grip_force_come_back(tmp_path, velocity):
    """The crank reading, its true rate and the grip force of /crank/grip_wrench come back.

    fig7_6 (0.5 s): crank_angle and handle_force_n (x, y, z) equal the in-process run's
    exactly, the experiment's handle-force and crank-rate metrics to 1e-12 (relative:
    the bag's times are t_ns / 1e9);
    crank_rate_rad_s comes from /crank/joint_states velocity only when the bridge
    published it.
    """
    scenario = Scenario.from_file(os.path.join(SCENARIOS, 'fig7_6.yaml')).variant(
        {'duration_s': 0.5})
    series = run_inprocess(scenario).series
    assert np.max(np.abs(series['handle_force_n'])) > 0.0
    replay = series_from_bag(record(str(tmp_path / 'bag'), scenario, series, velocity=velocity),
                             scenario)
    np.testing.assert_array_equal(replay['crank_angle'], series['crank_angle'])
    np.testing.assert_array_equal(replay['handle_force_n'], series['handle_force_n'])
    assert ('crank_rate_rad_s' in replay) == velocity
    if velocity:
        np.testing.assert_array_equal(replay['crank_rate_rad_s'], series['crank_rate_rad_s'])
    tolerance = scenario.analysis['tolerance']
    replayed = compute_metrics(replay, tolerance)['run']['experiment']
    expected = compute_metrics(series, tolerance)['run']['experiment']
    for name in ('handle_force_max_n', 'handle_force_rms_n', 'crank_rate_mean_rad_s',
                 'crank_rate_cv'):
        assert replayed[name] == pytest.approx(expected[name], rel=1e-12), name
