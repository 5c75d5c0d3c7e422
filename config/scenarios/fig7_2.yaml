# Thesis Fig. 7-2 (§7.4(1)): J.C.S., the joint coordinate servo of the 6-DOF
# arm, with the gravity term g(x_bar(t)) computed along the reference (the
# thesis precomputed it off line and read it as a bias each cycle:
# gravity_bias: reference), and the integral action (4-15) switched on once
# the reference has reached its end T.
# x(0) = 0 -> x_bar(T) = (0, 0, 25, 45, 0, 47) deg, cubic (Fig. 6-9) over
# T = 80 points x n_c = 2 x 9.8 ms = 1.6 s; servo cycle 9.8 ms.
# W = diag(116, 52, 12, 311, 8, 50.5), Q = diag(1.15, 1.66, 0.24, 75.0, 0.29, 0.21),
# S = diag(45.2, 65.0, 7.35, 134, 5, 12.8) (the thesis's numbers, read as
# N m/rad, N m s/rad, N m/(rad s); for y = q, Q1 and Q2 are the same term).
# Thesis: lags the reference, then the integral term removes the steady error.
#
# The 1981 hardware, emulated (devices): current-controlled DC amplifiers
# (K_t = 1 N m/A, current limits = the URDF effort limits, current-loop lag
# 5 ms), Coulomb + viscous friction of the drives, chain backlash 0.3 deg,
# potentiometers of pi/2048 rad resolution with 0.5 mrad noise, velocity by
# finite differences of the readings (velocity.source: difference), the
# one-cycle computation delay. Device values are our choice: the thesis
# gives none. The compare run is the same law on ideal hardware.
#
# Ours: see pass_criteria and test/test_fig7.py.
name: fig7_2
description: >-
  Fig. 7-2: J.C.S. on the 6-DOF arm, g(x_bar(t)) along a cubic reference
  (T = 1.6 s), integral action after T, 9.8 ms cycle, 1981 hardware emulated.
arm:
  urdf: arm_6dof.urdf
  initial_positions: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
servo:
  system: joint
  gains:
    W: [326, 197, 8.6, 23.7, 3.0, 2.97]           # max(R_e omega_n^2, 3 |dg_i/dq_i|)
    Q2: [22.8, 13.8, 0.602, 1.07, 0.21, 0.0588]   # min(2 zeta sqrt(W R_e), 0.3 R_e / P)
    S: [699, 432, 7.63, 24.8, 10.6, 5.69]         # W Q2 / (4 R_max): Routh margin 4
  reference:
    kind: cubic
    target: [0.0, 0.0, 0.4363323129985824, 0.7853981633974483, 0.0, 0.8203047484373349]
    duration_s: 1.6
  gravity_bias: reference
  velocity: {source: difference}
  integral: {start: after_reference}
period_s: 0.0098
physics_step_s: 0.001
duration_s: 4.9
computation_delay_cycles: 1
devices:
  amplifier:
    torque_constant_nm_per_a: 1.0
    current_limit_a: [60, 60, 20, 20, 5, 5]
    time_constant_s: 0.001
  friction:
    coulomb_nm: [1.0, 1.0, 0.3, 0.3, 0.05, 0.05]
    viscous_nm_s_per_rad: [0.5, 0.5, 0.1, 0.1, 0.02, 0.02]
  backlash:
    gap_rad: 0.005
  potentiometer:
    resolution_rad: 0.0015339807878856412   # pi / 2048
    noise_std_rad: 0.0005
compare:
  label: ideal
  description: The same law on ideal hardware (no devices, true velocity, no delay).
  devices: null
  computation_delay_cycles: 0
  servo: {velocity: {source: measured}}
