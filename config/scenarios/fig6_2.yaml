# Thesis Fig. 6-2 (§6.2(1)): joint-space PD with a constant gravity bias,
# (3-36) u = g(x_bar) - W (x - x_bar) - Q x_dot, on S.I's absolute link angles
# theta (the thesis's generalised coordinates x of S.I, §6.1), from x(0) = 0
# to theta_bar = (0, 0.52, 0.52, 0.52) rad. Gains (G.1), (G.2).
# (3-36)'s Q acts on theta_dot = y_dot, i.e. our task damping Q2 (Q1 = 0).
# Thesis: settles at about 6 s; theta2, theta3 overshoot badly, theta4 overdamped.
name: fig6_2
description: >-
  Fig. 6-2: (3-36) joint PD with gravity bias g(x_bar), W (G.1), Q (G.2);
  theta2 and theta3 overshoot, theta4 overdamped; settles (thesis: about 6 s).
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
    Q2: [0.0, 9.0, 6.0, 3.5]    # (G.2)
  reference: {kind: step, target: [0.0, 0.52, 0.52, 0.52]}
  gravity_bias: target          # g(x_bar) of (3-36)
period_s: 0.001
physics_step_s: 0.001
duration_s: 8.0
pass_criteria:
  # Thesis: theta2, theta3 overshoot badly, theta4 overdamped, settled at ~6 s.
  # Ours (1 ms ZOH servo on PyBullet): overshoot 7 % / 4 %, settled by ~1.9 s.
  theta2.overshoot: {min: 0.03}
  theta3.overshoot: {min: 0.02}
  theta4.overshoot: {max: 0.005}        # overdamped: no overshoot
  '*.final_error': {max: 1.0e-4}
  '*.settling_time_s': {max: 6.0}
  lyapunov_max_increase: {max: 1.0e-6}  # H with the (3-36) gravity term, J
