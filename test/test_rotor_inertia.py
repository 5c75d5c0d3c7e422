"""Reflected rotor inertia emulated by the torque transform (sim_bridge.devices.rotor_inertia)."""

import math
import os

import numpy as np
import pytest
from sim_bridge import DeviceConfig, EmulatedArm, Plant, RotorInertia
from sim_bridge.bridge_config import BridgeConfig

from takegaki_control.errors import ConfigError
from takegaki_control.runners.inprocess_runner import run_inprocess
from takegaki_control.runners.scenario import Scenario

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ARM_6DOF = os.path.join(ROOT, 'config', 'urdf', 'arm_6dof.urdf')

#: One link about the vertical axis (gravity gives it no torque), I_zz = 0.02 kg·m² at the axis.
ONE_JOINT_URDF = """<?xml version="1.0"?>
<robot name="one">
  <link name="base"><inertial><origin xyz="0 0 0"/><mass value="1"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="j1" type="continuous"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0"/><axis xyz="0 0 1"/><limit effort="100" velocity="100"/></joint>
  <link name="l1"><inertial><origin xyz="0 0 0"/><mass value="2"/>
    <inertia ixx="0.03" iyy="0.03" izz="0.02" ixy="0" ixz="0" iyz="0"/></inertial></link>
</robot>
"""

#: Planar 2-link arm in the x-z plane (axes −y: q > 0 lifts x towards +z), gravity along −z.
M1, LC1, I1, L1 = 2.0, 0.2, 0.01, 0.4
M2, LC2, I2 = 1.5, 0.15, 0.008
TWO_JOINT_URDF = f"""<?xml version="1.0"?>
<robot name="two">
  <link name="base"><inertial><origin xyz="0 0 0"/><mass value="1"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="j1" type="continuous"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0"/><axis xyz="0 -1 0"/><limit effort="100" velocity="100"/></joint>
  <link name="l1"><inertial><origin xyz="{LC1} 0 0"/><mass value="{M1}"/>
    <inertia ixx="0.002" iyy="{I1}" izz="0.011" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="j2" type="continuous"><parent link="l1"/><child link="l2"/>
    <origin xyz="{L1} 0 0"/><axis xyz="0 -1 0"/><limit effort="100" velocity="100"/></joint>
  <link name="l2"><inertial><origin xyz="{LC2} 0 0"/><mass value="{M2}"/>
    <inertia ixx="0.001" iyy="{I2}" izz="0.0085" ixy="0" ixz="0" iyz="0"/></inertial></link>
</robot>
"""
GRAVITY_MPS2 = 9.8


def _two_link_dynamics(q, qd):
    """Analytic R(q) and h(q, q̇) of the planar 2-link arm (textbook formulas)."""
    c2, s2 = math.cos(q[1]), math.sin(q[1])
    r11 = M1 * LC1 ** 2 + I1 + M2 * (L1 ** 2 + LC2 ** 2 + 2 * L1 * LC2 * c2) + I2
    r12 = M2 * (LC2 ** 2 + L1 * LC2 * c2) + I2
    r22 = M2 * LC2 ** 2 + I2
    coupling = M2 * L1 * LC2 * s2
    gravity = np.array([
        (M1 * LC1 + M2 * L1) * GRAVITY_MPS2 * math.cos(q[0])
        + M2 * LC2 * GRAVITY_MPS2 * math.cos(q[0] + q[1]),
        M2 * LC2 * GRAVITY_MPS2 * math.cos(q[0] + q[1])])
    coriolis = np.array([-coupling * (2 * qd[0] * qd[1] + qd[1] ** 2), coupling * qd[0] ** 2])
    return np.array([[r11, r12], [r12, r22]]), coriolis + gravity


def test_a_single_joint_under_constant_torque_accelerates_as_torque_over_i_plus_jr():
    """One joint (I = 0.02) with J_r = 0.06 under 0.5 N·m accelerates at τ/(I + J_r).

    With the rotor inertia on, the joint's velocity after 1 s is 0.5 / 0.08 rad/s and its
    angle ½ τ/(I + J_r) t² (semi-implicit Euler, within one step's error); without it the
    same torque gives τ/I, four times more.
    """
    torque_nm, inertia, rotor = 0.5, 0.02, 0.06
    rates = {}
    for jr in (0.0, rotor):
        with Plant.from_urdf_xml(ONE_JOINT_URDF, gravity_mps2=GRAVITY_MPS2) as plant:
            arm = EmulatedArm(plant, {'rotor_inertia': {'inertia_kg_m2': jr}})
            for _ in range(10):
                arm.apply([torque_nm], 0.1)
            rates[jr] = plant.velocities[0]
            angle = plant.positions[0]
        acceleration = torque_nm / (inertia + jr)
        assert rates[jr] == pytest.approx(acceleration * 1.0, rel=1e-9)
        assert angle == pytest.approx(0.5 * acceleration, rel=2e-3)
    assert rates[0.0] == pytest.approx(4.0 * rates[rotor], rel=1e-9)


def test_two_joints_follow_the_analytic_r_plus_jr_dynamics_with_gravity_and_coriolis():
    """2-link arm: one substep gives q̈ = (R + diag J_r)⁻¹(τ − h) of the analytic model.

    From a moving, non-symmetric state, the acceleration PyBullet integrates over one 1 ms
    substep with the rotor inertia on equals the textbook 2-link R(q) and h(q, q̇) (gravity,
    Coriolis, centrifugal) with J_r added to the diagonal, to 1e-6 relative; and it differs
    from the arm without rotors by far more than that.
    """
    q0, qd0 = np.array([0.3, -0.7]), np.array([1.2, -2.0])
    torque = np.array([4.0, -1.0])
    rotor = np.array([0.05, 0.02])
    mass, bias = _two_link_dynamics(q0, qd0)
    expected = np.linalg.solve(mass + np.diag(rotor), torque - bias)
    without = np.linalg.solve(mass, torque - bias)
    dt = 1e-3
    with Plant.from_urdf_xml(TWO_JOINT_URDF, gravity_mps2=GRAVITY_MPS2, time_step_s=dt) as plant:
        np.testing.assert_allclose(plant.mass_matrix(q0), mass, rtol=1e-9, atol=1e-12)
        plant.reset_state(q0, qd0)
        arm = EmulatedArm(plant, {'rotor_inertia': {'inertia_kg_m2': rotor.tolist()}})
        arm.apply(torque, dt)
        measured = (plant.velocities - qd0) / dt
    np.testing.assert_allclose(measured, expected, rtol=1e-6)
    assert np.max(np.abs(measured - without)) > 1e3 * np.max(np.abs(measured - expected))
    np.testing.assert_allclose(arm.last_applied.joint_torque_nm, torque)


def test_a_payload_moves_with_the_rotor_inertia_like_the_arm_s_own_links():
    """2-link arm with a payload and J_r: q̈ = (R + R_p + J_r)⁻¹(τ − h − h_p), not bare links.

    A 0.5 kg payload (sphere r = 0.02 m) at 0.3 m along link 2, attached at t = 0, from
    rest: the acceleration over the first 1 ms substep equals the analytic arm-plus-point-
    mass dynamics with J_r on the diagonal, within 1 % (PyBullet solves the payload's
    constraint iteratively). Before, the payload's weight acted on the bare links through
    its constraint: that acceleration is more than 10 times further off.
    """
    from sim_bridge.events import EventSchedule

    q0, qd0 = np.array([0.3, -0.7]), np.zeros(2)
    torque = np.array([4.0, -1.0])
    rotor = np.array([0.05, 0.02])
    mass_kg, reach_m, radius_m = 0.5, 0.3, 0.02
    mass, bias = _two_link_dynamics(q0, qd0)
    s1, c1 = math.sin(q0[0]), math.cos(q0[0])
    s12, c12 = math.sin(q0[0] + q0[1]), math.cos(q0[0] + q0[1])
    linear = np.array([[-L1 * s1 - reach_m * s12, -reach_m * s12],
                       [L1 * c1 + reach_m * c12, reach_m * c12]])  # x and z rows of J_v
    payload_mass = mass_kg * linear.T @ linear + 0.4 * mass_kg * radius_m ** 2 * np.ones((2, 2))
    payload_bias = mass_kg * GRAVITY_MPS2 * linear[1]
    expected = np.linalg.solve(mass + payload_mass + np.diag(rotor),
                               torque - bias - payload_bias)
    bare = np.linalg.solve(mass + np.diag(rotor), torque - bias)  # the old transform's target
    old = np.linalg.solve(mass + payload_mass,
                          mass @ bare + bias - bias - payload_bias)
    dt = 1e-3
    events = EventSchedule.from_config([{'type': 'payload', 'time_s': 0.0, 'link': 'l2',
                                         'mass_kg': mass_kg, 'offset_m': [reach_m, 0.0, 0.0],
                                         'radius_m': radius_m}])
    with Plant.from_urdf_xml(TWO_JOINT_URDF, gravity_mps2=GRAVITY_MPS2, time_step_s=dt) as plant:
        plant.reset_state(q0, qd0)
        arm = EmulatedArm(plant, {'rotor_inertia': {'inertia_kg_m2': rotor.tolist()}}, events)
        arm.apply(torque, dt)
        measured = (plant.velocities - qd0) / dt
    np.testing.assert_allclose(measured, expected, rtol=1e-2)
    assert np.max(np.abs(old - expected)) > 10.0 * np.max(np.abs(measured - expected))


def test_zero_rotor_inertia_leaves_the_emulated_arm_bit_identical():
    """J_r = 0 (or the section off) changes nothing: bit-identical states and records.

    The 6-DOF arm with every other device on, run for 20 cycles of 9.8 ms with a varying
    command, gives bit-identical joint states and applied torques with no rotor section,
    with ``inertia_kg_m2: 0`` and with ``enabled: false``; a non-zero J_r does not.
    """
    devices = {'amplifier': {'torque_constant_nm_per_a': 1.0, 'current_limit_a': 60.0,
                             'time_constant_s': 0.001},
               'friction': {'coulomb_nm': 0.3, 'viscous_nm_s_per_rad': 0.1},
               'backlash': {'gap_rad': 0.005},
               'potentiometer': {'noise_std_rad': 0.0005}}
    variants = {'absent': None, 'zero': {'inertia_kg_m2': 0.0},
                'disabled': {'enabled': False, 'inertia_kg_m2': 0.5},
                'on': {'inertia_kg_m2': 0.5}}
    traces = {}
    for name, section in variants.items():
        config = dict(devices) if section is None else dict(devices, rotor_inertia=section)
        with Plant(ARM_6DOF) as plant:
            arm = EmulatedArm(plant, config)
            rows = []
            for k in range(20):
                reading = arm.read_sensors()
                command = 5.0 * np.sin(0.3 * k + np.arange(6)) + plant.gravity_torque()
                effort = arm.apply(command, 0.0098)
                rows.append(np.concatenate([reading.joint_positions, plant.positions,
                                            plant.velocities, effort.joint_torque_nm]))
        traces[name] = np.array(rows)
    assert np.array_equal(traces['zero'], traces['absent'])
    assert np.array_equal(traces['disabled'], traces['absent'])
    assert not np.allclose(traces['on'], traces['absent'])


def test_friction_holds_an_arm_with_rotors_still_under_a_small_load():
    """With rotors, stick friction still holds: a load below F_c leaves the joint at rest.

    Friction's stick solve must use the inertia with J_r (the plant's accelerations are
    (R + J_r)⁻¹(τ − h)); one joint under 0.2 N·m with F_c = 0.3 N·m and J_r = 0.06 stays
    at rest for 1 s.
    """
    with Plant.from_urdf_xml(ONE_JOINT_URDF, gravity_mps2=GRAVITY_MPS2) as plant:
        arm = EmulatedArm(plant, {'rotor_inertia': {'inertia_kg_m2': 0.06},
                                  'friction': {'coulomb_nm': 0.3}})
        for _ in range(10):
            arm.apply([0.2], 0.1)
        assert abs(plant.velocities[0]) < 1e-9
        assert abs(plant.positions[0]) < 1e-9
        arm.apply([0.5], 0.1)  # above F_c it slips: (0.5 − 0.3) / 0.08 rad/s² for 0.1 s
        assert plant.velocities[0] == pytest.approx(0.2 / 0.08 * 0.1, rel=1e-6)


def test_the_rotor_inertia_section_is_validated_per_joint():
    """The section takes J_r ≥ 0, a scalar or one per joint; errors name the field."""
    config = DeviceConfig.from_dict({'rotor_inertia': {'inertia_kg_m2': [0.1, 0.2]}},
                                    joint_count=2)
    assert config.enabled('rotor_inertia')
    assert config.to_dict() == {'rotor_inertia': {'inertia_kg_m2': [0.1, 0.2]}}
    assert not DeviceConfig.ideal().enabled('rotor_inertia')
    with pytest.raises(ConfigError) as error:
        DeviceConfig.from_dict({'rotor_inertia': {'inertia_kg_m2': -0.1}}, joint_count=2)
    assert error.value.field == 'devices.rotor_inertia.inertia_kg_m2'
    with pytest.raises(ConfigError) as error:
        DeviceConfig.from_dict({'rotor_inertia': {'inertia_kg_m2': [0.1, 0.2, 0.3]}},
                               joint_count=2)
    assert error.value.field == 'devices.rotor_inertia.inertia_kg_m2'
    with pytest.raises(ConfigError) as error:
        DeviceConfig.from_dict({'rotor_inertia': {'gear_ratio': 100}}, joint_count=2)
    assert 'gear_ratio' in error.value.field
    device = RotorInertia(0.25, channel_count=3)
    np.testing.assert_array_equal(device.augmented_mass_matrix(np.eye(3)), 1.25 * np.eye(3))


def test_the_bridge_and_the_in_process_runner_both_emulate_the_rotor_inertia():
    """The bridge's devices parameter and a scenario's devices both reach the rotor inertia.

    The bridge node's configuration (devices as YAML text) builds an emulated arm with J_r;
    a scenario with a ``rotor_inertia`` section runs through the emulated arm in process
    and moves more slowly than the same scenario without it (heavier joints, same law).
    """
    config = BridgeConfig.from_parameters({
        'urdf_path': ARM_6DOF,
        'devices': '{rotor_inertia: {inertia_kg_m2: [1.0, 0.5, 0.05, 2.0, 0.05, 0.3]}}'})
    arm = config.build_arm()
    try:
        np.testing.assert_array_equal(arm.rotor_inertia.inertia_kg_m2,
                                      [1.0, 0.5, 0.05, 2.0, 0.05, 0.3])
    finally:
        arm.plant.close()
    scenario = Scenario.from_file(os.path.join(ROOT, 'config', 'scenarios', 'fig7_2.yaml'))
    scenario = scenario.compared().variant({'duration_s': 0.4})
    heavy = scenario.variant({'devices': {'rotor_inertia': {'inertia_kg_m2': 0.5}}})
    assert heavy.devices.enabled('rotor_inertia')
    light_q = run_inprocess(scenario).series['q']
    heavy_q = run_inprocess(heavy).series['q']
    assert np.all(np.abs(heavy_q[-1]) <= np.abs(light_q[-1]) + 1e-12)
    assert np.max(np.abs(light_q[-1]) - np.abs(heavy_q[-1])) > 0.01
