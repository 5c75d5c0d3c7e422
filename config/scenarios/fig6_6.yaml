# Thesis Fig. 6-6 (§6.2(2)a): trajectory tracking (4-3) on S.I,
#   u = g(x) - J^T { W (y - y_ref(t)) + Q2 (y_dot - y_ref_dot(t)) },
# as Fig. 6-5 (fig6_5.yaml: same start, target and gains (G.6), (G.7), Q1 = 0)
# with a straight-line reference reaching the target at T = 1.75 s:
# y_ref_dot = dy / 1.75 s for t < 1.75 s, 0 after (no acceleration feed-forward).
# Thesis: tracks the line well; overshoots after 1.75 s (the y_ref_dot jump).
name: fig6_6
description: >-
  Fig. 6-6: (4-3) tracking of a straight line reaching the Fig. 6-5 target at
  1.75 s; tracks well, overshoots after 1.75 s.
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
  gains:
    W: [30, 30, 30, 5]      # (G.6)
    Q2: [15, 20, 15, 5]     # (G.7)
  reference: {kind: linear, delta: [0.4, 0.3, 0.2, 0.0], duration_s: 1.75}
  gravity_bias: current
  velocity: {feedforward: true}   # damp y_dot - y_ref_dot (4-3)
period_s: 0.001
physics_step_s: 0.001
duration_s: 4.0
pass_criteria:
  x.overshoot: {min: 0.01}
  '*.final_error': {max: 2.0e-3}
