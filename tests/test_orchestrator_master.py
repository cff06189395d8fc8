"""The master: two-rate timing (hold and delay sample by sample), convergence of Gauss-Seidel and
Jacobi to the fused monolithic reference at first order, algebraic loops, level swaps.

Expectations are independent: the exact zero-order-hold response of a first-order lag, the
controller's own law applied to the delayed samples, the matrix exponential of a linear system
(for the fused reference itself), the algebraic fixed point, and the DC motor's analytic steady
speed K_m * V.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm

from models.block import BlockBuilder
from models.errors import InputError
from models.motor import gain_constant
from orchestrator.stepping.loops import AlgebraicLoopError
from orchestrator.system import System

TAU = 0.2  # s, plant time constant


def lag_plant():
    """tau dx/dt = u - x, y = x."""
    b = BlockBuilder("test_lag", "rk", "first-order lag")
    x = b.state("x", "m", 0.0, "lag state")
    u = b.input("u", "m", 0.0, "input")
    tau = b.parameter("tau", "s", TAU, "time constant")
    b.der(x, (u - x) / tau)
    b.output("y", "m", x, "output")
    return b.build()


def sampled_controller():
    """u_k = k (r - y_meas(t_k)), held between samples every T_s."""
    b = BlockBuilder("test_ctrl", "p", "sampled P controller")
    z = b.discrete_state("z", "m", 0.0, "held command")
    y = b.input("y_meas", "m", 0.0, "measurement")
    k = b.parameter("k", "1", 0.8, "gain")
    r = b.parameter("r", "m", 1.0, "set-point")
    ts = b.parameter("T_s", "s", 0.01, "sample period")
    b.sampled(ts)
    b.update(z, k * (r - y))
    b.output("u", "m", z, "command")
    return b.build()


def two_rate_system() -> System:
    s = System("two_rate")
    s.add_block("plant", lag_plant(), step=1e-3, substeps=2)
    s.add_block("ctrl", sampled_controller())  # step = its sample period, 10 ms
    s.connect("plant.y", "ctrl.y_meas", delay=0.5)
    s.connect("ctrl.u", "plant.u")
    return s


@pytest.mark.parametrize("algorithm", ["gauss_seidel", "jacobi"])
def test_two_rate_hold_and_delay_sample_by_sample(algorithm):
    r = two_rate_system().run(2.0, record_interval=1e-3, algorithm=algorithm, progress=False)
    n = len(r.time)
    assert n == 2001
    u, y_meas, y, plant_u = r["ctrl.u"], r["ctrl.y_meas"], r["plant.y"], r["plant.u"]
    for k in range(0, n - 1, 10):  # the command is held over each 10 ms sample interval
        assert np.all(u[k:k + 10] == u[k])
        assert np.all(y_meas[k:k + 10] == y_meas[k])
    for k in range(0, n, 10):  # the sensor sample at t_k is the plant output at t_k - 0.5 s
        expected = y[k - 500] if k >= 500 else 0.0  # before it arrives: the input's start
        assert y_meas[k] == expected
        assert u[k] == pytest.approx(0.8 * (1.0 - y_meas[k]), abs=1e-15)
    np.testing.assert_array_equal(plant_u, u)  # the fast receiver samples the held command
    decay = np.exp(-1e-3 / TAU)  # exact zero-order-hold step of the lag
    np.testing.assert_allclose(y[1:], u[:-1] + (y[:-1] - u[:-1]) * decay, atol=1e-11)
    assert np.any(np.diff(u[::10]) != 0)  # the loop does move


def test_two_rate_runs_are_the_same_with_both_algorithms():
    a = two_rate_system().run(1.0, algorithm="gauss_seidel", progress=False)
    b = two_rate_system().run(1.0, algorithm="jacobi", progress=False)
    np.testing.assert_array_equal(a["plant.y"], b["plant.y"])


def linear_block(name: str, pole: float, x0: float, feedthrough: float = 0.0):
    """dx/dt = -pole x + u, y = x + feedthrough * u."""
    b = BlockBuilder(name, "linear", "first-order linear block")
    x = b.state("x", "1", x0, "state")
    u = b.input("u", "1", 0.0, "input")
    b.der(x, (-pole * x + u) / b.constant("second", "s", 1.0, "the unit of 1/pole"))
    b.output("y", "1", x + feedthrough * u, "output")
    return b.build()


def coupled(h: float | None = None, solver: str = "cvodes") -> System:
    """x_a' = -x_a - x_b, x_b' = -2 x_b + x_a; x_a(0) = 1."""
    s = System("coupled")
    s.add_block("a", linear_block("a", 1.0, 1.0), step=h, solver=solver)
    s.add_block("b", linear_block("b", 2.0, 0.0), step=h, solver=solver)
    s.connect("b.y", "a.u", scale=-1.0)
    s.connect("a.y", "b.u")
    return s


def test_fused_reference_matches_the_matrix_exponential():
    fused = coupled().fuse()
    ref = fused.simulate(2.0, 0.1)
    A = np.array([[-1.0, -1.0], [1.0, -2.0]])
    exact = np.array([expm(A * t) @ [1.0, 0.0] for t in ref.time])
    np.testing.assert_allclose(ref["a.y"], exact[:, 0], atol=1e-8)
    np.testing.assert_allclose(ref["b.y"], exact[:, 1], atol=1e-8)
    a, b, c, d = fused.linearize(outputs=["a.y"])
    np.testing.assert_allclose(a, A)
    assert b.shape == (2, 0) and c.tolist() == [[1.0, 0.0]]


@pytest.mark.parametrize("algorithm", ["gauss_seidel", "jacobi"])
def test_cosimulation_converges_to_the_fused_reference_at_first_order(algorithm):
    ref = coupled().fuse().simulate(2.0, 0.04)
    errors = []
    for h in (0.04, 0.02, 0.01):
        r = coupled(h).run(2.0, record_interval=0.04, algorithm=algorithm, progress=False)
        errors.append(max(np.max(np.abs(r[s] - ref[s])) for s in ("a.y", "b.y")))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert errors[0] > errors[1] > errors[2]
    assert np.all((orders > 0.85) & (orders < 1.15)), (errors, orders)


def loop_system(can_rollback: bool = True) -> System:
    """y_a = x_a + 0.5 u_a, u_b = y_a, y_b = -0.8 u_b, u_a = y_b: y_a = x_a / 1.4."""
    s = System("loop")
    s.add_block("a", linear_block("a", 1.0, 1.0, feedthrough=0.5), step=0.01)
    gain = BlockBuilder("gain", "static", "y = -0.8 u")
    u = gain.input("u", "1", 0.0, "input")
    gain.output("y", "1", -0.8 * u, "output")
    s.add_block("b", gain.build(), step=0.01, can_rollback=can_rollback)
    s.connect("a.y", "b.u")
    s.connect("b.y", "a.u")
    return s


@pytest.mark.parametrize("solver", ["fixed_point", "newton"])
def test_algebraic_loop_is_iterated(solver):
    r = loop_system().run(1.0, loop_solver=solver, progress=False)
    # consistent at every instant: u_a = y_b = -0.8 y_a (no lagged value)
    np.testing.assert_allclose(r["a.u"], -0.8 * r["a.y"], rtol=1e-9)
    # so x = y_a / 1.4 follows the exact ZOH recursion of dx/dt = -x + u_a, u_a = -0.8 x / 1.4
    x = 1.4 * r["a.y"]
    h = 0.01
    step = np.exp(-h) + (1.0 - np.exp(-h)) * (-0.8 / 1.4)
    np.testing.assert_allclose(x[1:], step * x[:-1], rtol=1e-8)
    assert x[0] == pytest.approx(1.0)


def test_algebraic_loop_without_iteration_or_rollback_is_reported():
    with pytest.raises(AlgebraicLoopError) as err:
        loop_system().run(1.0, loop_solver=None, progress=False)
    assert set(err.value.variables) == {"a.y", "b.u", "b.y", "a.u"}
    assert isinstance(err.value, InputError)
    with pytest.raises(AlgebraicLoopError, match=r"\['b'\] cannot save and restore"):
        loop_system(can_rollback=False).run(1.0, progress=False)
    with pytest.raises(AlgebraicLoopError, match="cannot be fused"):
        loop_system().fuse()


def test_a_delay_breaks_the_loop():
    s = System("loop")
    s.add_block("a", linear_block("a", 1.0, 1.0, feedthrough=0.5), step=0.01)
    s.add_block("b", linear_block("b", 1.0, 0.0, feedthrough=1.0), step=0.01)
    s.connect("a.y", "b.u", delay=0.01)
    s.connect("b.y", "a.u")
    r = s.run(0.5, loop_solver=None, progress=False)
    np.testing.assert_array_equal(r["b.u"][1:], r["a.y"][:-1])


def motor_system(motor_level: str) -> System:
    """A DC motor at 12 V driving a viscous load; the level is the only argument."""
    s = System("swap")
    s.add_block("motor", "dc_motor", level=motor_level, step=1e-3, substeps=4,
                start={"pin.v": 12.0})
    load = BlockBuilder("load", "viscous", "tau = c w")
    w = load.input("flange.w", "rad/s", 0.0, "speed")
    c = load.parameter("c", "N.m.s/rad", 0.005, "viscous coefficient")
    load.output("flange.tau", "N.m", c * w, "torque")
    load.connector("flange", "rotational", w="flange.w", tau="flange.tau")
    s.add_block("load", load.build(), step=1e-3)
    s.connect("motor.flange", "load.flange")
    return s


def test_swapping_the_motor_level_changes_one_argument_and_nothing_else():
    first, arm = motor_system("first_order"), motor_system("armature")
    d1, d2 = first.describe(), arm.describe()
    assert d1["components"][0].pop("level") == "first_order"
    assert d2["components"][0].pop("level") == "armature"
    assert d1 == d2
    p = first.parameters_of("motor")
    # steady state of both levels: w = K_T V / (R_a (b + c) + K_T K_b)
    w_ss = gain_constant(p["R_a"], p["b"] + 0.005, p["K_T"], p["K_b"]) * 12.0
    for system in (first, arm):
        r = system.run(0.3, record_interval=0.01, progress=False)
        assert r["motor.flange.w"][-1] == pytest.approx(w_ss, rel=1e-4)
        assert r["load.flange.tau"][-1] == pytest.approx(0.005 * w_ss, rel=1e-4)
