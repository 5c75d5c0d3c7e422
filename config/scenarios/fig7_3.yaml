name: fig7_3
description: >-
  Fig. 7-3: Ca.C.S. carries a cup (0.3 kg, in the plant only) by (-18, 17, 4) cm
  with the hand kept level and its yaw free; ramp over T = 4 s, integral after T;
  50 ms cycle, 1981 hardware emulated.
arm:
  urdf: arm_6dof.urdf
  # hand at (0.546, 0, -0.510) m, e2 pointing straight down, e3 towards the base
  initial_positions: [0.0, -0.3236, 1.5700, -1.2236, 0.0, -0.0236]
servo:
  system: [x, y, z, e2x, e2y, e3x]
  gains:
    W: [88, 112, 112, 10.0, 3.0, 0.0]
    Q1: [12.0, 9.72, 1.44, 13.1, 0.366, 1.84]
    Q2: [0.2, 0.125, 0.125, 0.0, 0.0, 0.0]
    S: [44, 56, 56, 2.5, 0.75, 0.0]
  reference:
    kind: ramp
    delta: [-0.18, 0.17, 0.04, 0.0, 0.0, 0.0]
    steps_n: 40
    cycles_per_step: 2
    period_s: 0.05
  gravity_bias: current
  velocity: {source: difference}
  integral: {start: after_reference}
period_s: 0.05
physics_step_s: 0.001
duration_s: 30.0
computation_delay_cycles: 1
devices:
  amplifier:
    torque_constant_nm_per_a: 1.0
    current_limit_a: [60, 60, 20, 20, 5, 5]
    time_constant_s: 0.001
  friction:
    coulomb_nm: [1.0, 1.0, 0.3, 0.3, 0.05, 0.05]
    viscous_nm_s_per_rad: [0.5, 0.5, 0.1, 0.1, 0.02, 0.02]
  backlash:
    gap_rad: 0.005
  potentiometer:
    resolution_rad: 0.0015339807878856412   # pi / 2048
    noise_std_rad: 0.0005
  rotor_inertia:
    inertia_kg_m2: [1.0, 0.5, 0.05, 2.0, 0.05, 0.3]
events:
  - {type: payload, time_s: 0.0, link: hand, mass_kg: 0.3, offset_m: [0.0, 0.0, -0.05],
     radius_m: 0.035}
analysis:
  tolerance: {x: 0.0005, y: 0.0005, z: 0.0005, e2x: 0.01, e2y: 0.01, e3x: 0.01}
  cup: {radius_m: 0.035, height_m: 0.10, fill_m: 0.07, offset_m: [0.0, 0.0, -0.05],
        axis: [0.0, -1.0, 0.0]}
compare:
  label: ideal
  description: >-
    The same law on ideal hardware (no amplifier, friction, backlash or
    potentiometers; true velocity, no delay), the same arm (rotor inertia kept).
  devices: {amplifier: null, friction: null, backlash: null, potentiometer: null}
  computation_delay_cycles: 0
  servo: {velocity: {source: measured}}
