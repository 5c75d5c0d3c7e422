# Thesis Fig. 6-3 (§6.2(1)): as Fig. 6-2 (fig6_2.yaml), W (G.1) kept and the
# damping changed to Q (G.3) "because theta2, theta3 overshoot badly and theta4
# is overdamped". Thesis: a better response than Fig. 6-2.
name: fig6_3
description: >-
  Fig. 6-3: (3-36) as Fig. 6-2 with Q (G.3); better than Fig. 6-2.
arm:
  urdf: si_4dof.urdf
  initial_positions: [0.0, 0.0, 0.0, 0.0]
servo:
  system:
    - {name: theta1, weights: {joint1: 1}}
    - {name: theta2, weights: {joint2: 1}}
    - {name: theta3, weights: {joint2: 1, joint3: 1}}
    - {name: theta4, weights: {joint2: 1, joint3: 1, joint4: 1}}
  gains:
    W: [0.0, 10.5, 9.5, 5.7]    # (G.1)
    Q2: [0.0, 11.5, 8.0, 2.3]   # (G.3)
  reference: {kind: step, target: [0.0, 0.52, 0.52, 0.52]}
  gravity_bias: target          # g(x_bar) of (3-36)
period_s: 0.001
physics_step_s: 0.001
duration_s: 8.0
pass_criteria:
  theta2.overshoot: {max: 0.03}         # less than Fig. 6-2's 7 %
  theta3.overshoot: {max: 0.02}
  '*.final_error': {max: 1.0e-4}
  '*.settling_time_s': {max: 6.0}
  lyapunov_max_increase: {max: 1.0e-6}
