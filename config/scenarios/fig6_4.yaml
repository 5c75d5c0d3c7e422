# Thesis Fig. 6-4 (§6.2(1)): as Fig. 6-2 (fig6_2.yaml) with W (G.4), Q (G.5).
# Thesis: a good response, and the same gains work for other targets;
# compensating g(x) continuously instead of the bias g(x_bar) made the
# response sluggish. The comparison run is that: gravity_bias current.
name: fig6_4
description: >-
  Fig. 6-4: (3-36) with W (G.4), Q (G.5): good response; the comparison
  run compensates g(x) continuously (thesis: sluggish).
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
    W: [0.0, 13.0, 12.5, 8.0]   # (G.4)
    Q2: [0.0, 13.5, 8.5, 3.0]   # (G.5)
  reference: {kind: step, target: [0.0, 0.52, 0.52, 0.52]}
  gravity_bias: target          # g(x_bar) of (3-36)
period_s: 0.001
physics_step_s: 0.001
duration_s: 8.0
compare:
  label: continuous_gravity
  description: Fig. 6-4 gains with g(x) compensated continuously (3-19 in joint space).
  servo: {gravity_bias: current}
pass_criteria:
  theta2.overshoot: {max: 0.03}         # beats Fig. 6-2's 7 %
  theta3.overshoot: {max: 0.02}
  '*.final_error': {max: 1.0e-4}
  '*.settling_time_s': {max: 2.0}
  lyapunov_max_increase: {max: 1.0e-6}
  # g(x) compensated continuously is sluggish (thesis): theta2 settles > 2x later.
  ratio.theta2.settling_time_s: {min: 2.0}
