# Thesis Fig. 7-3 (§7.4(2)): Ca.C.S. carrying a cup. The hand moves by
# (dx, dy, dz) = (-18, 17, 4) cm with its orientation held: (e2^6)x and
# (e2^6)y keep the hand axis e2 vertical (the cup level), (e3^6)x has zero
# gain (W = S = 0: the yaw about the vertical is free, (B-3)). Ramp
# reference (no y_ref_dot) over T = 4 s (40 steps x n_c = 2 x 50 ms),
# integral action after T, servo cycle 50 ms, the 1981 hardware emulated as
# in fig7_2.yaml (amplifiers, friction, backlash, potentiometers pi/2048 with
# noise, differenced velocity, the one-cycle delay).
# Thesis gains: W = diag(88, 112, 112, 1.5, 1.5, 1.5) with the (e3^6)x gain
# zero, Q1 = diag(3.0, 4.3, 0.16, 8.9, 0.34, 0.56), Q2 = diag(0.2, 0.125,
# 0.125, 0, 0, 0), S = diag(8.75, 10, 10, 0, 0, 0). Thesis: a large error
# remains at T, the integral brings it to 2-5 mm, sometimes after > 10 s;
# an ice-filled beaker carried without spilling.
#
# The cup (ours; the thesis gives none): a cylinder of inner radius R = 35
# mm, height H = 100 mm, filled to h = 70 mm (water 0.27 kg + glass: 0.3
# kg), its centre 50 mm beyond the hand point (along the hand's -z,
# outwards), its opening along -e2 (up). It is in the PLANT only: a payload
# event at the hand, not in the controller's g(x); its 2.9 N weight and 0.15
# N m moment about the hand point are disturbances the servo must hold.
# analysis.cup gives the analysis its geometry: the liquid-surface tilt (the
# angle between the cup axis and g - a, a the cup's acceleration from the
# true joint states; analysis/cup_tilt.py, quasi-static) against the spill
# threshold atan((H - h) / R) = 40.6 deg (metrics cup_tilt_max_deg,
# cup_spill_margin_deg), the cup axis's own tilt, and the cup's turn about
# the vertical (cup_yaw_drift_deg: the free yaw at work).
#
# The arm has the drives' reflected rotor inertia of fig7_6.yaml, J_r =
# (1.0, 0.5, 0.05, 2.0, 0.05, 0.3) kg m^2, on the emulated AND the ideal run
# (it is the arm). The cup moves with the rotors: the emulated arm adds a
# payload's inertia and weight to the J_r transform (sim_bridge/events.py
# AttachedPayload.joint_space_terms). Before, a payload acted on the bare
# links through its constraint: on the wrist J_r6 / R_66 = 40, so the cup's
# weight was 40 times too strong against the servo and tipped the cup in
# 0.3 s with every gain set we tried (an earlier draft: "the capped orientation
# stiffness could not hold the cup's moment"). Without J_r at all, the
# cup tips too (test_fig7_cup.py): the bare wrist (R_e6 = 0.0077 kg m^2)
# allows at 50 ms with the delay only ~0.2 N m/rad of stiffness against the
# cup's 0.5 N m about joint 6.
#
# Deviation: the thesis's gains are unstable on this arm even with J_r
# (linearised at x(0), one-cycle delay, differenced velocity: spectral
# radius 1.09, on ideal hardware 1.02; both runs diverge once the integral
# is on and tip the cup). Our gains, one rule:
# - W on (x, y, z): the thesis's 88, 112, 112 N/m (x 1.5 or x 2 made the
#   wrist unstable);
# - W on (e2x, e2y) = (10, 3), e3x 0: e2x is turned by joints 2, 4, 6 (heavy
#   with J_r), e2y mostly by joint 5 (R_e5 = 0.061 kg m^2), whose stiffness
#   we keep below R_e5 (0.4 / P)^2 = 3.9 N m/rad (W = 10 on e2y flipped the
#   cup, 1.5 let it drift to 9 deg); 10 on e2x holds the cup's 0.15 N m
#   within 1 deg;
# - Q1_i = 0.3 R_e,i / P, R_e,i = 1 / ((R + J_r)^-1)_ii at x(0) = (2.00, 1.62,
#   0.24, 2.18, 0.061, 0.306) kg m^2: the damping bound of fig7_2.yaml's
#   rule (0.2 R_e / P made the wrist unstable); Q2 the thesis's;
# - S = W / 2 per s on (x, y, z) (W / 4 left the hand stuck in friction
#   16 mm off at 15 s; the thesis's is W / 10), W / 4 on (e2x, e2y) (it had
#   none: its cup stayed tilted by moment / W).
#
# Ours (test/test_fig7_cup.py; metrics.json of `takegaki run
# config/scenarios/fig7_3.yaml --transport inprocess --out DIR`), emulated / ideal,
# 30 s: liquid tilt max 7.99 / 7.06 deg, spill margin 32.6 / 33.5 deg;
# cup axis within 7.9 deg of vertical; yaw drift 53.3 / 38.2 deg (free, as the thesis
# wants); hand moved (-17.4, 17.3, 3.9) cm by 30 s; final hand error (true)
# 6.6 / 0.23 mm. Emulated the hand hunts 4-6 mm off the target after 20 s
# (the thesis: 2-5 mm): Coulomb friction of 1 N m at joints 1, 2 is ~2.5 N
# at the hand, 25 mm of W e, and the integral breaks it away slowly; our
# aim of < 0.5 mm is met on ideal hardware only (strict xfail emulated).
# Run on to 60 s the emulated hand hunts slowly (period ~40 s, shrinking):
# 6 mm at 30 s, through 0.3 mm at 52 s, 2.7 mm at 60 s.
# Note 0.5 mm is below one potentiometer step at the hand (pi/2048 rad x
# ~0.55 m from joints 1, 2 = 0.8 mm), but the noise dithers it: with the
# quantisation alone the hand ends 0.37 mm off.
#
# Why < 0.5 mm is not reached emulated (issue 10), the final error at 30 s
# by device, each alone on the ideal compare run (true velocity, no delay,
# J_r and cup kept), in-process:
#   ideal 0.23 mm; + friction 4.04; + backlash 0.23; + amplifier 0.23;
#   + quantisation (noise 0) 0.37; + noise (no quantisation) 0.30;
#   + one-cycle delay 91.7 (diverges); + differenced velocity 0.24;
#   + delay and differenced velocity 238 (diverges); all 6.56;
#   all but friction 40.8 (diverges).
# 1) Friction sets the error: alone it leaves 4.0 mm. The hand overshoots
#    at ~20 s and sticks; joints 1-5 stand still with the servo torque minus
#    the static load (arm + cup) inside each Coulomb band, and the integral
#    turns the joint 1, 2 torques at 0.023 / 0.040 N m/s: another 78 / 37 s
#    before they can break away. A stuck error e needs up to 2 F_c /
#    |J^T S e| to cross the band, growing as 1 / e. Emulated, run on to
#    60 s, the hand slips through the target once (below 0.5 mm for 0.85 s
#    at 51.4-52.2 s, 0.18 mm least) and sticks again: median 6.1 mm over
#    30-40 s, 1.8 mm over 50-60 s, 2.7 mm at 60 s. So neither a longer
#    settle (a final sample of a stick-slip cycle) nor a median over the
#    last seconds gives < 0.5 mm.
# 2) Friction cannot be lowered: the one-cycle delay makes the sampled loop
#    unstable at the target (linearised, no friction: radius 1.045 at 1.43 Hz,
#    elbow and wrist; 0.990 ideal; delay alone 1.021), whatever S on (x, y,
#    z) (S = 0: 1.043, the thesis's (8.75, 10, 10): 1.043, S = W: 1.048).
#    Friction is what bounds it: all devices with half the friction diverge
#    (69 mm at 30 s). Nor is 1 N m implausible: at N = 100 it is
#    10 mN m at the motor, the order of a small DC servo motor's own brush
#    and bearing friction (J_m 5e-5..1e-4 kg m^2, fig7_6.yaml) before the
#    chains' losses.
# 3) S on (x, y, z) changes the phase of the stick-slip, not its bound: the
#    thesis's (8.75, 10, 10): 6.0 mm at 60 s (5.6 median over 20-30 s); S = W:
#    2.1 mm at 30 s.
# test/test_fig7_cup.py checks 1) and 2) (the strict xfail's reason); the
# table: bench/bench_cup_error_by_device.py.
# The ramp lags the reference: x by up to 84 mm, 74 mm at T (the thesis too).
name: fig7_3
description: >-
  Fig. 7-3: Ca.C.S. carries a cup (0.3 kg, in the plant only) by (-18, 17, 4) cm
  with the hand kept level and its yaw free; ramp over T = 4 s, integral after T;
  50 ms cycle, 1981 hardware emulated.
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
    kind: ramp
    delta: [-0.18, 0.17, 0.04, 0.0, 0.0, 0.0]
    steps_n: 40
    cycles_per_step: 2
    period_s: 0.05
  gravity_bias: current
  velocity: {source: difference}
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
  experiment.cup_spill_margin_deg: {min: 31.0}     # 40.6 deg spill - 7.99 deg
  experiment.cup_tilt_max_deg: {max: 8.7}
  experiment.cup_yaw_drift_deg: {min: 30.0}        # the free yaw drifts (53.3 deg)
  experiment.hand_final_error_mm: {max: 10.0}      # 6.6 mm hunting (thesis 2-5 mm)
  experiment.torque_saturation_fraction: {max: 0.01}
  compare.experiment.hand_final_error_mm: {max: 0.5}
  compare.experiment.cup_spill_margin_deg: {min: 30.0}
