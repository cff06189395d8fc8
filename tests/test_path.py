"""Reference path geometry: targets on the arc, signed errors, angle branches."""
from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from models import path


def evaluate(block, pose, **parameters):
    """Outputs of an algebraic block for one pose, by name."""
    y = block.functions["output"](0.0, [], [], block.input_vector(
        {"pose.x": pose[0], "pose.y": pose[1], "pose.theta": pose[2]}),
        block.parameter_vector(parameters))
    return dict(zip(block.names("outputs"), np.array(y).ravel()))


def test_circle_target_is_the_lookahead_arc_ahead_with_its_tangent():
    R, lookahead = 3.0, 1.2
    block = path.circle()
    rng = np.random.default_rng(1)
    for _ in range(50):
        psi = rng.uniform(-math.pi, math.pi)
        outside = rng.uniform(-1.0, 1.0)  # radial offset of the pose from the circle
        rho = R + outside
        pose = (rho * math.sin(psi), R - rho * math.cos(psi), psi + rng.uniform(-0.5, 0.5))
        out = evaluate(block, pose, R=R, lookahead=lookahead)
        # the target is on the circle ...
        assert math.hypot(out["target.x"], out["target.y"] - R) == pytest.approx(R, abs=1e-12)
        # ... at arc length `lookahead` counter-clockwise from the projection (chord check)
        projection = (R * math.sin(psi), R - R * math.cos(psi))
        chord = math.dist(projection, (out["target.x"], out["target.y"]))
        assert chord == pytest.approx(2 * R * math.sin(lookahead / (2 * R)), abs=1e-12)
        dx, dy = out["target.x"] - projection[0], out["target.y"] - projection[1]
        assert math.cos(psi) * dx + math.sin(psi) * dy > 0  # ahead along the tangent
        assert math.cos(psi) * dy - math.sin(psi) * dx > 0  # and to its left: a left turn
        # tangent at the target is perpendicular to the radius there
        radial = (out["target.x"], out["target.y"] - R)
        tangent = (math.cos(out["target.theta"]), math.sin(out["target.theta"]))
        assert np.dot(radial, tangent) == pytest.approx(0.0, abs=1e-12)
        assert out["error"] == pytest.approx(outside, abs=1e-12)


def test_circle_error_sign_and_entry_point():
    block = path.circle()
    out = evaluate(block, (0.0, -0.1, 0.0))  # 0.1 m outside at the entry point
    assert out["error"] == pytest.approx(0.1)
    assert out["path.theta"] == pytest.approx(0.0)
    assert out["target.x"] == pytest.approx(3 * math.sin(1 / 3))
    assert evaluate(block, (0.0, 0.1, 0.0))["error"] == pytest.approx(-0.1)  # inside


def test_heading_outputs_follow_the_unbounded_vehicle_heading():
    """After k full laps the vehicle's theta is 2 pi k larger; the path headings follow it."""
    block = path.circle()
    R = 3.0
    for laps in (0, 1, 3, -2):
        for psi in (-3.1, -1.0, 0.0, 2.0, 3.1, 3.14159):
            pose = (R * math.sin(psi), R - R * math.cos(psi), psi + 2 * math.pi * laps + 0.2)
            out = evaluate(block, pose, R=R, lookahead=0.6)
            assert out["path.theta"] == pytest.approx(psi + 2 * math.pi * laps, abs=1e-9)
            assert out["target.theta"] - out["path.theta"] == pytest.approx(0.6 / R)


def test_line_geometry():
    block = path.line()
    out = evaluate(block, (2.0, 0.3, 4 * math.pi + 0.1), lookahead=0.5)
    assert (out["target.x"], out["target.y"]) == pytest.approx((2.5, 0.0))
    assert out["error"] == pytest.approx(-0.3)  # left of the line: negative
    assert out["path.theta"] == pytest.approx(4 * math.pi)
    assert out["target.theta"] == pytest.approx(4 * math.pi)
    assert evaluate(block, (-1.0, -0.2, 0.0))["error"] == pytest.approx(0.2)


def test_helpers_agree_on_numpy_and_casadi():
    x, y = np.array([0.0, 1.0, -2.0, 0.5]), np.array([-0.1, 3.0, 3.5, 6.2])
    xs, ys = ca.SX.sym("x"), ca.SX.sym("y")
    err = ca.Function("e", [xs, ys], [path.circle_tracking_error(xs, ys, 3.0)])
    arc = ca.Function("a", [xs, ys], [path.circle_arc_angle(xs, ys, 3.0)])
    np.testing.assert_allclose(np.array(err(x, y)).ravel(), path.circle_tracking_error(x, y, 3.0))
    np.testing.assert_allclose(np.array(arc(x, y)).ravel(), path.circle_arc_angle(x, y, 3.0))
    np.testing.assert_allclose(path.circle_tracking_error(x, y, 3.0),
                               np.hypot(x, y - 3.0) - 3.0)


def test_wrap_angle_and_frames():
    angles = np.array([-7.0, -math.pi, 0.0, 3.0, 7.0, 100.0])
    wrapped = path.wrap_angle(angles)
    assert np.all((wrapped > -math.pi - 1e-12) & (wrapped <= math.pi + 1e-12))
    np.testing.assert_allclose(np.cos(wrapped - angles), 1.0)
    assert path.nearest_branch(0.1, 13.0) == pytest.approx(0.1 + 4 * math.pi)
    local = path.to_local(1.0, 2.0, 1.0, 1.0, math.pi / 2)  # 1 m ahead of a pose facing +y
    assert local == pytest.approx((1.0, 0.0))
    assert path.to_world(*local, 1.0, 1.0, math.pi / 2) == pytest.approx((1.0, 2.0))
