# Thesis Fig. 6-10 (§6.2(3)): adaptive tracking (5-4) with adaptation (5-11),
# f of (5-15), on S.I with y = (x, y, z, theta4) from
# theta(0) = (0, -0.3, 1.2, 1.57) rad, dy = (0.3, 0.3, 0.3, 0), cubic T = 2 s.
# (G.10) K1(0) = diag(15, 15, 15, 4), K2(0) = diag(20, 20, 20, 4);
# K3(0) = -I adapted (0 without adaptation); k(0) = 0;
# gamma1 = gamma2 = 30, gamma3 = 20, gamma4 = 1; alpha = beta = 10;
# Lambda1 = 20 I, Lambda2 = 125 I (eigenvalues -10 +- 5i).
# Thesis: adaptive ~ exact tracking; fixed gains overshoot after T and recover
# slowly; K1, K2 change < 1/1000 of (G.10), K3 changes O(1).
# The comparison run is the thesis's non-adaptive one: the same law with
# every rate zero and K3 = 0, i.e. (4-3) with W = K2(0), Q2 = K1(0).
#
# Ours: K1 changes 1.5 %, K2 0.15 % (Frobenius, relative), not < 1/1000.
# That bar cannot hold together with the thesis's other claims: by (5-11)(i)
# and (5-15), Delta K1_ii >= gamma1 (alpha + beta/lambda2) int de_i^2 dt
# = 302 int de_i^2 dt, so Delta K1_ii < 0.015 gives int de_i^2 < 5e-5 m^2/s,
# and then (iii) with Cauchy-Schwarz (int yddot^2 = 0.135, int ydot^2 = 0.054
# for this cubic) bounds |Delta K3_ij| <= 20 sqrt(5e-5) (1.6 sqrt(0.054) +
# 10.08 sqrt(0.135)) = 0.57: K3 would stay <= -0.43 on its diagonal, the
# wrong sign for acceleration compensation (C^-1 = 0.87 ... 2.96 kg here),
# and could not give the ~ exact tracking the thesis reports.
name: fig6_10
description: >-
  Fig. 6-10: adaptive (5-4)/(5-11) vs fixed gains, cubic T = 2 s; adaptive tracks
  ~ exactly, fixed gains overshoot after T and recover slowly.
arm:
  urdf: si_4dof.urdf
  initial_positions: [0.0, -0.3, 1.2, 1.57]   # absolute link angles theta
  initial_positions_frame: absolute
servo:
  system:
    - x
    - y
    - z
    - {name: theta4, weights: {joint2: 1, joint3: 1, joint4: 1}}
  reference: {kind: cubic, delta: [0.3, 0.3, 0.3, 0.0], duration_s: 2.0}
  gravity_bias: current
  adaptive:
    K1: [15, 15, 15, 4]          # (G.10)
    K2: [20, 20, 20, 4]          # (G.10)
    K3: [-1, -1, -1, -1]
    k: 0.0
    gamma: [30, 30, 20, 1]       # gamma1..gamma4
    alpha: 10
    beta: 10
    lambda1: 20
    lambda2: 125
period_s: 0.001
physics_step_s: 0.001
duration_s: 4.0
compare:
  label: fixed
  description: Fig. 6-10 without adaptation (K3 = 0, every rate 0).
  servo:
    adaptive: {K3: 0.0, gamma: [0, 0, 0, 0]}
pass_criteria:
  # Ours: fixed/adaptive rms error 2.4 (x, y, z) and 9 (theta4) over the run,
  # 14 / 4.4 / 3.7 / 12 over t >= T (test_thesis_si.py); thesis: "~ exact".
  ratio.x.rms_error: {min: 2.0}            # fixed / adaptive
  ratio.y.rms_error: {min: 2.0}
  ratio.z.rms_error: {min: 2.0}
  ratio.theta4.rms_error: {min: 5.0}
  compare.x.overshoot: {min: 0.05}         # fixed gains overshoot after T ...
  x.overshoot: {max: 0.01}                 # ... the adaptive ones hardly
  # Thesis: K1, K2 change < 1/1000; ours 1.5 % and 0.15 % (Frobenius, relative).
  adaptive_change.K1.relative: {max: 0.02}
  adaptive_change.K2.relative: {max: 0.002}
  adaptive_change.K3.relative: {min: 0.3}  # O(1) change, as the thesis
