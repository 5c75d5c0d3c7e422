# Thesis Fig. 6-12 (§6.2(3)): adaptive tracking (5-4) as Fig. 6-10
# (fig6_10.yaml: same start, y, dy) with a cubic of T = 1 s, K1, K2 fixed
# (gamma1 = gamma2 = 0), gamma3 = 20, gamma4 = 1, alpha = 1, beta = 40.
# Initial gains "so that Gamma(0) = Lambda at x(0), K3 = C^-1 at x(0)" (§5.1):
# Gamma1 = C (K1 + A^T C^-1 - C^-1 A), Gamma2 = C (K2 + B - A^T C^-1 A) with
# A = d2H/dy dq, B = d2H/dy2, C = d2H/dq2 = J R^-1 J^T of the variational
# system (4-1)-(4-2). At rest (q = 0) A = 0 and B = d2V/dy2, so
#     K1 = C^-1 Lambda1,  K2 = C^-1 Lambda2 - d2V/dy2,  K3 = C^-1
# at x(0), Lambda1 = 20 I, Lambda2 = 125 I. Computed from si_4dof.urdf at
# theta(0) = (0, -0.3, 1.2, 1.57): C^-1 = (J R^-1 J^T)^-1 the task-space
# inertia, d2V/dy2 = d(J^-T g)/dx J^-1 by central differences (symmetric to
# 1e-9); test_thesis_si.py recomputes them and checks these numbers.
# The comparison run adapts nothing (same initial gains).
# Thesis: small overshoot without adaptation; ~ exact with it.
name: fig6_12
description: >-
  Fig. 6-12: adaptive tracking, cubic T = 1 s, K1 K2 K3 from the task-space
  inertia at x(0); small overshoot without adaptation, ~ exact with it.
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
  reference: {kind: cubic, delta: [0.3, 0.3, 0.3, 0.0], duration_s: 1.0}
  gravity_bias: current
  adaptive:
    K1:   # C^-1 Lambda1 at x(0)
      - [59.2892, 0, -11.0643, 3.3075]
      - [0, 17.4142, 0, 0]
      - [-11.0643, 0, 34.061, -7.21564]
      - [3.3075, 0, -7.21564, 1.9139]
    K2:   # C^-1 Lambda2 - d2V/dy2 at x(0)
      - [348.132, 0, -57.2029, 17.0926]
      - [0, 116.883, 0, 0]
      - [-57.2029, 0, 218.677, -46.8396]
      - [17.0926, 0, -46.8396, 13.9093]
    K3:   # C^-1 at x(0)
      - [2.96446, 0, -0.553213, 0.165375]
      - [0, 0.870711, 0, 0]
      - [-0.553213, 0, 1.70305, -0.360782]
      - [0.165375, 0, -0.360782, 0.0956951]
    k: 0.0
    gamma: [0, 0, 20, 1]
    alpha: 1
    beta: 40
    lambda1: 20
    lambda2: 125
period_s: 0.001
physics_step_s: 0.001
duration_s: 3.0
compare:
  label: fixed
  description: Fig. 6-12 without adaptation (same initial gains, every rate 0).
  servo:
    adaptive: {gamma: [0, 0, 0, 0]}
pass_criteria:
  # Ours: without adaptation overshoot 2.2 % (x), 3.8 % (y), theta4 error up to
  # 54 mrad; with it overshoot 1.1 % / 1.6 %, theta4 within 5 mrad.
  compare.y.overshoot: {min: 0.03}         # small overshoot without adaptation
  y.overshoot: {max: 0.02}
  ratio.theta4.rms_error: {min: 5.0}       # fixed / adaptive
  ratio.y.rms_error: {min: 1.5}
  x.max_error: {max: 0.006}                # within 2 % of the 0.3 m move
  y.max_error: {max: 0.006}
  z.max_error: {max: 0.006}
  '*.final_error': {max: 1.0e-3}
