"""Tests of sim_bridge.devices.friction: Coulomb + viscous friction with a stick–slip cap."""

import math
import os

import numpy as np
import pytest

from sim_bridge.devices.friction import Friction
from sim_bridge.emulated_arm import EmulatedArm
from sim_bridge.plant import Plant
from takegaki_control.errors import ConfigError, ConfigTypeError

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SI_URDF = os.path.join(ROOT, 'config', 'urdf', 'si_4dof.urdf')


def test_friction_opposes_motion_and_vanishes_at_rest():
    """τ_f·ω ≤ 0 for every ω, τ_f(0) = 0, and |τ_f| → F_c + b|ω| well above ω_s."""
    friction = Friction([0.3, 1.0], [0.05, 0.0], smoothing_rad_s=1e-3)
    rng = np.random.default_rng(1)
    for _ in range(200):
        velocity = rng.normal(scale=rng.choice([1e-4, 1e-2, 1.0]), size=2)
        torque = friction.torque(velocity)
        assert np.all(torque * velocity <= 0.0)
    assert friction.torque([0.0, 0.0]).tolist() == [0.0, 0.0]
    fast = friction.torque([2.0, -2.0])
    assert fast == pytest.approx([-(0.3 + 0.1), 1.0], rel=1e-12)


def test_stepped_law_never_reverses_a_velocity_within_a_substep():
    """Decoupled joints: ω + dt·(R⁻¹)ᵢᵢ·τ_f keeps the sign of ω (or reaches exactly 0)."""
    friction = Friction(5.0, 2.0, smoothing_rad_s=1e-3, channel_count=3)
    rng = np.random.default_rng(2)
    for _ in range(500):
        velocity = rng.normal(scale=rng.choice([1e-5, 1e-3, 0.1, 10.0]), size=3)
        inverse_inertia = rng.uniform(1.0, 1e3, size=3)
        dt = rng.choice([1e-4, 1e-3, 1e-2])
        torque = friction.torque(velocity, dt, np.diag(inverse_inertia))
        after = velocity + dt * inverse_inertia * torque
        assert np.all(after * velocity >= -1e-15 * velocity ** 2)
        assert np.all(np.abs(after) <= np.abs(velocity) * (1.0 + 1e-12))


def test_coupled_joints_stick_together_and_the_rest_slip_at_f_max():
    """Coupled R⁻¹: joints within F_c end the substep exactly at rest; the others give ±F_max."""
    rng = np.random.default_rng(3)
    for _ in range(200):
        root = rng.normal(size=(4, 4))
        inverse_inertia = root @ root.T + 0.5 * np.eye(4)
        velocity = rng.normal(scale=1e-3, size=4)
        load = rng.normal(scale=2.0, size=4)  # a = R^-1 (tau_t - h)
        coulomb = rng.choice([0.0, 0.5, 50.0], size=4)
        friction = Friction(coulomb, 0.1, channel_count=4)
        dt = 1e-3
        torque = friction.torque(velocity, dt, inverse_inertia, load)
        after = velocity + dt * (load + inverse_inertia @ torque)
        limit = coulomb + 0.1 * np.abs(velocity)
        slipping = np.isclose(np.abs(torque), limit, rtol=1e-12, atol=0.0) & (limit > 0)
        assert np.all(np.abs(torque) <= limit * (1 + 1e-12))
        np.testing.assert_allclose(after[~slipping], 0.0, atol=1e-12)
        if coulomb.min() >= 50.0:
            assert not slipping.any()


def test_coulomb_friction_brings_a_spinning_joint_to_rest_without_reversal():
    """A joint spinning freely under Coulomb friction slows monotonically, stops, and stays put.

    S.I hanging straight down, gravity off, joint 1 (vertical) spinning at
    2 rad/s against F_c = 1 N·m: with R₁₁ = 0.0515 kg·m² it stops after
    ≈ R₁₁ ω / F_c = 0.103 s; the velocity never changes sign and then stays 0.
    """
    with Plant(SI_URDF, gravity_mps2=0.0) as plant:
        plant.reset_state(np.zeros(4), [2.0, 0.0, 0.0, 0.0])
        arm = EmulatedArm(plant, {'friction': {'coulomb_nm': [1.0, 0.0, 0.0, 0.0]}})
        previous = 2.0
        stop_time_s = None
        for _ in range(300):
            arm.apply(np.zeros(4), 0.001)
            velocity = plant.velocities[0]
            assert -1e-15 <= velocity <= previous + 1e-15  # 0 up to rounding once stopped
            if velocity < 1e-9 and stop_time_s is None:
                stop_time_s = plant.time_s
            previous = velocity
        expected = plant.mass_matrix()[0, 0] * 2.0 / 1.0
        assert stop_time_s == pytest.approx(expected, abs=0.003)
        assert abs(plant.velocities[0]) < 1e-9
        assert arm.last_applied.friction_torque_nm.tolist() == [0.0] * 4


def test_coulomb_friction_holds_a_gravity_load_below_f_c_without_creep():
    """Karnopp: with F_c above each joint's gravity torque and no command, the arm sticks.

    S.I at q = (0, 0.3, 0.3, 0.3) needs g = (0, 12.1, 6.0, 1.2) N·m to hold;
    F_c = (1, 15, 10, 5) N·m holds it: after 2 s every joint has moved < 1e-9 rad.
    With F_c = (1, 10, 10, 5) joint 2's load exceeds F_c and the arm falls.
    """
    q0 = np.array([0.0, 0.3, 0.3, 0.3])
    for coulomb, holds in (([1.0, 15.0, 10.0, 5.0], True), ([1.0, 10.0, 10.0, 5.0], False)):
        with Plant(SI_URDF) as plant:
            plant.reset_state(q0, np.zeros(4))
            arm = EmulatedArm(plant, {'friction': {'coulomb_nm': coulomb}})
            for _ in range(2000):
                arm.apply(np.zeros(4), 0.001)
            moved = np.max(np.abs(plant.positions - q0))
            assert (moved < 1e-9) == holds, (coulomb, moved)


def test_viscous_friction_decays_a_spin_at_rate_b_over_inertia():
    """Pure viscous friction gives the exponential decay ω₀ (1 − dt·b/R)ᵏ of explicit damping."""
    with Plant(SI_URDF, gravity_mps2=0.0) as plant:
        plant.reset_state(np.zeros(4), [1.0, 0.0, 0.0, 0.0])
        inertia = plant.mass_matrix()[0, 0]
        arm = EmulatedArm(plant, {'friction': {'viscous_nm_s_per_rad': 0.01}})
        for _ in range(100):
            arm.apply(np.zeros(4), 0.001)
        expected = (1.0 - 0.001 * 0.01 / inertia) ** 100
        assert plant.velocities[0] == pytest.approx(expected, rel=1e-9)


def test_invalid_parameters_name_their_field():
    """Negative, non-finite or mistyped parameters and unknown keys are rejected by field."""
    with pytest.raises(ConfigError) as error:
        Friction.from_config({'coulomb_nm': -0.1}, field='devices.friction')
    assert error.value.field == 'devices.friction.coulomb_nm'
    with pytest.raises(ConfigError) as error:
        Friction.from_config({'smoothing_rad_s': 0.0})
    assert error.value.field == 'friction.smoothing_rad_s'
    with pytest.raises(ConfigError) as error:
        Friction.from_config({'viscous_nm_s_per_rad': [0.1, math.nan]})
    assert error.value.field == 'friction.viscous_nm_s_per_rad[1]'
    with pytest.raises(ConfigTypeError):
        Friction.from_config({'coulomb_nm': True})
    with pytest.raises(ConfigError) as error:
        Friction.from_config({'stiction_nm': 1.0})
    assert error.value.field == 'friction.stiction_nm'
    assert not Friction().active
    assert Friction(viscous_nm_s_per_rad=0.1).active
