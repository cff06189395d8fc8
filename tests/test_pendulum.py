"""The cart pendulum (Appendix C, Table 5.1): equations, linearisation, energy conservation."""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from models import registry
from models.simulate import simulate

M, m, l, g = 2.0, 0.1, 0.5, 9.81  # Table 5.1


@pytest.fixture(scope="module")
def levels():
    return {lvl: registry.create("cart_pendulum", lvl) for lvl in ("nonlinear", "linear")}


def state_matrices(block):
    """(A, B) of the block's ODE at the upright rest state, from CasADi's symbolic Jacobians."""
    linearise = ca.Function("linearise", [block.x, block.u, block.p],
                      [ca.jacobian(block.ode, block.x), ca.jacobian(block.ode, block.u)])
    A, B = linearise(np.zeros(4), 0.0, block.parameter_vector())
    return np.array(A), np.array(B)


def test_open_loop_poles_of_the_linear_level(levels):
    A, _ = state_matrices(levels["linear"])
    poles = np.sort_complex(np.linalg.eigvals(A))
    unstable = np.sqrt((M + m) * g / (M * l))
    assert unstable == pytest.approx(4.539, abs=5e-4)
    np.testing.assert_allclose(poles.real, [-unstable, 0.0, 0.0, unstable], atol=1e-9)
    np.testing.assert_allclose(poles.imag, 0.0, atol=1e-9)


def test_nonlinear_level_linearises_to_the_linear_level(levels):
    A_nl, B_nl = state_matrices(levels["nonlinear"])
    A_l, B_l = state_matrices(levels["linear"])
    np.testing.assert_allclose(A_nl, A_l, atol=1e-12)
    np.testing.assert_allclose(B_nl, B_l, atol=1e-12)
    # (C.10), (C.11): the input enters x'' with 1/M and theta'' with -1/(M l)
    np.testing.assert_allclose(B_l.ravel(), [0, 1 / M, 0, -1 / (M * l)], atol=1e-12)


def test_nonlinear_accelerations_solve_c4_and_c7(levels):
    """The closed-form accelerations satisfy (C.4) and (C.7) solved numerically as a 2x2 system."""
    blk = levels["nonlinear"]
    f = blk.functions["ode"]
    p = blk.parameter_vector()
    rng = np.random.default_rng(1)
    for _ in range(20):
        x, v, th, w = rng.uniform(-3, 3, 4)
        u = rng.uniform(-50, 50)
        mass = np.array([[M + m, m * l * np.cos(th)], [np.cos(th), l]])
        rhs = np.array([u + m * l * np.sin(th) * w**2, g * np.sin(th)])
        x_dd, th_dd = np.linalg.solve(mass, rhs)
        dx = np.array(f(0.0, [x, v, th, w], [], [u], p)).ravel()
        np.testing.assert_allclose(dx, [v, x_dd, w, th_dd], rtol=1e-12, atol=1e-12)


def test_levels_agree_for_small_angles_and_differ_for_large(levels):
    def theta(level, theta0):
        res = simulate(levels[level], 0.6, 0.01, start={"pendulum_angle": theta0})
        return res["theta"]

    small = theta("nonlinear", 0.005), theta("linear", 0.005)
    assert np.max(np.abs(small[0] - small[1])) < 1e-3 * np.max(np.abs(small[1]))
    large = theta("nonlinear", 0.4), theta("linear", 0.4)
    assert np.max(np.abs(large[0] - large[1])) > 0.3 * 0.4


@pytest.mark.parametrize("level, theta0", [("nonlinear", 0.3), ("linear", 0.001)])
def test_uncontrolled_pendulum_conserves_energy(levels, level, theta0):
    """Free motion over 5 s (the nonlinear pendulum falls and swings through the bottom)."""
    blk = levels[level]
    res = simulate(blk, 5.0 if level == "nonlinear" else 1.0, 0.01,
                   start={"pendulum_angle": theta0, "cart_speed": 0.2})
    energy = res["energy"]
    if level == "nonlinear":
        assert np.min(np.cos(res["theta"])) < -0.9  # it really swung down
    assert np.max(np.abs(energy - energy[0])) < 1e-6 * m * g * l


def test_force_power_balances_the_energy(levels):
    """dE/dt = u x_dot: the energy change equals the work of the force on the cart."""
    res = simulate(levels["nonlinear"], 2.0, 0.001, inputs={"force": lambda t: 3 * ca.sin(4 * t)},
                   start={"pendulum_angle": 0.2})
    power = res["force"] * res["x_dot"]
    work = np.concatenate([[0.0], np.cumsum(0.5 * (power[1:] + power[:-1]) * np.diff(res.time))])
    assert np.max(np.abs(res["energy"] - res["energy"][0])) > 0.1  # the force did work
    np.testing.assert_allclose(res["energy"] - res["energy"][0], work, atol=1e-4)
