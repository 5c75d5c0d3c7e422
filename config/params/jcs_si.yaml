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
