"""Task coordinates: values, Jacobians against finite differences, and the spec parser."""

import math

from conftest import ARM6_URDF, SI_URDF
import numpy as np
import pytest
from takegaki_control import (ConfigError, Cylindrical, HandOrientation, HandPosition, InputError,
                              JointCoordinate, LinearJointMap, MeasuredCrankAngle, RobotModel,
                              TaskSpace)

STEP = 1e-6


def _numeric_jacobian(coordinate, q, measured=None):
    columns = []
    for e in np.eye(len(q)):
        columns.append((coordinate.value(q + STEP * e, measured)
                        - coordinate.value(q - STEP * e, measured)) / (2 * STEP))
    return np.column_stack(columns)


def _configurations(model, count=20, seed=0):
    return np.random.default_rng(seed).uniform(-2.0, 2.0, size=(count, model.dof))


@pytest.fixture(params=[SI_URDF, ARM6_URDF], ids=['si_4dof', 'arm_6dof'])
def model(request):
    """Each shipped arm's model."""
    return RobotModel.from_urdf(request.param)


def _coordinates(model):
    return [
        JointCoordinate(model, model.joint_names[1]),
        LinearJointMap.from_weights(model, 'theta_sum', dict.fromkeys(model.joint_names, 1.0)),
        HandPosition(model, 'xyz'),
        HandPosition(model, 'zx'),
        HandOrientation(model, ['e1x', 'e1y', 'e1z', 'e2x', 'e2y', 'e2z', 'e3x', 'e3y', 'e3z']),
        Cylindrical(model, ['r', 'phi', 'z'], centre_world=(0.05, -0.1, 0.2)),
    ]


def test_every_jacobian_equals_central_difference(model):
    """Every task coordinate's Jacobian equals a central difference of its value to 1e-6."""
    for coordinate in _coordinates(model):
        for q in _configurations(model):
            np.testing.assert_allclose(coordinate.jacobian(q), _numeric_jacobian(coordinate, q),
                                       atol=1e-6, err_msg=repr(coordinate))


def test_values_match_their_definitions(model):
    """Values: joint = q_j, linear = M q, position = hand point, e_i = hand frame columns."""
    q = _configurations(model, 1)[0]
    position, rotation = model.hand_pose(q)
    assert JointCoordinate(model, model.joint_names[1]).value(q)[0] == q[1]
    assert LinearJointMap(model, ['s'], np.ones((1, model.dof))).value(q)[0] == pytest.approx(
        q.sum())
    np.testing.assert_array_equal(HandPosition(model, 'zx').value(q), position[[2, 0]])
    np.testing.assert_array_equal(HandOrientation(model, ['e2x', 'e3y']).value(q),
                                  [rotation[0, 1], rotation[1, 2]])
    offset = position - np.array([0.05, -0.1, 0.2])
    np.testing.assert_allclose(
        Cylindrical(model, ['r', 'phi', 'z'], (0.05, -0.1, 0.2)).value(q),
        [math.hypot(offset[0], offset[1]), math.atan2(offset[1], offset[0]), offset[2]])


def test_measured_crank_angle_row_is_b7(model):
    """The crank row is (1/r)(-sin phi, cos phi, 0) J_p, which is dphi/dx on the circle.

    On a crank of radius rho about the hand's own circle centre, the true
    angle's derivative along any joint motion is (-sin phi, cos phi).v / rho;
    with the controller radius r = rho the row must equal the cylindrical
    phi row about that centre.
    """
    q = _configurations(model, 1, seed=3)[0]
    position, _ = model.hand_pose(q)
    centre = position - np.array([0.175 * math.cos(0.7), 0.175 * math.sin(0.7), 0.0])
    crank = MeasuredCrankAngle(model, 'crank', radius_m=0.175)
    cylindrical = Cylindrical(model, ['phi'], centre)
    angle = cylindrical.value(q)[0]
    assert angle == pytest.approx(0.7)
    np.testing.assert_allclose(crank.jacobian(q, {'crank': angle}), cylindrical.jacobian(q),
                               atol=1e-12)
    assert crank.value(q, {'crank': 0.25})[0] == 0.25


def test_measured_crank_angle_needs_reading(model):
    """Without (or with a non-finite) crank reading the coordinate raises InputError."""
    crank = MeasuredCrankAngle(model)
    q = np.zeros(model.dof)
    with pytest.raises(InputError) as error:
        crank.value(q)
    assert error.value.field == 'measured.crank'
    with pytest.raises(InputError):
        crank.jacobian(q, {'crank': math.nan})


def test_task_space_stacks_in_order():
    """TaskSpace.from_spec stacks components in the order given, y and J row by row."""
    model = RobotModel.from_urdf(ARM6_URDF)
    space = TaskSpace.from_spec(model, ['z', 'x', 'e2x', 'joint3', 'y', 'e3x',
                                        {'name': 'sum', 'weights': {'joint2': 1, 'joint4': 1}}])
    assert space.names == ('z', 'x', 'e2x', 'joint3', 'y', 'e3x', 'sum')
    q = _configurations(model, 1, seed=9)[0]
    y, jacobian = space.evaluate(q)
    position, rotation = model.hand_pose(q)
    np.testing.assert_allclose(y, [position[2], position[0], rotation[0, 1], q[2], position[1],
                                   rotation[0, 2], q[1] + q[3]])
    np.testing.assert_allclose(jacobian, _numeric_jacobian(space, q), atol=1e-6)


def test_fused_servo_pass_equals_separate_passes(model):
    """evaluate_at (one compiled call) equals the separate forward pass and gather bit for bit.

    y, J, g(x) and the hand pose, for compiled and Python rows alike, at every
    q; and each call's outputs are its own (a later call does not overwrite them).
    """
    spec = ['z', 'x', 'e2x', model.joint_names[2], 'r', 'phi', 'crank',
            {'name': 'sum', 'weights': {model.joint_names[1]: 1.0, model.joint_names[3]: -2.0}}]
    space = TaskSpace.from_spec(model, spec, cylinder_centre=(0.05, -0.1, 0.2))
    measured = {'crank': 0.3}
    previous = None
    for q in _configurations(model, 8, seed=5):
        kinematics, y, jacobian = space.evaluate_at(q, measured)
        expected_y, expected_jacobian = space.evaluate(model.kinematics(q), measured)
        np.testing.assert_array_equal(y, expected_y)
        np.testing.assert_array_equal(jacobian, expected_jacobian)
        np.testing.assert_array_equal(kinematics.gravity(), model.gravity(q))
        np.testing.assert_array_equal(kinematics.hand_position, model.hand_pose(q)[0])
        if previous is not None:
            np.testing.assert_array_equal(previous[1], space.evaluate(previous[0], measured)[0])
        previous = (q, y)
    strided = np.repeat(q, 2)[::2]  # a view the compiled kernel does not take as is
    np.testing.assert_array_equal(space.evaluate_at(strided, measured)[1], y)


def test_presets():
    """Presets: joint = all joints; cartesian/cylindrical add e2x, e2y, e3x on 6-DOF arms."""
    arm = RobotModel.from_urdf(ARM6_URDF)
    si = RobotModel.from_urdf(SI_URDF)
    assert TaskSpace.from_spec(arm, 'joint').names == arm.joint_names
    assert TaskSpace.from_spec(arm, 'cartesian').names == ('x', 'y', 'z', 'e2x', 'e2y', 'e3x')
    assert TaskSpace.from_spec(si, 'cylindrical').names == ('r', 'phi', 'z')
    assert TaskSpace.from_spec(arm, ['crank', 'z']).needs_measurements == ('crank',)


@pytest.mark.parametrize('spec,field', [
    ('polar', 'servo_system'),
    (['x', 'x'], 'servo_system'),
    (['nonsense'], 'servo_system'),
    ([{'name': 't', 'weights': {'jointX': 1}}], 'servo_system.t.weights'),
    ([{'name': 't', 'type': 'spline'}], 'servo_system.t.type'),
    ([{'name': 't', 'weights': {'joint2': 1}, 'typ': 'measured_crank'}], 'servo_system.t.typ'),
    ([], 'servo_system'),
])
def test_bad_specs_name_the_field(spec, field):
    """Unknown, duplicate or malformed components raise ConfigError naming the field."""
    model = RobotModel.from_urdf(SI_URDF)
    with pytest.raises(ConfigError) as error:
        TaskSpace.from_spec(model, spec)
    assert error.value.field == field


def test_on_axis_cylindrical_stays_finite():
    """At r = 0 (hand on the cylinder axis) the cylindrical rows stay finite."""
    model = RobotModel.from_urdf(SI_URDF)
    q = np.zeros(model.dof)
    position, _ = model.hand_pose(q)
    coordinate = Cylindrical(model, ['r', 'phi', 'z'], position)
    with np.errstate(all='raise'):
        assert np.all(np.isfinite(coordinate.jacobian(q)))
