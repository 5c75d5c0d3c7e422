# Variant of fig6_7.yaml (thesis Figs. 6-7, 6-8: "the same for r = 15 ... 35 cm")
# with a circle of r = 0.15 m: the axis moved to x_hand(0) + 0.15 m, everything
# else as fig6_7.yaml (read its comments).
name: fig6_7_r015
description: >-
  Figs. 6-7, 6-8: (4-3) in cylindrical coordinates (r, phi, z, theta4), one turn
  of a 0.15 m circle in 10 s; r held exactly, z within 2 mm.
arm:
  urdf: si_4dof.urdf
  initial_positions: [0.0, -0.7, 1.5, 1.57]   # absolute link angles theta
  initial_positions_frame: absolute
servo:
  system:
    - r
    - phi
    - z
    - {name: theta4, weights: {joint2: 1, joint3: 1, joint4: 1}}
  cylinder_centre: [0.5622167858, 0.0, 0.0]   # x_hand(0) + 0.15 m
  gains:
    W: [200, 5, 15, 3]      # (G.8)
    Q2: [200, 5, 15, 3]     # (G.9)
  reference: {kind: circle, delta: [0.0, 0.0, 0.0, 0.0], angle_index: 1, period_s: 10.0,
              turns: 1.0}
  gravity_bias: current
period_s: 0.001
physics_step_s: 0.001
duration_s: 10.0
analysis:
  tolerance: {r: 0.001, phi: 0.01, z: 0.001, theta4: 0.01}
compare:
  # Beyond the thesis: the thesis's own integral action (4-15) on r cancels the
  # nearly constant centripetal force along r, and a 1 s smooth start and stop
  # of the turn removes the step in the phi rate at t = 0 (the thesis's remedy
  # for a discontinuous reference velocity, Sec. 6.2(2)a). S_r = 6000 keeps the
  # r loop's Routh-Hurwitz condition W_r Q_r > S_r (C^-1)_rr 1.8x satisfied
  # everywhere on the circle ((C^-1)_rr = 0.87 ... 3.76 kg). The turn then
  # takes 11 s. Ours: r within 0.21 mm, z within 0.90 mm.
  label: integral
  description: (4-15) on r (S_r = 6000) and a 1 s smooth start and stop of the turn.
  servo:
    gains: {S: [6000, 0, 0, 0]}
    integral: {start: always}
    reference: {ramp_s: 1.0}
  duration_s: 11.0
pass_criteria:
  r.max_error: {max: 0.0015}     # 1 % of r; thesis: "held exactly"
  z.max_error: {max: 0.002}
  phi.max_error: {max: 0.05}
  compare.r.max_error: {max: 0.001}   # beyond the thesis: r within 1 mm ...
  compare.z.max_error: {max: 0.002}   # ... and z within 2 mm
