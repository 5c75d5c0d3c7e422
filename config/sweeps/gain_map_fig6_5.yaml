# Gain map of Fig. 6-5's Ca.C.S. task-space regulation (3-19): W (G.6) and Q2
# (G.7) each scaled by 1/4 ... 4; settling time and overshoot of x, y, z (the
# largest of the three) per cell, with the (4-13) verdict of check-gains on
# each cell's gains. (3-40) is a condition of the joint PD law (3-36); Fig. 6-5
# compensates g(x) at the current state (law (3-19), H never increases for
# any W, Q >= 0), so (3-40) does not apply and the figure says so.
#   takegaki sweep gain_map_fig6_5.yaml --out runs/gain_map_fig6_5
name: gain_map_fig6_5
description: Fig. 6-5 Ca.C.S., W and Q2 scaled; settling time and overshoot maps.
base: fig6_5.yaml
overrides:
  analysis: {figures: false, save_series: false}
pass_criteria:
  '*.final_error': {max: 0.001}
metrics: ['*.settling_time_s', '*.overshoot', '*.final_error']
axes:
  - {field: servo.gains.W, mode: scale, name: W_scale, values: [0.25, 0.5, 1.0, 2.0, 4.0]}
  - {field: servo.gains.Q2, mode: scale, name: Q2_scale, values: [0.25, 0.5, 1.0, 2.0, 4.0]}
budget: {max_runs: 25}
analysis:
  kind: gain_map
  x: W_scale
  y: Q2_scale
  maps:
    settling_time_s: [x.settling_time_s, y.settling_time_s, z.settling_time_s]
    overshoot: [x.overshoot, y.overshoot, z.overshoot]
