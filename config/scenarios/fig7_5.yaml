# Thesis Fig. 7-5 (§7.4(2)): the Y-axis response of Ca.C.S. to a cubic
# reference (Fig. 6-9) with T = 2.8 s and its velocity y_ref_dot fed
# forward in the damping (velocity.feedforward: Q2 (y_dot - y_ref_dot)).
# Otherwise fig7_3.yaml (the move, the cup, the gains, read its comments).
# Thesis: faster than the ramp, but overshooting the reference in
# passing; after T = 2.8 s it converges quickly.
#
# Ours (test/test_fig7_cup.py), emulated: against 7-3's ramp (T = 4 s) the
# cubic is faster and overshoots more: y first within 2 mm of its target at
# 2.35 s (ramp 3.75 s); overshoot
# x / y / z 0.172 / 0.199 / 0.382 of the move (0.153 / 0.189 / 0.332).
# Against 7-4's ramp of the same T = 2.8 s it is NOT (strict xfail): the
# ramp settles y sooner (15.8 s) and overshoots y more (0.233). Our damping
# is mostly the joints' Q1 (absolute velocity; the thesis's Q1 >> Q2 too), so
# the feed-forward through Q2 <= 0.2 cannot lead: T decides. Liquid tilt
# max 8.4 deg (margin 32.2 deg), yaw drift 52 deg; final hand error 6.65 mm
# (ideal 0.08 mm).
# Not < 0.5 mm emulated, as in fig7_3.yaml (its decomposition by device):
# Coulomb friction against the integral (stick-slip), which also bounds
# the loop the one-cycle delay makes unstable.
name: fig7_5
description: >-
  Fig. 7-5: the cup move of Fig. 7-3 with a cubic reference (Fig. 6-9) over
  T = 2.8 s, y_ref_dot fed forward, integral after T; 50 ms, 1981 hardware emulated.
arm:
  urdf: arm_6dof.urdf
  # hand at (0.546, 0, -0.510) m, e2 straight down (e2x = e2y = 0), e3 towards the base
  initial_positions: [0.0, -0.3236, 1.5700, -1.2236, 0.0, -0.0236]
servo:
  system: [x, y, z, e2x, e2y, e3x]   # (e3^6)x: zero gain, the free yaw
  gains:   # ours (rule above); the thesis's are unstable on this arm
    W: [88, 112, 112, 10.0, 3.0, 0.0]
    Q1: [12.0, 9.72, 1.44, 13.1, 0.366, 1.84]   # 0.3 R_e,i / P
    Q2: [0.2, 0.125, 0.125, 0.0, 0.0, 0.0]      # the thesis's
    S: [44, 56, 56, 2.5, 0.75, 0.0]             # W / 2 (position), W / 4 (level) per s
  reference:
    kind: cubic
    delta: [-0.18, 0.17, 0.04, 0.0, 0.0, 0.0]
    duration_s: 2.8
  gravity_bias: current
  velocity: {source: difference, feedforward: true}
  integral: {start: after_reference}
period_s: 0.05
physics_step_s: 0.001
duration_s: 30.0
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
  rotor_inertia:   # J_m N^2 of the drives (fig7_6.yaml): the arm, kept by the compare run
    inertia_kg_m2: [1.0, 0.5, 0.05, 2.0, 0.05, 0.3]
events:   # the cup: in the plant only (not in g(x)), its centre as analysis.cup's
  - {type: payload, time_s: 0.0, link: hand, mass_kg: 0.3, offset_m: [0.0, 0.0, -0.05],
     radius_m: 0.035}
analysis:
  tolerance: {x: 0.0005, y: 0.0005, z: 0.0005, e2x: 0.01, e2y: 0.01, e3x: 0.01}
  cup:   # R, H, fill h; centre 50 mm beyond the hand point; opening along -e2 (up)
    radius_m: 0.035
    height_m: 0.10
    fill_m: 0.07
    offset_m: [0.0, 0.0, -0.05]
    axis: [0.0, -1.0, 0.0]
compare:
  label: ideal
  description: >-
    The same law on ideal hardware (no amplifier, friction, backlash or
    potentiometers; true velocity, no delay), the same arm (rotor inertia kept)
    and the same cup.
  devices: {amplifier: null, friction: null, backlash: null, potentiometer: null}
  computation_delay_cycles: 0
  servo: {velocity: {source: measured}}
pass_criteria:
  experiment.cup_spill_margin_deg: {min: 31.0}
  experiment.cup_yaw_drift_deg: {min: 30.0}
  experiment.hand_final_error_mm: {max: 10.0}
  compare.experiment.hand_final_error_mm: {max: 0.5}
