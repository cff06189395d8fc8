# Beyond the thesis: motor fidelity swap in the full TAGV loop, first_order (3.41) vs armature (A.1).
extends: tagv_circle.yaml
name: tagv_motor_swap
description: >
  The full TAGV loop of tagv_circle.yaml (hyper SMC 2/20, phi = 0.1, 2 % outer-track slip, 0.5 s
  vision delay) with the drive motors at two fidelity levels, swapped by one word per motor: the
  first-order motor (L_a = 0, (3.41), current algebraic in voltage and speed) and the armature
  motor (A.1)-(A.4) with L_a = 1 mH (current a state, electrical time constant L_a/R_a = 2.1 ms
  against the mechanical T_m of the loaded drive). Since L_a/R_a is short against every loop time
  scale (speed loop, 0.1 s vision frames), singular perturbation says the path must not change
  noticeably; what changes is the current: the first-order current steps with the voltage at
  every re-plan, the armature current cannot.
thesis: "beyond the thesis (PRODUCT.md 4): motor fidelity swap, (3.41) vs (A.1)-(A.4)"
experiment:
  record_step: 0.001
record: [vehicle.x, vehicle.y, path.error, controller.yaw_rate_cmd, loop_R.v, loop_L.v,
         motor_R.pin.i, motor_L.pin.i, motor_R.flange.w, motor_L.flange.w]
metrics:
  - {name: tracking_error_mm, kind: tracking_error_mm, signal: vehicle.x, signal_y: vehicle.y,
     path: path, window: 8.0}
  - {name: peak_error_m, kind: max_abs, signal: path.error}
  - {name: peak_current_A, kind: max_abs, signal: motor_R.pin.i}
  - {name: steady_peak_current_A, kind: max_abs, signal: motor_R.pin.i, window: 8.0}
  - {name: current_variation_A_per_s, kind: chattering, signal: motor_R.pin.i}
  - {name: electrical_energy_J, kind: energy, signal: loop_R.v, signal_y: motor_R.pin.i}
  - {name: chattering, kind: chattering, signal: controller.yaw_rate_cmd}
matrix:
  metric: tracking_error_mm
  rows:
    "first_order": {components.motor_R.level: first_order, components.motor_L.level: first_order}
    "armature": {components.motor_R.level: armature, components.motor_L.level: armature}
expectations:
  - {metric: tracking_error_mm, min: -50.0, max: 50.0, note: "errors at the mm scale (issue 5)"}
  - {metric: current_variation_A_per_s, case: "armature", less_than: "first_order",
     note: "the inductance smooths the current steps of every re-plan"}
plots:
  - name: swap_path
    kind: path
    title: "Path with the first-order and the armature motor"
    x: vehicle.x
    y: [vehicle.y]
    path: path  # the reference circle, R from the path component
    zoom:
      - {name: A, xlim: [0.0, 1.5], ylim: [-0.12, 0.3]}
      - {name: B, xlim: [2.9, 3.1], ylim: [2.5, 3.5]}
  - {name: swap_error, title: "Signed distance to the path (positive outside)", y: [path.error]}
  - {name: swap_current, title: "Right (outer) armature current (A)", y: [motor_R.pin.i]}
  - {name: swap_voltage, title: "Right armature voltage (V)", y: [loop_R.v]}
notes:
  - "The armature level's L_a = 1 mH is not in the thesis ('very small compared to R_a', 3.4); the swap shows that the thesis's first-order model (3.41) is adequate for the path (the tests hold the tracking errors of the two rows within 0.1 mm of each other) but not for the current waveform."
