# J.C.S. -- joint coordinate servo on the S.I model, thesis Fig. 6-4 (SPEC 2.6).
#
# (3-36) on the absolute link angles theta (theta1 = q1, theta_k = q2 + ... + q_k),
# the coordinates the thesis writes S.I in:
#     u = g(x_target) - M^T W (theta - theta_target) - M^T Q M x_dot
# so Q is the task damping Q2 on theta_dot (Q1 = 0), the gravity bias is taken at
# the target (gravity_bias: target; 'current' made the response sluggish, Fig. 6-4).
# Start x(0) = 0 (the bridge's initial positions); step to theta_target.
# Fig. 6-2 / 6-3 differ only in W, Q2: W = (0, 10.5, 9.5, 5.7) with
# Q2 = (0, 9.0, 6.0, 3.5) (6-2) or (0, 11.5, 8.0, 2.3) (6-3).
servo:
  ros__parameters:
    urdf_path: si_4dof.urdf
    servo_system: "[{name: theta1, weights: {joint1: 1.0}}, {name: theta2, weights: {joint2: 1.0}}, {name: theta3, weights: {joint2: 1.0, joint3: 1.0}}, {name: theta4, weights: {joint2: 1.0, joint3: 1.0, joint4: 1.0}}]"
    W: [0.0, 13.0, 12.5, 8.0]        # N m / rad
    Q2: [0.0, 13.5, 8.5, 3.0]        # N m s / rad
    gravity_bias: target
    reference_kind: step
    target: [0.0, 0.52, 0.52, 0.52]  # rad, absolute link angles
    velocity_source: measured        # falls back to differences when states carry no velocity
    watchdog_timeout_s: 0.5
    lockstep: true                   # reliable QoS, matching the lock-stepped bridge

# The bridge (PyBullet): Fig. 6-4 starts at x(0) = 0 (hanging straight down);
# 8 s as config/scenarios/fig6_4.yaml.
# Lock-step on the servo's commands; it publishes /clock (the servo and the
# recorder run with use_sim_time) and exits after duration_s of sim time, which
# ends `ros2 launch`. The launch files set wait_for_subscribers to 2 when the
# recorder runs, so its bag starts at t = 0.
bridge:
  ros__parameters:
    urdf_path: si_4dof.urdf
    initial_positions: [0.0, 0.0, 0.0, 0.0]   # rad, URDF joint order
    period_s: 0.001                  # s, the servo period P
    physics_step_s: 0.001            # s
    lockstep: true
    lockstep_timeout_s: 5.0          # s (wall) per command
    duration_s: 8.0                 # s (sim)
    publish_velocity: true           # velocity_source: measured
    wait_for_servo: true
    wait_for_subscribers: 1
    start_delay_s: 0.5               # s (wall) once the servo is matched
