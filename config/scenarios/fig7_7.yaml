# Thesis Fig. 7-7 (§7.4(4)): adaptive J.C.S. (5-4) with only the acceleration
# compensation K3 adapted ((5-11)(iii), lambda of (5-15)), on the 6-DOF arm.
# x(0) = 0 -> x_bar(T) = (0, 0, 20, 45, 0, 45) deg, cubic (Fig. 6-9), T = 1.6 s;
# the gravity term along the reference (precomputed off line in the thesis);
# K3(0) = 0; gamma3 alpha = 1, gamma3 beta = 549; Lambda1, Lambda2 as §6.2(3);
# servo cycle 19.8 ms (9.8 ms + 10 ms for the adaptation); the 1981 hardware
# emulated as in fig7_2.yaml (devices, velocity by differences).
# Thesis: faster; tracks until 0.5 s, then lags and overshoots.
# No integral action (the thesis mentions none for 7-7/7-8).
#
# Deviations, with the numbers behind them:
# - Gains: K1 = Q, K2 = W of fig7_2.yaml (ours: the thesis's 7-2 gains are
#   unstable on arm_6dof.urdf, see there).
# - No computation delay (computation_delay_cycles: 0): at 19.8 ms with the
#   one-cycle delay and differenced velocity joint 6 (R_e6 = 0.0019 kg m^2
#   at x = 0) has no stable gain pair with W6 >= 1 N m/rad, the gravity
#   stiffness |dg6/dq6| = 0.99 N m/rad (decoupled loop: best spectral radius
#   1.06 at W6 = 1, 1.21 at W6 = 2; without the delay 0.71, 0.86); the run
#   with the delay diverges (joint 6 RMS error 1.6 rad, no adaptation).
# - Adaptation rates: the thesis's x 0.1 (ratios kept). With the thesis's
#   own rates K3 and k diverge on this arm on both hardware (joint 6 passes
#   the 30 rad/s plausibility bound); 0.1 is the largest of 1, 0.1, 0.01 for
#   which fig7_7 and fig7_8 stay bounded on both. K3 estimates an inertia
#   (kg m^2): the rates scale with the arm's inertias, which are far smaller
#   here than the 1981 arm's (reflected motor inertia).
#
# Ours (test/test_fig7.py; RMS error norm over joints, 0 .. 2.4 s, rad, true
# joint error), emulated / ideal:
#   no adaptation 0.132 / 0.0175; fig7_7 0.132 / 0.0094; fig7_8 0.248 / 0.0130;
#   max |e(T)|: no adaptation 0.022 / 0.022, fig7_7 0.158 / 0.0088,
#   fig7_8 0.043 / 0.0092.
# So on ideal hardware K3 adaptation beats none (1.9x) and k brings |e(T)|
# down 2.4x against none, but fig7_8 does not beat fig7_7 in RMS (0.0130 vs
# 0.0094): with no drive losses on the ideal arm there is little for k to
# compensate (the thesis blames 7-7's lag on the losses).
# Why the ordering 7-8 < 7-7 < none fails on the emulated arm (issue 10,
# test_fig7.py): not the drive losses, not the noise alone, but the
# differenced velocity. RMS error norm none / 7-7 / 7-8, rad:
#   losses only (amplifier, friction, backlash), exact q and q_dot:
#     0.0403 / 0.0381 / 0.0152 (the ordering holds);
#   + velocity differenced from exact q (no quantisation, no noise):
#     0.0402 / 0.0374 / 0.1445 (joint 6: 0.138);
#   + quantisation pi/2048: 0.0406 / 0.0791 / 0.2149;
#   + noise 0.5 mrad (this scenario): 0.132 / 0.132 / 0.248.
# Linearised, coupled, sampled at 19.8 ms at x(0) without friction, these
# K1, K2 (the rule of fig7_2.yaml, made for 9.8 ms) have spectral radius
# 0.976 with the true velocity, 1.106 with the backward difference (half a
# period of lag) and 1.189 with k adapting: the loop is unstable, friction
# holds it to a limit cycle of the wrist that the readings excite, and k,
# an integral of the error (43.9 N m/(rad s) on every joint at these rates),
# grows it. The thesis computed velocity by plain differences too and says
# so (§7.5: noisy, worse at long cycles), and states no filter or dead
# zone, so none is added here. A filter would not help anyway: its lag is
# the problem (low-pass on the differenced velocity, none / 7-7 / 7-8:
# 10 Hz 0.258 / 0.457 / 0.811, 5 Hz 0.741 / 0.910 / 1.63 rad).
# The thesis's literal "K1 = W, K2 = Q" (W damping, Q stiffness) is no way
# out: emulated RMS 2.27 / 1.88 / 1.51 rad (no tracking at all), ideal
# diverges (joint 6 past 30 rad/s).
# With the rotor inertia of fig7_6.yaml and our rule applied to R + J_r at
# 19.8 ms (W = 1226, 497, 32.3, 852, 24.0, 122; K1 = 46.4, 18.8, 1.23,
# 32.3, 0.91, 4.62) the differenced loop is stable (radius 0.930) and the
# errors drop 14x: none / 7-7 / 7-8 emulated 0.0094 / 0.0096 / 0.0055,
# ideal 0.0042 / 0.0037 / 0.0041 at rates x 0.1; at the thesis's own rates
# 7-7 beats none on both (0.0079, 0.0025) but k is unstable (radius 1.04
# with the true velocity; 7-8 diverges at joint 5). The linearised loop
# with k is stable up to rates x 0.30; at x 0.15 (gain margin 2) none /
# 7-7 / 7-8 are 0.0094 / 0.0092 / 0.0050 emulated (7-7 ahead by 2 %) and
# 0.0042 / 0.0035 / 0.0041 ideal. Not adopted: the ordering rests on a 2 %
# margin (or on rates at the stability limit), 7-8 never beats 7-7 on ideal
# hardware, and 7-8's gain at T over 7-7 vanishes (0.0041 both).
#
# Rotor inertia (issue 10 part 2): with J_r of fig7_6.yaml on, the thesis's
# own K1 = Q, K2 = W of 7-2, its rates and the one-cycle delay diverge on
# both hardware (fig7_7 ideal: RMS 0.19 rad, joints 3, 5, 6 off by 0.2-0.4
# rad; fig7_8 ideal: joint 6 past the 30 rad/s bound); with the rates x 0.1,
# ideal RMS 0.052 (fig7_7) / 0.044 (fig7_8) rad, joint 6 never settles, and
# the emulated runs diverge at joints 5, 6. So these keep the rule's gains
# and no rotor inertia; the ordering 7-8 < 7-7 < none still does not hold.
name: fig7_7
description: >-
  Fig. 7-7: adaptive J.C.S., K3 only (thesis rates x 0.1), 19.8 ms, hardware emulated.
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
    gamma_alpha: [0, 0, 0.1, 0]  # gamma_L alpha for L = K1, K2, K3, k: thesis x 0.1
    gamma_beta: [0, 0, 54.9, 0]  # thesis 549 x 0.1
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
pass_criteria:
  # K3 adaptation beats no adaptation (0.0175 rad) on ideal hardware
  compare.experiment.rms_error_norm: {max: 0.015}
  experiment.torque_saturation_fraction: {max: 0.01}
