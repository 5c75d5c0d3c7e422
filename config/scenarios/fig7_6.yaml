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
# The arm includes the drives' reflected rotor inertia J_r = J_m N^2
# (devices.rotor_inertia; SPEC 2.6: DC motors driving the joints through
# chains), on the emulated arm AND on the ideal compare run: it is the arm,
# not a hardware imperfection. The thesis gives no J_r; ours, per joint,
# J_r = (1.0, 0.5, 0.05, 2.0, 0.05, 0.3) kg m^2, i.e. J_m N^2 with rotor
# inertias J_m = 1e-4 (joints 1, 4), 5e-5 (2), 3e-5 (6), 2e-5 (3, 5) kg m^2
# of small DC servo motors and reductions N = 100, 100, 50, 141, 50, 100
# (within 1e-5..1e-4 kg m^2 x 50^2..150^2). Joint 4's value is the one its
# thesis gains ask for: Q1 P / (R_e4 + J_r4) = 8.9 x 0.05 / 2.05 = 0.22
# (without J_r: 8.3, unstable).
# Not sensitive to our choice: J_r x 0.5 and x 2 pass the criteria below too
# (turn 5.28 s / 3.63 s and 6.62 s / 3.14 s emulated / ideal; handle force
# max 8.1 / 12.4 N and 13.6 / 22.6 N).
# With it the THESIS's gains above run as given (test/test_fig7.py); so
# they are used here, with two choices of ours the thesis does not state:
# - the integral bound |S int e| <= (3, 10) on (phi, z) (units of W e):
#   the carrot's error never changes sign, so S_phi = 25.4 unbounded winds up;
# - the carrot lead 0.35 rad (the thesis's keyboard value is not given).
# Emulated J_r is exact for the arm alone; the crank grip's constraint force
# acts against the arm's inertia without J_r (sim_bridge/devices/
# rotor_inertia.py), an approximation here.
# Without the rotor inertia (part 1 of issue 10) the thesis's gains are
# unstable on arm_6dof.urdf and this scenario used capped gains W = (15.2,
# 33.4, 0.254, 0.184, 0), Q1 = (3.0, 4.05, 0.16, 0.32, 0.067, 0.012), Q2 =
# (0.25, 0.125, 0.095, 0, 0), S = (5, 0.5, 0.1, 0.1, 0): one turn in 3.98 s /
# 2.89 s (emulated / ideal), handle force max 27.1 / 15.8 N, crank-rate CV
# 1.01 / 0.63.
# Ours (python -m takegaki_control.cli run config/scenarios/fig7_6.yaml, or
# test/test_fig7.py), emulated / ideal: one turn in 5.29 s / 4.23 s (thesis:
# about 26 s); handle force max 10.8 N / 10.9 N, RMS 1.60 N / 1.89 N;
# crank-rate CV 0.74 / 0.67 (std/mean over the turn of the crank reading
# differenced, as the thesis measured the rate; the thesis gives no number,
# its Fig. 7-6(a) shows stops); the same over ROS (test/test_fig7_ros.py); z within 1.3 mm;
# no torque saturation. The hand's tilt (e2x, e2y) swings by up to 0.93 rad
# on both (W = 1.5 on e2x, e2y, no integral there): the weak spot of this run.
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
    # the thesis's (SPEC 2.6), with the rotor inertia below
    W: [15.2, 120, 1.5, 1.5, 0.0]
    Q1: [3.0, 4.3, 0.16, 8.9, 0.34, 0.57]
    Q2: [0.25, 0.125, 0.125, 0.0, 0.0]
    S: [25.4, 60, 0.0, 0.0, 0.0]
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
  rotor_inertia:   # J_m N^2 of the drives: the arm itself, kept by the compare run
    inertia_kg_m2: [1.0, 0.5, 0.05, 2.0, 0.05, 0.3]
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
  description: >-
    The same law on ideal hardware (no amplifier, friction, backlash or
    potentiometers; true velocity, no delay), the same arm (rotor inertia kept).
  devices: {amplifier: null, friction: null, backlash: null, potentiometer: null,
            crank_potentiometer: null}
  computation_delay_cycles: 0
  servo: {velocity: {source: measured}}
