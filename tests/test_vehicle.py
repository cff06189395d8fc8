"""Tracked vehicle (models/vehicle.py) against the thesis's formulas, written out here anew.

The thrust formulas (3.21)-(3.22) and (3.39)-(3.40) are evaluated in this file in the thesis's
own form (W, a_y = V^2/rho', s_o, ...) at the speed and radius the simulation produced, and the
paths are checked by fitting circles to the simulated positions.
"""
from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from models import registry, vehicle
from models.errors import InputError
from models.simulate import simulate

P = vehicle.defaults()
W = P["m"] * P["g"]
MU, L, B, H, G = P["mu_t"], P["l"], P["B"], P["h"], P["g"]


def thrust_low_speed(V: float) -> tuple[float, float]:
    """(3.21)-(3.22): outer and inner thrust, low speed."""
    f_r = P["f0"] + P["fs"] * V  # (3.18)
    return f_r * W / 2 + MU * W * L / (4 * B), f_r * W / 2 - MU * W * L / (4 * B)


def thrust_at_speed(V: float, rho: float, mu_t: float = MU) -> tuple[float, float]:
    """(3.39)-(3.40): outer and inner thrust at speed on the turning radius rho' > 0, on a
    ground of lateral resistance mu_t."""
    f_r = P["f0"] + P["fs"] * V
    a_y = V**2 / rho
    s_o = L * a_y / (2 * mu_t * G)  # (3.25)
    turn = mu_t * W * L / (4 * B) * (1 - (a_y / (G * mu_t))**2)
    drag = W * a_y * s_o / (2 * G * rho)
    outer = (W / 2 + H * W * a_y / (B * G)) * f_r + drag + turn
    inner = (W / 2 - H * W * a_y / (B * G)) * f_r + drag - turn
    return outer, inner


def fit_circle(x: np.ndarray, y: np.ndarray) -> tuple[float, float, float]:
    """Least-squares circle (Kasa): centre x, centre y, radius."""
    A = np.column_stack([x, y, np.ones_like(x)])
    a, b, c = np.linalg.lstsq(A, -(x**2 + y**2), rcond=None)[0]
    cx, cy = -a / 2, -b / 2
    return cx, cy, math.sqrt(cx**2 + cy**2 - c)


def run(level: str, stop: float, step: float, v_R: float, v_L: float, **kw):
    return simulate(registry.create("tracked_vehicle", level), stop, step,
                    inputs={"track_R.v": v_R, "track_L.v": v_L} | kw.pop("inputs", {}), **kw)


# ------------------------------------------------------------------ kinematic levels
def test_levels_share_the_contract_ports():
    blk = registry.create("tracked_vehicle", "skid_dynamic")
    assert blk.names("inputs") == ["track_R.v", "track_L.v", "slip_R", "slip_L", "terrain.mu_t"]
    assert "mu_t" not in blk.names("parameters")  # the terrain is an input (it may change)
    assert blk.names("outputs") == ["x", "y", "theta", "V", "yaw_rate", "track_R.f",
                                    "track_L.f", "turning_radius"]
    for c in ("track_R", "track_L"):
        con = blk.connector(c)
        assert con.kind == "translational"
        assert con.port("v") in blk.names("inputs") and con.port("f") in blk.names("outputs")
    ports = {lvl: registry.interface(registry.create("tracked_vehicle", lvl))
             for lvl in registry.levels("tracked_vehicle")}
    assert set(ports) == {"kinematic", "slip_kinematic", "skid_dynamic"}
    assert ports["kinematic"] == ports["slip_kinematic"] == ports["skid_dynamic"]


@pytest.mark.parametrize("level", ["kinematic", "slip_kinematic"])
def test_straight_line(level):
    res = run(level, 10.0, 0.5, 0.5, 0.5, start={"px": 1.0, "heading": 0.3})
    assert res["x"][-1] == pytest.approx(1.0 + 5.0 * math.cos(0.3), rel=1e-9)
    assert res["y"][-1] == pytest.approx(5.0 * math.sin(0.3), rel=1e-9)
    assert np.allclose(res["theta"], 0.3) and np.allclose(res["yaw_rate"], 0.0)
    assert np.all(res["turning_radius"] == P["rho_max"])
    f_r = P["f0"] + P["fs"] * 0.5  # straight: each track pushes half the rolling resistance
    assert res["track_R.f"][-1] == pytest.approx(f_r * W / 2, rel=1e-12)
    assert res["track_L.f"][-1] == pytest.approx(f_r * W / 2, rel=1e-12)


def test_pivot_turn():
    res = run("kinematic", 5.0, 0.5, 0.2, -0.2)
    assert np.allclose(res["x"], 0.0, atol=1e-12) and np.allclose(res["y"], 0.0, atol=1e-12)
    assert res["theta"][-1] == pytest.approx(0.4 / B * 5.0, rel=1e-9)  # (3.3)
    assert np.allclose(res["turning_radius"], 0.0)
    # each track meets its own rolling resistance plus the full turning moment (3.20)
    F_R, F_L = res["track_R.f"][-1], res["track_L.f"][-1]
    assert F_R == pytest.approx(P["f0"] * W / 2 + MU * W * L / (4 * B), rel=1e-9)
    assert F_L == pytest.approx(-F_R, rel=1e-12)


@pytest.mark.parametrize("v_R, v_L", [(0.9, 0.7), (0.7, 0.9)])
def test_circle_radius_follows_3_6(v_R, v_L):
    rho = B * (v_R + v_L) / (2 * (v_R - v_L))  # (3.6), signed: negative turning right
    res = run("kinematic", 20.0, 0.05, v_R, v_L)
    cx, cy, radius = fit_circle(res["x"], res["y"])
    assert radius == pytest.approx(abs(rho), rel=1e-6)  # integrator tolerance ~1e-7
    assert (cx, cy) == pytest.approx((0.0, rho), abs=1e-6)  # centre on the inner side
    assert res["turning_radius"][-1] == pytest.approx(rho, rel=1e-12)
    # the thrust output is the quasi-steady (3.39)-(3.40) on that circle, outer = faster track
    outer, inner = thrust_at_speed((v_R + v_L) / 2, abs(rho))
    expected = (outer, inner) if rho > 0 else (inner, outer)
    assert (res["track_R.f"][-1], res["track_L.f"][-1]) == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("slip, radius", [(0.0, 3.0), (0.02, 3.49), (0.03, 3.81),
                                          (0.04, 4.19)])
def test_outer_track_slip_widens_the_R3_circle(slip, radius):
    V, R = 0.8, 3.0
    v_R, v_L = V * (1 + B / (2 * R)), V * (1 - B / (2 * R))  # commanded R = 3 m circle
    res = run("slip_kinematic", 30.0, 0.05, v_R, v_L, inputs={"slip_R": slip})
    g_R, g_L = v_R * (1 - slip), v_L
    rho = B * (g_R + g_L) / (2 * (g_R - g_L))  # (3.10)
    _, _, fitted = fit_circle(res["x"], res["y"])
    assert fitted == pytest.approx(rho, rel=1e-6)
    assert fitted == pytest.approx(radius, abs=5e-3)  # the thesis's 3.49, 3.81, 4.19 m
    assert res["turning_radius"][-1] == pytest.approx(rho, rel=1e-12)
    assert res["yaw_rate"][-1] == pytest.approx((g_R - g_L) / B, rel=1e-12)  # (3.11)


def test_slip_is_ignored_by_the_kinematic_level():
    with_slip = run("kinematic", 5.0, 0.5, 0.9, 0.7, inputs={"slip_R": 0.04, "slip_L": 0.01})
    without = run("kinematic", 5.0, 0.5, 0.9, 0.7)
    assert np.array_equal(with_slip["x"], without["x"])


# ------------------------------------------------------------------ thrust and resistance
def test_required_thrust_is_callable_with_numbers_and_gives_the_sizing_numbers():
    F_R, F_L = vehicle.required_thrust(0.8, 0.8 / 3.0)
    assert isinstance(F_R, float) and isinstance(F_L, float)
    assert (F_R, F_L) == pytest.approx(thrust_at_speed(0.8, 3.0), rel=1e-12)
    assert F_R > 190.0  # the outer track on concrete, PRODUCT.md's drive sizing note
    assert MU * W * L / 4 == pytest.approx(80.3, abs=0.05)  # M_r of (3.20)
    # grass (Table 3.2 rubber, up to 1.14) asks more
    assert vehicle.required_thrust(0.8, 0.8 / 3.0, {"mu_t": 1.14})[0] > F_R


def test_turning_resistance_falls_with_lateral_acceleration_and_vanishes_at_sliding():
    low = vehicle.turning_resistance(0.1, 0.2)  # a_y = 0.02 m/s2
    assert float(low) == pytest.approx(MU * W * L / 4, rel=1e-5)  # (3.20)
    V, rho = 2.0, 2.0
    assert float(vehicle.turning_resistance(V, V / rho)) == pytest.approx(
        MU * W * L / 4 * (1 - (V**2 / rho / (G * MU))**2), rel=1e-12)  # (3.27)
    sliding = math.sqrt(1.01 * MU * G * rho)  # a_y just above mu_t g
    assert float(vehicle.turning_resistance(sliding, sliding / rho)) == 0.0
    assert float(vehicle.turning_resistance(0.8, -0.8 / 3)) < 0  # opposes a right turn


def test_wong_thrust_relation():
    W_i = W / 2
    for v_t, i in [(0.8, 0.02), (1.5, 0.1), (3.0, 0.5)]:  # |v_t| >> v_slip: Wong's form
        v_g = v_t * (1 - i)
        F = float(vehicle.track_thrust(v_t, v_g, W_i))
        u = i * L / P["K"]
        wong = P["mu_a"] * W_i * (1 - (1 - math.exp(-u)) / u)
        assert F == pytest.approx(wong, rel=2e-3)  # v_slip = 0.05 m/s changes i by < 0.2 %
        assert float(vehicle.track_thrust(v_t, v_g, W_i, {"v_slip": 1e-9})) == pytest.approx(
            wong, rel=1e-9)
    assert float(vehicle.track_thrust(0.8, 0.8, W_i)) == 0.0  # no slip, no thrust
    # odd (skidding brakes), bounded by mu_a W_i, continuous through zero slip and zero speed
    assert float(vehicle.track_thrust(0.7, 0.8, W_i)) == pytest.approx(
        -float(vehicle.track_thrust(0.8, 0.7, W_i)), rel=0.2)
    assert float(vehicle.track_thrust(0.0, 1.0, W_i)) == pytest.approx(-P["mu_a"] * W_i,
                                                                       rel=1e-2)
    tiny = [float(vehicle.track_thrust(0.0, dv, W_i)) for dv in (-1e-7, 0.0, 1e-7)]
    assert tiny[1] == 0.0 and abs(tiny[0]) < 0.1 and tiny[0] == pytest.approx(-tiny[2])
    grid = np.linspace(-2.0, 2.0, 401)
    forces = np.array([float(vehicle.track_thrust(1.0, g, W_i)) for g in grid])
    assert np.all(np.abs(forces) < P["mu_a"] * W_i)
    assert np.all(np.diff(forces) < 0)  # a faster ground means less thrust, monotonically


# ------------------------------------------------------------------ skid_dynamic
def steady_run(v_R: float, v_L: float, **parameters: float):
    """Drive skid_dynamic from rest with constant track speeds until steady."""
    res = run("skid_dynamic", 20.0, 0.05, v_R, v_L, parameters=parameters)
    last = slice(-40, None)  # the last 2 s
    assert np.ptp(res["V"][last]) < 1e-9 and np.ptp(res["yaw_rate"][last]) < 1e-9
    return res


def test_steady_thrust_at_low_speed_is_3_21():
    res = steady_run(0.14, 0.06)
    V, rho = res["V"][-1], res["turning_radius"][-1]
    assert 0 < V < 0.15 and 0 < rho < 1.0 and V**2 / rho < 0.02  # slow, tight left turn
    outer, inner = thrust_low_speed(V)
    # the terms (3.21) neglects are ~1e-2 N here
    assert res["track_R.f"][-1] == pytest.approx(outer, abs=0.05)
    assert res["track_L.f"][-1] == pytest.approx(inner, abs=0.05)
    assert (res["track_R.f"][-1], res["track_L.f"][-1]) == pytest.approx(
        thrust_at_speed(V, rho), abs=1e-3)


def test_steady_thrust_at_speed_is_3_39_3_40():
    res = steady_run(2.2, 1.4)
    V, rho = res["V"][-1], res["turning_radius"][-1]
    a_y = V**2 / rho
    assert a_y > 1.5  # centrifugal effects matter
    assert rho == pytest.approx(V / res["yaw_rate"][-1])
    outer, inner = thrust_at_speed(V, rho)
    assert res["track_R.f"][-1] == pytest.approx(outer, rel=1e-8)
    assert res["track_L.f"][-1] == pytest.approx(inner, rel=1e-8)
    low_outer, low_inner = thrust_low_speed(V)  # and (3.21)-(3.22) are off by newtons
    assert abs(res["track_R.f"][-1] - low_outer) > 2.0
    assert abs(res["track_L.f"][-1] - low_inner) > 2.0
    # slip makes the turn wider than the track speeds command (3.10 with i_R > 0 > i_L)
    assert rho > B * (2.2 + 1.4) / (2 * (2.2 - 1.4))


def test_turning_right_mirrors_turning_left():
    left, right = steady_run(1.0, 0.6), steady_run(0.6, 1.0)
    assert np.allclose(right["y"], -left["y"], atol=1e-6)  # to the integrator's tolerance
    assert np.allclose(right["x"], left["x"], atol=1e-6)
    assert np.allclose(right["yaw_rate"], -left["yaw_rate"], atol=1e-6)
    assert np.allclose(right["track_R.f"], left["track_L.f"], atol=1e-5)
    assert np.allclose(right["track_L.f"], left["track_R.f"], atol=1e-5)
    assert right["turning_radius"][-1] == pytest.approx(-left["turning_radius"][-1])


def resistance_power(V, yaw_rate):
    """Power dissipated by the resistances of 3.3, from the thesis's formulas, directions
    smoothed by tanh with the block's default widths."""
    a_y = V * yaw_rate
    f_r = P["f0"] + P["fs"] * np.abs(V)
    power = 0.0
    for side in (+1, -1):  # right (outer in a left turn), left
        ground = V + side * yaw_rate * B / 2
        load = W / 2 + side * H * W * a_y / (B * G)  # (3.30)-(3.31)
        power = power + f_r * load * np.tanh(ground / P["v_smoothing"]) * ground  # (3.32)
    M_r = MU * W * L / 4 * np.maximum(1 - (a_y / (G * MU))**2, 0)  # (3.27)
    power = power + M_r * np.tanh(yaw_rate / P["yaw_smoothing"]) * yaw_rate
    s_o = L * np.abs(a_y) / (2 * MU * G)  # (3.25)
    drag = P["m"] * s_o * yaw_rate**2 * np.tanh(V / P["v_smoothing"])  # (3.36)
    return power + drag * V


def test_power_balance():
    v_R, v_L = 1.0, 0.6
    res = run("skid_dynamic", 3.0, 1e-3, v_R, v_L)
    V, yaw = res["V"], res["yaw_rate"]
    F_R, F_L = res["track_R.f"], res["track_L.f"]
    ground_R, ground_L = V + yaw * B / 2, V - yaw * B / 2
    thrust_power = F_R * v_R + F_L * v_L  # what the drive delivers
    body_power = F_R * ground_R + F_L * ground_L  # what reaches the vehicle
    assert np.all(thrust_power - body_power >= -1e-9)  # track slip only dissipates
    # kinetic energy grows by what reaches the body minus what the resistances dissipate
    kinetic = P["m"] * V**2 / 2 + P["Iz"] * yaw**2 / 2
    net = body_power - resistance_power(V, yaw)
    gained = np.concatenate([[0.0], np.cumsum((net[1:] + net[:-1]) / 2 * np.diff(res.time))])
    assert np.max(np.abs(kinetic - gained)) < 2e-3 * kinetic[-1]
    # in the steady turn all of the body power goes into the resistances
    assert body_power[-1] == pytest.approx(resistance_power(V[-1], yaw[-1]), rel=1e-6)
    assert thrust_power[-1] > resistance_power(V[-1], yaw[-1]) > 0


def test_standstill_is_an_equilibrium_without_singularity():
    res = run("skid_dynamic", 2.0, 0.1, 0.0, 0.0)
    for name in ("x", "y", "V", "yaw_rate", "track_R.f", "track_L.f"):
        assert np.all(res[name] == 0.0), name
    assert np.all(np.isfinite(res["turning_radius"]))


# ------------------------------------------------------------------ terrain input
GRASS = 1.14  # rubber on grass, upper end of Table 3.2 (concrete: 0.9)
SOFT_GRASS = 0.67  # its lower end


def concrete_then(mu_t: float, t_change: float):
    """terrain.mu_t as a function of time: concrete (0.9) before ``t_change`` s, then mu_t."""
    return lambda t: ca.if_else(t < t_change, MU, mu_t)


@pytest.mark.parametrize("level", ["kinematic", "slip_kinematic"])
def test_terrain_step_changes_the_required_thrust_by_3_21(level):
    """A slow turn (a_y = 0.06 m/s2) on concrete, then grass from t = 2 s: the quasi-steady
    thrust jumps by (mu_grass - mu_concrete) W l / (4 B) on each track, outer up, inner down;
    the kinematic path does not notice."""
    v_R, v_L = 0.3, 0.2  # both tracks well outside the rolling-resistance smoothing band
    V, rho = (v_R + v_L) / 2, B * (v_R + v_L) / (2 * (v_R - v_L))  # (3.6)
    res = run(level, 4.0, 0.5, v_R, v_L, inputs={"terrain.mu_t": concrete_then(GRASS, 2.0)})
    before = (res["track_R.f"][0], res["track_L.f"][0])
    after = (res["track_R.f"][-1], res["track_L.f"][-1])
    assert before == pytest.approx(thrust_at_speed(V, rho, MU), rel=1e-9)
    assert after == pytest.approx(thrust_at_speed(V, rho, GRASS), rel=1e-9)
    jump = (GRASS - MU) * W * L / (4 * B)  # (3.21) on grass minus (3.21) on concrete: 49 N
    assert after[0] - before[0] == pytest.approx(jump, rel=1e-3)
    assert after[1] - before[1] == pytest.approx(-jump, rel=1e-3)
    assert np.array_equal(res["x"], run(level, 4.0, 0.5, v_R, v_L)["x"])


def test_soft_grass_lets_skid_dynamic_turn_tighter_with_less_thrust():
    """Same track speeds on concrete, then on grass of the lowest lateral resistance (0.67,
    Table 3.2): less turning resistance, so less skid and slip and a tighter turn, and the new
    steady state is again (3.39)-(3.40), now with mu_t = 0.67."""
    res = run("skid_dynamic", 30.0, 0.05, 1.0, 0.6,
              inputs={"terrain.mu_t": concrete_then(SOFT_GRASS, 15.0)})
    on_concrete, on_grass = np.searchsorted(res.time, 15.0) - 1, -1
    for k, mu_t in ((on_concrete, MU), (on_grass, SOFT_GRASS)):
        V, rho = res["V"][k], res["turning_radius"][k]
        assert (res["track_R.f"][k], res["track_L.f"][k]) == pytest.approx(
            thrust_at_speed(V, rho, mu_t), rel=1e-6)
    assert res["turning_radius"][on_grass] < res["turning_radius"][on_concrete]
    drop = (MU - SOFT_GRASS) * W * L / (4 * B)  # (3.21): 48 N less on the outer track
    assert res["track_R.f"][on_concrete] - res["track_R.f"][on_grass] == pytest.approx(
        drop, rel=0.05)  # the rest is (3.39)'s speed terms at the new radius


def test_hard_grass_is_beyond_the_steerability_limit():
    """Upper end of grass (1.14): the outer track would need f_r W/2 + mu_t W l/(4 B) (3.21),
    more than its traction limit mu_a W/2, so the vehicle cannot skid-steer any more (Wong's
    steerability condition l/B < 2 (mu_a - f_r)/mu_t): the yaw rate collapses although the
    track speeds still command a tight turn."""
    f_r = P["f0"] + P["fs"] * 0.8
    assert f_r * W / 2 + GRASS * W * L / (4 * B) > P["mu_a"] * W / 2  # the condition fails
    res = run("skid_dynamic", 30.0, 0.05, 1.0, 0.6, inputs={"terrain.mu_t": GRASS})
    commanded = (1.0 - 0.6) / B  # (3.3) without slip
    assert 0 < res["yaw_rate"][-1] < 0.03 * commanded
    assert res["track_R.f"][-1] < P["mu_a"] * W / 2 < thrust_low_speed(res["V"][-1])[0] \
        + (GRASS - MU) * W * L / (4 * B)


def test_unknown_parameter_name_is_an_input_error():
    with pytest.raises(InputError, match="'mu'.*mu_t"):
        vehicle.required_thrust(0.8, 0.2, {"mu": 0.5})
