# The TAGV closed loop of PRODUCT.md 4a on the R = 3 m, V = 0.8 m/s circle (thesis Chapter 6).
name: tagv_circle
description: >
  Tracked vehicle (52 kg, Table 3.1) following a 3 m circle at 0.8 m/s, starting 0.1 m outside the
  path. Vision fixes every 0.1 s arrive 0.5 s late (T* of 6.2); between fixes the pose is dead-reckoned
  from the motor encoders, which know nothing of the 2 % outer-track slip. At each fix a cubic
  recovery path (6.1, corrected 4x4 system) is planned to the look-ahead target; the hyper-surface
  SMC (6.25)-(6.28) with boundary layer phi = 0.1 (6.20) commands the yaw rate; inverse kinematics
  (3.3)-(3.4) gives the motor speed set-points of two PI speed loops driving the Table 4.1 motors
  through 1:16 gearboxes and r = 0.05 m sprockets.
thesis: "Chapter 6: Figs 6.1, 6.18-6.20 (hyper SMC, 2 % slip)"
components:
  path:
    block: reference_path
    level: circle
    parameters: {lookahead: 0.75}  # R = 3 m is the level's default (Table 6.1)
  vision:
    block: vision
    level: delayed
    parameters: {T_frame: 0.1, T_delay: 0.5}
  planner:
    block: planner
    level: cubic
    parameters: {T_frame: 0.1, plan_from_fix: 1.0}
  controller:
    block: path_controller
    level: smc_hyper
    parameters: {V: 0.8, lambda1: 2.0, lambda2: 20.0, eta1: 5.0, eta2: 5.0, phi: 0.1}
  kinematics:
    block: inverse_kinematics
    level: differential
  loop_R: {block: speed_loop, level: pi}
  loop_L: {block: speed_loop, level: pi}
  # In the vehicle the motor's viscous friction is its own plus the reflected track-side friction
  # (A.3): b = b_m + n^2 b_L = 0 + 0.1/256 N m s/rad (Table 4.1); the 0.01 of the motor study is a
  # damping load, not drive friction.
  motor_R: {block: dc_motor, level: first_order, parameters: {b: 3.90625e-4}}
  motor_L: {block: dc_motor, level: first_order, parameters: {b: 3.90625e-4}}
  gear_R: {block: gearbox, level: ideal}
  gear_L: {block: gearbox, level: ideal}
  vehicle:
    block: tracked_vehicle
    level: slip_kinematic
    start: {y: -0.1, slip_R: 0.02, slip_L: 0.0, terrain.mu_t: 0.9}  # mu_t: rubber on concrete
connections:
  # true pose -> reference path (look-ahead target) and camera
  - {from: vehicle.x, to: path.pose.x}
  - {from: vehicle.y, to: path.pose.y}
  - {from: vehicle.theta, to: path.pose.theta}
  - {from: vehicle.x, to: vision.pose.x}
  - {from: vehicle.y, to: vision.pose.y}
  - {from: vehicle.theta, to: vision.pose.theta}
  - {from: path.target.x, to: vision.target.x}
  - {from: path.target.y, to: vision.target.y}
  - {from: path.target.theta, to: vision.target.theta}
  # odometry from the motor encoders
  - {from: motor_R.flange.w, to: vision.encoder_R.w}
  - {from: motor_L.flange.w, to: vision.encoder_L.w}
  # navigation -> planner -> path controller
  - {from: vision.estimate.x, to: planner.estimate.x}
  - {from: vision.estimate.y, to: planner.estimate.y}
  - {from: vision.estimate.theta, to: planner.estimate.theta}
  - {from: vision.estimate.V, to: planner.estimate.V}
  - {from: vision.estimate.yaw_rate, to: planner.estimate.yaw_rate}
  - {from: vision.goal.x, to: planner.goal.x}
  - {from: vision.goal.y, to: planner.goal.y}
  - {from: vision.goal.theta, to: planner.goal.theta}
  - {from: vision.fix.x, to: planner.origin.x}
  - {from: vision.fix.y, to: planner.origin.y}
  - {from: vision.fix.theta, to: planner.origin.theta}
  - {from: planner.e_p, to: controller.e_p}
  - {from: planner.e_theta, to: controller.e_theta}
  - {from: planner.e_p_dot, to: controller.e_p_dot}
  - {from: planner.e_theta_dot, to: controller.e_theta_dot}
  - {from: planner.curvature, to: controller.curvature}
  # inverse kinematics -> speed loops -> motors -> gearboxes -> tracks
  - {from: controller.speed_cmd, to: kinematics.speed_cmd}
  - {from: controller.yaw_rate_cmd, to: kinematics.yaw_rate_cmd}
  - {from: kinematics.w_R_ref, to: loop_R.w_ref}
  - {from: kinematics.w_L_ref, to: loop_L.w_ref}
  - {from: motor_R.flange.w, to: loop_R.w}
  - {from: motor_L.flange.w, to: loop_L.w}
  - {from: loop_R.v, to: motor_R.pin.v}
  - {from: loop_L.v, to: motor_L.pin.v}
  - connect: [motor_R.flange, gear_R.flange_a]
  - connect: [motor_L.flange, gear_L.flange_a]
  - connect: [gear_R.track, vehicle.track_R]
  - connect: [gear_L.track, vehicle.track_L]
experiment:
  stop: 25.0
  step: 0.001
  record_step: 0.01
  mode: compiled
  master: jacobi  # compiled mode has the sampled-data semantics of the Jacobi master
record: [vehicle.x, vehicle.y, vehicle.theta, path.error, vision.estimate.x, vision.estimate.y,
         planner.e_p, planner.e_theta, controller.yaw_rate_cmd, controller.s1, controller.s2,
         controller.s, loop_R.v, loop_L.v, motor_R.pin.i, motor_L.pin.i, vehicle.track_R.f,
         vehicle.track_L.f]
metrics:
  - {name: tracking_error_mm, kind: tracking_error_mm, signal: vehicle.x, signal_y: vehicle.y,
     path: path, window: 8.0}
  - {name: convergence_time, kind: convergence_time, signal: path.error, tolerance: 0.005,
     window: 8.0}
  - {name: chattering, kind: chattering, signal: controller.yaw_rate_cmd}
  - {name: control_effort, kind: control_effort, signal: controller.yaw_rate_cmd}
  - {name: max_voltage, kind: max_abs, signal: loop_R.v}
  - {name: inside_boundary_layer, kind: fraction_within, signal: controller.s, band: controller.phi,
     window: 8.0}
plots:
  - name: tagv_path
    kind: path
    title: "TAGV path on the reference circle (Figs 6.6, 6.9, 6.18)"
    x: vehicle.x
    y: [vehicle.y]
    path: path  # the reference circle, R from the path component
    zoom:
      - {name: A, xlim: [0.0, 1.5], ylim: [-0.12, 0.3]}
      - {name: B, xlim: [2.9, 3.1], ylim: [2.5, 3.5]}
  - {name: tagv_error, title: "Signed distance to the path (positive outside)", y: [path.error]}
  - {name: tagv_yaw_rate, title: "Yaw-rate command", y: [controller.yaw_rate_cmd]}
  - {name: tagv_surfaces, title: "Sliding surfaces", y: [controller.s1, controller.s2]}
