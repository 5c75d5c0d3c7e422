# Thesis Fig. 7-6 (§7.4(3)): Cy.C.S. turning a crank. The 0.175 m crank turns
# in the horizontal plane; the hand holds its handle (point grip: the handle
# may turn in the fingers); phi is read from the crank's own potentiometer
# (component `crank`, MeasuredCrankAngle) and its Jacobian row is (B-7) with
# r = 1 m: the controller is never told the true radius nor the centre.
# Task y = (phi, z, (e2^6)x, (e2^6)y, (e3^6)x): no feedback on r (the
# crank holds it), (e3^6)x free with zero gain. Carrot reference (§7.4(3)):
# phi_bar = measured phi + lead, re-advanced whenever phi reaches it, up to
# one full turn. Servo cycle 50 ms, the 1981 hardware emulated as in
# fig7_2.yaml plus the crank potentiometer.
# Thesis gains: W = diag(15.2, 120, 1.5, 1.5, 0), Q1 = diag(3.0, 4.3, 0.16,
# 8.9, 0.34, 0.57), Q2 = diag(0.25, 0.125, 0.125, 0, 0), S = diag(25.4, 60,
# 0, 0, 0). Thesis: one turn in about 26 s, slow where the arm turns the
# crank poorly, not perfectly smooth.
#
# Deviations, with the numbers behind them (arm_6dof.urdf at the start pose;
# Lambda = (J R^-1 J^T)^-1 of the free arm, R_e,i = 1/(R^-1)_ii):
# - The thesis's gains are unstable here at 50 ms with the one-cycle delay and
#   differenced velocity: e.g. Q1 of joint 4 gives Q1 P / R_e4 = 8.9 x 0.05 /
#   0.054 = 8.3 and W of e2x gives omega_n P = sqrt(1.5 / 0.016) x 0.05 = 0.48.
#   The rule of fig7_2.yaml caps each gain instead: W_i <= 16 Lambda_ii
#   (omega_n P <= 0.2), Q2_i <= 0.3 Lambda_ii / P, Q1_j <= 0.3 R_e,j / P; the
#   thesis's value is kept where it is below the cap (W_phi, Q1 of joints 1, 3,
#   Q2 of phi and z).
# - Integral: the thesis's S_phi = 25.4 with a carrot (whose error never
#   changes sign) winds up and throws the crank past its target (83 N peak
#   handle force); without S_phi the emulated friction stops the crank at
#   phi = 1.84 rad for good. S_phi = 5 with |S int e| <= 3 (N at the hand,
#   r = 1 m) breaks the stiction. S on z: 0.5 (Routh: W_z Q2_z / Lambda_zz = 2
#   bounds it; the thesis's 60 is unstable). S = 0.1 on e2x, e2y (not in the
#   thesis): the capped orientation stiffness (0.25 N m) is of the order of
#   the wrist friction (0.05 N m Coulomb), so without it the hand stays
#   tilted by 0.45-0.7 rad.
# - Lead 0.35 rad: the thesis does not give its keyboard value. With 0.2 rad
#   the emulated crank stalls near phi = pi/2 (where Lambda_phi is 5.6 against
#   1.5 at phi = 0) and does not finish the turn in 20 s.
# Ours (python -m takegaki_control.cli run ... or test/test_fig7.py), emulated
# / ideal: one turn in 3.98 s / 2.89 s; handle force max 27.1 N / 15.8 N, RMS
# 4.97 N / 2.33 N; crank-rate CV 1.01 / 0.63 (std/mean of the true crank rate
# over the turn; the thesis gives no number, its Fig. 7-6(a) shows stops); no
# torque saturation. The hand's tilt (e2x, e2y) still swings by up to 0.7 rad
# on the emulated hardware: the weak spot of this run.
name: fig7_6
description: >-
  Fig. 7-6: Cy.C.S. turns a 0.175 m crank by its handle with a carrot reference,
  the controller using r = 1 m in (B-7); 50 ms cycle, 1981 hardware emulated.
arm:
  urdf: arm_6dof.urdf
  # hand at (0.537, 0, -0.536) m, hand axis e2 pointing down (e2x = -0.07, e2y = 0)
  initial_positions: [0.0, -0.3, 1.57, -1.2, 0.0, 0.0]
crank:
  radius_m: 0.175
  initial_angle_rad: 0.0     # handle at the hand, centre 0.175 m towards the base
  grip: point
servo:
  system:
    - {name: crank, type: measured_crank, radius_m: 1.0}   # (B-7) with r = 1 m
    - z
    - e2x
    - e2y
    - e3x
  gains:
    W: [15.2, 33.4, 0.254, 0.184, 0.0]
    Q1: [3.0, 4.05, 0.16, 0.32, 0.067, 0.012]
    Q2: [0.25, 0.125, 0.095, 0.0, 0.0]
    S: [5.0, 0.5, 0.1, 0.1, 0.0]
  reference:
    kind: crank_carrot
    delta: [6.5, 0.0, 0.0, 0.0, 0.0]   # a little over one turn, rad
    angle_index: 0
    lead_rad: 0.35
  gravity_bias: current
  velocity: {source: difference}
  integral:
    start: always
    limit: [3.0, 10.0, 0.3, 0.3, 0.0]   # |S int e| bound, units of W e (anti-windup)
period_s: 0.05
physics_step_s: 0.001
duration_s: 15.0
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
  crank_potentiometer:
    resolution_rad: 0.0015339807878856412   # pi / 2048, as the joints'
    noise_std_rad: 0.0005
analysis:
  tolerance: {crank: 0.01, z: 0.002, e2x: 0.01, e2y: 0.01, e3x: 0.01}
pass_criteria:
  experiment.crank_turn_time_s: {max: 26.0}     # thesis: about 26 s
  experiment.handle_force_max_n: {max: 50.0}    # our bound (see test_fig7.py)
  experiment.crank_rate_cv: {max: 1.5}
  z.max_error: {max: 0.01}
  compare.experiment.crank_turn_time_s: {max: 26.0}
  compare.experiment.handle_force_max_n: {max: 50.0}
  compare.experiment.crank_rate_cv: {max: 1.0}
compare:
  label: ideal
  description: The same law on ideal hardware (no devices, true velocity, no delay).
  devices: null
  computation_delay_cycles: 0
  servo: {velocity: {source: measured}}
