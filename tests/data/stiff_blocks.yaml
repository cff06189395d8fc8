# Linear blocks with known eigenvalues for the explicit-step stability checks
# (tests/test_numerical_stability.py): a decay x' = -k x (eigenvalue -k) and an undamped
# oscillator q'' = -w^2 q (eigenvalues +-j w).
blocks:
  stiff_decay:
    parameters:
      k: {unit: 1/s, value: 100.0, min: 0}
    states: {x: {unit: m, start: 1.0}}
    outputs: {y: {unit: m}}
    equations:
      der(x): -k*x
      y: x
  stiff_oscillator:
    parameters:
      w: {unit: 1/s, value: 10.0, min: 0}
    states: {q: {unit: m, start: 1.0}, v: {unit: m/s, start: 0.0}}
    outputs: {pos: {unit: m}, vel: {unit: m/s}}
    equations:
      der(q): v
      der(v): -w**2*q
      pos: q
      vel: v
