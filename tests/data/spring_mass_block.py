"""A user block for the design tests: m q'' + c q' + k q = f (a spring-mass the thesis never
saw), loaded as a file library by the scenarios of tests/test_design_workflow.py, so it never
enters the registry as a built-in block."""
from models import Block, BlockBuilder, register

M, C, K, F_MAX = 2.0, 4.0, 3.0, 20.0  # kg, N.s/m, N/m, N: mass, damping, stiffness, force limit


@register("test_spring_mass", "linear")
def spring_mass() -> Block:  # a user-defined block, unknown to models.design
    b = BlockBuilder("test_spring_mass", "linear", "m q'' + c q' + k q = f")
    m = b.parameter("m", "kg", M, "mass")
    c = b.parameter("c", "N.s/m", C, "viscous damping")
    k = b.parameter("k", "N/m", K, "spring stiffness")
    f_max = b.parameter("f_max", "N", F_MAX, "actuator force limit")
    f = b.input("f", "N", 0.0, "force")
    q = b.state("q", "m", 1.0, "position")
    v = b.state("v", "m/s", 0.0, "speed")
    b.der(q, v)
    b.der(v, (f - c * v - k * q) / m)
    b.output("y", "m", q, "position")
    b.output("y_dot", "m/s", v, "speed")
    b.output("f_limit", "N", f_max, "the force limit")
    return b.build()
