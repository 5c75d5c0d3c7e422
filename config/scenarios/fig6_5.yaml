# Thesis Fig. 6-5 (§6.2(2)a): task-space regulation (3-19) on S.I,
# y = (x, y, z, theta4) of the hand, joint damping Q1 = 0, step of
# dy = (0.4 m, 0.3 m, 0.2 m, 0 rad) from theta(0) = (0, -0.3, 1.2, 1.57) rad.
# Thesis: "arrives smoothly at the target in about 2 s" (gains G.6, G.7).
name: fig6_5
description: >-
  Fig. 6-5: (3-19) in Cartesian coordinates (x, y, z, theta4), Q1 = 0;
  smooth arrival in about 2 s.
arm:
  urdf: si_4dof.urdf
  initial_positions: [0.0, -0.3, 1.2, 1.57]   # absolute link angles theta (Table 6-1 model)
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
    Q1: 0
  reference: {kind: step, delta: [0.4, 0.3, 0.2, 0.0]}
  gravity_bias: current
period_s: 0.001
physics_step_s: 0.001
duration_s: 4.0
pass_criteria:
  '*.final_error': {max: 0.001}
  x.settling_time_s: {max: 2.5}
  y.settling_time_s: {max: 2.5}
  z.settling_time_s: {max: 2.5}
  lyapunov_max_increase: {max: 1.0e-3}
