# Blocks whose outputs are computable by hand, for the interface-timing table
# (tests/test_interface_timing.py, README "Interface timing"): the consumer of each connection
# kind is an integrator, tau x' = u with u held over each communication step (RK4 is exact
# there: x(t_k+1) = x(t_k) + h u_k / tau), so its state tells which sample it saw.
blocks:
  timing_integrator:
    description: "tau x' = u; y = x, y_ft = x + u (fed through)"
    parameters:
      tau: {unit: s, value: 1.0, min: 0, description: integration time constant}
    inputs:
      u: {unit: "1", start: 0, description: integrated input}
    states:
      x: {unit: "1", start: 0, description: integral of u / tau}
    outputs:
      y: {unit: "1", description: the integral}
      y_ft: {unit: "1", description: the integral plus the input (direct feedthrough)}
    equations:
      der(x): u/tau
      y: x
      y_ft: x + u
  timing_sum:
    description: "y = a + b (static)"
    inputs:
      a: {unit: "1", start: 0, description: first term}
      b: {unit: "1", start: 0, description: second term}
    outputs:
      y: {unit: "1", description: the sum}
    equations:
      y: a + b
  timing_sampler:
    description: "y = u sampled every T_s and held (no continuous state)"
    parameters:
      T_s: {unit: s, value: 0.2, min: 0, description: sample period}
    inputs:
      u: {unit: "1", start: 0, description: sampled signal}
    outputs:
      y: {unit: "1", description: the latest sample}
    sampled:
      period: T_s
      states:
        z: {unit: "1", start: 0, description: the held sample}
      update:
        z: u
    equations:
      y: z
