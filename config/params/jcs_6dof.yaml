# J.C.S. -- joint coordinate servo on the 6-DOF arm (config/urdf/arm_6dof.urdf).
#
# (3-19) with y = q, the six joint angles (servo_system: joint):
#     u = g(x) - W (q - q_ref) - Q2 q_dot        (Q1 = 0)
# W and Q2 per joint group (60 / 20 / 4 N m/rad, damping ratio about 1 at the
# start pose); the target is absolute, a step 0.2-0.3 rad from the start pose
# (a restarted servo goes to the same target, never a second move). Our choice (the
# thesis gives no 6-DOF gains for this law): every joint settles within 1 mrad
# in about 2 s (`takegaki run` of the same set-up in process, 4 s).
servo:
  ros__parameters:
    urdf_path: arm_6dof.urdf
    servo_system: joint
    W: [60.0, 60.0, 20.0, 20.0, 4.0, 4.0]      # N m / rad
    Q2: [20.0, 20.0, 6.0, 6.0, 0.8, 0.8]       # N m s / rad
    gravity_bias: current
    reference_kind: step
    target: [0.3, 0.2, 0.2, 1.1, 0.2, 1.1]     # rad: start + (0.3, 0.2, -0.2, 0.3, 0.2, 0.3)
    velocity_source: measured
    watchdog_timeout_s: 0.5
    lockstep: true                   # reliable QoS, matching the lock-stepped bridge

# The bridge (PyBullet): starts at q = (0, 0, 0.4, 0.8, 0, 0.8) rad, 4 s.
# Lock-step on the servo's commands; it publishes /clock (the servo and the
# recorder run with use_sim_time) and exits after duration_s of sim time, which
# ends `ros2 launch`. The launch files set wait_for_subscribers to 2 when the
# recorder runs, so its bag starts at t = 0.
bridge:
  ros__parameters:
    urdf_path: arm_6dof.urdf
    initial_positions: [0.0, 0.0, 0.4, 0.8, 0.0, 0.8]   # rad, URDF joint order
    period_s: 0.001                  # s, the servo period P
    physics_step_s: 0.001            # s
    lockstep: true
    lockstep_timeout_s: 5.0          # s (wall) per command
    duration_s: 4.0                  # s (sim)
    publish_velocity: true           # velocity_source: measured
    wait_for_servo: true
    wait_for_subscribers: 1
    start_delay_s: 0.5               # s (wall) once the servo is matched
