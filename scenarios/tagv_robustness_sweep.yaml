# Beyond the thesis: robustness of the hyper SMC over slip x radius x speed (base of a sweep).
#
# Run the sweep (18 points, one table; resumable, parallel):
#     smcosim sweep scenarios/tagv_robustness_sweep.yaml \
#         --grid components.vehicle.start.slip_R=0,0.02,0.04 \
#         --grid components.path.parameters.R=2,3,4 \
#         --grid components.controller.parameters.V=0.8,1.3 \
#         --workers 2 -o results/tagv_robustness_sweep
# or random operating points:
#     smcosim sweep scenarios/tagv_robustness_sweep.yaml \
#         --random components.vehicle.start.slip_R='uniform(0,0.05)' \
#         --random components.path.parameters.R='uniform(2,5)' --samples 20
# A single point runs as usual: smcosim run scenarios/tagv_robustness_sweep.yaml
extends: tagv_circle.yaml
name: tagv_robustness_sweep
description: >
  The full TAGV loop of tagv_circle.yaml (hyper SMC 2/20, eta 5, phi = 0.1, 0.5 s vision delay,
  slip_kinematic vehicle) as the base point of a sweep over the operating conditions the thesis
  studies one at a time in Tables 6.1 and 6.2: outer-track slip (components.vehicle.start.slip_R),
  circle radius (components.path.parameters.R) and speed (components.controller.parameters.V).
  Every metric is written so that one key changes one condition: the tracking error is the mean
  of path.error (the reference path block's signed distance to its own circle, positive outside)
  over the last 8 s, so it follows the radius without touching the metric.
thesis: "beyond the thesis (PRODUCT.md 4): robustness sweep over slip x radius x speed (Tables 6.1, 6.2 combined)"
metrics:
  - {name: tracking_error_m, kind: final_mean, signal: path.error, window: 8.0}
  - {name: peak_error_m, kind: max_abs, signal: path.error}
  - {name: convergence_time, kind: convergence_time, signal: path.error, tolerance: 0.03}
  - {name: chattering, kind: chattering, signal: controller.yaw_rate_cmd}
  - {name: max_voltage, kind: max_abs, signal: loop_R.v, window: 8.0}
  - {name: turning_radius, kind: fitted_radius, signal: vehicle.x, signal_y: vehicle.y, window: 8.0}
expectations:
  - {metric: tracking_error_m, min: -0.05, max: 0.05, note: "errors at the mm scale (issue 5)"}
plots:
  - {name: sweep_error, title: "Signed distance to the path (positive outside)", y: [path.error]}
  - {name: sweep_yaw_rate, title: "Yaw-rate command", y: [controller.yaw_rate_cmd]}
notes:
  - "Metrics are in m (not mm) because final_mean of path.error (its mean over the last 8 s) is used; it equals tracking_error_mm / 1000 of the other TAGV scenarios (distance from the centre (0, R) minus R) without naming the radius."
  - "The path plot of tagv_circle.yaml is dropped: its circle is drawn for R = 3 m only; the sweep writes its own plots of each metric over the first swept key."
  - "As found: at V = 0.8 m/s the error stays at the mm scale over R = 2-4 m and 0-4 % slip (about +29 mm at 4 %), at V = 1.3 m/s it grows to 0.2-0.36 m outside, because the outer speed loop sits at the 24 V limit (max_voltage = 24): the Table 4.1 motor's back-EMF at the outer track's speed plus the R_a drop of its thrust (kinematic levels' quasi-steady (3.39)) exceed the supply. The sweep shows the drive's speed limit there, not the controller's. (The sweep table has no expectation verdicts; the mm-scale expectation applies when a point is run with smcosim run.)"
