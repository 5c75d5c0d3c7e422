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
           bridge_status=BRIDGE_STATUS, dropped=(), bridge_counts=None, monitors=True):
    """Write the bag of ``series`` as the three nodes would; ``events``: (log ns, message).

    ``dropped``: (topic, step) pairs left out (an unanswered state, a lost
    message; ``/bridge/answered``: no latency sample, the bridge took no
    answer); ``bridge_counts``: counters added to the bridge's last status.

    With ``true_state`` the true q, q_dot go to /bridge/true_joint_states and
    /joint_states carries q + ``reading_offset`` (a potentiometer's reading).
    ``bridge_status`` names the bridge's /diagnostics status. Without
    ``monitors`` the servo's task state, reference and gains are left out (a
    lock-step run's recording).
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
    dropped = set(dropped)
    with Rosbag2Writer(bag_dir, custom_data=custom) as writer:
        write_message = writer.write_message

        def write(topic, message, log_ns):
            stamp = message['header']['stamp']
            if (topic, (stamp['sec'] * 10**9 + stamp['nanosec']) // period_ns) in dropped:
                return
            write_message(topic, message, log_ns)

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
                write('/bridge/true_joint_states', {
                    'header': _header(t_ns), 'name': joints, 'position': list(q),
                    'velocity': list(q_dot)}, t_ns + 2)
            state = {'header': _header(t_ns), 'name': shuffled,
                     'position': [float(q[i]) + reading_offset for i in order] + [0.5],
                     'velocity': ([float(q_dot[i]) for i in order] + [0.0]) if velocity else []}
            command = {'header': _header(t_ns), 'name': joints,
                       'effort': [float(v) for v in torques[k]]}
            # The answer is logged before its state; a watchdog command repeats the stamp.
            write('/joint_commands', command, t_ns + 1)
            write('/joint_states', state, t_ns + 2)
            if 'crank_angle' in series:  # the bridge's crank reading and grip force
                _record_crank(writer, series, k, t_ns, velocity)
            if k == 10:
                junk = dict(command, effort=[99.0] * len(joints))
                write('/joint_commands', junk, t_ns + 3)
            if monitors:
                write('/servo/task_state', {
                    'header': _header(t_ns), 'name': names, 'position': list(series['y'][k]),
                    'velocity': list(series['y_dot'][k])}, t_ns + 4)
                write('/servo/reference', {
                    'header': _header(t_ns), 'name': names, 'position': list(series['y_ref'][k]),
                    'velocity': list(series['y_ref_dot'][k]),
                    'effort': list(series['y_ref_ddot'][k])}, t_ns + 5)
                if 'K1' in series:
                    values = np.concatenate([series[gain][k].ravel() for gain in
                                             ('K1', 'K2', 'K3', 'k')])
                    write('/servo/adaptive_gains', {
                        'header': _header(t_ns), 'name': adaptive_names(names),
                        'position': [float(v) for v in values]}, t_ns + 5)
            if ('/bridge/answered', k) not in dropped:  # the bridge took the answer
                samples.append(f'{k}:{latency_us(k):.1f}')
            if k % 50 == 49 or k == len(series) - 1:
                values = {'mode': mode, 'step': str(k), 'sim_time_s': repr(t_ns * 1e-9),
                          'latency_samples_us': ' '.join(samples), 'wall_time_s': '2.0'}
                if k == len(series) - 1:
                    values.update({key: str(v) for key, v in (bridge_counts or {}).items()})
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
                   'y_ref_ddot', 'error', 'potential_energy', 'kinetic_energy', 'lyapunov',
                   'saturated'):
        np.testing.assert_array_equal(replay[column], series[column], err_msg=column)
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


#: Steps the servo never answered (no command, task state or reference) in the gap tests.
UNANSWERED = (3, 4, 5, 40, 41, 120)
#: Steps whose reference the recorder lost (answered, but the error is unknown).
REFERENCE_LOST = (60, 61)
#: Steps whose task state was not published (answered; y comes from the state).
TASK_STATE_LOST = (80, 81, 82)
#: Steps the servo answered (the bridge took it) but whose command the recorder lost.
ANSWER_LOST = (100, 101)


def _gap_bag(bag_dir, scenario, series):
    dropped = [(topic, k) for k in UNANSWERED
               for topic in ('/joint_commands', '/servo/task_state', '/servo/reference',
                             '/bridge/answered')]
    dropped += [('/joint_commands', k) for k in ANSWER_LOST]
    dropped += [('/servo/reference', k) for k in REFERENCE_LOST]
    dropped += [('/servo/task_state', k) for k in TASK_STATE_LOST]
    return record(bag_dir, scenario, series, mode='realtime', dropped=dropped,
                  bridge_counts={'missed_cycles': 7, 'late_commands': 2})


def test_unanswered_cycles_leave_every_metric_finite_and_are_counted(run, tmp_path):
    """A real-time bag with unanswered states and lost messages: no metric turns None.

    The metrics are the in-process run's over the cycles known in full; the
    loop's losses are counted (states, answers, the bridge's missed steps) and
    said in one sentence; an answer the bridge took but the recorder lost
    counts as answered, not analysed. Before, the unanswered cycles' missing
    torque made ``finite`` false and ``max_abs_torque_nm`` null.
    """
    scenario, series = run
    replay = series_from_bag(_gap_bag(tmp_path / 'bag', scenario, series), scenario)
    tolerance = scenario.analysis['tolerance']
    metrics = compute_metrics(replay, tolerance)
    keep = np.ones(len(series), dtype=bool)
    keep[list(UNANSWERED + REFERENCE_LOST + ANSWER_LOST)] = False
    expected = compute_metrics(series.select(keep), tolerance)
    assert metrics['components'] == expected['components']
    run_metrics = metrics['run']
    assert run_metrics['finite'] is True
    for key in ('max_abs_torque_nm', 'effort_saturation_fraction', 'lyapunov_max_increase',
                'duration_s'):
        assert run_metrics[key] == expected['run'][key], key
    assert run_metrics['cycles_total'] == len(series)
    assert run_metrics['cycles_answered'] == len(series) - len(UNANSWERED)
    assert run_metrics['cycles_unanswered'] == len(UNANSWERED)
    assert run_metrics['cycles_analysed'] == int(np.count_nonzero(keep))
    assert run_metrics['steps_missed'] == 7
    assert run_metrics['cycles_unanswered_fraction'] == len(UNANSWERED) / len(series)
    statement = run_metrics['loop']
    assert f'answered {len(series) - len(UNANSWERED)} of {len(series)} states' in statement
    assert 'missed 7 steps' in statement and '2 commands came late' in statement
    assert f'{len(ANSWER_LOST)} of the answers are not in the recording' in statement
    assert f'over the {int(np.count_nonzero(keep))} cycles' in statement


def test_a_cycle_without_task_state_takes_y_from_the_recorded_state(run, tmp_path):
    """Task state not recorded for a cycle (not published, or lost): y, y_dot come from q.

    With ideal devices the servo's y is phi of the true q, so the rebuilt
    values equal the in-process ones to rounding, and the cycle keeps its error.
    """
    scenario, series = run
    replay = series_from_bag(_gap_bag(tmp_path / 'bag', scenario, series), scenario)
    rows = list(TASK_STATE_LOST)
    np.testing.assert_allclose(replay['y'][rows], series['y'][rows], rtol=0, atol=1e-12)
    np.testing.assert_allclose(replay['y_dot'][rows], series['y_dot'][rows], rtol=0, atol=1e-9)
    np.testing.assert_allclose(replay['error'][rows], series['error'][rows], rtol=0,
                               atol=1e-12)
    assert replay['answered'][rows].all()
    assert not replay['answered'][list(UNANSWERED)].any()


def test_analyze_of_a_bag_with_gaps_says_what_the_loop_lost(run, tmp_path, capsys):
    """`takegaki analyze` of a real-time bag with gaps prints the loop sentence, no null metric.

    metrics.json holds the same sentence and counts; every component metric
    the in-process run has is a number here too.
    """
    scenario, series = run
    bag = _gap_bag(tmp_path / 'run' / 'bag', scenario, series)
    capsys.readouterr()
    assert cli.main(['analyze', str(bag)]) in (0, 1)
    printed = capsys.readouterr().out
    with open(tmp_path / 'run' / 'metrics.json', encoding='utf-8') as stream:
        written = json.load(stream)
    assert f"  loop: {written['run']['loop']}" in printed.splitlines()
    assert written['run']['cycles_unanswered'] == len(UNANSWERED)
    assert written['run']['finite'] is True
    reference = compute_metrics(series, scenario.analysis['tolerance'])['components']
    for name, values in written['components'].items():
        for key, value in values.items():
            assert (value is None) == (reference[name][key] is None), (name, key)
    assert 'null' not in printed


# -- a lock-step run's recording: no task state, reference or gains; rebuilt by the servo --

REBUILT = ('y', 'y_dot', 'y_ref', 'y_ref_dot', 'y_ref_ddot', 'error', 'potential_energy')


def test_a_bag_without_the_servo_outputs_rebuilds_them_through_the_servo(run, tmp_path):
    """States and commands alone give the in-process y, y_ref, error and H back exactly.

    Every answered state is stepped again through the core servo; each rebuilt
    torque equals the recorded command.
    """
    scenario, series = run
    replay = series_from_bag(record(tmp_path / 'bag', scenario, series, monitors=False),
                             scenario)
    assert len(replay) == len(series)
    for column in REBUILT + ('q', 'torque'):
        np.testing.assert_array_equal(replay[column], series[column], err_msg=column)
    np.testing.assert_allclose(replay['lyapunov'], series['lyapunov'], rtol=1e-12, atol=1e-14)
    assert replay.metadata['ros']['servo_replay'] == {'cycles': len(series),
                                                      'command_mismatches': 0}
    assert (compute_metrics(replay, scenario.analysis['tolerance'])['components']
            == compute_metrics(series, scenario.analysis['tolerance'])['components'])


def test_a_rebuilt_torque_other_than_the_recorded_command_is_counted(run, tmp_path):
    """Commands that the scenario's servo would not have sent are counted as mismatches."""
    scenario, series = run
    torque = series['torque'].copy()
    torque[5:8] += 1e-6
    replay = series_from_bag(record(tmp_path / 'bag', scenario, series, torque=torque,
                                    monitors=False), scenario)
    assert replay.metadata['ros']['servo_replay']['command_mismatches'] == 3


def test_rebuilt_outputs_follow_recorded_gain_and_target_changes(run, tmp_path):
    """A recorded W set and a new target act in the rebuilt cycles after the ones named.

    The W set comes as a parameter event and the servo's ``parameters`` marker,
    the target as its ``target`` status. The expected cycles come from a core
    Servo changed by hand at those cycles.
    """
    from takegaki_control.law.servo import Servo
    from takegaki_control.ros.servo_parameters import (config_from_parameters,
                                                       parameters_from_config)
    scenario, series = run
    model = scenario.model
    new_w = [60.0, 50.0, 40.0, 10.0]
    target = [float(v) for v in series['y'][0] + [0.1, -0.05, 0.02, 0.0]]
    # As the servo node builds it: the configuration from its parameters.
    values = parameters_from_config(scenario.servo)
    servo = Servo(model, config_from_parameters(values, model), clock_jump_s=0.5)
    gains = config_from_parameters(dict(values, W=new_w), model).gains
    torques, records = [], []
    for k, t_s in enumerate(series.t_s):
        if k == 81:
            servo.use_gains(gains)
        if k == 151:
            servo.set_target(target)
        torque, step = servo.step(k * 1e-3, series['q'][k], series['q_dot'][k])
        torques.append(torque)
        records.append(step)
    period_ns = round(scenario.period_s * 1e9)
    status = _diagnostics(150 * period_ns, 'servo: target', {
        'target': ' '.join(repr(v) for v in target),
        'applies_after_stamp_ns': str(150 * period_ns)})
    events = _w_events(scenario, 80, new_w) + [(150 * period_ns, ('/diagnostics', status))]
    replay = series_from_bag(record(tmp_path / 'bag', scenario, series, events=events,
                                    torque=np.array(torques), monitors=False), scenario)
    assert replay.metadata['ros']['servo_replay']['command_mismatches'] == 0
    for column in ('y', 'y_ref', 'y_ref_dot', 'error'):
        np.testing.assert_array_equal(replay[column], [getattr(r, column) for r in records],
                                      err_msg=column)
    np.testing.assert_array_equal(replay['y_ref'][151:], np.broadcast_to(
        target, replay['y_ref'][151:].shape))
    assert not np.allclose(replay['y_ref'][150], target)


def test_adaptive_gains_are_rebuilt_when_the_bag_has_none(tmp_path):
    """Without /servo/adaptive_gains the rebuilt K1, K2, K3, k are the in-process run's.

    To rounding: the servo node (and so the replay) takes its adaptive rates from
    its parameters, the in-process servo from the scenario's configuration
    (1e-16 apart); the commands recorded from the in-process run then differ by
    as little.
    """
    scenario = Scenario.from_file(os.path.join(SCENARIOS, 'fig6_13.yaml')).variant(
        {'duration_s': 0.1}, name='adaptive_rebuilt')
    series = run_inprocess(scenario).series
    replay = series_from_bag(record(tmp_path / 'bag', scenario, series, monitors=False),
                             scenario)
    for column in ('K1', 'K2', 'K3', 'k', 'potential_energy', 'y_ref', 'y'):
        np.testing.assert_allclose(replay[column], series[column], rtol=1e-12, atol=1e-12,
                                   err_msg=column)
    assert replay.metadata['ros']['servo_replay']['cycles'] == len(series)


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
