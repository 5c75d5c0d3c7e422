# Robustness of Fig. 6-13's task-space move: a payload of random mass (0.1-3 kg)
# and position along link 4, and model errors (the plant's links 2-4 each
# 0.8-1.2 x their URDF mass and inertia; the servo keeps the URDF's), for the
# fixed-gain law (every adaptation rate 0) and the adaptive law (5-11).
# The same 60 draws for both laws (sample j from default_rng([seed, j])).
#   takegaki sweep robustness_fig6_13.yaml --out runs/robustness_fig6_13
name: robustness_fig6_13
description: Fig. 6-13, payload and link-mass errors sampled; fixed against adaptive gains.
base: fig6_13.yaml
overrides:
  compare: null
  analysis: {figures: false, save_series: false}
pass_criteria:
  '*.final_error': {max: 0.005}
metrics: ['*.rms_error', '*.final_error', z.max_error]
axes:
  - name: law
    choices:
      fixed: {servo: {adaptive: {gamma: [0, 0, 0, 0]}}}
      adaptive: {}
samples:
  count: 60
  fields:
    - {field: 'events[0].mass_kg', name: payload_kg, uniform: [0.1, 3.0]}
    - {field: 'events[0].offset_m[2]', name: payload_offset_m, uniform: [-0.3, 0.0]}
    - {field: plant.mass_scale.link2, name: link2_mass_scale, uniform: [0.8, 1.2]}
    - {field: plant.mass_scale.link3, name: link3_mass_scale, uniform: [0.8, 1.2]}
    - {field: plant.mass_scale.link4, name: link4_mass_scale, uniform: [0.8, 1.2]}
seed: 13
budget: {max_runs: 120}
analysis:
  kind: robustness
  group: law
  metrics: [z.rms_error, z.final_error]
  scatter: payload_kg
