# Thesis Fig. 6-13 (§6.2(3)): Fig. 6-12 (fig6_12.yaml, read its comments for
# the gains) with a 2 kg load on link 4 from t = 0, not in g(x).
# "The mass of the hand part (link 4) increased by 2 kg": a 2 kg point mass at
# link 4's centre of mass (0.15 m along the link), rigidly attached at t = 0.
# Thesis: without adaptation it oscillates and never reaches the target; with
# it ~ exact tracking (the disturbance term k at work, law (iv) of (5-11)).
#
# Our choice, differing from the thesis: gamma4 = 100 instead of the printed 1.
# With gamma4 = 1 (gamma4 beta = 40) k grows at 6.4 N/s per metre of error,
# a time constant of ~30 s against K2 (k reaches 1.7 N of the 19.6 N load by
# t = 3 s; z still 84 mm low), so the printed rate cannot be what made the
# thesis's figure. gamma4 = 100 (gamma4 beta = 4000, the order of Fig. 7-8's
# experimental gamma4 beta = 2745) lets k take up the load within ~1 s.
# Both runs start from k(0) = 0 (the load is unknown). The thesis added "a bias
# at first" to its non-adaptive run; a constant task-space bias would hold this
# load everywhere (its task-space gravity (0, 0, m g, -0.15 m g sin theta4) is
# constant while theta4 is held), so we leave it out: the fixed run sags.
name: fig6_13
description: >-
  Fig. 6-13: Fig. 6-12 with a 2 kg load on link 4 from t = 0, not in g(x);
  fixed gains never reach the target, adaptive ones do (k at work).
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
    gamma: [0, 0, 20, 100]       # gamma4 = 100, not the printed 1 (see above)
    alpha: 1
    beta: 40
    lambda1: 20
    lambda2: 125
period_s: 0.001
physics_step_s: 0.001
duration_s: 3.0
events:
  - {type: payload, time_s: 0.0, link: link4, mass_kg: 2.0, offset_m: [0.0, 0.0, -0.15]}
compare:
  label: fixed
  description: Fig. 6-13 without adaptation (same initial gains, every rate 0).
  servo:
    adaptive: {gamma: [0, 0, 0, 0]}
pass_criteria:
  compare.z.final_error: {min: 0.05}       # fixed gains never reach the target
  '*.final_error': {max: 1.0e-3}           # the adaptive ones do
  adaptive_change.k.absolute: {min: 15.0}  # k takes up the 19.6 N load
