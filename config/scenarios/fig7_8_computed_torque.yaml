# Fig. 7-8 against computed torque (issue 10): the adaptive J.C.S. of
# fig7_8.yaml ((5-4) with K3 and k adapted by (5-11), K3 cut off for t > T/2)
# and, as the comparison run, the computed-torque law the thesis argues
# against ("method 2", takegaki_control/law/computed_torque.py: inverse
# dynamics from the full model), both with an UNKNOWN 2 kg payload at the
# hand from t = 0 (in the plant, not in either controller's model; the
# thesis's §6.2(3) simulation adds 2 kg the same way). Move, cycle 19.8 ms,
# hardware emulation and the adaptive law's settings are fig7_8.yaml's (see
# there for the deviations from the thesis).
#
# Computed-torque gains: Kp = omega_n^2, Kv = 2 zeta omega_n with omega_n =
# 20 rad/s, zeta = 0.7 on every joint, the omega_n and zeta of the rule that
# gives the (4-3)/(5-4) gains W = K2, Q2 = K1 (fig7_2.yaml): the same
# designed bandwidth, so the runs differ in what the law knows, not in
# how hard it is tuned. Computed torque takes no gravity_bias, no K's.
#
# The claim (test/test_fig7.py), RMS error norm over joints, 0 .. 2.4 s, rad,
# true joint error, emulated / ideal hardware (ideal: no devices, true
# velocity):
#   exact model (no payload): computed torque 0.0218 / 0.0014 beats (4-3)
#     with fig7_2.yaml's W, Q2 (0.132 / 0.0175): 6x / 12x;
#   unknown 2 kg payload: computed torque 0.683 / 0.678 loses to (5-4)/(5-11)
#     0.073 / 0.075 (9x); (4-3) 0.434 / 0.428.
# Computed torque's stiffness is R(x) Kp: at the wrist (R_e6 = 0.0019 kg
# m^2) 0.76 N m/rad, so the payload's unmodelled torque bends it by most of
# a radian (error at T 0.87 rad); k of (5-11)(iv) learns that torque.
# Run: takegaki run fig7_8_computed_torque.yaml --out runs/ct (over ROS) or
# with --transport inprocess.
name: fig7_8_computed_torque
description: >-
  Fig. 7-8's adaptive J.C.S. against computed torque, both with an unknown 2 kg
  payload at the hand; 19.8 ms, hardware emulated.
arm:
  urdf: arm_6dof.urdf
  initial_positions: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
servo:
  system: joint
  reference:
    kind: cubic
    target: [0.0, 0.0, 0.3490658503988659, 0.7853981633974483, 0.0, 0.7853981633974483]
    duration_s: 1.6
  gravity_bias: reference
  velocity: {source: difference}
  adaptive:   # fig7_8.yaml's
    K1: [22.8, 13.8, 0.602, 1.07, 0.21, 0.0588]
    K2: [326, 197, 8.6, 23.7, 3.0, 2.97]
    K3: 0.0
    k: 0.0
    gamma_alpha: [0, 0, 0, 0]
    gamma_beta: [0, 0, 54.9, 274.5]
    k3_cutoff: true
    lambda1: 20
    lambda2: 125
period_s: 0.0198
physics_step_s: 0.001
duration_s: 2.4
computation_delay_cycles: 0   # as fig7_8.yaml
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
events:
  - {type: payload, time_s: 0.0, link: hand, mass_kg: 2.0}   # unknown to both laws
compare:
  label: computed_torque
  description: >-
    Computed torque (inverse dynamics of the model without the payload), Kp = 400,
    Kv = 28 (omega_n = 20 rad/s, zeta = 0.7); same arm, payload and hardware.
  servo:
    adaptive: null
    computed_torque:
      Kp: [400, 400, 400, 400, 400, 400]
      Kv: [28, 28, 28, 28, 28, 28]
pass_criteria:
  # computed torque / adaptive >= 3 in RMS error with the unknown payload (measured 9.3)
  ratio.experiment.rms_error_norm: {min: 3.0}
  experiment.torque_saturation_fraction: {max: 0.01}
  compare.experiment.torque_saturation_fraction: {max: 0.01}
