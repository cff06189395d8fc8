# Beyond the thesis: the path controller as an exported FMU in the TAGV loop.
#
# Make the FMU first (from the repository root; build/ is not in git):
#     smcosim export path_controller --level smc_hyper -o build/controller.fmu
# then run this scenario:
#     smcosim run scenarios/tagv_controller_fmu.yaml
# Another FMU with the same ports works too: --set components.controller.fmu=/path/to/it.fmu
extends: tagv_circle.yaml
name: tagv_controller_fmu
description: >
  The full TAGV loop of tagv_circle.yaml (2 % outer-track slip, 0.5 s vision delay), with the
  hyper-surface SMC (6.25)-(6.28) (lambda 2/20, eta 5, phi = 0.1) as an FMI 2.0 Co-Simulation FMU
  exported by smcosim (CasADi C code + our FMI wrapper, needs only libc/libm) in place of the
  symbolic block. The gains are set on the FMU at import from this file. Rows: the FMU and the
  symbolic block under the same co-simulation master (Jacobi, 1 ms), and the symbolic block
  in the compiled step function. The controller is a static law (no states), so the FMU evaluates
  the same expression in C and all three rows must follow the same trajectory to rounding (the
  tests hold the pose to 1e-9 m over a shortened run).
thesis: "beyond the thesis (PRODUCT.md 2, 4): controller FMU in the loop"
components:
  controller:
    block: null
    level: null
    fmu: ../build/controller.fmu
experiment:
  stop: 15.0
  mode: cosim
  master: jacobi  # the compiled row has the Jacobi master's sampled-data semantics
metrics:
  - {name: tracking_error_mm, kind: tracking_error_mm, signal: vehicle.x, signal_y: vehicle.y,
     path: path, window: 5.0}
  - {name: peak_error_m, kind: max_abs, signal: path.error}
  - {name: chattering, kind: chattering, signal: controller.yaw_rate_cmd}
  - {name: control_effort, kind: control_effort, signal: controller.yaw_rate_cmd}
  - {name: final_x_m, kind: final_value, signal: vehicle.x}
  - {name: final_y_m, kind: final_value, signal: vehicle.y}
matrix:
  metric: tracking_error_mm
  rows:
    "FMU (cosim)": {}
    "symbolic (cosim)": {components.controller.fmu: null, components.controller.block: path_controller, components.controller.level: smc_hyper}
    "symbolic (compiled)": {components.controller.fmu: null, components.controller.block: path_controller, components.controller.level: smc_hyper, experiment.mode: compiled}
expectations:
  - {metric: tracking_error_mm, min: -50.0, max: 50.0, note: "errors at the mm scale (issue 5)"}
plots:
  - name: fmu_path
    kind: path
    title: "Path with the controller FMU and the symbolic controller"
    x: vehicle.x
    y: [vehicle.y]
    path: path  # the reference circle, R from the path component
    zoom:
      - {name: A, xlim: [0.0, 1.5], ylim: [-0.12, 0.3]}
      - {name: B, xlim: [2.9, 3.1], ylim: [2.5, 3.5]}
  - {name: fmu_error, title: "Signed distance to the path (positive outside)", y: [path.error]}
  - {name: fmu_yaw_rate, title: "Yaw-rate command", y: [controller.yaw_rate_cmd]}
  - {name: fmu_surfaces, title: "Sliding surfaces", y: [controller.s1, controller.s2, controller.s]}
notes:
  - "Stop time 15 s (not 25 s as tagv_circle.yaml), kept from when the co-simulation master stepped every component from Python; both co-simulated rows now run in the native C loop (the FMU and the symbolic blocks in-process, a fraction of a second each)."
  - "Master: Jacobi, so that the compiled row (whose step function has the Jacobi semantics) is the same computation; under Gauss-Seidel the FMU and the symbolic rows still agree with each other, and differ from the compiled row by the coupling of one communication step (0.8 mm after 3 s)."
  - "The FMU path is relative to this file; if build/controller.fmu is missing, 'smcosim check' and 'run' stop with exit code 2 naming the path. Export it with the command at the top of this file."
