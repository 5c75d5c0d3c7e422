# Thesis Fig. 7-8 (§7.4(4)): as Fig. 7-7 (fig7_7.yaml) plus the disturbance
# compensation k adapted ((5-11)(iv)), and the acceleration compensation cut
# off for t > T/2 (k3_cutoff). alpha = 0, gamma3 beta = 549,
# gamma4 beta = 2745, k(0) = 0; cycle 19.8 ms; hardware emulated.
# Thesis: tracks through the whole move, ~ no steady error at T.
name: fig7_8
description: >-
  Fig. 7-8: adaptive J.C.S., K3 and k, K3 cut off after T/2, 19.8 ms, hardware emulated.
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
  adaptive:
    # (5-4): K1 multiplies the error rate, K2 the error. The SPEC row copies
    # the thesis's "K1 = W, K2 = Q"; in (5-4) K1 multiplies d(dy)/dt, so the
    # 7-2 gains go in as K1 = Q, K2 = W (fig7_2.yaml's Q2 and W: our gains,
    # the thesis's are unstable on arm_6dof.urdf, see fig7_2.yaml).
    K1: [22.8, 13.8, 0.602, 1.07, 0.21, 0.0588]  # = Q2 of fig7_2.yaml
    K2: [326, 197, 8.6, 23.7, 3.0, 2.97]          # = W of fig7_2.yaml
    K3: 0.0
    k: 0.0
    gamma_alpha: [0, 0, 0, 0]    # alpha = 0
    gamma_beta: [0, 0, 54.9, 274.5]  # thesis (549, 2745) x 0.1
    k3_cutoff: true              # no acceleration compensation for t > T/2
    lambda1: 20                  # Lambda1, Lambda2 of the §6.2(3) simulation
    lambda2: 125
period_s: 0.0198
physics_step_s: 0.001
duration_s: 2.4
computation_delay_cycles: 0   # not the thesis's 1: see "Deviations" above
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
