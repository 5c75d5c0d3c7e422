"""Newton-Euler inverse dynamics against PyBullet's calculateInverseDynamics / MassMatrix."""

import math

from conftest import ARM6_URDF, SI_URDF
import numpy as np
import pytest
from takegaki_control import ModelError, RobotModel

ARMS = [SI_URDF, ARM6_URDF]
SAMPLES = 30


def _states(model, count, seed):
    rng = np.random.default_rng(seed)
    lower = np.where(np.isfinite(model.lower_limits), model.lower_limits, -math.pi)
    upper = np.where(np.isfinite(model.upper_limits), model.upper_limits, math.pi)
    q = rng.uniform(lower, upper, size=(count, model.dof))
    return q, rng.uniform(-3.0, 3.0, size=q.shape), rng.uniform(-10.0, 10.0, size=q.shape)


def _relative(actual, expected):
    return np.max(np.abs(actual - expected)) / max(1.0, np.max(np.abs(expected)))


@pytest.mark.parametrize('urdf', ARMS)
def test_inverse_dynamics_equals_pybullet(urdf, pybullet_reference):
    """R q_ddot + C q_dot + g equals PyBullet's inverse dynamics to 1e-9 at 30 random states."""
    model = RobotModel.from_urdf(urdf)
    reference = pybullet_reference(urdf)
    for q, q_dot, q_ddot in zip(*_states(model, SAMPLES, seed=2)):
        expected = np.array(reference.p.calculateInverseDynamics(
            reference.body, q.tolist(), q_dot.tolist(), q_ddot.tolist(),
            physicsClientId=reference.client))
        assert _relative(model.inverse_dynamics(q, q_dot, q_ddot), expected) < 1e-9


@pytest.mark.parametrize('urdf', ARMS)
def test_inverse_dynamics_columns_are_the_mass_matrix(urdf, pybullet_reference):
    """At zero velocity and gravity, unit accelerations give PyBullet's mass matrix (1e-9)."""
    model = RobotModel.from_urdf(urdf)
    reference = pybullet_reference(urdf)
    zeros = np.zeros(model.dof)
    for q in _states(model, 10, seed=3)[0]:
        columns = np.column_stack([model.inverse_dynamics(q, zeros, unit, gravity=False)
                                   for unit in np.eye(model.dof)])
        assert _relative(columns, reference.mass_matrix(q)) < 1e-9


def test_inverse_dynamics_refuses_wrong_shapes():
    """A velocity of the wrong size is a ModelError naming q_dot."""
    model = RobotModel.from_urdf(SI_URDF)
    with pytest.raises(ModelError) as caught:
        model.inverse_dynamics(np.zeros(4), np.zeros(3), np.zeros(4))
    assert caught.value.field == 'q_dot'
