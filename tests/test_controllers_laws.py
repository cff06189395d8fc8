"""Controller laws evaluated at chosen points: signs, magnitudes, surfaces, boundary layer.

Expected values are written from the thesis's laws directly (k = +eta when s e > 0, (5.8)-(5.9),
(B.28); relay +-v (5.30); sat of (6.20)), not from the implementation's helper functions.
"""
from __future__ import annotations

import numpy as np
import pytest

from models import registry

HUGE = 1e9  # u_max / v_max that disables the clip


def outputs(block, inputs, parameters=None, states=None):
    """Outputs of ``block`` by name for given inputs, parameters and continuous states."""
    y = block.functions["output"](0.0, block.start_vector(states), block.discrete_start_vector(),
                                  block.input_vector(inputs), block.parameter_vector(parameters))
    return dict(zip(block.names("outputs"), np.array(y).ravel()))


def relay_gain(eta, surface, error):
    """k of (5.8)/(B.28): +eta when s e > 0, -eta when s e < 0."""
    return eta if surface * error > 0 else -eta


# ---------------------------------------------------------------- position_controller
@pytest.mark.parametrize("r, y, y_dot", [(1.0, 0.5, 0.0), (1.0, 0.5, 100.0),
                                         (-1.0, -0.5, 0.0), (-1.0, -0.5, -100.0),
                                         (0.2, 1.0, 3.0)])
def test_position_smc_relay_sign_and_magnitude(r, y, y_dot):
    blk = registry.create("position_controller", "smc")
    lam, eta = 110.0, 218.9
    out = outputs(blk, {"r": r, "y": y, "y_dot": y_dot}, {"u_max": HUGE})
    e, s = r - y, lam * (r - y) - y_dot
    assert out["s"] == pytest.approx(s)
    assert out["u"] == pytest.approx(relay_gain(eta, s, e) * e)
    # the same point pushes the angle towards the reference when the surface is positive
    assert np.sign(out["u"]) == np.sign(s)


def test_position_voltage_is_clipped_to_the_supply():
    for level in registry.levels("position_controller"):
        blk = registry.create("position_controller", level)
        state = {"K_c": 50.0} if level == "mrac" else None
        assert outputs(blk, {"r": 10.0}, states=state)["u"] == pytest.approx(24.0)
        assert outputs(blk, {"r": -10.0}, states=state)["u"] == pytest.approx(-24.0)
        assert outputs(blk, {"r": 10.0}, {"u_max": HUGE}, state)["u"] > 100.0


def test_position_p_pd_and_mrac_laws():
    point = {"r": 0.3, "y": 0.1, "y_dot": 2.0}
    e, e_dot = 0.2, -2.0
    assert outputs(registry.create("position_controller", "p"), point)["u"] == \
        pytest.approx(17.16 * e)
    assert outputs(registry.create("position_controller", "pd"), point)["u"] == \
        pytest.approx(22.0 * e + 0.04 * e_dot)
    mrac = registry.create("position_controller", "mrac")
    assert outputs(mrac, point, states={"K_c": 3.0})["u"] == pytest.approx(3.0 * e)
    # (4.51): dK_c/dt = beta (y_m_dot - y_dot) (r - y); the model is a 2nd-order lag of r
    dx = np.array(mrac.functions["ode"](0.0, [3.0, 0.05, 1.5], [], [0.3, 0.1, 2.0],
                                        mrac.parameter_vector({"beta": 7.0}))).ravel()
    w_m = 27.8
    np.testing.assert_allclose(dx, [7.0 * (1.5 - 2.0) * e, 1.5,
                                    w_m**2 * (0.3 - 0.05) - 2 * w_m * 1.5])


# ---------------------------------------------------------------- pendulum_controller
PENDULUM_POINTS = [(0.1, 0.0, 0.05, 0.0), (0.1, -1.0, 0.05, -1.0), (-0.2, 0.05, -0.02, 0.5),
                   (0.3, 0.1, -0.1, 0.2)]


def pendulum_point(x, x_dot, theta, theta_dot):
    return {"x": x, "x_dot": x_dot, "theta": theta, "theta_dot": theta_dot}


@pytest.mark.parametrize("state", PENDULUM_POINTS)
def test_pendulum_decoupled_switched_gains(state):
    x, x_dot, theta, theta_dot = state
    out = outputs(registry.create("pendulum_controller", "smc_decoupled"), pendulum_point(*state))
    s1, s2 = 0.7 * x + x_dot, 13.66 * theta + theta_dot
    assert (out["s1"], out["s2"], out["s"]) == pytest.approx((s1, s2, s1 + s2))
    expected = relay_gain(0.49, s1, x) * x + relay_gain(103.6, s2, theta) * theta
    assert out["force"] == pytest.approx(expected)


@pytest.mark.parametrize("state", PENDULUM_POINTS)
def test_pendulum_hyper_relay_is_plus_minus_v(state):
    x, x_dot, theta, theta_dot = state
    out = outputs(registry.create("pendulum_controller", "smc_hyper"), pendulum_point(*state))
    s = 0.7 * x + x_dot + 13.66 * theta + theta_dot  # (5.29)
    assert out["force"] == pytest.approx(90.0 * np.sign(s))


@pytest.mark.parametrize("state", PENDULUM_POINTS)
def test_pendulum_pure_inertial_adds_damping(state):
    x, x_dot, theta, theta_dot = state
    out = outputs(registry.create("pendulum_controller", "smc_pure_inertial"),
                  pendulum_point(*state))
    s1, s2 = 2.0 * x + x_dot, 13.66 * theta + theta_dot
    expected = (relay_gain(4.0, s1, x) * x + relay_gain(103.6, s2, theta) * theta
                + 9.0 * x_dot + 18.16 * theta_dot)
    assert out["force"] == pytest.approx(expected)


def test_pendulum_linear_laws_use_the_thesis_gains():
    state = (0.1, -0.2, 0.03, 0.4)
    p = outputs(registry.create("pendulum_controller", "p"), pendulum_point(*state))
    assert p["force"] == pytest.approx(0.49 * 0.1 + 103.6 * 0.03)  # (5.27)
    pd = outputs(registry.create("pendulum_controller", "pd"), pendulum_point(*state))
    assert pd["force"] == pytest.approx(163.1 * 0.1 - 73.4 * 0.2 + 298.15 * 0.03 + 60.7 * 0.4)


def test_pendulum_upright_pushes_the_cart_under_the_falling_bob():
    """theta > 0 at rest: every level pushes the cart towards +x (u > 0), which rights it."""
    for level in registry.levels("pendulum_controller"):
        out = outputs(registry.create("pendulum_controller", level), pendulum_point(0, 0, 0.05, 0))
        assert out["force"] > 0, level


# ---------------------------------------------------------------- path_controller
def path_point(e_p, e_theta, e_p_dot, e_theta_dot, curvature=1 / 3):
    return {"e_p": e_p, "e_theta": e_theta, "e_p_dot": e_p_dot, "e_theta_dot": e_theta_dot,
            "curvature": curvature}


def test_path_decoupled_and_hyper_switch_on_different_surfaces():
    # s1 = 2*0.05 + 0 = 0.1 > 0, s2 = 20*0.01 - 0.5 = -0.3 < 0, s = -0.2 < 0
    point = path_point(0.05, 0.01, 0.0, -0.5)
    relay = {"phi": 0.0}
    dec = outputs(registry.create("path_controller", "smc_decoupled"), point, relay)
    hyp = outputs(registry.create("path_controller", "smc_hyper"), point, relay)
    assert (dec["s1"], dec["s2"], dec["s"]) == pytest.approx((0.1, -0.3, -0.2))
    ff = 0.8 / 3
    assert dec["yaw_rate_cmd"] == pytest.approx(ff + 5 * 0.05 - 5 * 0.01)   # (6.7)-(6.8)
    assert hyp["yaw_rate_cmd"] == pytest.approx(ff - 5 * 0.05 - 5 * 0.01)   # (6.27)-(6.28)
    assert dec["speed_cmd"] == hyp["speed_cmd"] == pytest.approx(0.8)


def test_path_default_boundary_layer_interpolates():
    point = path_point(0.05, 0.01, 0.0, -0.17)  # s1 = 0.1, s2 = 0.03, s = 0.13 (phi = 0.1)
    dec = outputs(registry.create("path_controller", "smc_decoupled"), point)
    hyp = outputs(registry.create("path_controller", "smc_hyper"), point)
    assert dec["yaw_rate_cmd"] == pytest.approx(0.8 / 3 + 5 * 0.05 * 1.0 + 5 * 0.01 * 0.3)
    assert hyp["yaw_rate_cmd"] == pytest.approx(0.8 / 3 + 5 * 0.05 + 5 * 0.01)


def test_path_p_is_the_feed_forward_plus_fixed_gains():
    out = outputs(registry.create("path_controller", "p"), path_point(-0.1, 0.2, 1.0, 1.0, -0.5),
                  {"V": 1.3, "k1": 2.0, "k2": 3.0})
    assert out["yaw_rate_cmd"] == pytest.approx(1.3 * -0.5 - 2.0 * 0.1 + 3.0 * 0.2)
    assert out["speed_cmd"] == pytest.approx(1.3)


def test_path_controllers_turn_towards_a_path_on_the_left():
    """e_p > 0 (path to the left), no heading error, straight path: positive (left) yaw rate."""
    for level in registry.levels("path_controller"):
        out = outputs(registry.create("path_controller", level), path_point(0.1, 0, 0, 0, 0))
        assert out["yaw_rate_cmd"] > 0, level


# ---------------------------------------------------------------- boundary layer (6.20)
BOUNDARY_CASES = [
    # block, level, inputs at the error point, the input that moves s, d(s)/d(input),
    # gain magnitude, |error|, extra parameters
    ("position_controller", "smc", {"r": 0.5}, "y_dot", -1.0, 218.9, 0.5,
     {"phi": 5.0, "u_max": HUGE}),
    ("pendulum_controller", "smc_decoupled", {"theta": 0.05}, "theta_dot", 1.0, 103.6, 0.05,
     {"phi": 0.2, "eta1": 0.0}),
    ("path_controller", "smc_hyper", {"e_theta": 0.02}, "e_p_dot", 1.0, 5.0, 0.02,
     {"phi": 0.1, "eta1": 0.0}),
]


@pytest.mark.parametrize("block, level, point, mover, ds, eta, error, params", BOUNDARY_CASES)
def test_boundary_layer_is_continuous_and_lipschitz(block, level, point, mover, ds, eta, error,
                                                    params):
    blk = registry.create(block, level)
    control = blk.names("outputs")[0]
    surface = "s" if level in ("smc", "smc_hyper") else "s2"
    phi = params["phi"]
    base = outputs(blk, point, params)[surface]

    def law(s_target, parameters=params):
        """(surface, control) with the moving input set so that the surface is s_target."""
        res = outputs(blk, point | {mover: (s_target - base) / ds}, parameters)
        return res[surface], res[control]

    s_values, u_values = np.array([law(s) for s in np.linspace(-3 * phi, 3 * phi, 601)]).T
    lipschitz = eta * error / phi
    slopes = np.abs(np.diff(u_values)) / np.diff(s_values)
    assert slopes.max() <= lipschitz * (1 + 1e-6)
    assert slopes.max() == pytest.approx(lipschitz, rel=1e-3)  # the bound is attained inside
    inside = np.abs(s_values) <= phi
    np.testing.assert_allclose(u_values[inside], eta * error * s_values[inside] / phi,
                               rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(u_values[~inside], eta * error * np.sign(s_values[~inside]),
                               rtol=1e-9)
    eps = 1e-9
    (s_plus, u_plus), (s_minus, u_minus) = law(eps), law(-eps)
    assert abs(u_plus - u_minus) <= lipschitz * (s_plus - s_minus) * (1 + 1e-6)  # no jump
    # phi = 0 is the relay: a jump of 2 eta |e| across the surface
    relay = params | {"phi": 0.0}
    assert law(eps, relay)[1] - law(-eps, relay)[1] == pytest.approx(2 * eta * error, rel=1e-6)


# ---------------------------------------------------------------- inverse kinematics
def test_inverse_kinematics_inverts_the_track_kinematics():
    blk = registry.create("inverse_kinematics", "differential")
    B, r, n = 0.43, 0.05, 1 / 16
    V, yaw = 0.8, 0.8 / 3  # R = 3 m circle, turning left
    out = outputs(blk, {"speed_cmd": V, "yaw_rate_cmd": yaw})
    track_R, track_L = r * n * out["w_R_ref"], r * n * out["w_L_ref"]
    assert (track_R + track_L) / 2 == pytest.approx(V)          # (3.4)
    assert (track_R - track_L) / B == pytest.approx(yaw)        # (3.3)
    assert track_R > track_L  # the right track is the outer one turning left
    assert out["w_R_ref"] == pytest.approx((V + yaw * B / 2) / r * 16)


# ---------------------------------------------------------------- speed_loop
def test_speed_smc_switches_with_feed_forward():
    blk = registry.create("speed_loop", "smc")
    k_ff = (0.47 * 0.01 + 0.041**2) / 0.041  # 1/K_m of Table 4.1 (3.41)
    far = outputs(blk, {"w_ref": 100.0, "w": 50.0}, {"v_max": HUGE})["v"]
    assert far == pytest.approx(k_ff * 100 + 24.0)
    near = outputs(blk, {"w_ref": 100.0, "w": 102.0}, {"v_max": HUGE})["v"]
    assert near == pytest.approx(k_ff * 100 - 24.0 * 2 / 5)
    assert outputs(blk, {"w_ref": 100.0, "w": 50.0})["v"] == pytest.approx(24.0)


def test_speed_pi_law_and_conditional_integration():
    blk = registry.create("speed_loop", "pi")
    p = blk.parameter_vector()
    out = outputs(blk, {"w_ref": 10.0, "w": 4.0}, states={"integral": 0.3})
    assert out["v"] == pytest.approx(0.2 * 6 + 10 * 0.3)

    def integral_rate(w_ref, w, integral):
        return float(blk.functions["ode"](0.0, [integral], [], [w_ref, w], p))

    assert integral_rate(10.0, 4.0, 0.3) == pytest.approx(6.0)
    assert integral_rate(300.0, 100.0, 0.0) == 0.0    # clipped high and pushing higher: hold
    assert integral_rate(100.0, 300.0, 3.0) == pytest.approx(-200.0)  # clipped but unwinding
    assert integral_rate(-300.0, 0.0, 0.0) == 0.0     # clipped low and pushing lower: hold
