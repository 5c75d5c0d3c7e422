# Region of attraction of Fig. 6-2's joint PD law (3-36) with the J.C.S. gains
# (G.1), (G.2): certificate (section 3.5) against simulation.
# Start positions at rest on a 20 x 20 grid of (theta2, theta3) -- the thesis's
# x2, x3, absolute link angles -- over the box A = {|x_i - x_bar_i| <= pi}
# around the target x_bar = (0, 0.52, 0.52, 0.52) (cell centres, strictly inside A);
# theta1 = theta4 = 0 as in Fig. 6-2. A start "converges" when its run ends at
# the target (every |e| <= 0.02 rad at 6 s) without leaving A (max |e_i| < pi).
# The analysis draws the certified region {V0 < mu} of section 3.5 over the map
# and reports the certified area as a fraction of the simulated one.
#   takegaki sweep roa_fig6_2.yaml --out runs/roa_fig6_2
name: roa_fig6_2
description: >-
  Fig. 6-2 J.C.S. gains: which starts in the (theta2, theta3) plane converge
  without leaving |x - x_bar| <= pi, against the section 3.5 region {V0 < mu}.
base: fig6_2.yaml
overrides:
  arm:
    initial_positions: [0.0, 0.0, 0.0, 0.0]
    initial_positions_frame: absolute
  duration_s: 6.0
  analysis: {figures: false, save_series: false}
pass_criteria:
  '*.final_error': {max: 0.02}
  theta2.max_error: {max: 3.14159}
  theta3.max_error: {max: 3.14159}
  theta4.max_error: {max: 3.14159}
metrics: ['*.final_error', '*.max_error', '*.settling_time_s', lyapunov_max_increase]
axes:
  - {field: 'arm.initial_positions[1]', name: theta2, linspace: [-2.46451302, 3.50451302, 20]}
  - {field: 'arm.initial_positions[2]', name: theta3, linspace: [-2.46451302, 3.50451302, 20]}
budget: {max_runs: 400}
analysis:
  kind: region_of_attraction
  plane: [theta2, theta3]
  components: [theta2, theta3]
