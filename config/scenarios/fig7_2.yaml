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
# 1 ms), Coulomb + viscous friction of the drives, chain backlash 0.005 rad,
# potentiometers of pi/2048 rad resolution with 0.5 mrad noise, velocity by
# finite differences of the readings (velocity.source: difference), the
# one-cycle computation delay. Device values are our choice: the thesis
# gives none. The compare run is the same law on ideal hardware.
#
# Deviation: the thesis's gains are unstable on arm_6dof.urdf. Per joint, the
# closed loop with the one-cycle delay and differenced velocity (decoupled,
# inertia R_ii at the target) has spectral radius 1.62 (joint 4: Q P / R =
# 75 x 0.0098 / 0.237 = 3.1) and 1.31 (joint 6) at 9.8 ms, > 1 even on ideal
# hardware (2.13, 1.02): the 1981 arm's geared motors added reflected inertia
# that this URDF has not (its I_z note), and the gains were tuned on that
# arm. Our gains follow one rule, with R_e,i = 1 / (R^-1)_ii (the inertia a
# joint sees with the others free, the smallest along the path: 0.814,
# 0.493, 0.0215, 0.0349, 0.0075, 0.0019 kg m^2) and R_max,i the largest R_ii
# on the path: W = max(R_e omega_n^2, 3 |dg_i/dq_i|max) with omega_n = 20
# rad/s (omega_n P = 0.2; the gravity term keeps (3-36) with g(x_bar) stable),
# Q = min(2 zeta sqrt(W R_e), 0.3 R_e / P) with zeta = 0.7, S = W Q / (4
# R_max) (Routh-Hurwitz W Q > R S with margin 4). A first try with R_ii in
# place of R_e was unstable in the coupled arm (eigenvalues of R^-1 Q up to
# 214 1/s); one with omega_n = 10 rad/s and a 5 ms current lag as well.
#
# Ours (test/test_fig7.py), emulated / ideal, true joint error q - y_ref:
# every joint within 2 potentiometer steps (3.07 mrad) for good from 4.45 s
# / 4.20 s (T + 3 s = 4.6 s); RMS error norm 0.079 / 0.014 rad; max error at
# T 0.037 / 0.023 rad; no torque
# saturation. Past the run, on the emulated arm the integral and friction
# hunt: to 8 s joints 3 and 6 leave the band once more (at 7.4 s, 6.5 s) and
# return.
#
# Rotor inertia (issue 10 part 2, test_fig7.py): with the drives' reflected
# rotor inertia of fig7_6.yaml, J_r = (1.0, 0.5, 0.05, 2.0, 0.05, 0.3) kg m^2,
# the thesis's gains above stop diverging on ideal hardware (joint 4: Q P /
# (R_e4 + J_r4) = 0.36; largest joint error 0.028 rad) but do not settle:
# final error 9.2 steps, never within 2 steps (joint 6 hunts); on the
# emulated arm joint 6 diverges (0.47 rad at 4.9 s, 0.76 rad at 8 s). Joint
# 6 (W = 50.5, Q = 0.21) lacks damping whatever its inertia: sampled at 9.8
# ms with the one-cycle delay and differenced velocity, a decoupled joint
# needs a viscous drive damping b > 0.6 N m s/rad (joint 1, with S: b >
# 1.3); ours is 0.02 (0.5). With b = (1.5, 0.5, 0.1, 0.1, 0.02, 1.0) as well
# the emulated run settles (within 2 steps from 5.63 s, > T + 3 s; final 1.4
# steps; RMS 0.019 rad), but the ideal compare, without friction, cannot.
# So this scenario keeps the rule's gains and no rotor inertia.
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
pass_criteria:
  experiment.joint_time_within_2_steps_s: {max: 4.6}          # T + 3 s, emulated
  compare.experiment.joint_time_within_2_steps_s: {max: 4.6}  # ideal hardware
  experiment.torque_saturation_fraction: {max: 0.01}
