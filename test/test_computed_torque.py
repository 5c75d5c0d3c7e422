"""The computed-torque baseline ("method 2"): exact-model tracking, payload, wiring, errors.

The comparison runs are in-process lock-step runs on the S.I arm (1 ms
servo and physics steps) of one cubic joint reference; the error is the
RMS over the run of |x - x_ref| (rad, joint space).
"""

import copy
from dataclasses import replace
import os

from conftest import ROOT, SI_URDF
import numpy as np
import pytest
from takegaki_control import ComputedTorqueConfig, ConfigError, RobotModel, Servo, ServoConfig
from takegaki_control.certificates.gain_certificates import check_gains, COMPUTED_TORQUE_REASON
from takegaki_control.ros.servo_parameters import config_from_parameters, parameters_from_config
from takegaki_control.ros.servo_tuning import ServoTuning
from takegaki_control.runners.inprocess_runner import run_inprocess
from takegaki_control.runners.scenario import deep_merge, Scenario

FIG6_13 = os.path.join(ROOT, 'config', 'scenarios', 'fig6_13.yaml')
THETA4 = {'name': 'theta4', 'weights': {'joint2': 1, 'joint3': 1, 'joint4': 1}}
CYLINDRICAL_SYSTEM = ['r', 'phi', 'z', THETA4]
START = [0.0, -0.3, 1.2, 1.57]  # absolute link angles, as fig6_5 ... fig6_13
REFERENCE = {'kind': 'cubic', 'delta': [0.8, 0.5, -0.6, 0.4], 'duration_s': 1.0}
PAYLOAD = {'type': 'payload', 'time_s': 0.0, 'link': 'link4', 'mass_kg': 2.0,
           'offset_m': [0.0, 0.0, -0.15]}  # as fig6_13: in the plant, not in the model
LAWS = {
    # (4-3): u = g(x) - W e - Q2 (x_dot - x_ref_dot)
    'tracking': {'gains': {'W': [400, 400, 200, 50], 'Q2': [40, 40, 20, 5]}},
    # e_ddot + Kv e_dot + Kp e = 0 with the exact model: poles at -20 (double)
    'computed_torque': {'computed_torque': {'Kp': [400] * 4, 'Kv': [40] * 4}},
    # (5-4)/(5-11): K1, K2 of the tracking law; K3, k adapted at fig6_13's rates
    'adaptive': {'adaptive': {'K1': [40, 40, 20, 5], 'K2': [400, 400, 200, 50], 'K3': 0.0,
                              'k': 0.0, 'gamma': [0, 0, 20, 100], 'alpha': 1, 'beta': 40,
                              'lambda1': 20, 'lambda2': 125}},
}


def _scenario(servo, events=(), system='joint'):
    size = 3 if system == 'cartesian' else 4
    reference = REFERENCE if system == 'joint' else dict(REFERENCE, delta=[0.01] * size)
    return {'name': 'computed_torque',
            'arm': {'urdf': SI_URDF, 'initial_positions': START,
                    'initial_positions_frame': 'absolute'},
            'servo': dict(servo, system=system, reference=reference),
            'period_s': 0.001, 'physics_step_s': 0.001, 'duration_s': 2.0,
            'events': list(events)}


@pytest.fixture(scope='module')
def errors():
    """(law, 'exact' | 'payload') -> (RMS error norm, final max |error|), rad."""
    result = {}
    for law, servo in LAWS.items():
        for case, events in (('exact', ()), ('payload', (PAYLOAD,))):
            series = run_inprocess(Scenario.from_dict(_scenario(servo, events))).series
            error = series['y'] - series['y_ref']
            result[law, case] = (float(np.sqrt(np.mean(np.sum(error ** 2, axis=1)))),
                                 float(np.max(np.abs(error[-1]))))
    return result


def test_exact_model_tracks_better_than_tracking_law(errors):
    """With the exact model computed torque tracks >= 10x better in RMS than (4-3)."""
    assert errors['computed_torque', 'exact'][0] < 0.1 * errors['tracking', 'exact'][0]
    assert errors['computed_torque', 'exact'][1] < 1e-6


def test_unknown_payload_degrades_it_and_adaptation_wins(errors):
    """A 2 kg payload the model lacks costs >= 100x in RMS; (5-4)/(5-11) then beats it."""
    exact, loaded = errors['computed_torque', 'exact'], errors['computed_torque', 'payload']
    assert loaded[0] > 100.0 * exact[0]
    assert loaded[1] > 0.05  # no integral action: a steady error remains
    assert errors['adaptive', 'payload'][0] < 0.5 * loaded[0]
    assert errors['adaptive', 'payload'][1] < 0.1 * loaded[1]


def test_torque_is_the_inverse_dynamics_of_the_commanded_acceleration():
    """At a state off the reference, u = R a + C x_dot + g with a = Kv de + Kp e (no hold)."""
    model = RobotModel.from_urdf(SI_URDF)
    config = ServoConfig.from_dict(
        {'computed_torque': {'Kp': [4, 5, 6, 7], 'Kv': [1, 2, 3, 4]},
         'reference': {'kind': 'step', 'delta': [0.1, -0.2, 0.3, 0.0]}}, model)
    servo = Servo(model, config)
    q = np.array([0.1, -0.4, 0.9, 0.3])
    q_dot = np.array([0.5, -0.2, 0.1, 0.3])
    torque, record = servo.step(0.0, q, q_dot)
    error = np.array([0.1, -0.2, 0.3, 0.0])
    acceleration = np.array([4, 5, 6, 7]) * error - np.array([1, 2, 3, 4]) * q_dot
    expected = model.inverse_dynamics(q, q_dot, acceleration)
    np.testing.assert_allclose(record.torque_unclamped, expected, rtol=1e-12, atol=1e-12)
    assert not np.allclose(expected, model.gravity(q))


@pytest.mark.parametrize('servo, system, field', [
    ({'computed_torque': {'Kp': [1.0, 2.0]}}, 'joint', 'servo.computed_torque.Kp'),
    ({'computed_torque': {'Kd': [1.0] * 4}}, 'joint', 'servo.computed_torque.Kd'),
    ({'computed_torque': {'Kv': [-1.0] * 4}}, 'joint', 'servo.computed_torque.Kv'),
    ({'computed_torque': {'Kp': [1.0] * 4}}, 'cartesian', 'servo.system'),
    ({'computed_torque': {'Kp': [1.0] * 4}}, CYLINDRICAL_SYSTEM, 'servo.system'),
    ({'computed_torque': {'Kp': [1.0] * 4}, 'gains': {'S': [1.0] * 4}}, 'joint',
     'servo.gains.S'),
    (dict(LAWS['adaptive'], computed_torque={'Kp': [1.0] * 4}), 'joint',
     'servo.computed_torque'),
])
def test_scenario_errors_name_the_field(servo, system, field):
    """A bad computed_torque section is a ConfigError naming the dotted scenario field."""
    with pytest.raises(ConfigError) as caught:
        Scenario.from_dict(_scenario(servo, system=system))
    assert caught.value.field == field


def test_parameters_round_trip_and_name_the_parameter():
    """The node parameters give the same config back; a bad Kp is an error naming Kp."""
    model = RobotModel.from_urdf(SI_URDF)
    config = ServoConfig.from_dict(dict(LAWS['computed_torque'], reference=REFERENCE), model)
    values = parameters_from_config(config)
    assert values['computed_torque_enabled'] and values['Kp'] == [400.0] * 4
    again = config_from_parameters(values, model)
    np.testing.assert_array_equal(again.computed_torque.Kv, config.computed_torque.Kv)
    with pytest.raises(ConfigError) as caught:
        config_from_parameters(dict(values, Kp=[1.0, 2.0]), model)
    assert caught.value.field == 'Kp'
    # Checked while disabled too, so enabling it later cannot fail on them.
    with pytest.raises(ConfigError) as caught:
        config_from_parameters(dict(values, computed_torque_enabled=False, Kv=[-1.0] * 4),
                               model)
    assert caught.value.field == 'Kv'


def test_check_gains_says_the_thesis_certificates_do_not_apply():
    """check-gains skips every thesis check for the computed-torque law, saying why."""
    result = check_gains(_scenario(LAWS['computed_torque']))
    assert set(result['checks']) == {'(3-40)', '(3-34)', '(4-20)', '(4-13)'}
    assert all(check == {'skipped': COMPUTED_TORQUE_REASON}
               for check in result['checks'].values())
    assert result['verdict'] == 'nothing checked' and not result['passed']


def test_any_joint_scenario_compares_it_through_a_compare_section():
    """A shipped joint scenario (fig7_7, adaptive) gets a computed-torque compare run."""
    scenario = Scenario.from_file(os.path.join(ROOT, 'config', 'scenarios', 'fig7_7.yaml'))
    compare = {'label': 'computed_torque', 'servo': {
        'adaptive': None, 'computed_torque': {'Kp': [400] * 6, 'Kv': [40] * 6}}}
    compared = Scenario.from_dict(dict(scenario.raw, compare=compare)).compared()
    assert compared.servo.computed_torque is not None and compared.servo.adaptive is None
    assert scenario.servo.computed_torque is None  # never the default
    with pytest.raises(ConfigError) as caught:
        Scenario.from_dict(dict(scenario.raw, compare={'servo': {
            'computed_torque': {'Kp': [400] * 6}}}))
    assert caught.value.field == 'compare.servo.computed_torque'


def test_servo_refuses_a_non_square_system_built_around_the_parser():
    """A ServoConfig given computed_torque by hand on a 3-component system is refused by Servo."""
    model = RobotModel.from_urdf(SI_URDF)
    config = ServoConfig.from_dict({'system': 'cartesian', 'gains': {'W': [1.0] * 3}}, model)
    config = replace(config, computed_torque=ComputedTorqueConfig(np.eye(4), np.eye(4)))
    with pytest.raises(ConfigError) as caught:
        Servo(model, config)
    assert caught.value.field == 'system'


def test_switching_it_on_live_rebuilds_the_servo():
    """A live parameter change to computed_torque_enabled + Kp, Kv is a rebuild with the law."""
    model = RobotModel.from_urdf(SI_URDF)
    tuning = ServoTuning({'servo_system': 'joint', 'W': [30.0] * 4}, model)
    assert tuning.config.computed_torque is None
    change = tuning.propose({'computed_torque_enabled': True, 'Kp': [100.0] * 4,
                             'Kv': [20.0] * 4})
    assert change.rebuilds
    np.testing.assert_array_equal(change.config.computed_torque.Kp, 100.0 * np.eye(4))
    assert Servo(model, change.config).computed_torque is not None


def _fig6_13(servo, payload):
    """fig6_13.yaml (task space x, y, z, theta4 on S.I) with its servo section changed."""
    raw = copy.deepcopy(Scenario.from_file(FIG6_13).raw)
    for section in ('compare', 'pass_criteria'):
        raw.pop(section)
    raw['servo'] = deep_merge(raw['servo'], servo)
    if not payload:
        raw['events'] = []
    series = run_inprocess(Scenario.from_dict(raw)).series
    error = series['y'] - series['y_ref']
    return (float(np.sqrt(np.mean(np.sum(error ** 2, axis=1)))),
            float(np.max(np.abs(error[-1]))))


def test_task_space_reference_by_inverse_kinematics_on_fig6_13():
    """On fig6_13's task-space move: exact model >= 10x better than (4-3); payload: adaptive wins.

    The reference is mapped to the joints by inverse kinematics each cycle;
    fig6_13's own adaptive law (5-4)/(5-11) carries the unknown 2 kg load
    better than computed torque, whose model lacks it.
    """
    computed = {'adaptive': None, 'computed_torque': {'Kp': [400] * 4, 'Kv': [40] * 4}}
    tracking = {'adaptive': None, 'gains': {'W': [30, 30, 30, 5], 'Q2': [15, 20, 15, 5]}}
    exact = _fig6_13(computed, payload=False)
    assert exact[0] < 0.1 * _fig6_13(tracking, payload=False)[0]
    assert exact[1] < 1e-6
    loaded, adaptive = _fig6_13(computed, payload=True), _fig6_13({}, payload=True)
    assert loaded[0] > 100.0 * exact[0]
    assert adaptive[0] < 0.5 * loaded[0] and adaptive[1] < 0.1 * loaded[1]


def test_a_reference_without_joint_image_commands_the_safe_torque(monkeypatch):
    """Where the inverse kinematics fails the cycle is a fault commanding g(x), never NaN."""
    import takegaki_control.law.computed_torque as computed_torque

    def fail(task, target, start):
        raise ConfigError('target', list(target), 'inverse kinematics did not reach it')

    model = RobotModel.from_urdf(SI_URDF)
    config = ServoConfig.from_dict(
        {'system': ['x', 'y', 'z', 'joint4'],
         'computed_torque': {'Kp': [1.0] * 4, 'Kv': [1.0] * 4},
         'reference': {'kind': 'step', 'delta': [0.0] * 4}}, model)
    servo = Servo(model, config)
    q = np.array([0.1, -0.4, 0.9, 0.3])
    torque, record = servo.step(0.0, q, np.zeros(4))
    assert record.fault is None
    monkeypatch.setattr(computed_torque, 'joint_positions', fail)
    torque, record = servo.step(0.001, q, np.zeros(4))
    assert record.fault is not None
    np.testing.assert_allclose(torque, servo.safe_torque(q))
