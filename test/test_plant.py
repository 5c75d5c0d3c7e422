"""Tests of sim_bridge.plant: the faithful PyBullet plant."""

import math
import os

import numpy as np
import pybullet
import pytest

from sim_bridge.crank import crank_urdf
from sim_bridge.plant import Plant, substep_plan
from sim_bridge.urdf_check import check_urdf
from takegaki_control.errors import ConfigError, InputError, ModelError

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SI_URDF = os.path.join(ROOT, 'config', 'urdf', 'si_4dof.urdf')
ARM6_URDF = os.path.join(ROOT, 'config', 'urdf', 'arm_6dof.urdf')
CRANK_URDF = os.path.join(ROOT, 'config', 'urdf', 'crank.urdf')

SI_POSE = (0.3, -0.3, 1.5, 0.37)
ARM6_POSE = (0.3, -0.4, 0.5, 0.9, -0.2, 0.6)


@pytest.mark.parametrize('urdf, pose', [(SI_URDF, SI_POSE), (ARM6_URDF, ARM6_POSE)])
def test_gravity_compensation_holds_the_arm_still(urdf, pose):
    """The inverse-dynamics gravity torque of PyBullet holds either arm within 1e-6 rad for 1 s."""
    with Plant(urdf, pose) as plant:
        for _ in range(1000):
            plant.step_once(plant.gravity_torque())
        assert plant.time_s == pytest.approx(1.0, abs=1e-12)
        assert np.max(np.abs(plant.positions - np.array(pose))) < 1e-6
        assert np.max(np.abs(plant.velocities)) < 1e-6


def _energy_error(time_step_s, link_damping=0.0, duration_s=2.0):
    """Largest |E(t) − E(0)| of a free swing and the peak kinetic energy, J."""
    with Plant(SI_URDF, (0.0, 0.5, 0.3, 0.2), time_step_s=time_step_s,
               link_damping=link_damping) as plant:
        start = plant.kinetic_energy() + plant.potential_energy()
        zero = np.zeros(plant.dof).tolist()
        worst, peak = 0.0, 0.0
        for _ in range(int(round(duration_s / time_step_s))):
            plant.step_unchecked(zero)
            kinetic = plant.kinetic_energy()
            worst = max(worst, abs(kinetic + plant.potential_energy() - start))
            peak = max(peak, kinetic)
        return worst, peak


def test_free_swing_conserves_energy_to_first_order_in_the_step():
    """A free-swinging, undamped S.I keeps its energy up to the integrator's O(dt) error.

    PyBullet integrates with first-order semi-implicit Euler, so a free swing
    does not conserve energy exactly: its error is proportional to dt. The
    tolerance is therefore twofold: at dt = 1 ms the error stays below 0.5 %
    of the peak kinetic energy over 2 s (measured ≈ 0.25 %), and halving dt
    halves it (ratio 2 ± 10 %), which shows it is discretisation error that
    vanishes as dt → 0, not a damping hidden in the model. PyBullet's default
    link damping (0.04) loses over ten times more.
    """
    error_1ms, peak = _energy_error(1e-3)
    error_half, _ = _energy_error(5e-4)
    assert error_1ms < 0.005 * peak
    assert 1.8 < error_1ms / error_half < 2.2
    damped_error, _ = _energy_error(1e-3, link_damping=0.04)
    assert damped_error > 10.0 * error_1ms


def test_link_damping_is_zero_by_default_and_inertias_come_from_the_file():
    """Link damping 0 leaves a spin undamped; 0.04 damps it; inertias are the URDF's.

    PyBullet 3.2.7's getDynamicsInfo reports mass and inertia but not the
    link damping, so the damping is verified by its effect: with gravity off
    and the arm spinning about its vertical joint, the spin keeps its rate to
    1e-12 with link_damping = 0 and decays measurably with 0.04.
    """
    rates = {}
    for damping in (0.0, 0.04):
        with Plant(SI_URDF, gravity_mps2=0.0, link_damping=damping) as plant:
            assert plant.link_damping == damping
            info = pybullet.getDynamicsInfo(plant.body_id, plant.link_index('link2'),
                                            physicsClientId=plant.client_id)
            assert info[0] == 2.0
            assert info[2] == pytest.approx((0.06, 0.06, 0.008), abs=1e-12)
            plant.reset_state(np.zeros(4), (1.0, 0.0, 0.0, 0.0))
            for _ in range(500):
                plant.step_once(np.zeros(plant.dof))
            rates[damping] = plant.velocities[0]
    assert rates[0.0] == pytest.approx(1.0, abs=1e-12)
    assert rates[0.04] < 0.999


def test_urdf_joint_damping_is_ignored_unless_asked():
    """The crank URDF's 0.05 N·m·s/rad is not applied by default; asked, it is −b·q̇ in float64.

    Explicit damping in semi-implicit Euler gives q̇ₖ = q̇₀ (1 − dt·b/I)ᵏ
    exactly, I the crank's inertia about its axis.
    """
    with Plant(CRANK_URDF, gravity_mps2=0.0) as plant:
        plant.reset_state([0.0], [1.0])
        for _ in range(200):
            plant.step_once([0.0])
        assert plant.velocities[0] == pytest.approx(1.0, abs=1e-12)
    with Plant(CRANK_URDF, gravity_mps2=0.0, urdf_joint_damping=True) as plant:
        assert plant.urdf_joint_damping.tolist() == [0.05]
        inertia = plant.mass_matrix()[0, 0]
        plant.reset_state([0.0], [1.0])
        for _ in range(200):
            plant.step_once([0.0])
        expected = (1.0 - 1e-3 * 0.05 / inertia) ** 200
        assert plant.velocities[0] == pytest.approx(expected, rel=1e-9)


def test_substep_plan_splits_servo_periods_evenly():
    """A period becomes ceil(P / h) equal substeps ≤ h; exact multiples stay exact."""
    assert substep_plan(0.001, 0.001) == (1, 0.001)
    assert substep_plan(0.05, 0.001) == (50, 0.001)
    count, step = substep_plan(0.0098, 0.001)
    assert (count, step) == (10, 0.0098 / 10)
    count, step = substep_plan(0.0198, 0.001)
    assert count == 20 and step == pytest.approx(0.00099, rel=1e-15)
    assert substep_plan(0.0005, 0.001) == (1, 0.0005)
    with pytest.raises(InputError):
        substep_plan(0.0, 0.001)
    with pytest.raises(InputError):
        substep_plan(math.nan, 0.001)


def test_time_is_exact_bookkeeping_across_step_changes():
    """time_s is base + steps × dt, kept exact when the step changes."""
    with Plant(SI_URDF) as plant:
        for _ in range(10):
            plant.step_once(np.zeros(4))
        plant.set_time_step(0.00098)
        assert plant.time_step_s == 0.00098
        for _ in range(10):
            plant.step_once(np.zeros(4))
        assert plant.time_s == 10 * 0.001 + 10 * 0.00098
        with pytest.raises(InputError):
            plant.set_time_step(-1.0)


def test_initial_positions_accept_arrays_and_mappings():
    """Initial positions are set by array or by joint name; missing names stay at 0."""
    with Plant(SI_URDF, [0.1, 0.2, 0.3, 0.4]) as plant:
        assert plant.joint_names == ('joint1', 'joint2', 'joint3', 'joint4')
        assert plant.positions.tolist() == [0.1, 0.2, 0.3, 0.4]
        assert plant.velocities.tolist() == [0.0] * 4
    with Plant(SI_URDF, {'joint3': 0.5}) as plant:
        assert plant.positions.tolist() == [0.0, 0.0, 0.5, 0.0]


def test_invalid_arguments_are_rejected_with_their_field():
    """Bad configuration raises ConfigError naming the field; bad torques raise InputError."""
    with pytest.raises(ConfigError) as error:
        Plant(SI_URDF, {'elbow': 0.1})
    assert error.value.field == 'initial_positions.elbow'
    with pytest.raises(ConfigError) as error:
        Plant(SI_URDF, [0.1, 0.2])
    assert error.value.field == 'initial_positions'
    with pytest.raises(ConfigError) as error:
        Plant(SI_URDF, time_step_s=0.0)
    assert error.value.field == 'time_step_s'
    with pytest.raises(ConfigError) as error:
        Plant('/nonexistent.urdf')
    assert error.value.field == 'urdf_path'
    with Plant(SI_URDF) as plant:
        with pytest.raises(InputError):
            plant.step_once([0.0, math.nan, 0.0, 0.0])
        with pytest.raises(InputError):
            plant.step_once([0.0, 0.0])
        assert plant.time_s == 0.0


def test_plants_in_one_process_are_independent():
    """Two plants step in separate physics clients: one moving leaves the other untouched."""
    with Plant(SI_URDF, SI_POSE) as moving, Plant(SI_URDF, SI_POSE) as resting:
        assert moving.client_id != resting.client_id
        for _ in range(100):
            moving.step_once(np.zeros(4))
        assert resting.positions.tolist() == list(SI_POSE)
        assert np.max(np.abs(moving.positions - np.array(SI_POSE))) > 1e-3


def test_plant_from_urdf_text_equals_plant_from_file():
    """A plant built from URDF text has the same joints and mass matrix as from the file."""
    with open(SI_URDF) as stream:
        text = stream.read()
    with Plant.from_urdf_xml(text, initial_positions=SI_POSE) as from_text, \
            Plant(SI_URDF, SI_POSE) as from_file:
        assert from_text.joint_names == from_file.joint_names
        assert np.array_equal(from_text.mass_matrix(), from_file.mass_matrix())


def test_point_jacobian_is_the_rigid_body_velocity_of_a_point_in_the_link_frame():
    """point_jacobian(p) = J_origin − [R p]× J_angular for a point p off the centre of mass.

    (Finite differences of link positions would be limited by PyBullet's
    single-precision link states; the rigid-body relation is exact.)
    """
    with Plant(ARM6_URDF, ARM6_POSE) as plant:
        point = np.array((0.01, -0.02, -0.1))
        index = plant.link_index('link4')
        origin, angular = pybullet.calculateJacobian(
            plant.body_id, index, [0.0, 0.0, 0.0], list(ARM6_POSE), [0.0] * 6, [0.0] * 6,
            physicsClientId=plant.client_id)
        rotation = np.array(pybullet.getMatrixFromQuaternion(
            plant.link_frame_pose('link4')[1])).reshape(3, 3)
        expected = np.array(origin) - np.cross(rotation @ point, np.array(angular).T).T
        assert np.max(np.abs(plant.point_jacobian('link4', point) - expected)) < 1e-7
        assert np.array_equal(plant.point_jacobian('link4'), np.array(origin))


# -- the URDF check before PyBullet ----------------------------------------------------------

with open(SI_URDF, encoding='utf-8') as _stream:
    SI_TEXT = _stream.read()
LINK2_MASS = '<mass value="2.0"/>'
LINK2_INERTIA = '<inertia ixx="0.06" ixy="0" ixz="0" iyy="0.06" iyz="0" izz="0.008"/>'
ORPHAN = '  <link name="orphan"/>\n</robot>'
JOINT3_AXIS = '<origin xyz="0 0 -0.6" rpy="0 0 0"/>\n    <axis xyz="0 -1 0"/>\n    '


def _link2_inertia(**values):
    text = LINK2_INERTIA
    for key, value in values.items():
        text = text.replace(f'{key}="{"0.06" if key in ("ixx", "iyy") else "0"}"',
                            f'{key}="{value}"')
    assert text != LINK2_INERTIA
    return SI_TEXT.replace(LINK2_INERTIA, text)


BAD_URDFS = {
    'two roots': (SI_TEXT.replace('</robot>', ORPHAN), 'link[orphan]', 'second root'),
    'three roots': (SI_TEXT.replace('</robot>', '<link name="a"/>' + ORPHAN), 'link[a]',
                    'second root'),
    'two parents': (SI_TEXT.replace('</robot>', '<joint name="jx" type="fixed"><parent '
                                    'link="base_link"/><child link="link3"/></joint></robot>'),
                    'link[link3]', 'more than one joint'),
    'closed loop': (SI_TEXT.replace('</robot>', '<joint name="jc" type="fixed"><parent '
                                    'link="hand"/><child link="base_link"/></joint></robot>'),
                    'robot', 'no root link'),
    'NaN mass': (SI_TEXT.replace(LINK2_MASS, '<mass value="nan"/>'),
                 'link[link2].inertial.mass.value', 'finite'),
    'infinite mass': (SI_TEXT.replace(LINK2_MASS, '<mass value="inf"/>'),
                      'link[link2].inertial.mass.value', 'finite'),
    'negative mass': (SI_TEXT.replace(LINK2_MASS, '<mass value="-2.0"/>'),
                      'link[link2].inertial.mass', '>= 0'),
    'NaN inertia': (_link2_inertia(ixx='nan'), 'link[link2].inertial.inertia.ixx', 'finite'),
    'negative inertia': (_link2_inertia(ixx='-0.06'), 'link[link2].inertial.inertia',
                         'positive semi-definite'),
    'indefinite inertia': (_link2_inertia(ixy='0.5'), 'link[link2].inertial.inertia',
                           'positive semi-definite'),
    'triangle inequality': (_link2_inertia(ixx='0.2'),
                            'link[link2].inertial.inertia', 'triangle inequality'),
    'missing parent link': (SI_TEXT.replace('<parent link="link2"/>', '<parent link="x"/>'),
                            'joint[joint3].parent', 'names no link'),
    'missing child link': (SI_TEXT.replace('<child link="link3"/>', '<child link="x"/>'),
                           'joint[joint3].child', 'names no link'),
    'unknown joint type': (SI_TEXT.replace('name="joint3" type="continuous"',
                                           'name="joint3" type="floating"'),
                           'joint[joint3].type', 'supported joint types'),
    'duplicate link': (SI_TEXT.replace('</robot>', '<link name="link2"/></robot>'),
                       'link[link2]', 'two <link>'),
    'lower above upper': (SI_TEXT.replace('name="joint3" type="continuous"',
                                          'name="joint3" type="revolute"').replace(
        JOINT3_AXIS + '<limit effort="200.0"',
        JOINT3_AXIS + '<limit lower="1" upper="-1" effort="200.0"'),
        'joint[joint3].limit', 'lower > upper'),
    'negative effort limit': (SI_TEXT.replace('<limit effort="200.0"', '<limit effort="-1"', 1),
                              'joint[joint1].limit.effort', '>= 0'),
    'malformed XML': (SI_TEXT.replace('</robot>', ''), 'urdf', 'not well-formed'),
}


@pytest.mark.parametrize('name', list(BAD_URDFS))
def test_a_urdf_pybullet_would_crash_on_or_alter_is_refused_naming_the_element(tmp_path, name):
    """Each bad URDF, as file or text, raises ModelError naming the element before PyBullet.

    Today's PyBullet segfaults on two roots or two parents, loads a negative
    mass, integrates NaN from a NaN mass and zeroes an unphysical inertia: the
    check must come first, so no physics client is left connected either.
    """
    text, element, phrase = BAD_URDFS[name]
    assert text != SI_TEXT
    path = tmp_path / 'bad.urdf'
    path.write_text(text, encoding='utf-8')
    before = _connected_clients()
    for source, make in (('urdf_path', lambda: Plant(str(path))),
                         ('robot_description', lambda: Plant.from_urdf_xml(text))):
        with pytest.raises(ModelError) as caught:
            make()
        assert caught.value.field == f'{source}.{element}'
        assert phrase in str(caught.value)
    assert _connected_clients() == before


def _connected_clients():
    return [c for c in range(64) if pybullet.getConnectionInfo(c)['isConnected']]


def test_a_missing_urdf_file_is_refused():
    """A path that is no file is refused by name before PyBullet (ConfigError on urdf_path)."""
    with pytest.raises(ConfigError) as caught:
        Plant(os.path.join(ROOT, 'no_such.urdf'))
    assert caught.value.field == 'urdf_path'


def test_the_shipped_urdfs_and_generated_cranks_pass_the_check():
    """The shipped arms and crank, and cranks of any radius, pass check_urdf unchanged.

    Below r = 0.044 m the crank arm's axial inertia used to break the triangle
    inequality (PyBullet then zeroed the whole tensor); it is capped now.
    """
    for path in (SI_URDF, ARM6_URDF, CRANK_URDF):
        check_urdf(path)
    for radius_m in (0.005, 0.03, 0.175, 2.0):
        robot = check_urdf(crank_urdf(radius_m))
        assert np.all(np.linalg.eigvalsh(robot.links['crank_arm'].inertia_com_link) > 0.0)


def test_effort_limits_are_the_urdf_limits_in_joint_order(tmp_path):
    """Plant.effort_limits lists each movable joint's <limit effort>, inf where none."""
    with Plant(ARM6_URDF) as plant:
        assert plant.effort_limits.tolist() == [60.0, 60.0, 20.0, 20.0, 5.0, 5.0]
    path = tmp_path / 'free.urdf'
    path.write_text(SI_TEXT.replace('<limit effort="200.0" velocity="10.0"/>', '', 1))
    with Plant(str(path)) as plant:
        assert plant.effort_limits.tolist() == [math.inf, 200.0, 200.0, 200.0]
