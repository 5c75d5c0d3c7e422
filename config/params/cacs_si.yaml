# Ca.C.S. -- Cartesian coordinate servo on the S.I model, thesis Fig. 6-5 (SPEC 2.6).
#
# (3-19) on y = (x, y, z, theta4): hand position of the tip of link 4 (m) and the
# absolute angle of link 4 (rad, theta4 = q2 + q3 + q4):
#     u = g(x) - J^T W (y - y_ref) - J^T Q2 y_dot        (Q1 = 0)
# Start theta(0) = (0, -0.3, 1.2, 1.57) (the bridge's initial positions); the
# target is the start plus delta, a step.
# Fig. 6-6 (tracking (4-3)): the same with reference_kind: linear and
# reference_duration_s: 1.75.
servo:
  ros__parameters:
    urdf_path: si_4dof.urdf
    servo_system: "[x, y, z, {name: theta4, weights: {joint2: 1.0, joint3: 1.0, joint4: 1.0}}]"
    W: [30.0, 30.0, 30.0, 5.0]       # N/m (x, y, z), N m / rad (theta4)
    Q2: [15.0, 20.0, 15.0, 5.0]      # N s/m, N m s / rad
    gravity_bias: current
    reference_kind: step
    delta: [0.4, 0.3, 0.2, 0.0]      # m, m, m, rad from the first state's y
    # The thesis's relative move, opted into: without it a delta is refused, since a
    # restarted servo would repeat the move from wherever the arm then is. On a real
    # arm give an absolute target instead (a restart then holds or goes to the same target).
    apply_delta: true
    velocity_source: measured
    watchdog_timeout_s: 0.5
    lockstep: true                   # reliable QoS, matching the lock-stepped bridge

# The bridge (PyBullet): Fig. 6-5 starts at theta(0) = (0, -0.3, 1.2, 1.57) rad,
# i.e. q = (0, -0.3, 1.5, 0.37); 4 s as config/scenarios/fig6_5.yaml.
# Lock-step on the servo's commands; it publishes /clock (the servo and the
# recorder run with use_sim_time) and exits after duration_s of sim time, which
# ends `ros2 launch`. The launch files set wait_for_subscribers to 2 when the
# recorder runs, so its bag starts at t = 0.
bridge:
  ros__parameters:
    urdf_path: si_4dof.urdf
    initial_positions: [0.0, -0.3, 1.5, 0.37]   # rad, URDF joint order
    period_s: 0.001                  # s, the servo period P
    physics_step_s: 0.001            # s
    lockstep: true
    lockstep_timeout_s: 5.0          # s (wall) per command
    duration_s: 4.0                 # s (sim)
    publish_velocity: true           # velocity_source: measured
    wait_for_servo: true
    wait_for_subscribers: 1
    start_delay_s: 0.5               # s (wall) once the servo is matched
