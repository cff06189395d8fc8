# Table 6.2: hyper SMC vs P at R = 2/3/4 m (V = 0.8 m/s) and V = 1.3 m/s (R = 3 m), 4 % slip.
extends: tagv_circle.yaml
name: tagv_table_6_2
description: >
  Operating-condition study of Table 6.2: hyper-surface SMC (2, 20; eta = 5) and the proportional
  controller (k1 = k2 = 5) with 4 % outer-track slip at radii 2 m, 3 m and 4 m (0.8 m/s) and at 1.3 m/s on
  the 3 m circle.
thesis: "Table 6.2, Figs 6.27-6.35"
components:
  vehicle:
    start: {slip_R: 0.04}
matrix:
  metric: tracking_error_mm
  rows:
    "Hyper SMC": {components.controller.level: smc_hyper}
    "P-controller": {components.controller.level: p, components.controller.parameters: {V: 0.8, k1: 5.0, k2: 5.0}}
  columns:
    "V=0.8 R=2": {components.path.parameters.R: 2.0}
    "V=0.8 R=3": {}
    "V=0.8 R=4": {components.path.parameters.R: 4.0}
    "V=1.3 R=3": {components.controller.parameters.V: 1.3, components.path.parameters.lookahead: 1.21, components.loop_R.parameters.v_max: 30.0, components.loop_L.parameters.v_max: 30.0, components.motor_R.parameters.v_max: 30.0, components.motor_L.parameters.v_max: 30.0}
  thesis:
    "Hyper SMC": {"V=0.8 R=2": 5.0, "V=0.8 R=3": 4.0, "V=0.8 R=4": 3.0, "V=1.3 R=3": 18.5}
    "P-controller": {"V=0.8 R=2": 14.0, "V=0.8 R=3": -9.0, "V=0.8 R=4": -11.0, "V=1.3 R=3": 34.0}
notes:
  - "The look-ahead distance keeps the thesis's 0.93 s 'minimum time to execute the recovery path' (6.6): 0.75 m at 0.8 m/s, 1.21 m at 1.3 m/s. With the 0.75 m of 0.8 m/s, at 1.3 m/s the vehicle covers 0.65 m during the 0.5 s vision delay, the delivered target is only ~0.1 m ahead and the loop goes unstable - the 'control system time delay' case of 6.2."
  - "At 1.3 m/s the outer track needs about 446 rad/s at the motor and 0.64 N m: about 25.6 V, more than the 24 V battery. The V = 1.3 column therefore uses the top of the Table 4.1 rated voltage range, 30 V, for the speed loops and motors; with 24 V the outer speed loop saturates and the vehicle cannot hold the circle (the design check flags it)."
  - "The thesis explains the sign swing of the P controller (inside at 3-4 m, outside at 2 m and at 1.3 m/s) by the larger centrifugal slip at small radius and high speed; with slip imposed as a fixed 4 % here, any change with radius and speed comes from the loop itself (delay, look-ahead, gains), which is what this study isolates. Use vehicle level skid_dynamic to let slip follow the centrifugal load."
