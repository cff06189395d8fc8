# Beyond the thesis: the TAGV loop of tagv_circle.yaml tracking a lane change on a straight road.
extends: tagv_circle.yaml
name: tagv_lane_change
description: >
  The closed loop of tagv_circle.yaml (vision fixes 0.5 s late, cubic recovery paths, hyper SMC,
  PI speed loops, 2 % outer-track slip) on a straight path along +x with a 1.5 m lane change to
  the left between x = 5 m and x = 15 m (cosine blend, peak curvature w pi^2 / (2 L^2) =
  0.074 1/m), starting 0.1 m right of the path.
thesis: "not in the thesis (Chapter 6 loop on a new path)"
components:
  path:
    block: reference_path
    level: lane_change
    options: {width: 1.5, start: 5.0, length: 10.0, end: 30.0}
experiment:
  stop: 30.0
record: [vehicle.x, vehicle.y, vehicle.theta, path.error, path.path.curvature, controller.yaw_rate_cmd,
         controller.s, planner.curvature, loop_R.v, loop_L.v]
metrics:
  - {name: path_iae, kind: iae, signal: path.error}
  - {name: path_rms_after_5s, kind: rms, signal: path.error, start: 5.0}
  - {name: max_path_error, kind: max_abs, signal: path.error}
  - {name: final_lateral_offset, kind: final_mean, signal: path.error, window: 3.0}
  - {name: chattering, kind: chattering, signal: controller.yaw_rate_cmd}
expectations:
  - {metric: max_path_error, max: 0.2, note: "stays within 0.2 m of the lane (0.1 m start offset)"}
  - {metric: final_lateral_offset, min: -0.05, max: 0.05, note: "back on the new lane"}
plots:
  - name: lane_change_path
    kind: path
    title: "TAGV path through a 1.5 m lane change"
    x: vehicle.x
    y: [vehicle.y]
    path: path
  - {name: lane_change_error, title: "Signed distance to the path (positive right)", y: [path.error]}
  - {name: lane_change_curvature, title: "Path curvature (feed-forward) and planned curvature",
     y: [path.path.curvature, planner.curvature]}
notes:
  - "path.curvature is the curvature of the reference path at the vehicle's projection (the feed-forward of (6.5) for a law that tracks the path directly); the loop here follows the planner's recovery cubic, whose curvature (planner.curvature) the controller uses."
