# Thesis Fig. 6-11 (§6.2(3)): as Fig. 6-10 (fig6_10.yaml) with K1, K2 fixed at
# (G.10) and only K3 adapted from K3(0) = -I (G.11): gamma = (0, 0, 20, 0),
# alpha = beta = 10. The comparison run adapts nothing (K3 = -I fixed).
# Thesis: adapting K3 clearly improves tracking.
name: fig6_11
description: >-
  Fig. 6-11: only K3 adapted (from -I) vs nothing adapted; adapting K3 clearly
  improves tracking.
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
    K3: [-1, -1, -1, -1]         # (G.11)
    gamma: [0, 0, 20, 0]
    alpha: 10
    beta: 10
    lambda1: 20
    lambda2: 125
period_s: 0.001
physics_step_s: 0.001
duration_s: 4.0
compare:
  label: fixed
  description: Fig. 6-11 without adaptation (K3 = -I fixed).
  servo:
    adaptive: {gamma: [0, 0, 0, 0]}
pass_criteria:
  # Ours: fixed/K3-adaptive rms error 2.5 (x), 3.6 (y), 3.7 (z), 6.7 (theta4).
  ratio.x.rms_error: {min: 2.0}            # fixed / K3-adaptive
  ratio.y.rms_error: {min: 2.0}
  ratio.z.rms_error: {min: 2.0}
  compare.x.overshoot: {min: 0.05}
  x.overshoot: {max: 0.01}
  adaptive_change.K1.absolute: {max: 0.0}  # not adapted
  adaptive_change.K2.absolute: {max: 0.0}
  adaptive_change.K3.relative: {min: 0.3}
