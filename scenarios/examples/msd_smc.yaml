# A mass-spring-damper under sliding-mode position control, both written as YAML equation
# blocks (msd_blocks.yaml). Try: smcosim blocks --library scenarios/examples/msd_blocks.yaml
name: msd_smc
description: >
  Position step of 0.1 m on a mass-spring-damper (m = 2 kg, k = 50 N/m, c = 4 N s/m) under a
  sampled sliding-mode controller (T_s = 10 ms, lambda = 5 1/s, boundary layer 0.05 m/s).
libraries: [msd_blocks.yaml]
components:
  plant:
    block: mass_spring_damper
    level: linear
  controller:
    block: msd_smc
    level: sampled
stimuli:
  reference: {type: step, initial: 0.0, final: 0.1, time: 0.0, unit: m}
connections:
  - {from: reference.y, to: controller.r}
  - {from: plant.position, to: controller.y}
  - {from: plant.flange.v, to: controller.y_dot}
  - {from: controller.F, to: plant.flange.f}
experiment:
  stop: 2.0
  step: 0.01
  mode: compiled
  master: jacobi
record: [plant.position, plant.flange.v, controller.F, controller.s]
metrics:
  - {name: settling_time, kind: settling_time, signal: plant.position, reference: 0.1}
  - {name: overshoot, kind: overshoot, signal: plant.position, reference: 0.1}
  - {name: final_position, kind: final_value, signal: plant.position}
expectations:
  - {metric: final_position, value: 0.1, tolerance: 0.002, note: "the SMC removes the static spring deflection"}
plots:
  - {name: position, title: "Mass position", y: [plant.position]}
  - {name: phase, kind: phase, title: "Phase portrait in error coordinates", x: plant.position, y: [plant.flange.v], reference: 0.1, surface_slope: controller.lambda}
