"""The one inverse kinematics (takegaki_control.task.joint_positions)."""

import math

from conftest import SI_URDF
import numpy as np
import pytest
from takegaki_control import ConfigError, RobotModel, TaskSpace
from takegaki_control.task import joint_positions, joint_space_map


@pytest.fixture(scope='module')
def si():
    """The S.I arm's model."""
    return RobotModel.from_urdf(SI_URDF)


def test_joint_system_inverts_its_map(si):
    """A joint servo system's target maps back through M^-1, with no iteration."""
    space = TaskSpace.from_spec(si, 'joint')
    matrix = joint_space_map(space)
    assert matrix is not None
    q = np.array([0.3, -0.4, 0.5, 0.2])
    np.testing.assert_allclose(joint_positions(space, space.value(q), None), q, atol=1e-12)


def test_cartesian_target_is_reached_with_wrapped_joints(si):
    """Newton steps reach a reachable hand target; revolute joints come back in [-pi, pi)."""
    space = TaskSpace.from_spec(si, 'cartesian')
    assert joint_space_map(space) is None
    q_true = np.array([0.2, 0.5, -0.8, 0.4])[:si.dof]
    target = space.value(q_true)
    start = q_true + 2.0 * math.pi * np.array([1.0, 0.0, 0.0, 0.0])[:si.dof] + 0.05
    q = joint_positions(space, target, start)
    np.testing.assert_allclose(space.value(q), target, atol=1e-9)
    revolute = np.asarray(si.is_revolute, dtype=bool)
    assert np.all(q[revolute] >= -math.pi) and np.all(q[revolute] < math.pi)


def test_unreachable_target_names_the_field(si):
    """A target out of reach raises ConfigError naming the given field."""
    space = TaskSpace.from_spec(si, 'cartesian')
    with pytest.raises(ConfigError) as caught:
        joint_positions(space, [100.0, 0.0, 0.0], np.zeros(si.dof), field='servo.target')
    assert caught.value.field == 'servo.target'
