"""RobotModel against PyBullet, Pinocchio and the thesis's S.I structure."""

import math
import os

from conftest import ARM6_URDF, SI_URDF
import numpy as np
import pytest
from takegaki_control import ModelError, RobotModel

ARMS = [SI_URDF, ARM6_URDF]
SAMPLES = 50


def _random_configurations(model, count, seed=0):
    rng = np.random.default_rng(seed)
    lower = np.where(np.isfinite(model.lower_limits), model.lower_limits, -math.pi)
    upper = np.where(np.isfinite(model.upper_limits), model.upper_limits, math.pi)
    return rng.uniform(lower, upper, size=(count, model.dof))


def _relative(actual, expected):
    return np.max(np.abs(actual - expected)) / max(1.0, np.max(np.abs(expected)))


@pytest.mark.parametrize('urdf', ARMS)
def test_gravity_and_jacobian_equal_pybullet(urdf, pybullet_reference):
    """Gravity and hand Jacobian equal PyBullet's to 1e-9 (relative) at 50 configurations."""
    model = RobotModel.from_urdf(urdf)
    reference = pybullet_reference(urdf)
    assert reference.joint_names == list(model.joint_names)
    for q in _random_configurations(model, SAMPLES):
        kinematics = model.kinematics(q)
        assert _relative(kinematics.gravity(), reference.gravity(q)) < 1e-9
        assert _relative(kinematics.jacobian(), reference.jacobian(q, 'hand')) < 1e-9


@pytest.mark.parametrize('urdf', ARMS)
def test_hand_pose_and_mass_matrix_equal_pybullet(urdf, pybullet_reference):
    """Hand pose equals getLinkState to 1e-6 (its float32 error) and R(x) to 1e-9."""
    model = RobotModel.from_urdf(urdf)
    reference = pybullet_reference(urdf)
    for q in _random_configurations(model, SAMPLES, seed=1):
        position, rotation = model.hand_pose(q)
        expected_position, expected_rotation = reference.link_pose(q, 'hand')
        assert np.max(np.abs(position - expected_position)) < 1e-6
        assert np.max(np.abs(rotation - expected_rotation)) < 1e-6
        assert _relative(model.mass_matrix(q), reference.mass_matrix(q)) < 1e-9


def _pinocchio_q(pin, pin_model, q):
    values = []
    for joint, angle in zip(pin_model.joints[1:], q):
        values.extend([math.cos(angle), math.sin(angle)] if joint.nq == 2 else [angle])
    return np.array(values)


@pytest.mark.parametrize('urdf', ARMS)
def test_equal_pinocchio(urdf):
    """Gravity, hand pose and Jacobian equal Pinocchio's to 1e-9 where `pin` is installed."""
    pin = pytest.importorskip('pinocchio')
    model = RobotModel.from_urdf(urdf)
    pin_model = pin.buildModelFromUrdf(urdf)
    pin_model.gravity.linear = model.gravity_world
    data = pin_model.createData()
    frame = pin_model.getFrameId('hand')
    assert list(pin_model.names)[1:] == list(model.joint_names)
    for q in _random_configurations(model, SAMPLES, seed=2):
        pin_q = _pinocchio_q(pin, pin_model, q)
        gravity = pin.computeGeneralizedGravity(pin_model, data, pin_q)
        pin.framesForwardKinematics(pin_model, data, pin_q)
        jacobian = pin.computeFrameJacobian(pin_model, data, pin_q, frame,
                                            pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        kinematics = model.kinematics(q)
        assert _relative(kinematics.gravity(), gravity) < 1e-9
        assert np.max(np.abs(kinematics.hand_position - data.oMf[frame].translation)) < 1e-9
        assert np.max(np.abs(kinematics.hand_rotation - data.oMf[frame].rotation)) < 1e-9
        assert _relative(kinematics.jacobian(), jacobian) < 1e-9


def _si_absolute_angle_map():
    # theta = M q: theta1 = q1, theta_k = q2 + ... + q_k for the pitch links.
    return np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 1, 1, 0], [0, 1, 1, 1]], dtype=float)


def test_si_potential_has_the_thesis_structure():
    """S.I potential is V = -sum g_i cos(theta_i) with the thesis's g2, g3, g4 (9.8 m/s^2)."""
    model = RobotModel.from_urdf(SI_URDF)
    gravity = 9.8
    m2, m3, m4 = 2.0, 1.5, 1.0
    l2, l3 = 0.6, 0.5
    s2, s3, s4 = 0.3, 0.25, 0.15
    g2 = (m2 * s2 + (m3 + m4) * l2) * gravity
    g3 = (m3 * s3 + m4 * l3) * gravity
    g4 = m4 * s4 * gravity
    mapping = _si_absolute_angle_map()
    for q in _random_configurations(model, SAMPLES, seed=3):
        theta = mapping @ q
        potential = -(g2 * math.cos(theta[1]) + g3 * math.cos(theta[2]) + g4 * math.cos(theta[3]))
        assert model.potential(q) == pytest.approx(potential, abs=1e-12)
        dv_dtheta = np.array([0.0, g2 * math.sin(theta[1]), g3 * math.sin(theta[2]),
                              g4 * math.sin(theta[3])])
        np.testing.assert_allclose(model.gravity(q), mapping.T @ dv_dtheta, atol=1e-12)


def _si_mass_matrix_absolute(theta):
    """S.I inertia matrix in absolute angles, derived from first principles.

    Derivation. Links 2..4 move in the vertical "arm plane", which turns with
    the azimuth theta1. In that plane the centre of mass of link i sits at
    horizontal distance rho_i from the vertical axis and height h_i:
        rho2 = S2 sin th2,                  h2 = -S2 cos th2
        rho3 = l2 sin th2 + S3 sin th3,     h3 = -l2 cos th2 - S3 cos th3
        rho4 = l2 sin th2 + l3 sin th3 + S4 sin th4, likewise h4.
    Its velocity has an in-plane part (from the pitch rates) and an azimuthal
    part rho_i * dth1 normal to the plane; the two are orthogonal. The angular
    velocity of link i is dth1 e_z + dth_i e_y(i) (e_y the pitch axis, a
    principal axis of the link; e_z lies in the link's x-z plane at angle
    th_i from its long axis), so no rotational cross term couples th1 with a
    pitch rate. Kinetic energy T = 1/2 dth^T R dth then gives
        R11 = I1z + sum_i [m_i rho_i^2 + I_ix sin^2 th_i + I_iz cos^2 th_i]
        R22 = m2 S2^2 + I2y + (m3 + m4) l2^2
        R33 = m3 S3^2 + I3y + m4 l3^2
        R44 = m4 S4^2 + I4y
        R23 = (m3 S3 + m4 l3) l2 cos(th2 - th3)
        R24 = m4 S4 l2 cos(th2 - th4)
        R34 = m4 S4 l3 cos(th3 - th4)
        R1j = 0 for j = 2, 3, 4,
    (the OCR'd matrix of section 6.1 garbles some of these entries). In
    relative joint angles q with theta = M q, R_q = M^T R_theta M.
    """
    m = {2: 2.0, 3: 1.5, 4: 1.0}
    length = {2: 0.6, 3: 0.5}
    com = {2: 0.3, 3: 0.25, 4: 0.15}
    i_x = {2: 0.06, 3: 0.03, 4: 0.01}
    i_y = i_x
    i_z = {2: 0.008, 3: 0.0025, 4: 0.001}
    sin = {k: math.sin(theta[k - 1]) for k in (2, 3, 4)}
    cos = {k: math.cos(theta[k - 1]) for k in (2, 3, 4)}
    rho = {2: com[2] * sin[2], 3: length[2] * sin[2] + com[3] * sin[3],
           4: length[2] * sin[2] + length[3] * sin[3] + com[4] * sin[4]}
    inertia = np.zeros((4, 4))
    inertia[0, 0] = 0.04 + sum(m[k] * rho[k] ** 2 + i_x[k] * sin[k] ** 2 + i_z[k] * cos[k] ** 2
                               for k in (2, 3, 4))
    inertia[1, 1] = m[2] * com[2] ** 2 + i_y[2] + (m[3] + m[4]) * length[2] ** 2
    inertia[2, 2] = m[3] * com[3] ** 2 + i_y[3] + m[4] * length[3] ** 2
    inertia[3, 3] = m[4] * com[4] ** 2 + i_y[4]
    inertia[1, 2] = (m[3] * com[3] + m[4] * length[3]) * length[2] * math.cos(theta[1] - theta[2])
    inertia[1, 3] = m[4] * com[4] * length[2] * math.cos(theta[1] - theta[3])
    inertia[2, 3] = m[4] * com[4] * length[3] * math.cos(theta[2] - theta[3])
    return np.triu(inertia) + np.triu(inertia, 1).T


def test_si_mass_matrix_matches_first_principles():
    """S.I mass matrix equals M^T R_theta M of the first-principles derivation to 1e-12."""
    model = RobotModel.from_urdf(SI_URDF)
    mapping = _si_absolute_angle_map()
    for q in _random_configurations(model, SAMPLES, seed=4):
        expected = mapping.T @ _si_mass_matrix_absolute(mapping @ q) @ mapping
        np.testing.assert_allclose(model.mass_matrix(q), expected, atol=1e-12)


def _pybullet_data(*parts):
    pybullet_data = pytest.importorskip('pybullet_data')
    return os.path.join(pybullet_data.getDataPath(), *parts)


@pytest.mark.parametrize('urdf_parts,tip', [
    (('kuka_iiwa', 'model.urdf'), None),
    (('franka_panda', 'panda.urdf'), 'panda_leftfinger'),
])
def test_third_party_urdf_equals_pybullet(urdf_parts, tip, pybullet_reference):
    """A URDF we did not write (pybullet_data's KUKA iiwa, Franka Panda) works unchanged.

    The Panda chain to its left finger has fixed joints (folded in), a prismatic
    joint (the finger) and a side branch with a movable joint (the right finger,
    held at zero and carried rigidly).
    """
    urdf = _pybullet_data(*urdf_parts)
    model = RobotModel.from_urdf(urdf, tip_link=tip)
    reference = pybullet_reference(urdf)
    columns = [reference.joint_names.index(name) for name in model.joint_names]
    assert (~model.is_revolute).sum() == (1 if tip else 0)
    rng = np.random.default_rng(5)
    for _ in range(SAMPLES):
        q = _random_configurations(model, 1, seed=int(rng.integers(1 << 30)))[0]
        full_q = np.zeros(len(reference.joint_names))
        full_q[columns] = q
        kinematics = model.kinematics(q)
        assert _relative(kinematics.gravity(), reference.gravity(full_q)[columns]) < 1e-9
        link = tip or 'lbr_iiwa_link_7'
        expected = reference.jacobian(full_q, link)[:, columns]
        assert _relative(kinematics.jacobian(), expected) < 1e-9
        position, _ = reference.link_pose(full_q, link)
        assert np.max(np.abs(kinematics.hand_position - position)) < 1e-6


@pytest.mark.parametrize('urdf_parts,tip', [
    (('config', 'urdf', 'si_4dof.urdf'), None),
    (('config', 'urdf', 'arm_6dof.urdf'), None),
    (('franka_panda', 'panda.urdf'), 'panda_leftfinger'),
])
def test_kinetic_energy_equals_the_mass_matrix_form(urdf_parts, tip):
    """kinetic_energy (one compiled pass) equals 1/2 x_dot^T R(x) x_dot to 1e-12, prismatic too."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    urdf = (os.path.join(root, *urdf_parts) if urdf_parts[0] == 'config'
            else _pybullet_data(*urdf_parts))
    model = RobotModel.from_urdf(urdf, tip_link=tip)
    rng = np.random.default_rng(8)
    for q in _random_configurations(model, SAMPLES, seed=8):
        q_dot = rng.normal(0.0, 1.0, model.dof)
        expected = 0.5 * q_dot @ model.mass_matrix(q) @ q_dot
        assert model.kinetic_energy(q, q_dot) == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize('urdf_parts,tip', [
    (('config', 'urdf', 'si_4dof.urdf'), None),
    (('config', 'urdf', 'arm_6dof.urdf'), None),
    (('franka_panda', 'panda.urdf'), 'panda_leftfinger'),
])
def test_kinetic_energies_equal_kinetic_energy_bit_for_bit(urdf_parts, tip):
    """kinetic_energies (all rows of a run in one call) equals kinetic_energy per row exactly.

    The in-process runner computes its kinetic column after the loop with it; the
    values must be the per-cycle ones to the last bit (prismatic joints too).
    """
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    urdf = (os.path.join(root, *urdf_parts) if urdf_parts[0] == 'config'
            else _pybullet_data(*urdf_parts))
    model = RobotModel.from_urdf(urdf, tip_link=tip)
    rng = np.random.default_rng(9)
    q_rows = _random_configurations(model, 500, seed=9)
    q_dot_rows = rng.normal(0.0, 3.0, q_rows.shape)
    energies = model.kinetic_energies(q_rows, q_dot_rows)
    expected = [model.kinetic_energy(q, q_dot) for q, q_dot in zip(q_rows, q_dot_rows)]
    assert energies.shape == (500,) and np.all(energies > 0.0)
    np.testing.assert_array_equal(energies, expected)
    np.testing.assert_array_equal(model.kinetic_energies(q_rows[:0], q_dot_rows[:0]), [])
    with pytest.raises(ModelError):
        model.kinetic_energies(q_rows, q_dot_rows[:, :-1])


def test_gravity_hessian_equals_difference_of_gravity():
    """gravity_hessian equals the central difference of gravity to 1e-6 and is symmetric."""
    for urdf in ARMS:
        model = RobotModel.from_urdf(urdf)
        for q in _random_configurations(model, 10, seed=6):
            hessian = model.gravity_hessian(q)
            step = 1e-6
            numeric = np.column_stack([
                (model.gravity(q + step * e) - model.gravity(q - step * e)) / (2 * step)
                for e in np.eye(model.dof)])
            np.testing.assert_allclose(hessian, numeric, atol=1e-6)
            np.testing.assert_array_equal(hessian, hessian.T)


def test_prismatic_hessian_equals_difference():
    """Hessian with a prismatic joint (Panda finger) equals differences of gravity."""
    model = RobotModel.from_urdf(_pybullet_data('franka_panda', 'panda.urdf'),
                                 tip_link='panda_leftfinger')
    for q in _random_configurations(model, 5, seed=7):
        step = 1e-6
        numeric = np.column_stack([
            (model.gravity(q + step * e) - model.gravity(q - step * e)) / (2 * step)
            for e in np.eye(model.dof)])
        np.testing.assert_allclose(model.gravity_hessian(q), numeric, atol=1e-6)


def test_kinematics_rejects_wrong_shape():
    """A q of the wrong length raises ModelError naming the field q."""
    model = RobotModel.from_urdf(SI_URDF)
    with pytest.raises(ModelError) as error:
        model.kinematics(np.zeros(3))
    assert error.value.field == 'q'


def test_branching_tree_needs_tip_link():
    """A tree with several leaves and no tip_link is rejected, listing the leaves."""
    with pytest.raises(ModelError, match='leaves'):
        RobotModel.from_urdf(_pybullet_data('franka_panda', 'panda.urdf'))


def test_effort_limits_from_urdf():
    """Effort limits come from the URDF, in chain order."""
    model = RobotModel.from_urdf(ARM6_URDF)
    np.testing.assert_array_equal(model.effort_limits, [60, 60, 20, 20, 5, 5])
