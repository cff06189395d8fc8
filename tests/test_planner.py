"""Cubic recovery path (6.1) with the corrected 4x4 system, curvature (6.5), planner block."""
from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from models import planner
from models.simulate import simulate

coordinate = st.floats(-5.0, 5.0)
heading = st.floats(-1.3, 1.3)


def boundary_matrix(x0: float, x2: float) -> np.ndarray:
    """The corrected 4x4 system of (6.2): value and slope rows at both ends."""
    return np.array([[x0**3, x0**2, x0, 1.0], [3 * x0**2, 2 * x0, 1.0, 0.0],
                     [x2**3, x2**2, x2, 1.0], [3 * x2**2, 2 * x2, 1.0, 0.0]])


@settings(max_examples=200, deadline=None)
@given(coordinate, coordinate, heading, st.floats(0.2, 4.0), st.booleans(), coordinate, heading)
def test_cubic_meets_both_poses_and_slopes(x0, y0, theta1, span, backwards, y2, theta2):
    x2 = x0 - span if backwards else x0 + span
    a = planner.cubic_coefficients(x0, y0, theta1, x2, y2, theta2)
    scale = 1 + abs(x0) ** 3 + abs(x2) ** 3
    assert planner.cubic_value(a, x0) == pytest.approx(y0, abs=1e-11 * scale)
    assert planner.cubic_value(a, x2) == pytest.approx(y2, abs=1e-11 * scale)
    assert planner.cubic_slope(a, x0) == pytest.approx(math.tan(theta1), abs=1e-11 * scale)
    assert planner.cubic_slope(a, x2) == pytest.approx(math.tan(theta2), abs=1e-11 * scale)
    solved = np.linalg.solve(boundary_matrix(x0, x2),
                             [y0, math.tan(theta1), y2, math.tan(theta2)])
    np.testing.assert_allclose(a, solved, rtol=1e-8, atol=1e-9 * scale)


def test_cubic_coefficients_are_symbolic_too():
    syms = ca.SX.sym("pose", 6)
    coefficients = planner.cubic_coefficients(*ca.vertsplit(syms))
    fun = ca.Function("cubic", [syms], [ca.vertcat(*coefficients)])
    args = [0.3, -0.2, 0.4, 1.7, 0.5, -0.6]
    np.testing.assert_allclose(np.array(fun(args)).ravel(), planner.cubic_coefficients(*args),
                               rtol=1e-13)


def test_same_abscissa_is_rejected():
    with pytest.raises(planner.DegeneratePathError, match="x2 = 1.5 equals"):
        planner.cubic_coefficients(1.5, 0.0, 0.0, 1.5, 1.0, 0.0)


def test_curvature_matches_heading_change_per_arc_length():
    """1/rho of (6.5) = d(heading)/d(arc length), both from the sampled points of the curve."""
    a = planner.cubic_coefficients(0.0, 0.0, 0.2, 2.0, 0.8, -0.9)
    x = np.linspace(-0.5, 2.5, 30001)
    y = planner.cubic_value(a, x)
    dx, dy = np.diff(x), np.diff(y)
    heading_mid = np.unwrap(np.arctan2(dy, dx))
    arc_mid = np.cumsum(np.hypot(dx, dy)) - np.hypot(dx, dy) / 2
    numeric = np.diff(heading_mid) / np.diff(arc_mid)  # at the interior points x[1:-1]
    exact = planner.curvature(planner.cubic_slope(a, x[1:-1]),
                              planner.cubic_second_derivative(a, x[1:-1]))
    np.testing.assert_allclose(numeric, exact, atol=1e-6)
    assert exact.max() > 0.5 and exact.min() < -0.5  # the test covers both turn directions


def evaluate(block, plan_inputs, inputs, **parameters):
    """Plan with ``plan_inputs`` (update), then the outputs for ``inputs``; by name."""
    p = block.parameter_vector(parameters)
    F, g = block.functions["update"], block.functions["output"]
    z = F(0.0, [], block.discrete_start_vector(), block.input_vector(plan_inputs), p)
    y = g(0.0, [], z, block.input_vector(plan_inputs | inputs), p)
    return dict(zip(block.names("outputs"), np.array(y).ravel()))


POSE = {"estimate.x": 1.0, "estimate.y": 2.0, "estimate.theta": math.pi / 2 + 2 * math.pi}


def test_error_signs_against_a_straight_plan():
    """A plan straight ahead (goal 1 m ahead, same heading) is the vehicle's x axis."""
    block = planner.cubic()
    plan = POSE | {"goal.x": 1.0, "goal.y": 3.0, "goal.theta": math.pi / 2}
    right_of_path = {"estimate.x": 1.1, "estimate.y": 2.3}  # world +x is the vehicle's right
    out = evaluate(block, plan, right_of_path)
    assert out["e_p"] == pytest.approx(0.1)  # the path is to the left: positive
    assert out["curvature"] == pytest.approx(0.0)
    turned_right = {"estimate.theta": POSE["estimate.theta"] - 0.2}
    assert evaluate(block, plan, turned_right)["e_theta"] == pytest.approx(0.2)
    at_plan = evaluate(block, plan, {})
    assert (at_plan["e_p"], at_plan["e_theta"]) == pytest.approx((0.0, 0.0))


def test_goal_to_the_left_bends_the_path_left():
    block = planner.cubic()
    # goal 1 m ahead and 0.2 m to the left of a vehicle facing +y: world (0.8, 3)
    out = evaluate(block, POSE | {"goal.x": 0.8, "goal.y": 3.0, "goal.theta": math.pi / 2},
                   {"estimate.y": 2.5})
    a = planner.cubic_coefficients(0.0, 0.0, 0.0, 1.0, 0.2, 0.0)
    assert out["e_p"] == pytest.approx(planner.cubic_value(a, 0.5))  # = 0.1 by symmetry
    assert out["e_p"] == pytest.approx(0.1)
    assert out["e_theta"] == pytest.approx(math.atan(planner.cubic_slope(a, 0.5)))
    at_start = evaluate(block, POSE | {"goal.x": 0.8, "goal.y": 3.0,
                                       "goal.theta": math.pi / 2}, {})
    assert at_start["curvature"] == pytest.approx(2 * a[1]) and a[1] > 0  # f'(0) = 0


def test_goal_behind_is_guarded():
    """Goal 1 m behind, facing right: planned at 0.5 m ahead with the heading clipped to -1."""
    block = planner.cubic()
    p = block.parameter_vector({"min_goal_distance": 0.5, "max_goal_heading": 1.0})
    plan = POSE | {"goal.x": 1.0, "goal.y": 1.0, "goal.theta": 0.0}
    z = block.functions["update"](0.0, [], block.discrete_start_vector(),
                                  block.input_vector(plan), p)
    coefficients = np.array(z).ravel()[block.index("discrete_states", "plan.a0"):]
    np.testing.assert_allclose(coefficients,
                               planner.cubic_coefficients(0.0, 0.0, 0.0, 0.5, 0.0, -1.0),
                               atol=1e-12)


def trajectory(t):
    """An analytic estimate moving along y = 0.3 sin(x) at dx/dt = 0.8, rotated by 0.5 rad."""
    c, s = math.cos(0.5), math.sin(0.5)
    x_path, y_path = 0.8 * t, 0.3 * ca.sin(0.8 * t)
    dy_path = 0.3 * 0.8 * ca.cos(0.8 * t)
    ddy_path = -0.3 * 0.64 * ca.sin(0.8 * t)
    speed = ca.sqrt(0.64 + dy_path**2)
    return {"estimate.x": c * x_path - s * y_path, "estimate.y": s * x_path + c * y_path,
            "estimate.theta": 0.5 + ca.atan2(dy_path, 0.8), "estimate.V": speed,
            "estimate.yaw_rate": 0.8 * ddy_path / speed**2}


def goal_stream(t):
    """A goal that jumps around so that every frame plans a different cubic."""
    return {"goal.x": 1.5 + 0.8 * t + 0.3 * ca.sin(7 * t), "goal.y": 0.9 + 0.3 * ca.cos(5 * t),
            "goal.theta": 0.5 + 0.4 * ca.sin(3 * t)}


def run_planner(stop=1.0, step=0.001):
    inputs = {name: (lambda t, n=name: trajectory(t)[n]) for name in trajectory(0.0)}
    inputs |= {name: (lambda t, n=name: goal_stream(t)[n]) for name in goal_stream(0.0)}
    return simulate(planner.cubic(), stop, step, inputs=inputs)


def test_replans_only_at_frame_instants():
    res = run_planner(stop=0.5, step=0.01)
    states = np.column_stack([res[n] for n in planner.cubic().names("discrete_states")])
    frame = np.floor(res.time / 0.1 + 1e-9).astype(int)
    for k in range(6):
        rows = states[frame == k]
        np.testing.assert_array_equal(rows, np.repeat(rows[:1], len(rows), axis=0))
        # the frozen cubic joins the estimate at t_k to the goal at t_k (vehicle frame)
        tk = 0.1 * k
        est, goal = trajectory(tk), goal_stream(tk)
        theta = float(est["estimate.theta"])
        dx = float(goal["goal.x"] - est["estimate.x"])
        dy = float(goal["goal.y"] - est["estimate.y"])
        expected = planner.cubic_coefficients(
            0.0, 0.0, 0.0, math.cos(theta) * dx + math.sin(theta) * dy,
            -math.sin(theta) * dx + math.cos(theta) * dy, float(goal["goal.theta"]) - theta)
        np.testing.assert_allclose(rows[0, 3:], expected, rtol=1e-12, atol=1e-12)
    assert len({tuple(states[frame == k][0]) for k in range(6)}) == 6


def test_error_rates_match_finite_differences():
    res = run_planner(stop=1.0, step=0.001)
    frame = np.floor(res.time / 0.1 + 1e-9).astype(int)
    inner = np.flatnonzero(frame[:-2] == frame[2:]) + 1  # central differences within a frame
    dt = 0.002
    for error, rate in (("e_p", "e_p_dot"), ("e_theta", "e_theta_dot")):
        numeric = (res[error][inner + 1] - res[error][inner - 1]) / dt
        np.testing.assert_allclose(numeric, res[rate][inner], atol=2e-5)
        assert np.abs(res[rate]).max() > 0.05  # the rates are not trivially zero
