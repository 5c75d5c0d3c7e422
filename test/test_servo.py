"""Servo: each law of the thesis against a torque computed by hand at a fixed state."""

import math

from conftest import SI_URDF
import numpy as np
import pytest
from takegaki_control import ConfigError, InputError, RobotModel
from takegaki_control.law.law_kernel import spring_energy
from takegaki_control.law.servo import Servo
from takegaki_control.law.servo_config import ServoConfig

THETA4 = {'name': 'theta4', 'weights': {'joint2': 1, 'joint3': 1, 'joint4': 1}}
CARTESIAN = ['x', 'y', 'z', THETA4]
ABSOLUTE = np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 1, 1, 0], [0, 1, 1, 1]], dtype=float)
G2 = (2.0 * 0.3 + 2.5 * 0.6) * 9.8
G3 = (1.5 * 0.25 + 0.5) * 9.8
G4 = 0.15 * 9.8
Q = np.array([0.1, -0.3, 1.4, 0.4])
Q_DOT = np.array([0.2, 0.5, -0.4, 0.3])


@pytest.fixture(scope='module')
def model():
    """The S.I model."""
    return RobotModel.from_urdf(SI_URDF)


def _servo(model, **servo):
    return Servo(model, ServoConfig.from_dict(servo, model))


def _si_gravity(q):
    theta = ABSOLUTE @ q
    dv_dtheta = np.array([0.0, G2 * math.sin(theta[1]), G3 * math.sin(theta[2]),
                          G4 * math.sin(theta[3])])
    return ABSOLUTE.T @ dv_dtheta


def _si_hand(q):
    """Hand position of S.I by hand: planar chain in the azimuth plane."""
    theta = ABSOLUTE @ q
    reach = 0.6 * math.sin(theta[1]) + 0.5 * math.sin(theta[2]) + 0.3 * math.sin(theta[3])
    height = -(0.6 * math.cos(theta[1]) + 0.5 * math.cos(theta[2]) + 0.3 * math.cos(theta[3]))
    return np.array([reach * math.cos(q[0]), reach * math.sin(q[0]), height])


def _cartesian_by_hand(q):
    y = np.append(_si_hand(q), (ABSOLUTE @ q)[3])
    step = 1e-7
    jacobian = np.column_stack([
        (np.append(_si_hand(q + step * e), (ABSOLUTE @ (q + step * e))[3])
         - np.append(_si_hand(q - step * e), (ABSOLUTE @ (q - step * e))[3])) / (2 * step)
        for e in np.eye(4)])
    return y, jacobian


def test_task_space_regulation_3_19(model):
    """(3-19): u = g(x) - J^T W (y - y_ref) - Q1 x_dot - J^T Q2 y_dot, by hand."""
    W, Q1, Q2 = np.array([30, 30, 30, 5.0]), np.array([1, 2, 3, 4.0]), np.array([15, 20, 15, 5.])
    target = [0.3, 0.2, -1.0, 1.0]
    servo = _servo(model, system=CARTESIAN, gains={'W': W.tolist(), 'Q1': Q1.tolist(),
                                                   'Q2': Q2.tolist()},
                   reference={'kind': 'step', 'target': target})
    torque, record = servo.step(0.0, Q, Q_DOT)
    y, jacobian = _cartesian_by_hand(Q)
    expected = (_si_gravity(Q) - jacobian.T @ (W * (y - target)) - Q1 * Q_DOT
                - jacobian.T @ (Q2 * (jacobian @ Q_DOT)))
    np.testing.assert_allclose(torque, expected, atol=1e-6)
    np.testing.assert_allclose(record.y, y, atol=1e-12)
    assert record.potential_energy == pytest.approx(0.5 * np.sum(W * (y - target) ** 2))


def test_free_component_has_no_effect(model):
    """A zero gain leaves its component free: moving its target changes no torque (3-33)."""
    gains = {'W': [30, 0, 30, 5], 'Q2': [15, 0, 15, 5]}
    torques = []
    for y_target in (0.0, 0.5):
        servo = _servo(model, system=CARTESIAN, gains=gains,
                       reference={'kind': 'step', 'target': [0.3, y_target, -1.0, 1.0]})
        torques.append(servo.step(0.0, Q, Q_DOT)[0])
    np.testing.assert_array_equal(torques[0], torques[1])


def test_joint_pd_with_target_gravity_3_36(model):
    """(3-36) on absolute angles: u = g(x_target) - M^T W (theta - theta_t) - M^T Q M x_dot."""
    W, Qd = np.array([0, 10.5, 9.5, 5.7]), np.array([0, 9.0, 6.0, 3.5])
    theta_target = np.array([0.0, 0.52, 0.52, 0.52])
    system = [{'name': f'theta{i + 1}', 'weights': {
        name: ABSOLUTE[i, j] for j, name in enumerate(model.joint_names) if ABSOLUTE[i, j]}}
        for i in range(4)]
    servo = _servo(model, system=system, gains={'W': W.tolist(), 'Q2': Qd.tolist()},
                   gravity_bias='target', reference={'kind': 'step', 'target': theta_target})
    torque, _ = servo.step(0.0, Q, Q_DOT)
    q_target = np.linalg.solve(ABSOLUTE, theta_target)
    expected = (_si_gravity(q_target) - ABSOLUTE.T @ (W * (ABSOLUTE @ Q - theta_target))
                - ABSOLUTE.T @ (Qd * (ABSOLUTE @ Q_DOT)))
    np.testing.assert_allclose(torque, expected, atol=1e-12)


def test_reference_gravity_bias_follows_the_reference(model):
    """gravity_bias 'reference' uses g(x_ref(t)) along a cubic joint reference."""
    servo = _servo(model, system='joint', gains={'W': 1.0}, gravity_bias='reference',
                   reference={'kind': 'cubic', 'target': [0.0, 1.0, 0.0, 0.0],
                              'duration_s': 2.0})
    servo.step(0.0, np.zeros(4), np.zeros(4))
    torque, record = servo.step(1.0, np.zeros(4), np.zeros(4))
    np.testing.assert_allclose(record.y_ref, [0, 0.5, 0, 0])
    np.testing.assert_allclose(torque, _si_gravity(record.y_ref) + record.y_ref, atol=1e-12)


def test_gravity_bias_needs_joint_system(model):
    """A 'target' bias with a Cartesian system is rejected at configuration, naming the field."""
    with pytest.raises(ConfigError) as error:
        _servo(model, system=CARTESIAN, gravity_bias='target',
               reference={'target': [0, 0, 0, 0]})
    assert error.value.field == 'servo.gravity_bias'


def test_tracking_4_3(model):
    """(4-3): the damping acts on y_dot - y_ref_dot of a linear reference."""
    W, Q2 = np.array([30, 30, 30, 5.0]), np.array([15, 20, 15, 5.0])
    servo = _servo(model, system=CARTESIAN, gains={'W': W.tolist(), 'Q2': Q2.tolist()},
                   reference={'kind': 'linear', 'delta': [0.4, 0.3, 0.2, 0.0],
                              'duration_s': 1.75})
    servo.step(0.0, Q, Q_DOT)
    torque, record = servo.step(0.5, Q, Q_DOT)
    y, jacobian = _cartesian_by_hand(Q)
    y_ref = y + np.array([0.4, 0.3, 0.2, 0.0]) * 0.5 / 1.75
    y_ref_dot = np.array([0.4, 0.3, 0.2, 0.0]) / 1.75
    error_rate = jacobian @ Q_DOT - y_ref_dot
    expected = _si_gravity(Q) - jacobian.T @ (W * (y - y_ref) + Q2 * error_rate)
    np.testing.assert_allclose(record.y_ref_dot, y_ref_dot)
    np.testing.assert_allclose(torque, expected, atol=1e-6)


def test_integral_action_4_15_switches_on_after_the_reference(model):
    """(4-15): no integral before T; from T on, S times the running integral of e from T."""
    S = np.array([0.0, 8.0, 6.0, 4.0])
    servo = _servo(model, system='joint', gains={'W': 10.0, 'S': S.tolist()},
                   reference={'kind': 'cubic', 'target': [0, 0.5, 0.5, 0.5], 'duration_s': 1.0},
                   integral={'start': 'after_reference'})
    q = np.zeros(4)
    error = q - np.array([0, 0.5, 0.5, 0.5])
    _, record = servo.step(0.0, q, np.zeros(4))
    _, record = servo.step(0.6, q, np.zeros(4))
    assert not record.integral_active and not record.integral.any()
    _, record = servo.step(1.2, q, np.zeros(4))
    assert record.integral_active
    integral = record.integral.copy()
    np.testing.assert_allclose(integral, error * 0.2)  # only (T, 1.2], not from 0.6
    torque, record = servo.step(1.3, q, np.zeros(4))
    np.testing.assert_allclose(torque, _si_gravity(q) - 10.0 * error - S * integral)
    np.testing.assert_allclose(record.integral, integral + error * 0.1)


def test_integral_anti_windup_freezes_into_saturation(model):
    """A component whose integral pushes a saturated joint further stops integrating."""
    servo = _servo(model, system='joint', gains={'W': 1000.0, 'S': 100.0},
                   reference={'kind': 'step', 'target': [0, 2.0, 0, 0]},
                   integral={'start': 'always', 'limit': [1, 1, 1, 50]},
                   effort_limits=[200, 50, 200, 200])
    q = np.zeros(4)
    servo.step(0.0, q, np.zeros(4))
    _, record = servo.step(0.01, q, np.zeros(4))
    assert record.saturated[1]
    assert record.integral[1] == 0.0
    assert not record.saturated[0]


def test_adaptive_4_5_first_cycle(model):
    """(5-4): u = g(x) + J^T (-K1 de - K2 e + K3 y_ref_ddot + k) with the initial gains."""
    K1, K2, K3, k = np.diag([15, 15, 15, 4.]), np.diag([20, 20, 20, 4.]), -np.eye(4), np.array(
        [0.1, 0.2, 0.3, 0.4])
    servo = _servo(model, system=CARTESIAN, reference={
        'kind': 'cubic', 'delta': [0.3, 0.3, 0.3, 0.0], 'duration_s': 2.0},
        adaptive={'K1': K1.tolist(), 'K2': K2.tolist(), 'K3': K3.tolist(), 'k': k.tolist(),
                  'gamma': [30, 30, 20, 1], 'alpha': 10, 'beta': 10})
    torque, record = servo.step(0.0, Q, Q_DOT)
    y, jacobian = _cartesian_by_hand(Q)
    acceleration = 6 * np.array([0.3, 0.3, 0.3, 0.0]) / 4.0
    np.testing.assert_allclose(record.y_ref_ddot, acceleration)
    de = jacobian @ Q_DOT
    expected = _si_gravity(Q) + jacobian.T @ (-K1 @ de - K2 @ np.zeros(4) + K3 @ acceleration
                                              + k)
    np.testing.assert_allclose(torque, expected, atol=1e-6)


def test_adaptation_step_5_11(model):
    """(5-11) with f of (5-15): one cycle moves K1, K2, K3, k by gamma f (.)^T dt, after use."""
    servo = _servo(model, system='joint', reference={'kind': 'step', 'target': [0, .1, .2, .3]},
                   adaptive={'K1': 1.0, 'K2': 2.0, 'gamma': [30, 30, 20, 1], 'alpha': 10,
                             'beta': 10})
    servo.step(0.0, np.zeros(4), np.zeros(4))
    _, record = servo.step(0.01, np.zeros(4), Q_DOT)
    error = -np.array([0, .1, .2, .3])
    f = 10 * (20 / 125) * error + (10 + 10 / 125) * Q_DOT  # (5-15)
    np.testing.assert_allclose(record.adaptive['K1'], np.eye(4) + 30 * np.outer(f, Q_DOT) * 0.01)
    np.testing.assert_allclose(record.adaptive['K2'], 2 * np.eye(4) + 30 * np.outer(f, error)
                               * 0.01)
    np.testing.assert_allclose(record.adaptive['K3'], np.zeros((4, 4)))  # step: y_ref_ddot = 0
    np.testing.assert_allclose(record.adaptive['k'], -f * 0.01)
    # The energy is that of the K2 this cycle's torque used, before the update.
    assert record.potential_energy == pytest.approx(0.5 * error @ (2 * np.eye(4)) @ error)


def test_k3_cutoff_after_half_the_reference(model):
    """With k3_cutoff the acceleration term and its adaptation stop for t > T/2."""
    servo = _servo(model, system='joint', reference={'kind': 'cubic', 'target': [0, 1, 0, 0],
                                                     'duration_s': 1.0},
                   adaptive={'K3': 1.0, 'gamma_beta': [0, 0, 549, 0], 'k3_cutoff': True})
    q = np.zeros(4)
    servo.step(0.0, q, np.zeros(4))
    torque, record = servo.step(0.75, q, np.zeros(4))
    np.testing.assert_allclose(torque, _si_gravity(q))
    assert record.y_ref_ddot[1] != 0.0


def test_effort_clamp_is_reported(model):
    """Torques beyond the effort limits are clamped and the clamped joints reported."""
    servo = _servo(model, system='joint', gains={'W': 1000.0},
                   reference={'kind': 'step', 'target': [0, 1, 0, 0]}, effort_limits=[5] * 4)
    torque, record = servo.step(0.0, np.zeros(4), np.zeros(4))
    assert torque[1] == 5.0 and record.torque_unclamped[1] == 1000.0
    np.testing.assert_array_equal(record.saturated, [False, True, False, False])


def test_differenced_velocity(model):
    """Without a measured velocity, the joint velocity is the difference of positions."""
    servo = _servo(model, system='joint', gains={'Q1': 2.0}, velocity={'source': 'difference'},
                   reference={'kind': 'step', 'delta': [0, 0, 0, 0]})
    servo.step(0.0, np.zeros(4))
    torque, record = servo.step(0.01, Q_DOT * 0.01, [9.0] * 4)
    np.testing.assert_allclose(record.joint_velocity, Q_DOT)
    np.testing.assert_allclose(torque, _si_gravity(Q_DOT * 0.01) - 2.0 * Q_DOT)


def test_bad_state_rejected_and_state_kept(model):
    """Non-finite or mis-sized positions and repeated stamps raise InputError; state holds."""
    servo = _servo(model, system='joint', gains={'W': 1.0, 'S': 1.0},
                   integral={'start': 'always'}, reference={'kind': 'step', 'delta': [0.1] * 4})
    servo.step(0.0, np.zeros(4), np.zeros(4))
    with pytest.raises(InputError) as error:
        servo.step(0.1, [0, math.nan, 0, 0], np.zeros(4))
    assert error.value.field == 'position'
    with pytest.raises(InputError):
        servo.step(0.1, np.zeros(3), np.zeros(4))
    with pytest.raises(InputError) as error:
        servo.step(0.0, np.zeros(4), np.zeros(4))
    assert error.value.field == 'stamp'
    _, record = servo.step(0.1, np.zeros(4), np.zeros(4))
    np.testing.assert_allclose(record.integral, [-0.01] * 4)


def test_gain_update_is_atomic(model):
    """An invalid gain set changes nothing; a valid one applies at the next cycle."""
    servo = _servo(model, system='joint', gains={'W': 1.0},
                   reference={'kind': 'step', 'delta': [0.1] * 4})
    with pytest.raises(ConfigError) as error:
        servo.update_gains({'W': [2.0] * 4, 'Q2': [1, 1, -1, 1]})
    assert error.value.field == 'Q2'
    np.testing.assert_array_equal(np.diag(servo.gains.W), [1.0] * 4)
    servo.update_gains({'W': [2.0] * 4, 'Q2': [1.0] * 4})
    torque, _ = servo.step(0.0, np.zeros(4), np.zeros(4))
    np.testing.assert_allclose(torque, _si_gravity(np.zeros(4)) + 0.2)


def test_new_target_restarts_from_current_reference(model):
    """set_target restarts the reference at the next cycle from y_ref there, to the new target."""
    servo = _servo(model, system='joint', gains={'W': 1.0},
                   reference={'kind': 'linear', 'target': [0, 1, 0, 0], 'duration_s': 1.0})
    servo.step(0.0, np.zeros(4), np.zeros(4))
    _, record = servo.step(0.5, np.zeros(4), np.zeros(4))
    servo.set_target([0, -1, 0, 0])
    _, after = servo.step(0.6, np.zeros(4), np.zeros(4))
    assert after.y_ref[1] == pytest.approx(0.6)  # continuous: restarted at this cycle
    _, later = servo.step(1.6, np.zeros(4), np.zeros(4))
    assert later.y_ref[1] == pytest.approx(-1.0)
    with pytest.raises(InputError):
        servo.set_target([0, 1, 0])


@pytest.mark.parametrize('servo_section,field', [
    ({'system': 'joint', 'gains': {'W': [1, 2]}}, 'servo.gains.W'),
    ({'system': 'joint', 'gains': {'X': 1}}, 'servo.gains.X'),
    ({'system': 'joint', 'reference': {'kind': 'wobble', 'delta': [0] * 4}},
     'servo.reference.kind'),
    ({'system': 'joint', 'reference': {'kind': 'cubic', 'delta': [0] * 4}},
     'servo.reference.duration_s'),
    ({'system': 'joint', 'gravity_bias': 'moon'}, 'servo.gravity_bias'),
    ({'system': 'joint', 'velocity': {'source': 'radar'}}, 'servo.velocity.source'),
    ({'system': 'joint', 'adaptive': {'gamma': [1, 2]}}, 'servo.adaptive.gamma'),
    ({'system': 'joint', 'adaptive': {'gamma': 1, 'gamma_beta': 1}}, 'servo.adaptive.gamma'),
    ({'system': 'joint', 'integral': {'start': 'later'}}, 'servo.integral.start'),
    ({'system': 'joint', 'wobble': 1}, 'servo.wobble'),
])
def test_config_errors_name_the_field(model, servo_section, field):
    """Invalid servo sections raise ConfigError naming the dotted field."""
    with pytest.raises(ConfigError) as error:
        ServoConfig.from_dict(servo_section, model)
    assert error.value.field == field


def test_update_adaptive_takes_new_rates_and_keeps_adapted_gains(model):
    """update_adaptive swaps the rates at once; only the named gains are reset."""
    section = {'system': 'joint', 'reference': {'kind': 'step', 'target': [0, .1, .2, .3]},
               'adaptive': {'K2': 2.0, 'gamma': [0, 30, 0, 0], 'alpha': 1, 'beta': 1}}
    servo = _servo(model, **section)
    servo.step(0.0, np.zeros(4), np.zeros(4))
    _, record = servo.step(0.01, np.zeros(4), np.zeros(4))
    adapted = record.adaptive['K2']
    assert not np.array_equal(adapted, 2 * np.eye(4))
    section['adaptive'] = {'K2': 5.0, 'k': [1.0] * 4, 'gamma': [0, 0, 0, 0]}
    new = ServoConfig.from_dict(section, model).adaptive
    servo.update_adaptive(new, reset_gains=['k'])
    _, record = servo.step(0.02, np.zeros(4), np.zeros(4))
    np.testing.assert_array_equal(record.adaptive['K2'], adapted)
    np.testing.assert_array_equal(record.adaptive['k'], [1.0] * 4)
    with pytest.raises(ConfigError):
        _servo(model, system='joint').update_adaptive(new)


def test_periodic_error_is_taken_on_the_circle(model):
    """A phi reference past +pi gives the short-way error, not a 2 pi jump."""
    q = np.array([0.0, 0.5, 0.3, 0.2])
    position, _ = model.hand_pose(q)
    centre = position + np.array([0.2, 0.0, 0.0])  # hand at phi = pi about the centre
    servo = _servo(model, system=['r', 'phi', 'z'], cylinder_centre=centre.tolist(),
                   gains={'W': [0, 1, 0]}, reference={'kind': 'step', 'target': [0.2, -3.0, 0]})
    _, record = servo.step(0.0, q, np.zeros(4))
    assert record.y[1] == pytest.approx(math.pi)
    assert record.error[1] == pytest.approx(math.pi + 3.0 - 2 * math.pi)


def test_carrot_on_phi_keeps_advancing_past_pi(model):
    """A carrot on the wrapped cylindrical phi sees phi unwrapped along the run, past +pi."""
    servo = _servo(model, system=['r', 'phi', 'z'], cylinder_centre=[0.0, 0.0, 0.0],
                   gains={'W': [0, 1, 0]},
                   reference={'kind': 'crank_carrot', 'delta': [0, 1.0, 0], 'angle_index': 1,
                              'lead_rad': 0.2})
    q = np.array([2.9, 0.5, 0.3, 0.2])  # phi = q1 about the base axis
    records = []
    for k, azimuth in enumerate(np.arange(2.9, 3.55, 0.05)):
        q[0] = azimuth
        records.append(servo.step(k * 0.01, q, np.zeros(4))[1])
    assert records[-1].y[1] == pytest.approx(3.5 - 2 * math.pi, abs=1e-9)  # y stays wrapped
    carrot = records[-1].y_ref[1]
    assert 3.5 < carrot <= 3.7 + 1e-9  # ahead of the unwrapped phi by at most the lead
    assert records[-1].error[1] == pytest.approx(3.5 - carrot, abs=1e-9)


def test_retarget_keeps_the_integral_torque(model):
    """A new target pauses the integral's accumulation but its torque keeps acting (no jump)."""
    def make():
        return _servo(model, system='joint', gains={'W': 10.0, 'S': 20.0},
                      reference={'kind': 'cubic', 'target': [0, 0.1, 0, 0], 'duration_s': 1.0},
                      integral={'start': 'after_reference'})
    retargeted, unchanged = make(), make()
    q = np.zeros(4)
    for k in range(300):
        for servo in (retargeted, unchanged):
            servo.step(k * 0.01, q, np.zeros(4))
    retargeted.set_target([0, 0.1, 0, 0])
    after, record = retargeted.step(3.0, q, np.zeros(4))
    expected, _ = unchanged.step(3.0, q, np.zeros(4))
    np.testing.assert_allclose(after, expected, atol=1e-12)
    assert record.integral[1] != 0.0 and not record.integral_active


def test_velocity_dropout_differences_from_the_last_measured_state(model):
    """A state without velocity after measured ones uses the difference from the last state."""
    servo = _servo(model, system='joint', gains={'Q1': 1.0},
                   reference={'kind': 'step', 'delta': [0, 0, 0, 0]})
    servo.step(0.0, np.zeros(4), np.ones(4))
    _, record = servo.step(0.01, Q_DOT * 0.01)
    np.testing.assert_allclose(record.joint_velocity, Q_DOT)


def test_non_finite_stamp_is_an_input_error_and_keeps_state(model):
    """Non-finite stamps raise InputError (field stamp) and leave a pending target in place."""
    servo = _servo(model, system='joint', gains={'W': 1.0},
                   reference={'kind': 'step', 'delta': [0, 0, 0, 0]})
    for stamp in (math.nan, math.inf):
        with pytest.raises(InputError) as error:
            servo.step(stamp, np.zeros(4), np.zeros(4))
        assert error.value.field == 'stamp'
    servo.step(0.0, np.zeros(4), np.zeros(4))
    servo.set_target([0, 0.2, 0, 0])
    with pytest.raises(InputError):
        servo.step(math.inf, np.zeros(4), np.zeros(4))
    _, record = servo.step(0.1, np.zeros(4), np.zeros(4))
    assert record.y_ref[1] == pytest.approx(0.2)


def test_update_adaptive_validates_before_changing(model):
    """Unknown gain names or a wrong size are rejected with nothing changed."""
    section = {'system': 'joint', 'reference': {'kind': 'step', 'delta': [0] * 4},
               'adaptive': {'K1': 1.0}}
    servo = _servo(model, **section)
    good = ServoConfig.from_dict(dict(section, adaptive={'K1': 5.0}), model).adaptive
    with pytest.raises(ConfigError):
        servo.update_adaptive(good, reset_gains=['K1', 'bogus'])
    np.testing.assert_array_equal(servo.adaptive.K1, np.eye(4))
    small = ServoConfig.from_dict({'system': ['joint1', 'joint2'],
                                   'reference': {'kind': 'step', 'delta': [0, 0]},
                                   'adaptive': {'K1': 1.0}}, model).adaptive
    with pytest.raises(ConfigError):
        servo.update_adaptive(small)


def test_integral_after_a_never_ending_reference_is_rejected(model):
    """S with start 'after_reference' on a crank carrot (never final) is a config error."""
    with pytest.raises(ConfigError) as error:
        ServoConfig.from_dict({'system': 'joint', 'gains': {'S': 1.0},
                               'reference': {'kind': 'crank_carrot', 'delta': [0, 1, 0, 0],
                                             'angle_index': 1, 'lead_rad': 0.1},
                               'integral': {'start': 'after_reference'}}, model)
    assert error.value.field == 'servo.integral.start'


@pytest.mark.parametrize('servo_spec', [
    {'system': CARTESIAN, 'gains': {'W': [30, 30, 30, 5], 'Q2': [15, 20, 15, 5], 'Q1': 0.5,
                                    'S': [4, 4, 4, 1]},
     'integral': {'start': 'always'}, 'reference': {'kind': 'step', 'delta': [0.4, 0.3, 0.2, 0]}},
    {'system': 'joint', 'gains': {'W': 400.0, 'Q1': 20.0, 'S': 50.0}, 'gravity_bias': 'target',
     'velocity': {'feedforward': False}, 'effort_limits': [3.0, 40.0, 20.0, 2.0],
     'reference': {'kind': 'cubic', 'target': [0.4, 0.2, 1.0, 0.1], 'duration_s': 0.02},
     'integral': {'start': 'always'}},
], ids=['cartesian_integral', 'joint_target_bias_saturating'])
def test_compiled_law_equals_the_numpy_law(model, servo_spec):
    """The compiled plain law (law_kernel) gives the numpy law's every record field to 1e-12.

    Two servos step the same states, one with the compiled path switched off;
    torques, errors, rates, energies, saturation flags and integrals agree
    (the second case saturates and integrates, so the freeze logic is exercised).
    """
    compiled, reference = _servo(model, **servo_spec), _servo(model, **servo_spec)
    reference._pack_law = lambda: setattr(reference, '_law_constants', None)
    reference._pack_law()
    assert compiled._law_constants is not None
    rng = np.random.default_rng(4)
    saturated_any = False
    for k in range(40):
        q, q_dot = Q + rng.normal(0.0, 0.2, 4), rng.normal(0.0, 1.0, 4)
        mine, theirs = compiled.step(k * 1e-3, q, q_dot)[1], reference.step(k * 1e-3, q, q_dot)[1]
        for field in ('y', 'y_dot', 'error', 'torque_unclamped', 'torque', 'integral'):
            np.testing.assert_allclose(getattr(mine, field), getattr(theirs, field),
                                       rtol=1e-12, atol=1e-12, err_msg=field)
        assert mine.potential_energy == pytest.approx(theirs.potential_energy, rel=1e-12)
        np.testing.assert_array_equal(mine.saturated, theirs.saturated)
        saturated_any |= bool(mine.saturated.any())
    assert saturated_any == (servo_spec.get('effort_limits') is not None)


def test_spring_energy_sums_as_the_compiled_law_does(model):
    """spring_energy(e, W) is the compiled law's 1/2 e^T W e bit for bit, and e @ W @ e / 2.

    Bag replay and the numpy laws use it, so their H equals the kernel's on
    every CPU (numpy's own e @ W @ e rounds differently where BLAS fuses).
    """
    W = np.diag([30.0, 20.0, 10.0, 5.0])
    servo = _servo(model, system=CARTESIAN, gains={'W': np.diag(W).tolist(), 'Q2': 10.0},
                   reference={'kind': 'step', 'delta': [0.4, 0.3, 0.2, 0.1]})
    assert servo._law_constants is not None
    rng = np.random.default_rng(7)
    for k in range(20):
        record = servo.step(k * 1e-3, Q + rng.normal(0.0, 0.2, 4), rng.normal(0.0, 1.0, 4))[1]
        assert record.potential_energy == spring_energy(record.error, W)
        assert spring_energy(record.error, W) == pytest.approx(
            0.5 * record.error @ W @ record.error, rel=1e-14)


def test_strided_state_arrays_give_the_same_torque(model):
    """A state given as strided views (not contiguous) steps exactly as its contiguous copy."""
    spec = {'system': CARTESIAN, 'gains': {'W': [30, 30, 30, 5], 'Q2': [15, 20, 15, 5]},
            'reference': {'kind': 'step', 'delta': [0.1, 0.0, 0.0, 0.0]}}
    strided, contiguous = _servo(model, **spec), _servo(model, **spec)
    for k in range(3):
        q, q_dot = Q + 0.01 * k, Q_DOT - 0.1 * k
        mine = strided.step(k * 1e-3, np.repeat(q, 2)[::2], np.repeat(q_dot, 2)[::2])[0]
        np.testing.assert_array_equal(mine, contiguous.step(k * 1e-3, q, q_dot)[0])
