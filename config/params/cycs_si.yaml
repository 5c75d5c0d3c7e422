# Cy.C.S. -- cylindrical coordinate servo on the S.I model, thesis Fig. 6-7 (SPEC 2.6).
#
# (4-3) on y = (r, phi, z, theta4) about a vertical axis through cylinder_centre:
# r held at 0.20 m, one turn of phi in 10 s (circle reference, component 1),
# z and theta4 held; W = Q2 = diag(200, 5, 15, 3), Q1 = 0.
# Start theta(0) = (0, -0.7, 1.5, 1.57), i.e. q = (0, -0.7, 2.2, 0.07), puts the hand at
# (0.412217, 0, -0.494513) m; the axis is 0.20 m beyond it on the x axis, as in
# config/scenarios/fig6_7.yaml, so the circle starts at the hand (phi(0) = pi) and
# turns on the far side of the arm, and the target (r, z, theta4) is where it is.
# (An axis 0.20 m behind the hand takes the circle within 12 mm of the base axis,
# where the azimuth must turn fast: r then strays by about 37 mm.)
# For r = 0.15 ... 0.35 m move the centre to x = 0.412217 + r and set target[0] = r.
servo:
  ros__parameters:
    urdf_path: si_4dof.urdf
    servo_system: "[r, phi, z, {name: theta4, weights: {joint2: 1.0, joint3: 1.0, joint4: 1.0}}]"
    cylinder_centre: [0.612217, 0.0, 0.0]   # m
    W: [200.0, 5.0, 15.0, 3.0]       # N/m (r), N m / rad (phi), N/m (z), N m / rad (theta4)
    Q2: [200.0, 5.0, 15.0, 3.0]
    gravity_bias: current
    reference_kind: circle
    reference_params: "{angle_index: phi, period_s: 10.0, turns: 1.0, direction: 1}"
    target: [0.20, 0.0, -0.494513, 1.57]    # r m, phi (ignored by circle), z m, theta4 rad
    velocity_source: measured
    watchdog_timeout_s: 0.5
    lockstep: true                   # reliable QoS, matching the lock-stepped bridge

# The bridge (PyBullet): Fig. 6-7 starts at q = (0, -0.7, 2.2, 0.07) rad;
# one turn, 10 s, as config/scenarios/fig6_7.yaml.
# Lock-step on the servo's commands; it publishes /clock (the servo and the
# recorder run with use_sim_time) and exits after duration_s of sim time, which
# ends `ros2 launch`. The launch files set wait_for_subscribers to 2 when the
# recorder runs, so its bag starts at t = 0.
bridge:
  ros__parameters:
    urdf_path: si_4dof.urdf
    initial_positions: [0.0, -0.7, 2.2, 0.07]   # rad, URDF joint order
    period_s: 0.001                  # s, the servo period P
    physics_step_s: 0.001            # s
    lockstep: true
    lockstep_timeout_s: 5.0          # s (wall) per command
    duration_s: 10.0                 # s (sim)
    publish_velocity: true           # velocity_source: measured
    wait_for_servo: true
    wait_for_subscribers: 1
    start_delay_s: 0.5               # s (wall) once the servo is matched
