"""DC motor (models/motor.py) against the thesis's numbers and analytic solutions.

Expectations are independent of the block's equations: the steady speed (4.38) and the
speed-torque line (4.36) are evaluated here from Table 4.1, the time constant is read off the
simulated step response, and the first-order response is the closed-form exponential.
"""
from __future__ import annotations

import numpy as np
import pytest

from models import motor, registry
from models.simulate import simulate, steady_state

P = {name: value for name, (_, value, _) in motor.TABLE_4_1.items()}
R_A, K_T, K_B, J, B = P["R_a"], P["K_T"], P["K_b"], P["J"], P["b"]


def steady_speed_438(e_a: float) -> float:
    """(4.38): speed of the motor against the viscous load b alone, rad/s."""
    return e_a * K_T / (K_B * K_T + R_A * B)


def step_speed(level: str, stop: float, step: float, **parameters: float):
    """Speed response to a 24 V step from rest."""
    blk = registry.create("dc_motor", level)
    res = simulate(blk, stop, step, inputs={"pin.v": 24.0}, parameters=parameters)
    return res.time, res["flange.w"], res


def test_steady_speed_is_154_21_rad_s_at_24_V():
    assert steady_speed_438(24.0) == pytest.approx(154.21, abs=5e-3)  # the thesis's number
    for level in ("first_order", "armature"):
        _, w, _ = step_speed(level, 0.5, 1e-3)
        assert w[-1] == pytest.approx(steady_speed_438(24.0), rel=1e-7), level
        eq = steady_state(registry.create("dc_motor", level), inputs={"pin.v": 24.0},
                          free=["w"] + (["i_a"] if level == "armature" else []))
        assert eq["flange.w"] == pytest.approx(154.21, abs=5e-3), level


def test_time_constant_from_the_step_response():
    t, w, _ = step_speed("first_order", 0.1, 1e-4)
    w_final = steady_speed_438(24.0)
    k = int(np.argmax(w >= (1 - np.exp(-1)) * w_final))
    # linear interpolation of the 63.2 % crossing between two output samples
    frac = ((1 - np.exp(-1)) * w_final - w[k - 1]) / (w[k] - w[k - 1])
    t63 = t[k - 1] + frac * (t[k] - t[k - 1])
    assert t63 == pytest.approx(0.0181, abs=5e-5)  # thesis: T_m = 0.018 s
    assert t63 == pytest.approx(motor.time_constant(R_A, J, B, K_T, K_B), rel=1e-4)
    analytic = w_final * (1 - np.exp(-t / t63))
    assert np.max(np.abs(w - analytic)) < 1e-4 * w_final


def test_armature_level_converges_to_first_order_as_inductance_vanishes():
    _, w_ref, _ = step_speed("first_order", 0.05, 1e-4)
    errors = []
    for L_a in (1e-2, 1e-3, 1e-4, 1e-5):
        _, w, _ = step_speed("armature", 0.05, 1e-4, L_a=L_a)
        errors.append(np.max(np.abs(w - w_ref)))
    assert all(a > b for a, b in zip(errors, errors[1:])), errors
    # first order in L_a: the error scales with the electrical time constant L_a/R_a
    assert 8.0 < errors[-2] / errors[-1] < 12.0, errors
    assert errors[-1] < 2e-3 * steady_speed_438(24.0)


@pytest.mark.parametrize("level", ["first_order", "armature"])
def test_voltage_is_clipped_at_v_max(level):
    _, w, _ = step_speed(level, 0.3, 1e-3, v_max=24.0)
    blk = registry.create("dc_motor", level)
    over = simulate(blk, 0.3, 1e-3, inputs={"pin.v": 30.0})
    assert np.allclose(over["flange.w"], w, rtol=1e-8, atol=1e-8)
    below = simulate(blk, 0.3, 1e-3, inputs={"pin.v": -30.0})
    assert below["flange.w"][-1] == pytest.approx(-steady_speed_438(24.0), rel=1e-7)


@pytest.mark.parametrize("level", ["first_order", "armature"])
def test_current_limit_holds(level):
    i_max = 6.1  # rated current, Table 4.1
    _, w, res = step_speed(level, 0.5, 2e-4, i_max=i_max)
    i = res["pin.i"]
    assert np.max(np.abs(i)) <= i_max * (1 + 1e-6)
    assert np.max(i) == pytest.approx(i_max, rel=1e-6)  # the limit is actually reached
    # while limited the torque is K_T i_max, so J w' + b w = K_T i_max: an exponential
    # towards w_inf = K_T i_max / b from where the limit was reached
    limited = np.flatnonzero(i >= i_max * (1 - 1e-9))
    k0 = limited[0]
    assert np.all(np.diff(limited) == 1) and limited[-1] == len(i) - 1
    w_inf, t = K_T * i_max / B, res.time[k0:] - res.time[k0]
    analytic = w_inf + (w[k0] - w_inf) * np.exp(-t * B / J)
    assert np.max(np.abs(w[k0:] - analytic)) < 1e-6 * w_inf
    # 6.1 A cannot hold 154 rad/s against b = 0.01: the speed settles where K_T i_max = b w
    assert w[-1] == pytest.approx(K_T * i_max / B, rel=1e-6)


@pytest.mark.parametrize("tau_load", [0.05, 0.2])
def test_load_torque_reduces_speed_along_the_speed_torque_line(tau_load):
    blk = registry.create("dc_motor", "first_order")
    res = simulate(blk, 0.5, 1e-3, inputs={"pin.v": 24.0, "flange.tau": tau_load})
    w, torque = res["flange.w"][-1], res["torque"][-1]
    # (4.36): theta_dot = e_a/K_b - R_a T/(K_b K_T), T the motor torque
    assert w == pytest.approx(24.0 / K_B - R_A * torque / (K_B * K_T), rel=1e-7)
    # the motor torque balances friction and load
    assert torque == pytest.approx(B * w + tau_load, rel=1e-7)
    # speed drop from the no-load speed: R_a tau_L / (K_b K_T + R_a b)
    drop = R_A * tau_load / (K_B * K_T + R_A * B)
    assert steady_speed_438(24.0) - w == pytest.approx(drop, rel=1e-6)
