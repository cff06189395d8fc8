# Section 4.9 (Figs 4.26-4.27): MRAC vs the lambda = 110 SMC under a rapidly changing load.
name: motor_mrac
description: >
  The Table 4.1 motor (b = 0.01, 24 V) holding a 1 rad position step while a load torque changes
  rapidly (+0.2 N m at 0.4 s, -0.2 N m at 0.6 s, 0 at 0.8 s). Model reference adaptive control (4.51)
  with adaptation constant beta = 20000 and a critically damped reference model, against the
  energy-based SMC (lambda = 110 1/s, k = 218.9 V/rad). The thesis finds the SMC less sensitive.
thesis: "Section 4.9, (4.51), Figs 4.25-4.27"
components:
  motor: {block: dc_motor, level: first_order}
  controller:
    block: position_controller
    level: mrac
    parameters: {beta: 20000.0, u_max: 24.0}
stimuli:
  reference: {type: step, final: 1.0, unit: rad}
  load: {type: table, times: [0.0, 0.4, 0.6, 0.8], values: [0.0, 0.2, -0.2, 0.0],
         interpolation: hold, unit: N.m}
connections:
  - {from: reference.y, to: controller.r}
  - {from: motor.flange.phi, to: controller.y}
  - {from: motor.flange.w, to: controller.y_dot}
  - {from: controller.u, to: motor.pin.v}
  - {from: load.y, to: motor.flange.tau}
experiment:
  stop: 1.2
  step: 0.0001
  record_step: 0.0005
  mode: compiled
  master: jacobi  # compiled mode has the sampled-data semantics of the Jacobi master
record: [motor.flange.phi, motor.flange.w, controller.u, load.y]
metrics:
  - {name: settling_time, kind: settling_time, signal: motor.flange.phi, reference: 1.0}
  - {name: overshoot, kind: overshoot, signal: motor.flange.phi, reference: 1.0}
  - {name: disturbance_deviation, kind: max_deviation, signal: motor.flange.phi, reference: 1.0,
     start: 0.4}
  - {name: control_effort, kind: control_effort, signal: controller.u}
matrix:
  metric: disturbance_deviation
  rows:
    "MRAC beta=20000": {}
    "SMC lambda=110": {components.controller.level: smc, components.controller.parameters: {lambda: 110.0, eta: 218.9, u_max: 24.0}}
expectations:
  - {metric: disturbance_deviation, case: "SMC lambda=110", less_than: "MRAC beta=20000",
     note: "4.9: the SMC is less sensitive to the load disturbance than the MRAC (Fig 4.27)"}
plots:
  - {name: mrac_response, title: "Position under a changing load (Figs 4.26-4.27)", y: [motor.flange.phi]}
  - {name: mrac_voltage, title: "Armature voltage", y: [controller.u]}
notes:
  - "Fig 4.25 (the MRAC block diagram) is not in the text: (4.51) is read as dK_c/dt = beta de_m/dt (r - y) with e_m the error to a critically damped second-order reference model (w_m = 1/(2 T_m)); see models/controllers/position.py."
  - "The load profile is ours: the thesis says only that the load changes rapidly."
