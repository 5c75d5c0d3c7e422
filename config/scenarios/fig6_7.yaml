# Thesis Figs. 6-7, 6-8 (§6.2(2)b): tracking (4-3) in cylindrical coordinates
# y = (r, phi, z, theta4) on S.I from theta(0) = (0, -0.7, 1.5, 1.57) rad;
# r and z held, phi one turn in 10 s (circle reference), r = 0.20 m.
# Gains (G.8), (G.9): W = Q = diag(200, 5, 15, 3); Q here is Q2 (task damping).
# Thesis: r = const. held exactly; z within about 2 mm; the same for r = 15..35 cm.
# Ours: r within 1.45 mm, z within 1.2 mm. (4-3) has no acceleration
# feed-forward, so r is off by the centripetal force over W_r,
# (C^-1)_rr v^2 / (r W_r) = 3.74 kg (0.126 m/s)^2 / (0.2 m 200 N/m) = 1.5 mm
# (1.1 mm for r = 0.15 m, 2.6 mm for 0.35 m; test_thesis_si.py checks it);
# "exactly" is at the scale of the thesis's 0.4 m wide X-Y plot.
#
# Our choices:
# - The axis: the thesis does not say where the circle's centre is. We put it
#   r beyond the hand along +x (x_c = x_hand(0) + r, y_c = 0), so the hand
#   starts at phi = pi and turns on the far side of the arm, away from the base
#   axis (r = 0.20 m: hand x from 0.41 m to 0.81 m). z is the world z of
#   the hand (component z of the hand position).
# - phi is periodic: its error is taken modulo 2 pi, so the turn passes +-pi.
# Variants: fig6_7_r015.yaml, fig6_7_r035.yaml.
name: fig6_7
description: >-
  Figs. 6-7, 6-8: (4-3) in cylindrical coordinates (r, phi, z, theta4), one turn
  of a 0.20 m circle in 10 s; r held exactly, z within 2 mm.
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
  cylinder_centre: [0.6122167858, 0.0, 0.0]   # x_hand(0) + 0.20 m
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
  # takes 11 s. Ours: r within 0.32 mm, z within 1.16 mm.
  label: integral
  description: (4-15) on r (S_r = 6000) and a 1 s smooth start and stop of the turn.
  servo:
    gains: {S: [6000, 0, 0, 0]}
    integral: {start: always}
    reference: {ramp_s: 1.0}
  duration_s: 11.0
pass_criteria:
  r.max_error: {max: 0.002}      # 1 % of r; thesis: "held exactly"
  z.max_error: {max: 0.002}
  phi.max_error: {max: 0.05}
  compare.r.max_error: {max: 0.001}   # beyond the thesis: r within 1 mm ...
  compare.z.max_error: {max: 0.002}   # ... and z within 2 mm
